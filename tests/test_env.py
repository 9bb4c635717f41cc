"""The Gymnasium environments: API, semantics, baseline exactness, options, terminations, batching."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import inversion_gym
from inversion_gym import ENV_IDS, load_condition
from inversion_gym.envs import TERMINATION_REASONS, ManeuverEnv, ManeuverVectorEnv
from inversion_gym.envs.config import PARAM_BOUND
from inversion_gym.envs.layout import OBS, OBS_DIM, OBS_SCALE, S
from inversion_gym.envs.sb3 import SB3VecEnv, make_sb3_vec_env
from inversion_gym.law import InversionController
from inversion_gym.reference import Reference
from inversion_gym.scenarios import paper_reference

D = math.pi / 180


def rollout(env, actions=None, options=None, seed=0, n=None):
    """Step until the episode ends; returns lists of obs, rewards, infos."""
    obs, info = env.reset(seed=seed, options=options)
    obs_l, rew_l, info_l = [obs], [], [info]
    k = 0
    while True:
        a = np.zeros(3, np.float32) if actions is None else actions(k, obs)
        obs, r, term, trunc, info = env.step(a)
        obs_l.append(obs)
        rew_l.append(r)
        info_l.append(info)
        k += 1
        if term or trunc or (n is not None and k >= n):
            return obs_l, rew_l, info_l


@pytest.mark.parametrize("mode", ["residual", "direct"])
@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_check_env_gymnasium_and_sb3(env_id, mode):
    env = gym.make(env_id, action_mode=mode, uncertainty="uniform")
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(env_id, action_mode=mode), warn=False)


def test_registered_ids_carry_their_task():
    assert gym.make("InversionGym/PhiThetaBeta-v0").unwrapped.config.task == "phi_theta_beta"
    assert gym.make("InversionGym/PAlphaBeta-v0").unwrapped.config.task == "p_alpha_beta"
    assert gym.make("InversionGym/Maneuver-v0", task="p_alpha_beta").unwrapped.config.task == "p_alpha_beta"


def _reference_sampled_data(task, plant, design, reference, dt, steps):
    """An independent sampled-data loop: the Python controller and a numpy RK4 on [x, xi]."""
    from inversion_gym.dynamics import state_derivative
    from inversion_gym.inversion import OUTPUT_INDEX, task_index

    ctrl = InversionController(design, task, reference)
    idx = OUTPUT_INDEX[task_index(task)]
    x = np.zeros(7)
    x[3] = plant.alpha0
    xi = np.zeros(4)

    def rates(xa, t, u):
        xs, ref = xa[:7], reference(t)[0]
        z = xs[idx] - ref
        xid = np.array([z[1], z[2], 0.0, z[0]]) if task == "p_alpha_beta" else np.append(z, 0.0)
        return np.concatenate([state_derivative(xs, u, plant), xid])

    xs, us = [], []
    for k in range(steps):
        t = k * dt
        u = ctrl.command(x, t, xi=xi).u
        s = np.concatenate([x, xi])
        k1 = rates(s, t, u)
        k2 = rates(s + 0.5 * dt * k1, t + 0.5 * dt, u)
        k3 = rates(s + 0.5 * dt * k2, t + 0.5 * dt, u)
        k4 = rates(s + dt * k3, t + dt, u)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x, xi = s[:7], s[7:]
        xs.append(x.copy())
        us.append(u)
    return np.array(xs), np.array(us)


@pytest.mark.parametrize("task", ["phi_alpha_beta", "phi_theta_beta", "p_alpha_beta"])
def test_zero_residual_is_exactly_the_inversion_baseline(task):
    env = ManeuverEnv(task=task)
    n = 300
    obs, rew, infos = rollout(env, options={"scenario": "offnominal_II"}, n=n)
    ep = env.episode
    xs, us = _reference_sampled_data(task, ep.plant, ep.design, ep.reference, env.config.control_dt, n)
    applied = np.array([i["u_applied"] for i in infos[1:]])
    np.testing.assert_allclose(applied, us, rtol=1e-9, atol=1e-12)
    for info in infos[1:]:
        np.testing.assert_array_equal(info["u_applied"], info["u_inv"])
    np.testing.assert_allclose(env._s[:7], xs[-1], rtol=1e-9, atol=1e-12)


def test_nominal_sampled_data_baseline_within_paper_bounds():
    """Defaults (inversion at 200 Hz, surfaces held) on the nominal paper scenarios."""
    bounds = {"phi_alpha_beta": (slice(0, 3), [0.06, 0.08, 0.04]), "p_alpha_beta": (slice(1, 3), [0.04, 0.09])}
    for task, (sl, bound) in bounds.items():
        obs, rew, infos = rollout(ManeuverEnv(task=task), options={"scenario": "nominal"})
        assert infos[-1]["termination"] == "time_limit" and infos[-1]["t"] == pytest.approx(8.0)
        err = np.abs(np.array([i["tracking_error_deg"] for i in infos])).max(axis=0)
        assert np.all(err[sl] < bound), (task, err)
        # the baseline scores near the best possible step reward of 1
        assert np.mean(rew) > 0.97


def test_residual_and_direct_action_mapping():
    env = ManeuverEnv(residual_scale_deg=(2.0, 3.0, 4.0))
    env.reset(seed=1)
    a = np.array([0.5, -1.0, 0.25], np.float32)
    _, _, _, _, info = env.step(a)
    np.testing.assert_allclose(info["u_applied"] - info["u_inv"], np.radians([1.0, -3.0, 1.0]), rtol=1e-6)
    # out-of-range finite values are clipped to [-1, 1]
    _, _, _, _, info = env.step(np.array([5.0, -7.0, 0.0]))
    np.testing.assert_allclose(info["u_applied"] - info["u_inv"], np.radians([2.0, -3.0, 0.0]), rtol=1e-9)
    env = ManeuverEnv(action_mode="direct")
    env.reset(seed=1)
    _, _, _, _, info = env.step(np.array([1.0, -0.5, 2.0]))
    np.testing.assert_allclose(info["u_applied"], np.radians([21.5, -15.0, 25.0]), rtol=1e-12)


def test_realistic_actuators_limit_lag_and_rate():
    dt, tau = 0.005, 1 / 20.2
    env = ManeuverEnv(action_mode="direct", actuators="realistic", duration=2.0)
    env.reset(seed=0)
    # small elevator step: first-order lag, below the rate limit
    target = 0.02 * np.radians(25.0)
    for k in range(1, 6):
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.02]))
        assert info["u_applied"][2] == pytest.approx(target * (1 - math.exp(-k * dt / tau)), rel=1e-12)
    # full aileron: the rate limit (80 deg/s) binds, then the position limit (21.5 deg)
    env.reset(seed=0)
    prev = 0.0
    for _ in range(200):
        _, _, term, _, info = env.step(np.array([1.0, 0.0, 0.0]))
        da = info["u_applied"][0]
        assert da - prev <= math.radians(80.0) * dt + 1e-15
        assert abs(da) <= math.radians(21.5) + 1e-15
        prev = da
        if term:
            break
    assert prev == pytest.approx(math.radians(21.5), rel=1e-3)
    # the residual's total command is limited too
    env = ManeuverEnv(actuators="realistic", residual_scale_deg=90.0)
    env.reset(seed=0)
    for _ in range(50):
        _, _, _, _, info = env.step(np.ones(3))
        assert np.all(np.abs(info["u_applied"]) <= np.radians([21.5, 30.0, 25.0]) + 1e-15)


def test_transport_delay():
    env = ManeuverEnv(action_mode="direct", delay_steps=3)
    env.reset(seed=0)
    seq = [np.array([0.1 * k, 0.0, 0.0]) for k in range(1, 9)]
    applied = [env.step(a)[4]["u_applied"][0] for a in seq]
    np.testing.assert_allclose(applied[:3], 0.0)
    np.testing.assert_allclose(applied[3:], [math.radians(21.5) * 0.1 * k for k in range(1, 6)], rtol=1e-12)


def test_determinism_and_seeds():
    rng = np.random.default_rng(5)
    acts = rng.uniform(-1, 1, (200, 3))

    def run(seed):
        env = gym.make("InversionGym/Maneuver-v0", uncertainty="uniform")
        obs, rew, infos = rollout(env, actions=lambda k, o: acts[k], seed=seed, n=200)
        return np.array(obs), np.array(rew), infos[0]["plant_params"]

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2] == b[2] and a[2] != c[2]
    assert not np.array_equal(a[0], c[0])


def test_uncertainty_modes():
    cond_I, cond_II = load_condition("I"), load_condition("II")
    env = ManeuverEnv(uncertainty="none")
    assert env.reset(seed=0)[1]["plant_params"] == cond_I
    env = ManeuverEnv(uncertainty="paper")
    info = env.reset(seed=0)[1]
    assert info["plant_params"] == cond_II and info["design_params"] == cond_I.design_model()
    env = ManeuverEnv(uncertainty="paper", design_condition="II")
    assert env.reset(seed=0)[1]["plant_params"] == cond_I
    env = ManeuverEnv(uncertainty="uniform", spread=0.2, uncertain_derivatives=("l_da", "n_dr"))
    plant = env.reset(seed=0)[1]["plant_params"]
    changed = [n for n in ("l_da", "n_dr", "l_beta", "mbar_de") if getattr(plant, n) != getattr(cond_I, n)]
    assert changed == ["l_da", "n_dr"]
    assert 0.8 <= plant.l_da / cond_I.l_da <= 1.2
    assert env.reset(seed=0)[1]["design_params"] == cond_I.design_model()


def test_reset_options():
    env = ManeuverEnv(task="phi_alpha_beta")
    info = env.reset(seed=0, options={"scenario": "offnominal_I"})[1]
    assert info["plant_params"] == load_condition("I")
    assert info["design_params"] == load_condition("II").design_model()
    assert env.episode.reference == paper_reference("phi_alpha_beta")
    custom = load_condition("I").replace(l_p=-5.0)
    info = env.reset(options={"plant_params": custom, "design_params": "II"})[1]
    assert info["plant_params"] == custom and info["design_params"] == load_condition("II")
    ref = Reference((0, 1.5 * D, 0), (90 * D, 5 * D, 0), 2.0)
    env.reset(options={"reference": ref})
    assert env.episode.reference == ref
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['bogus'\].*valid options"):
        env.reset(options={"bogus": 1})
    with pytest.raises(ValueError, match=r"unknown scenario 'nominal_III'.*'offnominal_I'"):
        env.reset(options={"scenario": "nominal_III"})


def test_random_maneuvers_in_envelope():
    env = ManeuverEnv(task="p_alpha_beta", envelope={"p": (30.0, 40.0)})
    for seed in range(5):
        env.reset(seed=seed)
        ref = env.episode.reference
        assert 30 * D <= ref.terminal[0] <= 40 * D and 0 <= ref.terminal[1] <= 15 * D
        assert 1.5 <= ref.lambda_c <= 3.0 and ref.roll_rate == 1.5
    with pytest.raises(ValueError, match=r"envelope: unknown key\(s\) \['phi'\]"):
        ManeuverEnv(task="p_alpha_beta", envelope={"phi": (0, 1)})


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(task="roll"), r"unknown task 'roll'; valid choices are \['phi_alpha_beta'"),
        (
            dict(uncertainty="gaussian"),
            r"unknown uncertainty 'gaussian'; valid choices are \['none', 'paper', 'uniform'\]",
        ),
        (dict(actuators="hydraulic"), r"unknown actuators 'hydraulic'"),
        (dict(action_mode="delta"), r"unknown action_mode 'delta'"),
        (dict(spread=-0.1), r"spread must lie in \[0, 1\), got -0.1"),
        (dict(spread=1.5), r"spread must lie in \[0, 1\)"),
        (dict(control_dt=0.0), r"control_dt must lie in \[1e-05, 1\]"),
        (dict(delay_steps=1.5), r"delay_steps must be an integer in \[0, 100\]"),
        (dict(residual_scale_deg=(1, 2)), r"residual_scale_deg must be a number or 3 numbers"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ManeuverEnv(**kwargs)


def _episode_end(env, action, options=None, n=4000):
    return rollout(env, actions=lambda k, o: action, options=options, n=n)[2][-1]["termination"]


def test_every_termination_reason():
    z = np.zeros(3)
    seen = {
        "time_limit": _episode_end(ManeuverEnv(duration=0.05), z),
        "alpha_limit": _episode_end(ManeuverEnv(action_mode="direct"), np.array([0, 0, -1.0])),
        "beta_limit": _episode_end(ManeuverEnv(action_mode="direct"), np.array([0, 1.0, 0])),
        "theta_limit": _episode_end(ManeuverEnv(task="phi_theta_beta", theta_limit_deg=20), z, {"scenario": "nominal"}),
        "singular_M": _episode_end(ManeuverEnv(task="p_alpha_beta", singular_tol=0.9), z, {"scenario": "nominal"}),
        "singular_M2": _episode_end(
            ManeuverEnv(task="phi_theta_beta", singular_tol=0.3),
            z,
            {"reference": Reference((0, 0, 0), (90 * D, 0, 0), 3.0)},
        ),
    }
    # every accepted configuration stays finite; the kernel's check still catches a state that overflows
    env = ManeuverEnv()
    env.reset(seed=0)
    env._s[:2] = 1e300
    obs, r, term, trunc, info = env.step(z)
    seen["non_finite"] = info["termination"]
    assert term and np.all(np.isfinite(obs)) and math.isfinite(r)
    # M1 (Eq. 9) is not reached from trim in ordinary flight; place the aircraft next to it
    P = load_condition("I")
    env = ManeuverEnv()
    env.reset(seed=0)
    alpha, beta, phi = 30 * D, 0.1, 150 * D
    sa, ca = math.sin(P.alpha0) + alpha - P.alpha0, math.cos(P.alpha0)
    theta = math.atan(-ca / (sa * math.cos(phi) + beta * math.sin(phi) * ca))
    env._s[:7] = [0, 0, 0, alpha, beta, phi, theta]
    obs, r, term, trunc, info = env.step(z)
    seen["singular_M1"] = info["termination"]
    assert term and not trunc and r < -90
    for reason, got in seen.items():
        assert got == reason
    assert set(seen) == set(TERMINATION_REASONS) - {""}


def _numeric(v) -> bool:
    return isinstance(v, (float, int, np.ndarray)) and np.asarray(v).dtype.kind in "fiu"


def test_never_nan_after_blow_up():
    env = ManeuverEnv()
    blow_up = load_condition("I").replace(l_p=PARAM_BOUND, mbar_q=PARAM_BOUND)  # the largest a reset takes
    obs, rew, infos = rollout(env, options={"plant_params": blow_up})
    assert infos[-1]["termination"] == "alpha_limit"  # departs within a few steps, outputs finite
    assert all(np.all(np.isfinite(np.asarray(v, float))) for info in infos for v in info.values() if _numeric(v))
    assert all(np.all(np.isfinite(o)) for o in obs) and all(math.isfinite(r) for r in rew)
    assert env.observation_space.contains(obs[-1])


def test_info_contents():
    env = ManeuverEnv(task="phi_alpha_beta")
    obs, rew, infos = rollout(env, options={"scenario": "nominal"}, n=400)
    info = infos[-1]
    for key in (
        "u_inv",
        "u_applied",
        "tracking_error_deg",
        "rms_error_deg",
        "nmae",
        "plant_params",
        "design_params",
        "termination",
        "t",
    ):
        assert key in info
    errs = np.array([i["tracking_error_deg"] for i in infos[1:]])
    assert info["rms_error_deg"] == pytest.approx(np.sqrt(np.mean(errs**2)), rel=1e-9)
    assert info["t"] == pytest.approx(2.0)


def test_observation_holds_what_the_expert_needs():
    """Rebuild the law's inputs (state, integrators, reference with its derivatives) from the
    observation alone and recompute the inversion command it reports."""
    for task, tid in (("phi_alpha_beta", 0), ("p_alpha_beta", 2)):
        env = ManeuverEnv(task=task, uncertainty="paper")
        obs, rew, infos = rollout(env, options={"scenario": "nominal"}, n=300)
        o = obs[-2].astype(np.float64) * OBS_SCALE[tid, :OBS_DIM]
        x, xi = o[OBS["state"]], o[OBS["integrators"]]
        ref = np.stack([o[OBS["reference"]], o[OBS["reference_rate"]], o[OBS["reference_accel"]]])
        ctrl = InversionController(env.episode.design, task)
        u = ctrl.command_with_reference(x, ref, xi=xi).u
        u_obs = o[OBS["u_inv"]] * np.radians([21.5, 30.0, 25.0])
        np.testing.assert_allclose(u, u_obs, rtol=1e-3, atol=2e-5)  # float32 observation
        # ... and it is the command the next step flies
        np.testing.assert_allclose(u_obs, infos[-1]["u_inv"], rtol=1e-6, atol=1e-9)


def test_bad_actions_raise_and_change_nothing():
    env = ManeuverEnv()
    env.reset(seed=0)
    before = env._s.copy()
    for bad, match in [
        (np.array([np.nan, 0, 0]), "finite"),
        (np.array([0, np.inf, 0]), "finite"),
        (np.zeros(4), r"shape \(3,\)"),
        (np.zeros((1, 3)), r"shape \(3,\)"),
        (np.array(["a", "b", "c"]), "dtype"),
        (np.array([1 + 1j, 0, 0]), "dtype"),
    ]:
        with pytest.raises(ValueError, match=match):
            env.step(bad)
        np.testing.assert_array_equal(env._s, before)


def test_render_rgb_array():
    env = gym.make("InversionGym/Maneuver-v0", render_mode="rgb_array")
    env.reset(seed=0, options={"scenario": "nominal"})
    for _ in range(100):
        env.step(np.zeros(3, np.float32))
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3 and img.shape[0] > 200
    assert img.std() > 10  # a drawing, not a blank canvas


def test_render_human(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    monkeypatch.setattr(plt, "pause", lambda *_: None)
    env = ManeuverEnv(render_mode="human")
    env.reset(seed=0)
    env.step(np.zeros(3))
    assert env.render() is None
    assert env._fig is not None
    env.close()


# ---- batched env -------------------------------------------------------------------------------------
def test_batched_equals_single_envs_step_for_step():
    n, steps = 8, 260
    kwargs = dict(uncertainty="uniform", spread=0.3, duration=0.5, actuators="realistic")
    venv = gym.make_vec(
        "InversionGym/Maneuver-v0", num_envs=n, vectorization_mode="vector_entry_point", vector_kwargs={}, **kwargs
    )
    assert isinstance(venv.unwrapped, ManeuverVectorEnv)
    singles = [gym.make("InversionGym/Maneuver-v0", **kwargs) for _ in range(n)]
    rng = np.random.default_rng(0)
    vobs, _ = venv.reset(seed=10)
    sobs = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_allclose(vobs, np.array(sobs), atol=1e-10)
    pending = np.zeros(n, bool)
    resets = 0
    for _ in range(steps):
        acts = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(acts)
        for i, e in enumerate(singles):
            if pending[i]:  # NextStep autoreset: this step resets env i
                o, _ = e.reset()
                r, done = 0.0, False
                resets += 1
            else:
                o, r, term, trunc, _ = e.step(acts[i])
                done = term or trunc
                assert (term, trunc) == (vterm[i], vtrunc[i])
            np.testing.assert_allclose(vobs[i], o, atol=1e-10)
            assert abs(vrew[i] - r) <= 1e-10
            pending[i] = done
    assert resets >= n  # every env went through at least one autoreset


def test_batched_same_step_and_disabled_modes():
    venv = ManeuverVectorEnv(4, autoreset_mode="SameStep", duration=0.02)
    venv.reset(seed=0)
    for _ in range(4):
        obs, rew, term, trunc, info = venv.step(np.zeros((4, 3)))
    assert trunc.all() and "final_obs" in info and info["_final_obs"].all()
    assert np.all(info["t"] == 0.0) and np.all(info["final_info"]["t"] > 0.0)
    venv = ManeuverVectorEnv(2, autoreset_mode="Disabled", duration=0.01)
    venv.reset(seed=0)
    venv.step(np.zeros((2, 3)))
    _, _, _, trunc, _ = venv.step(np.zeros((2, 3)))
    assert trunc.all()
    obs, info = venv.reset(options={"reset_mask": np.array([True, False])})
    assert info["t"][0] == 0.0
    with pytest.raises(ValueError, match="unknown autoreset_mode 'Sometimes'"):
        ManeuverVectorEnv(2, autoreset_mode="Sometimes")
    with pytest.raises(ValueError, match=r"actions must be finite.*env 1"):
        venv.step(np.array([[0, 0, 0], [0, np.nan, 0]]))


def test_parallel_and_serial_kernels_agree():
    a = ManeuverVectorEnv(128, parallel_threshold=1, uncertainty="uniform")
    b = ManeuverVectorEnv(128, parallel_threshold=10**9, uncertainty="uniform")
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(20):
        acts = rng.uniform(-1, 1, (128, 3))
        oa, ra, *_ = a.step(acts)
        ob, rb, *_ = b.step(acts)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)


def test_sb3_adapter():
    env = make_sb3_vec_env("InversionGym/PAlphaBeta-v0", n_envs=3, seed=0, duration=0.05)
    assert isinstance(env, SB3VecEnv) and env.num_envs == 3
    obs = env.reset()
    assert obs.shape == (3, OBS_DIM)
    dones_seen = False
    for _ in range(12):
        obs, rew, dones, infos = env.step(np.zeros((3, 3), np.float32))
        if dones.any():
            dones_seen = True
            i = int(np.flatnonzero(dones)[0])
            assert infos[i]["terminal_observation"].shape == (OBS_DIM,)
            assert infos[i]["TimeLimit.truncated"] is True
    assert dones_seen
    assert env.get_attr("num_envs") == [3, 3, 3]
    with pytest.raises(ValueError, match="SameStep"):
        SB3VecEnv(ManeuverVectorEnv(2))


def test_package_import_registers_ids():
    assert inversion_gym.ENV_IDS.keys() <= set(gym.registry)


def test_env_card_has_every_section_and_the_observation_layout():
    import inspect

    from inversion_gym.envs.layout import OBS

    card = inspect.cleandoc(ManeuverEnv.__doc__)
    for section in (
        "Description",
        "Action Space",
        "Observation Space",
        "Rewards",
        "Starting State",
        "Episode End",
        "Arguments",
    ):
        assert f"## {section}" in card
    for span, _, doc in OBS.table():  # the observation table is the layout the kernel writes
        assert f"| {span} | {doc} |" in card
    assert OBS.table()[-1][0] == "51" and OBS.table()[0][0] == "0-2"


def test_reward_formula():
    env = ManeuverEnv(residual_penalty=0.2, reward_error_scale_deg=0.5)
    env.reset(seed=2, options={"scenario": "offnominal_II"})
    a = np.array([0.3, -2.0, 0.1])
    for _ in range(200):
        _, r, _, _, info = env.step(a)
    e = np.abs(info["tracking_error_deg"])
    expected = 1 - np.mean(np.minimum(e / 0.5, 1)) - 0.2 * np.mean(np.clip(a, -1, 1) ** 2)
    assert r == pytest.approx(expected, rel=1e-9)
    # a departure costs departure_penalty on its step
    env = ManeuverEnv(action_mode="direct", departure_penalty=55.0)
    env.reset(seed=0)
    while True:
        _, r, term, trunc, info = env.step(np.array([0, 0, -1.0]))
        if term or trunc:
            break
    assert term and info["termination"] == "alpha_limit" and -56.0 <= r <= -54.0


def test_action_repeat_holds_the_action_over_control_steps():
    fast = ManeuverEnv(action_mode="direct")
    slow = ManeuverEnv(action_mode="direct", action_repeat=4)
    fast.reset(seed=0)
    slow.reset(seed=0)
    acts = [np.array([0.2, -0.1, 0.05]), np.array([-0.3, 0.2, 0.0])]
    for a in acts:
        for _ in range(4):
            fast.step(a)
        _, _, _, _, info = slow.step(a)
    assert info["t"] == pytest.approx(8 * 0.005)
    np.testing.assert_allclose(slow._s[:7], fast._s[:7], rtol=1e-12, atol=1e-15)
    assert slow.config.steps_per_episode == 400


def test_substeps_refine_the_integration():
    def final_state(substeps, dt=0.01):
        env = ManeuverEnv(control_dt=dt, substeps=substeps, duration=2.0)
        rollout(env, options={"scenario": "offnominal_II"})
        return env._s[:11].copy()

    fine = final_state(32)
    err1 = np.abs(final_state(1) - fine).max()
    err4 = np.abs(final_state(4) - fine).max()
    assert err4 < err1 / 50  # RK4: about 4^4 = 256 times smaller


def test_clip_command_limits_the_total_in_ideal_mode():
    lim = np.radians([21.5, 30.0, 25.0])
    peaks = {}
    for clip in (True, False):
        env = ManeuverEnv(clip_command=clip, residual_scale_deg=50.0, duration=0.5)
        env.reset(seed=0)
        applied = [env.step(np.array([1.0, -1.0, 1.0]))[4]["u_applied"] for _ in range(100)]
        peaks[clip] = np.abs(np.array(applied)).max(axis=0)
    assert np.all(peaks[True] <= lim + 1e-15) and np.any(np.isclose(peaks[True], lim, rtol=1e-12))
    assert np.any(peaks[False] > lim)


def test_nominal_fraction_mixes_unperturbed_episodes():
    cond_I = load_condition("I")
    env = ManeuverEnv(uncertainty="uniform", nominal_fraction=0.5)
    plants = [env.reset(seed=s)[1]["plant_params"] for s in range(40)]
    nominal = sum(p == cond_I for p in plants)
    assert 10 <= nominal <= 30
    assert all(ManeuverEnv(uncertainty="uniform").reset(seed=s)[1]["plant_params"] != cond_I for s in range(10))
    with pytest.raises(ValueError, match=r"nominal_fraction must lie in \[0, 1\]"):
        ManeuverEnv(nominal_fraction=1.5)


def test_residual_gate_follows_the_model_mismatch():
    """The gate against an independent numpy evaluation of the mismatch (plant vs design model angular
    accelerations, deg/s^2), its running maximum, and the residual it lets through."""
    from inversion_gym.dynamics import state_derivative

    low, high, scale = 0.5, 20.0, 4.0
    env = ManeuverEnv(uncertainty="uniform", residual_scale_deg=scale, residual_gate_deg_s2=(low, high))
    _, info = env.reset(seed=3)
    plant, design = info["plant_params"], info["design_params"]
    assert info["residual_gate"] == 0.0
    a = np.array([0.5, -0.25, 0.75])
    gate, seen = 0.0, []
    for _ in range(60):
        _, r, _, _, info = env.step(a)
        np.testing.assert_allclose(
            info["u_applied"] - info["u_inv"], gate * np.radians(scale) * a, rtol=1e-12, atol=1e-15
        )
        e = np.abs(info["tracking_error_deg"])
        assert r == pytest.approx(1 - np.mean(np.minimum(e, 1)) - 0.1 * gate**2 * np.mean(a**2), rel=1e-12)
        x, u = env._s[S["x"]], info["u_applied"]
        m = np.abs(state_derivative(x, u, plant)[:3] - state_derivative(x, u, design)[:3]).max() / D
        gate = max(gate, min(max((m - low) / (high - low), 0.0), 1.0))
        assert info["residual_gate"] == pytest.approx(gate, rel=1e-9, abs=1e-12)
        seen.append(gate)
    assert any(0 < g < 1 for g in seen) and seen[-1] == 1.0


def test_closed_residual_gate_makes_any_action_the_baseline():
    """On the nominal aircraft the design model's moment equations are exact: the gate never opens."""
    kw = dict(actuators="realistic", action_repeat=4, clip_command=True, residual_scale_deg=(10, 15, 10))
    rng = np.random.default_rng(0)
    _, _, base = rollout(ManeuverEnv(**kw), options={"scenario": "nominal"})
    _, _, gated = rollout(
        ManeuverEnv(residual_gate_deg_s2=(1.0, 5.0), **kw),
        options={"scenario": "nominal"},
        actions=lambda k, obs: rng.uniform(-1, 1, 3),
    )
    assert len(gated) == len(base) == 401
    for b, g in zip(base, gated, strict=True):
        np.testing.assert_array_equal(g["u_applied"], b["u_applied"])
        assert g["residual_gate"] == 0.0 and b["residual_gate"] == 1.0
    # without the gate the same actions move the surfaces
    rng = np.random.default_rng(0)
    _, _, ungated = rollout(
        ManeuverEnv(**kw), options={"scenario": "nominal"}, actions=lambda k, obs: rng.uniform(-1, 1, 3)
    )
    assert np.abs(ungated[-1]["u_applied"] - base[-1]["u_applied"]).max() > 1e-3
    # the perturbed aircraft of the paper's off-nominal case, and a fault on the nominal one, open it
    for options in (
        {"scenario": "offnominal_II"},
        {"scenario": "nominal", "fault": "loss_of_effectiveness:aileron:0:0.5"},
    ):
        _, _, infos = rollout(ManeuverEnv(residual_gate_deg_s2=(1.0, 5.0), **kw), options=options, n=50)
        assert infos[-1]["residual_gate"] == 1.0, options


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(residual_gate_deg_s2=(3.0, 1.0)), r"residual_gate_deg_s2 must satisfy 0 <= low < high"),
        (dict(residual_gate_deg_s2=(-1.0, 1.0)), r"residual_gate_deg_s2 must satisfy 0 <= low < high"),
        (dict(residual_gate_deg_s2=(1.0, float("nan"))), r"residual_gate_deg_s2 must satisfy"),
        (dict(residual_gate_deg_s2=2.0), r"residual_gate_deg_s2 must be None or two numbers"),
        (dict(residual_gate_deg_s2=("a", 1)), r"residual_gate_deg_s2 must be None or two numbers"),
        (
            dict(residual_gate_deg_s2=(1.0, 3.0), action_mode="direct"),
            r"residual_gate_deg_s2 applies to action_mode='residual' only",
        ),
    ],
)
def test_bad_residual_gate(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ManeuverEnv(**kwargs)


def test_clip_inversion_keeps_the_residual_authority_in_saturation():
    lim = np.radians([21.5, 30.0, 25.0])
    a = np.array([-1.0, 0.5, 0.0])
    for clip_inversion in (True, False):
        env = ManeuverEnv(clip_inversion=clip_inversion, residual_scale_deg=10.0, duration=0.5)
        env.reset(seed=0)
        env._s[S.x + 5] -= 60 * D  # a large roll error: the law asks for far more aileron than there is
        env._s[S.x + 0] -= 2.0
        _, _, _, _, info = env.step(np.zeros(3))
        u_inv = env._s[S["u_inv"]].copy()
        assert abs(u_inv[0]) > 2 * lim[0]
        _, _, _, _, info = env.step(a)
        base = np.clip(u_inv, -lim, lim) if clip_inversion else u_inv
        np.testing.assert_allclose(info["u_applied"], base + np.radians(10.0) * a, rtol=1e-12)
    with pytest.raises(ValueError, match="clip_inversion must be True or False"):
        ManeuverEnv(clip_inversion="yes")


@pytest.mark.parametrize("gate", [None, (1.0, 5.0)])
@pytest.mark.parametrize(
    "index, limit_deg, reason", [(3, 35.0, "alpha_limit"), (4, 15.0, "beta_limit"), (6, 80.0, "theta_limit")]
)
def test_envelope_limits_end_the_episode_with_or_without_the_gate(gate, index, limit_deg, reason):
    env = ManeuverEnv(uncertainty="paper", residual_gate_deg_s2=gate)
    env.reset(seed=0)
    env._s[S.x + index] = (limit_deg + 1.0) * D
    _, _, term, _, info = env.step(np.zeros(3))
    assert term and info["termination"] == reason


def test_observe_mismatch_appends_the_model_mismatch():
    """Entries 36-38 against an independent numpy evaluation (plant vs design model angular accelerations
    at the state and surfaces, rad/s^2); entries 0-35 as without the option; zero on the nominal aircraft."""
    from inversion_gym.dynamics import state_derivative

    kw = dict(uncertainty="uniform", actuators="realistic", action_repeat=2, residual_scale_deg=3.0)
    env, plain = ManeuverEnv(observe_mismatch=True, **kw), ManeuverEnv(**kw)
    assert env.observation_space.shape == (39,) and plain.observation_space.shape == (36,)
    obs, info = env.reset(seed=5)
    obs0, _ = plain.reset(seed=5)
    np.testing.assert_array_equal(obs[:36], obs0)
    plant, design = info["plant_params"], info["design_params"]
    rng = np.random.default_rng(1)
    big = 0.0
    for _ in range(80):
        a = rng.uniform(-1, 1, 3)
        obs, _, _, _, info = env.step(a)
        obs0, _, _, _, _ = plain.step(a)
        np.testing.assert_array_equal(obs[:36], obs0)
        x, u = env._s[S["x"]], info["u_applied"]
        m = state_derivative(x, u, plant)[:3] - state_derivative(x, u, design)[:3]
        np.testing.assert_allclose(obs[36:], np.clip(m, -10, 10), rtol=1e-5, atol=1e-6)
        big = max(big, np.abs(m).max())
    assert big > 0.05  # the check is not vacuous
    nominal = ManeuverEnv(observe_mismatch=True, actuators="realistic")
    nominal.reset(seed=0, options={"scenario": "nominal"})
    for _ in range(100):
        obs, *_ = nominal.step(rng.uniform(-1, 1, 3))
        assert np.all(obs[36:] == 0.0)
    vec = ManeuverVectorEnv(3, observe_mismatch=True, **kw)
    assert vec.reset(seed=5)[0].shape == (3, 39) and vec.single_observation_space.shape == (39,)
    with pytest.raises(ValueError, match="observe_mismatch must be True or False"):
        ManeuverEnv(observe_mismatch=1)


def test_a_copied_or_pickled_env_flies_its_own_episode():
    import copy
    import pickle

    env = ManeuverEnv(uncertainty="uniform")
    env.reset(seed=0)
    for _ in range(100):
        env.step(np.zeros(3))
    for clone in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        obs, _ = clone.reset(seed=1)
        _, _, _, _, info = clone.step(np.zeros(3))
        assert info["t"] == pytest.approx(0.005)
        fresh = ManeuverEnv(uncertainty="uniform")
        fresh_obs, _ = fresh.reset(seed=1)
        np.testing.assert_array_equal(obs, fresh_obs)
    assert env.step(np.zeros(3))[4]["t"] == pytest.approx(0.505)  # the original is untouched


def test_a_misspelt_argument_is_a_value_error_listing_the_valid_ones():
    with pytest.raises(
        ValueError, match=r"unknown env argument\(s\) \['uncertanty'\]; valid arguments are .*'uncertainty'"
    ):
        ManeuverEnv(uncertanty="uniform")
    with pytest.raises(ValueError, match=r"unknown env argument\(s\) \['actuator'\]"):
        ManeuverVectorEnv(2, actuator="realistic")


def test_a_rejected_reset_leaves_the_episode_and_the_rng_as_they_were():
    bad = {"reference": Reference((0, 0, 0), (1, 0.1, 0), 1.5, t0=1.0), "plant_params": "II"}
    env, twin = ManeuverEnv(uncertainty="uniform"), ManeuverEnv(uncertainty="uniform")
    for e in (env, twin):
        e.reset(seed=3)
        for _ in range(100):
            e.step(np.zeros(3))
    with pytest.raises(ValueError, match="t0 = 0"):
        env.reset(seed=9, options=bad)
    a, b = env.step(np.zeros(3)), twin.step(np.zeros(3))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[4]["t"] == pytest.approx(0.505) and a[4]["plant_params"] == b[4]["plant_params"]
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])  # the RNG was not reseeded
    venv, vtwin = ManeuverVectorEnv(3, uncertainty="uniform"), ManeuverVectorEnv(3, uncertainty="uniform")
    for e in (venv, vtwin):
        e.reset(seed=3)
        for _ in range(50):
            e.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="t0 = 0"):
        venv.reset(seed=9, options=bad)
    for _ in range(2000):  # through the autoresets: the rejected options were not stored
        a, b = venv.step(np.zeros((3, 3))), vtwin.step(np.zeros((3, 3)))
        np.testing.assert_array_equal(a[0], b[0])


def test_the_vector_env_refuses_a_step_before_reset():
    venv = ManeuverVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 3)))
    venv.reset(seed=0)
    assert np.all(np.isfinite(venv.step(np.zeros((2, 3)))[1]))


def test_vector_info_has_gymnasiums_key_masks():
    venv = ManeuverVectorEnv(3, duration=0.02, autoreset_mode="Disabled")
    _, info = venv.reset(seed=0)
    assert info["_t"].tolist() == [True] * 3 and info["_rms_error_deg_per_output"].tolist() == [False] * 3
    for _ in range(4):
        _, _, term, trunc, info = venv.step(np.zeros((3, 3)))
    assert (term | trunc).all() and info["_rms_error_deg_per_output"].all() and info["_samples"].all()
    assert set(k for k in info if not k.startswith("_")) == {k[1:] for k in info if k.startswith("_")}


def test_render_caption_and_reference_tell_what_is_flown():
    env = ManeuverEnv(render_mode="rgb_array", uncertainty="uniform")
    env.reset(seed=3, options={"scenario": "nominal"})
    for _ in range(10):
        env.step(np.zeros(3))
    assert "nominal scenario" in env._caption() and "uniform" not in env._caption()
    t, *_, commanded, _ = env._history[-1]
    np.testing.assert_allclose(commanded, env.episode.reference(t)[0], rtol=0, atol=1e-12)
    env.reset(seed=3)
    assert "uncertainty uniform (spread 0.3)" in env._caption()
    assert env.render().shape[2] == 3


def test_a_render_updated_in_place_equals_a_fresh_one():
    frames = []
    for renders_at in ((100, 200), (200,)):
        env = ManeuverEnv(render_mode="rgb_array")
        env.reset(seed=5)
        for k in range(1, 201):
            env.step(np.zeros(3))
            if k in renders_at:
                frame = env.render()
        frames.append(frame)
    assert np.array_equal(frames[0], frames[1])


def test_the_aircraft_view_rotates_like_the_euler_angles():
    from scipy.spatial.transform import Rotation

    from inversion_gym.plotting import aircraft_segments, body_to_earth

    rng = np.random.default_rng(4)
    for phi, theta in rng.uniform(-1.5, 1.5, (10, 2)):
        # aerospace yaw-pitch-roll (intrinsic z, y, x) with heading 0: body to north-east-down
        want = Rotation.from_euler("ZYX", [0.0, theta, phi]).as_matrix()
        np.testing.assert_allclose(body_to_earth(phi, theta), want, atol=1e-12)
    right_down = body_to_earth(np.pi / 2, 0.0) @ np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(right_down, [0.0, 0.0, 1.0], atol=1e-12)  # a right roll lowers the right wing
    level = aircraft_segments(0.0, 0.0, 0.0, 0.0, np.zeros(3))
    rolled = aircraft_segments(np.pi / 2, 0.0, 0.0, 0.0, np.zeros(3))
    np.testing.assert_allclose(level["fuselage"], rolled["fuselage"], atol=1e-12)  # rolling about the fuselage
    assert not np.allclose(level["wing"], rolled["wing"])
    deflected = aircraft_segments(0.0, 0.0, 0.0, 0.0, np.radians([10.0, 0.0, 0.0]))
    assert not np.allclose(level["aileron R"], deflected["aileron R"])
    np.testing.assert_allclose(level["elevator"], deflected["elevator"], atol=1e-12)


def test_frames_show_the_aircraft_and_change_with_its_attitude():
    from inversion_gym.reference import Reference

    frames, wings = [], []
    for phi_star in (0.0, np.pi / 2):
        env = gym.make("InversionGym/PhiAlphaBeta-v0", render_mode="rgb_array")
        ref = Reference((0.0, np.radians(1.5), 0.0), (phi_star, np.radians(1.5), 0.0), 3.0)
        env.reset(seed=0, options={"reference": ref})
        for _ in range(600):
            env.step(np.zeros(3, np.float32))
        frames.append(env.render())
        view = env.unwrapped._frame[1].fig.axes[5]
        lines = {line.get_gid(): line for line in view.get_lines()}
        assert set(lines) >= {"fuselage", "wing", "velocity", "rudder", "aileron R", "elevator"}
        wings.append(np.asarray(lines["wing"].get_xydata()))
    assert not np.allclose(wings[0], wings[1])  # the view drew the two attitudes
    assert frames[0].shape == frames[1].shape and frames[0].dtype == np.uint8
    assert not np.array_equal(frames[0], frames[1])
