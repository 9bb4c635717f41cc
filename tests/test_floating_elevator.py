"""bench/floating_elevator.py: the pitch analysis agrees with Eq. (1) and with the env's flights, and the
sampling oracle's rollouts are the env's own flight."""

import importlib.util
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
from inversion_gym.agents.suite import parse_faults

from inversion_gym.dynamics import state_derivative
from inversion_gym.envs import kernel as K
from inversion_gym.envs.layout import S

_PATH = Path(__file__).resolve().parents[1] / "bench" / "floating_elevator.py"
_SPEC = importlib.util.spec_from_file_location("floating_elevator", _PATH)
fe = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(fe)

SETTINGS = {"task": "phi_alpha_beta", "uncertainty": "uniform", "spread": 0.3, "actuators": "ideal"}


def _plant(seed: int):
    env = gym.make("InversionGym/PhiAlphaBeta-v0", uncertainty="uniform", spread=0.3).unwrapped
    env.reset(seed=seed)
    return env.episode.plant


def test_the_pitch_eigenvalue_is_that_of_eq_1_with_the_elevator_trailing():
    """The 2x2 pitch matrix's eigenvalue equals that of the (alpha, q) block of Eq. (1)'s Jacobian at trim,
    taken by central differences with de = trail x dalpha substituted; a wrong sign of the trail fails it."""
    for seed in (1_000_003, 1_000_004, 1_000_009):
        plant = _plant(seed)

        def xdot(x, plant=plant):
            return state_derivative(x, np.array([0.0, 0.0, fe.TRAIL * (x[3] - plant.alpha0)]), plant)

        x0, h = np.array([0.0, 0.0, 0.0, plant.alpha0, 0.0, 0.0, 0.0]), 1e-6
        jac = np.zeros((2, 2))
        for j, slot in enumerate((3, 1)):  # (alpha, q)
            e = np.zeros(7)
            e[slot] = h
            d = (xdot(x0 + e) - xdot(x0 - e)) / (2 * h)
            jac[:, j] = d[[3, 1]]
        assert abs(fe.pitch_eigenvalue(plant) - np.linalg.eigvals(jac).real.max()) < 1e-5
        if seed != 1_000_003:  # pitch-unstable with the elevator trailing; stable were it to lead
            assert fe.pitch_eigenvalue(plant) > 1.0 and fe.pitch_eigenvalue(plant, trail=+1.0) < 0.0


def test_the_aileron_and_rudder_do_not_enter_the_pitch_rows():
    """Eq. (1)'s B(x): row q is (0, 0, mbar_de), row alpha (0, 0, z_de) (MODEL.md)."""
    plant = _plant(1_000_004)
    rows = fe.pitch_rows_of_b(plant)
    np.testing.assert_allclose(rows["q"], [0.0, 0.0, plant.mbar_de], atol=1e-6)
    np.testing.assert_allclose(rows["alpha"], [0.0, 0.0, plant.z_de], atol=1e-6)
    assert plant.z_de != 0.0


def test_the_laws_depart_where_the_trailing_elevator_makes_pitch_unstable():
    """The env's flights with the fault agree with the linear analysis on these draws: the pitch-unstable
    ones (1.94 and 2.57 /s) depart at the alpha limit, the stable ones (-0.88, 0.05 /s) fly to the end."""
    seeds = [1_000_003, 1_000_004, 1_000_006, 1_000_009]
    flights = fe.law_flights("inversion", SETTINGS, seeds)
    for seed, flight in zip(seeds, flights, strict=True):
        unstable = fe.pitch_eigenvalue(_plant(seed)) > 0.5
        assert (flight["termination"] == "alpha_limit") == unstable, (seed, flight)
        assert unstable or flight["termination"] == "time_limit"


def test_a_cloned_kernel_row_flies_as_the_env_itself():
    """The oracle's premise: a kernel row copied mid-flight and flown with some residuals reproduces, bit for
    bit, a separate env flown with the same residuals from the same reset; planning leaves the flight as it
    was."""
    fault = parse_faults([fe.FAULT])[0]
    kwargs = fe.oracle_env_kwargs("ideal")
    vec = gym.make_vec(
        "InversionGym/PhiAlphaBeta-v0", num_envs=3, vectorization_mode="vector_entry_point", **kwargs
    ).unwrapped
    vec.reset(seed=[1_000_004] * 3, options={"fault": fault})
    single = gym.make("InversionGym/PhiAlphaBeta-v0", **kwargs).unwrapped
    single.reset(seed=1_000_004, options={"fault": fault})
    batch = vec._batch
    obs, out = np.zeros((3, vec.config.obs_dim), np.float32), np.zeros((3, K.NOUT))
    for _ in range(120):  # 2.4 s: past the fault at 2 s
        batch.step(np.zeros((3, 3)), obs, out, False)
        single.step(np.zeros(3, np.float32))
    rng = np.random.default_rng(1)
    plans = np.clip(0.3 * rng.standard_normal((2, 20, 3)), -1.0, 1.0).astype(np.float32)
    plans[:, :, 2] = 0.0
    limits = {k: math.radians(30.0) for k in ("alpha", "beta", "theta")}
    flight = batch.S[0].copy()
    here = batch.S[0].copy()
    costs = fe.rollout_cost(batch, here, plans.astype(np.float64), obs, out, limits)
    np.testing.assert_array_equal(batch.S[0], flight)
    assert costs.shape == (2,) and np.all(np.isfinite(costs)) and costs[0] != costs[1]
    for k in range(20):
        single.step(plans[0, k])
    np.testing.assert_array_equal(batch.S[1, S["x"]], single.state)


def test_an_oracle_that_never_deviates_flies_the_law_beneath_it():
    """With one sample the oracle's plan stays the zero residual, so its flight is that of its own env
    settings with zero action: the same end at the same time as a separate env flown so."""
    env = gym.make("InversionGym/PhiAlphaBeta-v0", **fe.oracle_env_kwargs("ideal")).unwrapped
    env.reset(seed=1_000_009, options={"fault": parse_faults([fe.FAULT])[0]})
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        if terminated or truncated:
            break
    oracle = fe.fly_oracle(1_000_009, "ideal", samples=1, horizon=0.2, iterations=1, replan=0.1, knot=0.1)
    assert oracle["termination"] == info["termination"] == "alpha_limit"
    assert oracle["t_s"] == round(float(info["t"]), 3)
    assert oracle["rms_error_deg"] == round(float(info["rms_error_deg"]), 4)
