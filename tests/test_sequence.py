"""Maneuver sequences: the command selector in the env (bumpless switches, one phase = one task, seeding)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import inversion_gym  # noqa: F401
from inversion_gym import InversionController, Reference
from inversion_gym.envs import ManeuverEnv, ManeuverVectorEnv
from inversion_gym.envs.layout import OBS_DIM, S
from inversion_gym.envs.sequence import Phase, first_reference, nearest_bank

ROLL, PULL, HOLD = (
    Phase("phi_alpha_beta", (40.0, 4.0, 1.0), 2.0, 0.0),
    Phase("phi_theta_beta", (-30.0, 15.0, 0.0), 2.0, 3.0),
    Phase("p_alpha_beta", (60.0, 5.0, -1.0), 2.0, 6.0),
)


def spy_on_switches(batch) -> list:
    """Record (row, task before, task after, |y_c jump| max) at every switch the batch makes."""
    seen = []
    original = batch.switch_due

    def spy(rows, kobs, out):
        yc, phase, task = (batch.S[:, S[f]].copy() for f in ("yc", "sequence_phase", "task"))
        original(rows, kobs, out)
        for i in np.flatnonzero(batch.S[:, S.sequence_phase] != phase[:, 0]):
            jump = float(np.abs(batch.S[i, S["yc"]] - yc[i]).max())
            seen.append((int(i), int(task[i, 0]), int(batch.S[i, S.task]), jump))

    batch.switch_due = spy
    return seen


def fly(env, policy=None, **reset):
    obs, info = env.reset(**reset)
    rows = [(obs, 0.0, env.unwrapped.state, info["rms_error_deg"])]
    done = False
    while not done:
        action = np.zeros(3, np.float32) if policy is None else policy(obs)
        obs, reward, term, trunc, info = env.step(action)
        rows.append((obs, reward, env.unwrapped.state, info["rms_error_deg"]))
        done = term or trunc
    return rows, info


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"uncertainty": "uniform", "actuators": "realistic"},
        {"uncertainty": "uniform", "actuators": "realistic", "saturation": "anti_windup+governor"},
        {"uncertainty": "uniform", "actuators": "realistic", "saturation": "anti_windup+governor+attitude"},
        {"uncertainty": "uniform", "sensor_noise": "typical", "turbulence": "light"},
    ],
)
def test_every_switch_is_bumpless_in_the_env(kwargs):
    env = ManeuverEnv(sequence=[ROLL, PULL, HOLD], duration=9.0, **kwargs)
    seen = spy_on_switches(env._batch)
    _, info = fly(env, seed=4)
    assert info["termination"] == "time_limit"
    tasks = ("phi_alpha_beta", "phi_theta_beta", "p_alpha_beta")
    assert [(a, b) for _, a, b, _ in seen] == [(0, 1), (1, 2)]  # roll -> pull-up -> roll-rate hold
    assert all(task == tasks.index(p.task) for task, p in zip((0, 1, 2), (ROLL, PULL, HOLD), strict=True))
    assert max(j for *_, j in seen) < 1e-9


def test_the_attitude_protection_changes_nothing_while_theta_stays_within_its_threshold():
    """Through the switches of random sequences that never pitch past 70 deg, the attitude option flies the
    hedged law bit for bit (observations, states, errors)."""
    kwargs = {"uncertainty": "uniform", "actuators": "realistic"}
    for seed in (3, 4):
        plain, _ = fly(ManeuverEnv(sequence="random", saturation="anti_windup+governor", **kwargs), seed=seed)
        aware, _ = fly(ManeuverEnv(sequence="random", saturation="anti_windup+governor+attitude", **kwargs), seed=seed)
        assert max(abs(r[2][6]) for r in plain) < np.radians(70.0)
        for a, b in zip(plain, aware, strict=True):
            np.testing.assert_array_equal(a[0], b[0])
            np.testing.assert_array_equal(a[2], b[2])
            assert a[3] == b[3]


def test_switches_of_random_sequences_are_bumpless_in_the_vector_env():
    venv = ManeuverVectorEnv(6, sequence="random", duration=12.0, uncertainty="uniform", actuators="realistic")
    seen = spy_on_switches(venv._batch)
    venv.reset(seed=100)
    for _ in range(venv.config.steps_per_episode):
        venv.step(np.zeros((6, 3), np.float32))
    assert len(seen) == 6 * 2  # three phases: two switches per episode
    assert max(j for *_, j in seen) < 1e-9


def test_the_switch_matches_the_controllers_bumpless_switch():
    """At a switch the env's new integrators equal those of InversionController.switch (an independent
    code path: the controller's own solve) for the same state and phase."""
    env = ManeuverEnv(sequence=[ROLL, PULL], duration=5.0)
    batch = env._batch
    env.reset(seed=0)
    for _ in range(int(round(PULL.start / 0.005)) - 1):
        env.step(np.zeros(3, np.float32))
    before = batch.S[0].copy()
    env.step(np.zeros(3, np.float32))  # the step that reaches t = 3 s and switches
    assert int(batch.S[0, S.task]) == 1
    # replay the last step without the switch: the state and the old loop's integrators at t = 3 s
    replay = ManeuverEnv(sequence=[ROLL, PULL], duration=5.0)
    replay.reset(seed=0)
    replay._batch.S[0] = before
    replay._batch.switch_due = lambda *a: None
    replay.step(np.zeros(3, np.float32))
    x, xi_old = replay.state, replay._batch.S[0, S["xi"]].copy()
    ctl = InversionController(env.episode.design, "phi_alpha_beta", Reference(*_ref_fields(env.episode.reference)))
    ctl.xi = xi_old
    ctl.switch("phi_theta_beta", x, 3.0, terminal=np.radians(_absolute(PULL, x)), lambda_c=PULL.lambda_c)
    np.testing.assert_allclose(batch.S[0, S["xi"]], ctl.xi, rtol=0, atol=1e-9)
    np.testing.assert_allclose(batch.S[0, S["yc"]], ctl.command(x, 3.0).yc, rtol=0, atol=1e-9)


def _ref_fields(ref):
    return ref.initial, ref.terminal, ref.lambda_c


def _absolute(phase, x):
    terminal = np.array(phase.terminal)
    terminal[0] = math.degrees(nearest_bank(phase.terminal[0], x[5]))  # the bank as an attitude
    return terminal


@pytest.mark.parametrize("task", ["phi_alpha_beta", "phi_theta_beta", "p_alpha_beta"])
def test_a_one_phase_sequence_is_the_single_task_env_bit_for_bit(task):
    phase = {"phi_alpha_beta": ROLL, "phi_theta_beta": PULL, "p_alpha_beta": HOLD}[task]
    phase = Phase(phase.task, phase.terminal, phase.lambda_c, 0.0)
    kwargs = {"uncertainty": "uniform", "actuators": "realistic", "duration": 3.0}
    seq = ManeuverEnv(sequence=[phase], **kwargs)
    single = ManeuverEnv(task=task, **kwargs)
    seq_rows, _ = fly(seq, seed=9)
    ref = first_reference(phase, seq.episode.plant.alpha0)
    single_rows, _ = fly(single, seed=9, options={"reference": ref})
    assert len(seq_rows) == len(single_rows) == 601
    for (o1, r1, x1, rms1), (o2, r2, x2, rms2) in zip(seq_rows, single_rows, strict=True):
        assert np.array_equal(o1[:OBS_DIM], o2) and r1 == r2 and np.array_equal(x1, x2) and rms1 == rms2
    tasks = ("phi_alpha_beta", "phi_theta_beta", "p_alpha_beta")
    assert seq_rows[-1][0][OBS_DIM + tasks.index(task)] == 1.0


def test_the_observation_carries_the_task_and_the_time_to_the_switch():
    env = gym.make("InversionGym/Sequence-v0", sequence=[ROLL, PULL, HOLD], duration=9.0)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.shape == (OBS_DIM + 4,) and env.observation_space.contains(obs)
    np.testing.assert_allclose(obs[OBS_DIM:], [1, 0, 0, 3.0 / 9.0], atol=1e-7)
    for _ in range(600):  # 3 s: the switch to the pull-up
        obs, *_ = env.step(np.zeros(3, np.float32))
    np.testing.assert_allclose(obs[OBS_DIM:], [0, 1, 0, 3.0 / 9.0], atol=1e-6)
    for _ in range(700):  # 6.5 s: the roll-rate hold, 2.5 s to the end
        obs, *_ = env.step(np.zeros(3, np.float32))
    np.testing.assert_allclose(obs[OBS_DIM:], [0, 0, 1, 2.5 / 9.0], atol=1e-6)


def test_random_sequences_are_seeded_and_sub_env_i_draws_seed_plus_i():
    single = gym.make("InversionGym/Sequence-v0")
    venv = gym.make_vec("InversionGym/Sequence-v0", num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=50)
    for i in range(3):
        single.reset(seed=50 + i)
        assert single.unwrapped.episode.phases == venv.unwrapped.episodes[i].phases
    a, _ = fly(single, seed=52)
    b, _ = fly(gym.make("InversionGym/Sequence-v0"), seed=52)
    assert all(np.array_equal(r1[0], r2[0]) for r1, r2 in zip(a, b, strict=True))
    phases = single.unwrapped.episode.phases
    assert len(phases) == 3 and [p.start for p in phases] == [0.0, 4.0, 8.0]
    drawn = {p.task for s in range(30) for p in (single.reset(seed=s) and single.unwrapped.episode.phases)}
    assert drawn == {"phi_alpha_beta", "phi_theta_beta", "p_alpha_beta"}


def test_the_vector_env_flies_what_single_envs_fly():
    venv = ManeuverVectorEnv(2, sequence="random", duration=12.0, uncertainty="uniform")
    obs_v, _ = venv.reset(seed=7)
    singles = [ManeuverEnv(sequence="random", duration=12.0, uncertainty="uniform") for _ in range(2)]
    obs_s = [e.reset(seed=7 + i)[0] for i, e in enumerate(singles)]
    for _ in range(venv.config.steps_per_episode):
        obs_v, rew_v, *_ = venv.step(np.zeros((2, 3), np.float32))
        for i, e in enumerate(singles):
            obs_s[i], rew, *_ = e.step(np.zeros(3, np.float32))
            assert np.array_equal(obs_v[i], obs_s[i]) and rew_v[i] == rew


def test_the_experts_fly_a_sequence():
    from inversion_gym.agents import IncrementalExpert

    env = ManeuverEnv(
        sequence="random", duration=12.0, uncertainty="uniform", actuators="realistic", observe_mismatch=True
    )
    expert = IncrementalExpert(env.config.residual_scale_deg)
    rows, info = fly(env, policy=lambda o: expert.predict(o)[0], seed=3)
    law_rows, law_info = fly(env, seed=3)
    assert info["termination"] == law_info["termination"] == "time_limit"
    assert all(np.isfinite(r[0]).all() for r in rows)
    assert info["rms_error_deg"] != law_info["rms_error_deg"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sequence": [Phase("phi_alpha_beta", (10, 2, 0), 2.0, 0.5)]}, "first phase must start at 0"),
        ({"sequence": [ROLL, Phase("phi_theta_beta", (0, 5, 0), 2.0, 3.0001)]}, "multiple of the agent's step"),
        ({"sequence": [ROLL, ROLL]}, "not after phase 0"),
        (
            {"sequence": [{"task": "phi_alpha_beta", "terminal": (10, 2, 0), "lambda_c": 2.0, "rolls": 9}]},
            "phase rolls",
        ),
        (
            {"sequence": [{"task": "p_alpha_beta", "terminal": (10, 2, 0), "lambda_c": 2.0, "rolls": 1}]},
            "tracks no bank",
        ),
        ({"sequence": [ROLL, Phase("phi_theta_beta", (0, 5, 0), 2.0, 9.0)], "duration": 8.0}, "before the episode"),
        ({"sequence": "sometimes"}, "sequence must be"),
        ({"sequence": [{"task": "phi_alpha_beta", "terminal": (1, 2, 3)}]}, "lacks"),
        ({"sequence": [{"task": "roll", "terminal": (1, 2, 3), "lambda_c": 1}]}, "phase task"),
    ],
)
def test_bad_sequences_are_one_line_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ManeuverEnv(**kwargs)


def test_reset_options_of_a_sequence_env():
    env = ManeuverEnv(sequence="random")
    with pytest.raises(ValueError, match="takes no reset option reference"):
        env.reset(seed=0, options={"reference": first_reference(ROLL, 0.0)})
    env.reset(seed=0, options={"sequence": [ROLL, PULL]})
    assert env.episode.phases == (ROLL, PULL)
    with pytest.raises(ValueError, match="needs an env made with sequence"):
        ManeuverEnv().reset(seed=0, options={"sequence": [ROLL]})


def test_a_residual_sac_agent_learns_on_sequences_and_starts_as_the_law():
    from inversion_gym.agents.residual import ALGOS, zero_init_actor
    from inversion_gym.agents.suite import Method, baseline_method, run_method
    from stable_baselines3.common.vec_env import VecMonitor

    from inversion_gym.envs.sb3 import make_sb3_vec_env

    kwargs = {"sequence": [ROLL, PULL, HOLD], "duration": 9.0, "action_repeat": 4, "uncertainty": "uniform"}
    env = VecMonitor(make_sb3_vec_env("InversionGym/Sequence-v0", n_envs=2, seed=0, **kwargs))
    assert env.observation_space.shape == (OBS_DIM + 4,)
    model = zero_init_actor(
        ALGOS["sac"]("MlpPolicy", env, seed=0, device="cpu", learning_starts=50, batch_size=32, buffer_size=2000)
    )
    agent = Method("agent", lambda obs: model.predict(obs, deterministic=True)[0], {})
    law = run_method(baseline_method(), kwargs, [1_000_000, 1_000_001])
    untrained = run_method(agent, kwargs, [1_000_000, 1_000_001])
    assert [r.rms_tracked for r in untrained] == [r.rms_tracked for r in law]  # a zero residual is the law
    model.learn(300)
    trained = run_method(agent, kwargs, [1_000_000, 1_000_001])
    assert all(np.isfinite(r.rms_tracked) for r in trained) and model.num_timesteps >= 300
    assert [r.rms_tracked for r in trained] != [r.rms_tracked for r in law]
