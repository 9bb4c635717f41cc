"""The offset-free MPC (agents.mpc): its prediction model and QP against the env that flies them."""

import math

import numpy as np
import pytest
from inversion_gym.agents import mpc
from inversion_gym.agents.dagger import ENV_KWARGS as STUDENT_KWARGS

from inversion_gym.envs import ManeuverEnv

DT = 0.02  # the agent's step: four control steps of 5 ms
#: The hedged law on the default envelope, +-30 %, realistic actuators: the benchmark's common settings.
BASE = {"uncertainty": "uniform", "spread": 0.3, "actuators": "realistic", "saturation": "anti_windup+governor"}
KWARGS = {**BASE, "action_repeat": 4, "clip_command": True}
#: Whole flights last this long (s): the rolls of the draws below saturate the ailerons within it.
SHORT = {"duration": 3.0}


def _fly_law(env, seed):
    env.reset(seed=seed)
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        if terminated or truncated:
            return info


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
        x, u_now = env.state, env.actuator_positions
        command = np.clip(command + rng.uniform(-1, 1, 3) * np.radians(0.8), -limits / 3, limits / 3)
        m = mpc.discrete_model(env.episode.plant, x, u_now, tau, DT)
        s0 = np.concatenate([x, u_now])
        predicted = m[:, :10] @ s0 + m[:, 10:13] @ command + m[:, 13]
        env.step((command / limits).astype(np.float32))
        actual = np.concatenate([env.state, env.actuator_positions])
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


@pytest.mark.slow
@pytest.mark.parametrize("seed", [950_001, 950_005])
def test_the_qp_respects_the_limits_and_beats_the_law_on_a_saturated_roll(seed):
    """On draws where the ailerons saturate, the first QP command lies within the position limits and one
    rate-limited move of the actuators, and the MPC that knows the aircraft tracks the commanded maneuver
    better than the hedged law."""
    env = ManeuverEnv(**BASE, **mpc.ENV_KWARGS, **SHORT)
    cfg = env.config
    limits, rates = np.radians(cfg.position_limits_deg), np.radians(cfg.rate_limits_deg_s)
    env.reset(seed=seed)
    u_now = env.actuator_positions
    m = mpc.discrete_model(env.episode.plant, env.state, u_now, cfg.actuator_tau, DT)
    u = mpc.mpc_input(env.episode.reference, 0.0, env.state, u_now, limits, rates, math.radians(5.0), 0.5, m, DT)
    assert np.all(np.abs(u) <= limits + 1e-9)
    info, failures = mpc.fly(env, seed, mpc.MPCSettings(model="true", offset_free=False))
    law_info = _fly_law(ManeuverEnv(**BASE, **mpc.ENV_KWARGS, **SHORT), seed)  # the hedged law alone, same draw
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
        x, u_now = env.state, env.actuator_positions
        command = np.clip(command + rng.uniform(-1, 1, 3) * np.radians(0.8), -limits / 3, limits / 3)
        m = mpc.discrete_model(design, x, u_now, tau, DT)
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


@pytest.mark.slow
def test_the_mpc_sees_what_the_sensors_measure_and_tracks_the_tasks_outputs():
    """With typical sensor noise the benchmark's MPC plans from the measured state (its first command
    differs from the one planned on the true state); on the (p, alpha, beta) task it tracks p_c (rolling at
    up to 150 deg/s: measured 0.23 deg/s RMS), alpha and beta; a sequence is refused in one line. (On that
    task's benign draws the law, an exact inversion, is better still: 0.0007 against 0.016 deg.)"""
    env = ManeuverEnv(**BASE, **mpc.ENV_KWARGS, sensor_noise="typical")
    env.reset(seed=950_002)
    seen, true = mpc.MPCController(), mpc.MPCController(mpc.MPCSettings(measured=False))
    seen.reset(env)
    true.reset(env)
    assert not np.array_equal(env.measured_state, env.state)
    assert np.abs(seen.command(env) - true.command(env)).max() > 1e-6
    p_env = ManeuverEnv(**{**BASE, "task": "p_alpha_beta"}, **mpc.ENV_KWARGS, **SHORT)
    info, failures = mpc.fly(p_env, 950_002)
    assert failures == 0 and info["termination"] == "time_limit"
    p_error, alpha_error, beta_error = info["rms_error_deg_per_output"]
    assert p_error < 1.0 and alpha_error < 0.1 and beta_error < 0.1, info["rms_error_deg_per_output"]
    with pytest.raises(ValueError, match="single-task"):
        mpc.MPCController().reset(ManeuverEnv(sequence="random", **BASE, **mpc.ENV_KWARGS))


def test_a_teachers_labels_at_the_students_scale_fly_its_commands():
    """In the student's env (residual scale twice the limits) every command the MPC plans is reached from the
    law's clipped command by an action in [-1, 1], and that action, flown, puts the planned command on the
    surfaces (ideal actuators, one control step an agent step)."""
    env = ManeuverEnv(**{**STUDENT_KWARGS, "actuators": "ideal", "action_repeat": 1})
    env.reset(seed=950_003)
    scale = np.radians(env.config.residual_scale_deg)
    teacher = mpc.MPCController(mpc.MPCSettings(measured=False))
    teacher.reset(env)
    moved = 0.0
    for _ in range(10):
        law = teacher.law(env)
        u = teacher.command(env)
        action = (u - law) / scale
        assert np.all(np.abs(action) <= 1.0)
        teacher.applied(u)
        _, _, _, _, info = env.step(action.astype(np.float32))
        np.testing.assert_allclose(info["u_applied"], u, atol=1e-6)
        moved = max(moved, float(np.abs(u - law).max()))
    assert moved > math.radians(0.5)  # the MPC's commands are not the law's
