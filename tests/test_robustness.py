"""Bad input, faults and long runs: clear errors, nothing lost, never NaN."""

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from inversion_gym import load_condition
from inversion_gym.aircraft import AircraftParams
from inversion_gym.envs import TERMINATION_REASONS, Fault, ManeuverEnv, ManeuverVectorEnv
from inversion_gym.envs.config import BOUNDS, ENVELOPE_BOUNDS, INTEGER_BOUNDS
from inversion_gym.reference import Reference

from . import cli

ROOT = Path(__file__).resolve().parents[1]
D = math.pi / 180


def _fly(env, n, action=np.zeros(3), options=None, seed=0):
    env.reset(seed=seed, options=options)
    infos = []
    for _ in range(n):
        *_, term, trunc, info = env.step(action)
        infos.append(info)
        if term or trunc:
            break
    return infos


# ---- faults ---------------------------------------------------------------------------------------------
def test_stuck_surface_at_its_position_when_it_struck():
    env = ManeuverEnv(actuators="realistic")
    infos = _fly(env, 400, options={"scenario": "nominal", "fault": "stuck:aileron:1.0"})
    t = np.array([i["t"] for i in infos])
    da = np.array([i["u_applied"][0] for i in infos])
    before, after = da[t < 1.0 - 1e-9], da[t > 1.0 + 1e-9]
    assert np.ptp(before) > 0.05  # it was moving
    np.testing.assert_array_equal(after, after[0])
    assert abs(after[0] - before[-1]) < 80 * D * 0.005 + 1e-12  # stuck where it was


def test_stuck_surface_at_a_given_deflection():
    infos = _fly(ManeuverEnv(), 100, options={"fault": Fault("stuck", "rudder", 0.1, 5 * D)})
    for info in infos:
        if info["t"] > 0.1 + 1e-9:
            assert info["u_applied"][1] == pytest.approx(5 * D, rel=1e-15)


def test_loss_of_effectiveness_scales_a_column_of_B():
    P = load_condition("I")
    names = ("l_da", "l_alphada", "n_da", "n_alphada", "y_da")  # the aileron column of B
    weak = P.scaled({n: 0.4 for n in names})
    a = ManeuverEnv()
    b = ManeuverEnv()
    a.reset(options={"scenario": "nominal", "fault": "loss_of_effectiveness:aileron:0:0.4"})
    b.reset(options={"scenario": "nominal", "plant_params": weak})
    for _ in range(300):
        a.step(np.zeros(3))
        b.step(np.zeros(3))
    np.testing.assert_allclose(a._s[:7], b._s[:7], rtol=1e-9, atol=1e-12)
    # and it differs from the healthy aircraft
    c = ManeuverEnv()
    c.reset(options={"scenario": "nominal"})
    for _ in range(300):
        c.step(np.zeros(3))
    assert np.abs(a._s[:7] - c._s[:7]).max() > 1e-3


def test_floating_surface_trails_the_flow_and_ignores_commands():
    k_float, dt, tau = -0.5, 0.005, 1 / 20.2
    runs = []
    for action in (np.array([0, 0, 1.0]), np.array([0, 0, -1.0])):  # residual on the elevator: +-4 deg
        env = ManeuverEnv(duration=0.5)
        env.reset(options={"scenario": "nominal", "fault": f"floating:elevator:0:{k_float}"})
        dalpha, de = [env._s[3] - env.episode.plant.alpha0], []
        for _ in range(100):
            *_, term, trunc, info = env.step(action)
            de.append(info["u_applied"][2])
            dalpha.append(env._s[3] - env.episode.plant.alpha0)
            if term or trunc:
                break
        runs.append((np.array(dalpha), np.array(de)))
        # the deflection relaxes towards k_float * dalpha with the actuator lag, step by step
        prev, lag = 0.0, 1 - math.exp(-dt / tau)
        for k, d in enumerate(de):
            prev = prev + (k_float * dalpha[k] - prev) * lag
            assert d == pytest.approx(prev, rel=1e-12, abs=1e-15)
    # opposite elevator commands fly the same: the floating surface ignores them
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert np.abs(runs[0][1]).max() > 1e-4


@pytest.mark.parametrize(
    "spec,match",
    [
        ("stuck", r"must read type:surface"),
        ("melted:aileron", r"unknown fault type 'melted'"),
        ("stuck:wing", r"unknown fault surface 'wing'"),
        ("loss_of_effectiveness:rudder:0:1.5", r"loss_of_effectiveness value must lie in \[0, 1\], got 1.5"),
        ("stuck:rudder:x", r"time and value must be numbers"),
        ({"type": "stuck", "where": 1}, r"unknown fault key"),
    ],
)
def test_bad_faults(spec, match):
    with pytest.raises(ValueError, match=match):
        ManeuverEnv().reset(options={"fault": spec})


# ---- bad parameters ----------------------------------------------------------------------------------
def test_bad_parameters_name_the_field():
    P = load_condition("I")
    with pytest.raises(ValueError, match=r"AircraftParams\.l_p must be finite"):
        ManeuverEnv().reset(options={"plant_params": {**P.as_dict(), "l_p": math.inf}})
    with pytest.raises(ValueError, match=r"missing field\(s\) \['theta0'\]"):
        ManeuverEnv().reset(options={"plant_params": {k: v for k, v in P.as_dict().items() if k != "theta0"}})
    with pytest.raises(ValueError, match="D1 is singular at trim"):
        AircraftParams.from_mapping({**P.as_dict(), "n_dr": 0.0, "l_dr": 0.0})
    with pytest.raises(ValueError, match=r"spread must lie in \[0, 1\), got -0.2"):
        ManeuverEnv(uncertainty="uniform", spread=-0.2)


# ---- fuzzing -----------------------------------------------------------------------------------------
extreme = st.sampled_from([-1e6, -1.0, -0.5, 0.0, 0.5, 1.0, 1e6, 1e300, -1e300])
action_st = st.lists(st.one_of(extreme, st.floats(-3, 3, allow_nan=False)), min_size=3, max_size=3)
config_st = st.fixed_dictionaries(
    {
        "task": st.sampled_from(["phi_alpha_beta", "phi_theta_beta", "p_alpha_beta"]),
        "uncertainty": st.sampled_from(["none", "paper", "uniform"]),
        "spread": st.floats(0.0, 0.5),
        "actuators": st.sampled_from(["ideal", "realistic"]),
        "action_mode": st.sampled_from(["residual", "direct"]),
        "delay_steps": st.integers(0, 3),
        "action_repeat": st.integers(1, 4),
        "residual_scale_deg": st.floats(0.0, 30.0),
        "clip_command": st.booleans(),
    }
)
fault_st = st.one_of(
    st.none(),
    st.builds(
        lambda ty, sf, t, v: f"{ty}:{sf}:{t}" + ("" if v is None else f":{v}"),
        st.sampled_from(["stuck", "floating"]),
        st.sampled_from(["aileron", "rudder", "elevator"]),
        st.floats(0.0, 2.0),
        st.one_of(st.none(), st.floats(-0.4, 0.4)),
    ),
    st.builds(
        lambda sf, v: f"loss_of_effectiveness:{sf}:0.5:{v}",
        st.sampled_from(["aileron", "rudder", "elevator"]),
        st.floats(0.0, 1.0),
    ),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    cfg=config_st,
    fault=fault_st,
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(action_st, min_size=1, max_size=8),
    steps=st.integers(50, 400),
)
def test_fuzz_env_never_emits_non_finite_values(cfg, fault, seed, actions, steps):
    env = ManeuverEnv(**cfg)
    obs, info = env.reset(seed=seed, options={"fault": fault})
    assert np.all(np.isfinite(obs))
    for k in range(steps):
        obs, r, term, trunc, info = env.step(np.array(actions[k % len(actions)]))
        assert np.all(np.isfinite(obs)) and math.isfinite(r)
        assert env.observation_space.contains(obs)
        for key in ("u_inv", "u_applied", "tracking_error_deg"):
            assert np.all(np.isfinite(info[key])), key
        if term:
            assert info["termination"] in TERMINATION_REASONS[2:]
            break
        if trunc:
            assert info["termination"] == "time_limit"
            break
        assert info["termination"] == ""
        x = env._s[:7]
        # still flying: inside the validity bounds the env enforces
        assert abs(x[3]) <= env.config.alpha_limit_deg * D and abs(x[4]) <= env.config.beta_limit_deg * D


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1), spread=st.floats(0.0, 0.5), task=st.sampled_from(["phi_alpha_beta", "p_alpha_beta"])
)
def test_fuzz_batched_env(seed, spread, task):
    venv = ManeuverVectorEnv(
        16,
        task=task,
        uncertainty="uniform",
        spread=spread,
        actuators="realistic",
        action_mode="direct",
        duration=1.0,
        parallel_threshold=8,
    )
    obs, _ = venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(220):  # through at least one autoreset
        obs, rew, term, trunc, info = venv.step(rng.choice([-1.0, 1.0, 0.0, 5.0], size=(16, 3)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))


# ---- boundary values: every accepted configuration gives finite output, the rest a ValueError ----------
def _edges(bound: dict) -> list:
    """Each range's ends, just beyond them, and the usual absurd values."""
    lo, hi = bound.get("low"), bound.get("high")
    vals = [1e308, -1e308, 1e-300, 10**9, True, -(10**9)]
    for v in (lo, hi):
        if v is not None:
            vals += [v, v * (1 + 1e-9) + 1e-12, v * (1 - 1e-9) - 1e-12]
    return vals


NUMERIC_EDGES = {name: _edges(b) for name, b in BOUNDS.items()}
NUMERIC_EDGES.update({n: [lo, hi, lo - 1, hi + 1, 10**9, True, 1.5] for n, (lo, hi) in INTEGER_BOUNDS.items()})
ENVELOPE_EDGES = st.sampled_from(sorted(ENVELOPE_BOUNDS)).flatmap(
    lambda key: st.tuples(
        st.just(key),
        st.sampled_from([*ENVELOPE_BOUNDS[key], 1e308, -1e308, 1e-300, 0.0]),
        st.sampled_from([*ENVELOPE_BOUNDS[key], 1e308, 1e-300]),
    )
)
edge_st = st.one_of(
    st.sampled_from(sorted(NUMERIC_EDGES)).flatmap(lambda n: st.tuples(st.just(n), st.sampled_from(NUMERIC_EDGES[n]))),
    ENVELOPE_EDGES.map(lambda e: ("envelope", {e[0]: (e[1], e[2])})),
    st.builds(
        lambda ty, v: ("fault", f"{ty}:aileron:0.01:{v}"),
        st.sampled_from(["stuck", "floating", "loss_of_effectiveness"]),
        st.sampled_from([1e308, -1e308, 1e-300, math.pi / 2, -math.pi / 2, 10.0, -10.0, 1.0, 0.0]),
    ),
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    edges=st.lists(edge_st, min_size=1, max_size=3),
    task=st.sampled_from(["phi_alpha_beta", "phi_theta_beta", "p_alpha_beta"]),
    actuators=st.sampled_from(["ideal", "realistic"]),
    seed=st.integers(0, 2**31 - 1),
)
def test_fuzz_boundary_values_give_finite_output_or_a_value_error(edges, task, actuators, seed):
    kwargs = {"task": task, "actuators": actuators, "uncertainty": "uniform", "duration": 0.5}
    kwargs.update(dict(edges))
    if task == "p_alpha_beta" and "envelope" in kwargs and "phi" in kwargs["envelope"]:
        kwargs["envelope"] = {"p": kwargs["envelope"]["phi"]}
    if task != "phi_theta_beta" and "envelope" in kwargs and "theta" in kwargs["envelope"]:
        kwargs["envelope"] = {"alpha": kwargs["envelope"]["theta"]}
    try:
        env = ManeuverEnv(**kwargs)
        obs, info = env.reset(seed=seed)
    except ValueError:
        return
    rng = np.random.default_rng(seed)
    for _ in range(min(env.config.steps_per_episode, 40)):
        assert np.all(np.isfinite(obs))
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 3))
        assert np.all(np.isfinite(obs)) and math.isfinite(r)
        for key, v in info.items():
            if isinstance(v, (float, np.ndarray)) and np.asarray(v).dtype.kind == "f":
                assert np.all(np.isfinite(v)), key
        if term or trunc:
            break


# ---- interrupted training --------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_saves_a_checkpoint_and_resume_continues(tmp_path, sig, code):
    args = [
        sys.executable,
        str(ROOT / "train.py"),
        "--algo",
        "sac",
        "--env",
        "InversionGym/PhiAlphaBeta-v0",
        "--env-kwargs",
        "duration:0.5",
        "--hyperparams",
        "pretrain:null",
        "learning_starts:50",
        "batch_size:32",
        "policy_kwargs:{net_arch: [32, 32]}",
        "--n-envs",
        "2",
        "--log-folder",
        str(tmp_path),
        "--eval-freq",
        "-1",
        "--save-freq",
        "200",
        "--save-replay-buffer",
        "--no-progress",
        "-n",
        "1000000",
    ]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    run = tmp_path / "sac" / "InversionGym-PhiAlphaBeta-v0_1"
    deadline = time.time() + 300
    while time.time() < deadline and len(list(run.glob("rl_model_*_steps.zip"))) < 2:
        time.sleep(0.5)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "interrupted at" in out
    final = run / "InversionGym-PhiAlphaBeta-v0.zip"
    from inversion_gym.agents.loading import load_agent

    stopped_at = load_agent(final)[0].num_timesteps
    ckpts = sorted(run.glob("rl_model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[2]))
    newest = ckpts[-1]
    # the interrupt's own checkpoint holds every step: nothing lost (at most one interval in any case)
    assert int(newest.stem.split("_")[2]) == stopped_at
    assert (run / f"rl_model_replay_buffer_{stopped_at}_steps.pkl").is_file()
    buffer = run / f"rl_model_replay_buffer_{stopped_at}_steps.pkl"
    flags = [*args[2:-2], "-n", stopped_at + 200, "--resume", newest, "--replay-buffer", buffer]
    resumed = cli.run("train.py", *flags, cwd=ROOT)
    assert resumed.returncode == 0, resumed.stderr
    assert "replay buffer restored" in resumed.stdout
    assert load_agent(run.with_name(run.name[:-1] + "2") / final.name)[0].num_timesteps == stopped_at + 200


# ---- wrong types, closed envs, bounded memory -------------------------------------------------------------
@pytest.mark.parametrize("seed", [True, 1.5, -1, "3"])
def test_bad_seeds_are_value_errors_and_change_nothing(seed):
    env = ManeuverEnv()
    env.reset(seed=7)
    state = env._np_random.bit_generator.state
    with pytest.raises(ValueError, match="reset seed must be an integer >= 0"):
        env.reset(seed=seed)
    assert env._np_random.bit_generator.state == state
    venv = ManeuverVectorEnv(2)
    with pytest.raises(ValueError, match=r"reset seed"):
        venv.reset(seed=seed)
    with pytest.raises(ValueError, match=r"reset seed\[1\] must be an integer >= 0"):
        venv.reset(seed=[1, seed])


@pytest.mark.parametrize("options", [5, "scenario", [("scenario", "nominal")]])
def test_options_that_are_not_a_mapping(options):
    with pytest.raises(ValueError, match="reset options must be a mapping"):
        ManeuverEnv().reset(options=options)
    with pytest.raises(ValueError, match="reset options must be a mapping"):
        ManeuverVectorEnv(2).reset(options=options)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"envelope": {"phi": 5}}, r"envelope\['phi'\] must be two numbers"),
        ({"envelope": {"phi": (1, 2, 3)}}, r"envelope\['phi'\] must be two numbers"),
        ({"envelope": [("phi", (1, 2))]}, r"envelope must be a mapping"),
        ({"envelope": {"phi": (-1e308, 1e308)}}, r"envelope\['phi'\]\[0\] must lie in \[-1080, 1080\]"),
        ({"envelope": {"lambda_c": (1e200, 1e200)}}, r"envelope\['lambda_c'\]\[0\] must lie in \(0, 100\]"),
        ({"uncertain_derivatives": 5}, r"uncertain_derivatives must be a list"),
        ({"uncertain_derivatives": "l_p"}, r"uncertain_derivatives must be a list"),
        ({"fault": {"surface": "aileron"}}, r"fault mapping .* lacks \['type'\]"),
        ({"fault": "stuck:aileron:0:1e200"}, r"stuck value must lie in"),
        ({"residual_penalty": 1e308}, r"residual_penalty must lie in \[0, 1e\+06\]"),
        ({"control_dt": 10}, r"control_dt must lie in"),
        ({"action_repeat": 10**4}, r"must not exceed duration"),
        ({"substeps": 10**9}, r"substeps must be an integer in \[1, 1000\]"),
        ({"substeps": True}, r"substeps must be an integer"),
    ],
)
def test_values_beyond_physical_bounds_are_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ManeuverEnv(**kwargs)


def test_reset_options_beyond_physical_bounds():
    big = load_condition("I").replace(l_p=1e300)
    with pytest.raises(ValueError, match=r"reset option plant_params.l_p must lie in"):
        ManeuverEnv().reset(options={"plant_params": big})
    with pytest.raises(ValueError, match=r"reset option reference.terminal\[0\] must lie in"):
        ManeuverEnv().reset(options={"reference": Reference((0, 0, 0), (1e300, 0, 0), 1.0)})


def test_num_envs_must_be_a_positive_integer():
    for n in (True, 0, 2.0, 10**9):
        with pytest.raises(ValueError, match="num_envs must be an integer"):
            ManeuverVectorEnv(n)


def test_a_closed_env_refuses_to_step():
    env = ManeuverEnv()
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(3))
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)
    venv = ManeuverVectorEnv(2)
    venv.reset(seed=0)
    venv.close()
    with pytest.raises(RuntimeError, match="closed"):
        venv.step(np.zeros((2, 3)))


def test_render_history_is_bounded():
    from inversion_gym.envs.maneuver import RENDER_HISTORY

    env = ManeuverEnv(render_mode="rgb_array", duration=200.0)
    env.reset(seed=0)
    for _ in range(RENDER_HISTORY + 500):
        env.step(np.zeros(3))
    appended = RENDER_HISTORY + 501  # the reset's sample and one per step
    kept = len(env._history)
    assert RENDER_HISTORY // 2 <= kept <= RENDER_HISTORY
    dt = env.config.control_dt
    assert env._history[0][0] == pytest.approx((appended - kept) * dt)  # the most recent ones, in order
    assert env._history[-1][0] == pytest.approx((appended - 1) * dt)
    assert np.allclose(np.diff(env._history.arrays()[0]), dt)


def test_sb3_vec_env_honours_set_options():
    from inversion_gym.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("InversionGym/PhiAlphaBeta-v0", n_envs=2)
    venv.set_options({"scenario": "nominal"})
    venv.reset()
    assert [ep.scenario for ep in venv.venv.episodes] == ["nominal", "nominal"]
    venv.reset()  # options are used once, as SB3's own VecEnvs do
    assert [ep.scenario for ep in venv.venv.episodes] == [None, None]
    venv.set_options([{"scenario": "nominal"}, {}])
    with pytest.raises(ValueError, match="every sub-env must get the same options"):
        venv.reset()
