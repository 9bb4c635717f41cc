"""The incremental correction of the base law (``inversion_gym.incremental``, the env's ``incremental_deg``)."""

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from inversion_gym.agents import IncrementalExpert

from inversion_gym.aircraft import load_condition
from inversion_gym.dynamics import B, X
from inversion_gym.envs.layout import OBS, OBS_SCALE, S
from inversion_gym.envs.maneuver import ManeuverEnv
from inversion_gym.envs.vector import ManeuverVectorEnv
from inversion_gym.incremental import incremental_corrections

REAL = dict(uncertainty="uniform", spread=0.3, actuators="realistic", clip_command=True, observe_mismatch=True)


def test_the_correction_solves_the_design_models_rate_rows():
    """du = -D1_d(alpha)^-1 m against numpy's solve of the (p, q, r) rows of Eq. (1)'s B (dynamics.B)."""
    design = load_condition("I").design_model()
    rng = np.random.default_rng(3)
    alpha = rng.uniform(-0.2, 0.6, 50)
    mismatch = rng.normal(0.0, 2.0, (50, 3))
    x = np.zeros((50, 7))
    x[:, X.alpha] = alpha
    truth = -np.linalg.solve(B(x, design)[:, :3, :], mismatch[:, :, None])[:, :, 0]
    got = incremental_corrections(alpha, mismatch, design.array, np.full(3, 1e9))
    np.testing.assert_allclose(got, truth, rtol=1e-12, atol=1e-14)
    bound = np.array([0.01, 0.02, 0.03])
    clipped = incremental_corrections(alpha, mismatch, design.array, bound)
    np.testing.assert_allclose(clipped, np.clip(truth, -bound, bound), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize(
    "condition",
    [
        {},
        {"turbulence": "moderate", "sensor_noise": "typical"},
        {"sensor_noise": "typical", "fault": "stuck:aileron:1"},
    ],
    ids=["clean", "real", "fault"],
)
def test_a_zero_action_flies_the_incremental_expert_at_every_sample(condition):
    """At 50 Hz agent steps (action_repeat 4) with a zero action, the base flies what the incremental expert
    commands as a 200 Hz policy (read from float32 observations): the same surfaces at every agent step."""
    n, seeds = 8, list(range(700, 708))
    kw = {**REAL, "saturation": "anti_windup+governor", **condition}
    expert = IncrementalExpert((20, 20, 20))
    policy = ManeuverVectorEnv(n, autoreset_mode=AutoresetMode.DISABLED, residual_scale_deg=(20, 20, 20), **kw)
    base = ManeuverVectorEnv(
        n, autoreset_mode=AutoresetMode.DISABLED, incremental_deg=(20, 20, 20), action_repeat=4, **kw
    )
    obs, _ = policy.reset(seed=seeds)
    base.reset(seed=seeds)
    for k in range(320):
        obs, _, _, _, info = policy.step(expert.predict(obs)[0])
        if k % 4 == 3:
            _, _, _, _, info_base = base.step(np.zeros((n, 3), np.float32))
            np.testing.assert_allclose(np.degrees(info_base["u_applied"]), np.degrees(info["u_applied"]), atol=1e-4)
            np.testing.assert_allclose(base.states, policy.states, atol=1e-6)


def test_the_nominal_aircraft_flies_the_law_itself():
    """No mismatch on the nominal aircraft in still air: the correction is zero and the flight the law's."""
    runs = []
    for extra in ({}, {"incremental_deg": (20, 20, 20)}):
        env = ManeuverEnv(task="p_alpha_beta", actuators="realistic", observe_mismatch=True, **extra)
        obs, _ = env.reset(options={"scenario": "nominal"})
        runs.append([obs] + [env.step(np.zeros(3, np.float32))[0] for _ in range(200)])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))


def test_the_correction_cancels_the_mismatch():
    """On uncertain aircraft the correction brings the rates to the law's commands: the rate errors of the
    (p, alpha, beta) task's rate loop fall well below the law's alone."""

    def rate_error(**extra):
        env = ManeuverVectorEnv(16, autoreset_mode=AutoresetMode.DISABLED, task="p_alpha_beta", **REAL, **extra)
        env.reset(seed=list(range(40, 56)))
        errors = []
        for _ in range(300):
            env.step(np.zeros((16, 3), np.float32))
            errors.append(env.states[:, :3] - env.rate_commands)
        return np.sqrt(np.mean(np.square(errors)))

    assert rate_error(incremental_deg=(20, 20, 20)) < 0.5 * rate_error()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"incremental_deg": (20, 20, 20), "action_mode": "direct"},
            "incremental_deg applies to action_mode='residual'",
        ),
        ({"incremental_deg": (20, -1, 20)}, "incremental_deg"),
        ({"incremental_deg": (0, 20, 20)}, "incremental_deg"),
        ({"incremental_deg": (20, 20)}, "incremental_deg"),
    ],
)
def test_bad_bounds_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ManeuverEnv(**kwargs)


def test_the_held_correction_acts_within_authority_only():
    """With ``incremental_hold`` the correction is zero at the samples where the anti-windup holds (the law
    beyond a limit: full rolls saturate the ailerons), and elsewhere numpy's solve of the design model's rate
    rows (dynamics.B) against the sample's mismatch (the observation's, float32), within the bound."""
    kw = {**REAL, "saturation": "anti_windup+governor", "incremental_deg": (20, 20, 20), "incremental_hold": True}
    env = ManeuverVectorEnv(4, autoreset_mode=AutoresetMode.DISABLED, **kw)
    env.reset(seed=[11, 12, 13, 14])
    design = load_condition("I").design_model()
    rows = env._batch.S
    held_samples = free_samples = 0
    for _ in range(600):
        obs, _, term, trunc, _ = env.step(np.zeros((4, 3), np.float32))
        live = ~(term | trunc)
        held = (rows[:, S.held] > 0) & live
        free = (rows[:, S.held] == 0) & live
        correction = rows[:, S.incremental : S.incremental + 3]
        assert np.all(correction[held] == 0.0)
        x = np.zeros((4, 7))
        x[:, X.alpha] = rows[:, S.x + X.alpha]
        mismatch = obs[:, OBS["mismatch"]].astype(float) * OBS_SCALE[0][OBS["mismatch"]]
        truth = -np.linalg.solve(B(x, design)[:, :3, :], mismatch[:, :, None])[:, :, 0]
        bound = np.radians(20.0)
        np.testing.assert_allclose(correction[free], np.clip(truth, -bound, bound)[free], rtol=1e-5, atol=1e-9)
        held_samples += int(held.sum())
        free_samples += int(free.sum())
    assert held_samples > 100 and free_samples > 100


def test_the_hold_needs_the_correction():
    with pytest.raises(ValueError, match="incremental_hold applies with incremental_deg only"):
        ManeuverEnv(incremental_hold=True)


def test_a_held_row_is_its_agents_base_with_a_zero_action():
    """``held+incremental+LAW`` (and its compensated and filtered twins) flies as an incremental agent's env
    with its residual at zero, draw for draw, under turbulence and sensor noise; the hold changes the flight
    where the anti-windup holds; a law without the anti-windup is refused by name."""
    from inversion_gym.agents.suite import Method, non_learned_method, run_method, zero_action
    from inversion_gym.agents.validation import base_method_name

    import inversion_gym

    seeds = list(range(1_000_000, 1_000_006))
    cell = {"uncertainty": "uniform", "spread": 0.3, "actuators": "realistic"}
    for env_id in (
        "InversionGym/PhiAlphaBetaFilteredCompensatedIncrementalReconfigureResidual-v0",
        "InversionGym/PhiThetaBetaCompensatedIncrementalAllocationResidual-v0",
    ):
        kwargs = dict(inversion_gym.AGENT_ENV_IDS[env_id])
        suite = {**cell, "task": kwargs.pop("task"), "turbulence": "moderate", "sensor_noise": "typical"}
        row = run_method(non_learned_method(base_method_name(kwargs)), suite, seeds)
        agent = run_method(Method("base", zero_action, kwargs), suite, seeds)
        assert all(np.array_equal(a.rms_per_output, b.rms_per_output) for a, b in zip(row, agent, strict=True))
    held = non_learned_method("held+incremental+anti_windup+governor")
    unheld = Method("unheld", zero_action, {**held.env_kwargs, "incremental_hold": False})
    suite = {**cell, "task": "phi_alpha_beta"}  # the full envelope: the anti-windup holds on some draws
    pairs = zip(run_method(held, suite, seeds), run_method(unheld, suite, seeds), strict=True)
    assert any(not np.array_equal(a.rms_per_output, b.rms_per_output) for a, b in pairs)
    with pytest.raises(ValueError, match="'allocation' for the held incremental correction"):
        non_learned_method("held+incremental+allocation")
