"""bench/oracle_mpc.py's prediction model and QP against the env that flies them."""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from inversion_gym.envs import ManeuverEnv
from inversion_gym.envs.layout import S

_BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(_BENCH))  # oracle_mpc imports its sibling saturation_headroom
_SPEC = importlib.util.spec_from_file_location("oracle_mpc", _BENCH / "oracle_mpc.py")
mpc = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(mpc)
sys.path.remove(str(_BENCH))

KWARGS = {**mpc.KWARGS, "action_repeat": 4, "clip_command": True}


def _prediction_errors(tau_model=None):
    """Per component (x, actuator positions), the summed |prediction - env| and the summed |change| over 60
    agent steps of random surface commands."""
    env = ManeuverEnv(**KWARGS, action_mode="direct")
    env.reset(seed=950_001)
    limits = np.radians(env.config.position_limits_deg)
    tau = env.config.actuator_tau if tau_model is None else tau_model
    rng = np.random.default_rng(0)
    errors, changes = np.zeros(10), np.zeros(10)
    command = np.zeros(3)
    for _ in range(60):
        x, u_now = env.state, env._s[S["actuators"]].copy()
        command = np.clip(command + rng.uniform(-1, 1, 3) * np.radians(0.8), -limits / 3, limits / 3)
        m = mpc.discrete_model(env.episode.plant, x, u_now, tau, mpc.DT)
        s0 = np.concatenate([x, u_now])
        predicted = m[:, :10] @ s0 + m[:, 10:13] @ command + m[:, 13]
        env.step((command / limits).astype(np.float32))
        actual = np.concatenate([env.state, env._s[S["actuators"]]])
        errors += np.abs(predicted - actual)
        changes += np.abs(actual - s0)
    return errors, changes


def test_the_prediction_model_is_the_envs_next_state():
    """One agent step (0.02 s, four control steps of the env's RK4 with realistic actuators), predicted by the
    model linearised at the step's start with the actuators' lag: every component's change within 10 %
    (measured: within 3.1 %); the same model without the lag misses the rates by 19 to 59 %."""
    errors, changes = _prediction_errors()
    assert np.all(errors <= 0.1 * changes), errors / changes
    no_lag, _ = _prediction_errors(tau_model=1e-4)
    assert np.all(no_lag[:3] > 0.15 * changes[:3]), no_lag[:3] / changes[:3]


@pytest.mark.parametrize("seed", [950_001, 950_005])
def test_the_qp_respects_the_limits_and_beats_the_law_on_a_saturated_roll(seed):
    """On draws where the ailerons saturate, the first QP command lies within the position limits and one
    rate-limited move of the actuators, and the MPC that knows the aircraft tracks the commanded maneuver
    better than the combined law (what bench/oracle_mpc.py reports)."""
    kwargs = {**KWARGS, "clip_inversion": True, "residual_scale_deg": (mpc.SCALE_DEG,) * 3}
    env = ManeuverEnv(**kwargs)
    cfg = env.config
    limits, rates = np.radians(cfg.position_limits_deg), np.radians(cfg.rate_limits_deg_s)
    env.reset(seed=seed)
    u_now = env._s[S["actuators"]].copy()
    u = mpc._mpc_input(
        env.episode.plant,
        env.episode.reference,
        0.0,
        env.state,
        u_now,
        limits,
        rates,
        math.radians(5.0),
        0.5,
        cfg.actuator_tau,
    )
    assert np.all(np.abs(u) <= limits + 1e-9)
    info, failures = mpc.fly(env, seed, limits, rates, math.radians(5.0), 0.5)
    _, law_info = mpc._fly(ManeuverEnv(**kwargs), seed)  # the combined law alone on the same draw
    assert info["termination"] == "time_limit" and failures == 0
    assert info["rms_error_deg"] < 0.8 * law_info["rms_error_deg"], (info["rms_error_deg"], law_info["rms_error_deg"])


def test_the_offset_free_estimate_brings_the_design_model_to_the_aircraft():
    """Planned on the law's design model (condition I) on a draw whose derivatives are off by up to 30 %, the
    one-step prediction of the aircraft states misses the env by a large share of their change; adding the
    last step's miss (the offset-free MPC's disturbance estimate, ``MPCController(offset_free=True)``) cuts
    that miss for the angular rates at least in half, and fits the env better in total (measured: the rates'
    miss 17 to 32 % of their change without it, 7 to 14 % of that with it)."""
    env = ManeuverEnv(**KWARGS, action_mode="direct")
    env.reset(seed=950_001)
    limits = np.radians(env.config.position_limits_deg)
    design, tau = env.episode.design, env.config.actuator_tau
    rng = np.random.default_rng(1)
    plain, offset_free, changes = np.zeros(7), np.zeros(7), np.zeros(7)
    command, last_miss = np.zeros(3), None
    for _ in range(60):
        x, u_now = env.state, env._s[S["actuators"]].copy()
        command = np.clip(command + rng.uniform(-1, 1, 3) * np.radians(0.8), -limits / 3, limits / 3)
        m = mpc.discrete_model(design, x, u_now, tau, mpc.DT)
        predicted = m[:7, :10] @ np.concatenate([x, u_now]) + m[:7, 10:13] @ command + m[:7, 13]
        env.step((command / limits).astype(np.float32))
        miss = env.state - predicted
        if last_miss is not None:
            plain += np.abs(miss)
            offset_free += np.abs(miss - last_miss)
            changes += np.abs(env.state - x)
        last_miss = miss
    assert np.all(plain[:3] > 0.1 * changes[:3]), plain[:3] / changes[:3]
    assert np.all(offset_free[:3] < 0.5 * plain[:3]), offset_free[:3] / plain[:3]
    assert offset_free.sum() < plain.sum()


def test_the_pooled_rms_is_the_suites():
    """oracle_mpc's pooled RMS of a set of episodes (from each one's RMS and samples) equals the suite's
    pooled RMS, which sums the squared errors per output, on the same draws of the narrowed profile."""
    from inversion_gym.agents.suite import baseline_method, run_method, summarise

    kwargs = {**mpc.KWARGS, "envelope": mpc.NARROWED}
    env = ManeuverEnv(**kwargs)
    seeds = [1_000_000, 1_000_001, 1_000_002]
    rows = []
    for seed in seeds:
        _, info = mpc._fly(env, seed)
        rows.append({"law": mpc._episode_rms(info), "law_samples": int(info["samples"])})
    method = baseline_method("anti_windup+governor")
    suite_kwargs = {k: v for k, v in kwargs.items() if k != "saturation"}
    pooled = summarise(run_method(method, suite_kwargs, seeds), "phi_alpha_beta")["rms_error_deg"]
    assert mpc._pooled(rows, "law") == pytest.approx(pooled, rel=1e-9)
    assert np.ptp([r["law"] for r in rows]) > 1e-3  # the draws differ: a plain mean of the RMS would not pass
