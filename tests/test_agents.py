"""Agents: the expert, residual SB3 learning, train.py and evaluate.py suite (fast versions)."""

import json
import re
import zipfile
from pathlib import Path

import gymnasium as gym
import inversion_gym.agents
import numpy as np
import pytest
import torch
import yaml
from inversion_gym.agents import IncrementalExpert, InversionExpert
from inversion_gym.agents.bc import ExpertAnchor, behaviour_clone, collect_expert_data
from inversion_gym.agents.errors import CLIError
from inversion_gym.agents.loading import load_agent, make_expert
from inversion_gym.agents.residual import ALGOS, ActorWarmup, actor_modules, zero_init_actor
from inversion_gym.agents.yaml12 import parse_kv
from inversion_gym.agents.zips import algo_of
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecMonitor

from inversion_gym.envs.sb3 import make_sb3_vec_env

from . import cli

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(duration=0.2, action_repeat=2)
AGENTS_DIR = Path(inversion_gym.agents.__file__).parent
HYPERPARAMS = AGENTS_DIR / "hyperparams"
PRETRAINED = sorted((AGENTS_DIR / "pretrained").glob("*.zip"))
#: The (phi, alpha, beta) agents: one suite flies one task.
PRETRAINED_PHI_ALPHA_BETA = [p for p in PRETRAINED if "phi_alpha_beta" in p.name]
#: The same with the direct agent first (``--agent-envelope`` takes the first agent's envelope).
FIRST_DIRECT = sorted(PRETRAINED_PHI_ALPHA_BETA, key=lambda p: p.name != "sac_direct_phi_alpha_beta.zip")


def small_env(n=2, seed=0, **kw):
    return VecMonitor(make_sb3_vec_env("InversionGym/PhiAlphaBeta-v0", n_envs=n, seed=seed, **{**SMALL, **kw}))


def make_model(algo, env):
    kwargs = {
        "sac": dict(learning_starts=50, buffer_size=2000, batch_size=32, policy_kwargs=dict(net_arch=[32, 32])),
        "td3": dict(learning_starts=50, buffer_size=2000, batch_size=32, policy_kwargs=dict(net_arch=[32, 32])),
        "ppo": dict(n_steps=64, batch_size=32, n_epochs=2, policy_kwargs=dict(net_arch=[32, 32], log_std_init=-1.0)),
    }
    return ALGOS[algo]("MlpPolicy", env, seed=0, device="cpu", **kwargs[algo])


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_untrained_residual_agent_acts_exactly_zero(algo):
    model = zero_init_actor(make_model(algo, small_env()))
    obs = np.random.default_rng(0).uniform(-3, 3, (64, 36)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    assert np.all(actions == 0.0)


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_train_save_load_evaluate(algo, tmp_path):
    env = small_env()
    model = zero_init_actor(make_model(algo, env))
    model.learn(300)
    path = tmp_path / f"{algo}.zip"
    model.save(path)
    assert algo_of(path) == algo
    loaded, _ = load_agent(path)
    obs = env.reset()
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    mean, std = evaluate_policy(loaded, small_env(seed=7), n_eval_episodes=2)
    assert np.isfinite(mean)
    assert loaded.num_timesteps >= 300


def test_expert_reproduces_the_baseline():
    # residual mode: the expert's action is zero, so with ideal actuators every surface flown is the
    # inversion command the env reports (and that command is not zero: the law is flying a maneuver)
    env = gym.make("InversionGym/PhiAlphaBeta-v0", uncertainty="uniform").unwrapped
    expert = InversionExpert.for_env(env)
    assert expert.action_mode == "residual"
    obs, _ = env.reset(seed=3)
    largest = 0.0
    for _ in range(300):
        obs, _, _, _, info = env.step(expert.predict(obs)[0])
        np.testing.assert_array_equal(info["u_applied"], info["u_inv"])
        largest = max(largest, float(np.abs(info["u_inv"]).max()))
    assert largest > np.radians(1.0)
    # direct mode: the expert commands the inversion's surfaces (read from the float32 observation)
    e_res = gym.make("InversionGym/PhiAlphaBeta-v0").unwrapped
    e_dir = gym.make("InversionGym/PhiAlphaBeta-v0", action_mode="direct").unwrapped
    expert = InversionExpert("direct")
    o_res, _ = e_res.reset(options={"scenario": "nominal"})
    o_dir, _ = e_dir.reset(options={"scenario": "nominal"})
    for _ in range(400):
        o_res, *_, i_res = e_res.step(np.zeros(3))
        o_dir, *_, i_dir = e_dir.step(expert.predict(o_dir)[0])
    np.testing.assert_allclose(i_dir["u_applied"], i_res["u_applied"], rtol=2e-4, atol=1e-6)
    np.testing.assert_allclose(i_dir["tracking_error_deg"], i_res["tracking_error_deg"], atol=2e-3)


def test_actor_warmup_holds_the_actor_then_releases_it():
    env = small_env()
    model = zero_init_actor(make_model("sac", env))
    before = [p.detach().clone() for m in actor_modules(model) for p in m.parameters()]
    warm = ActorWarmup(200)
    model.learn(200, callback=warm)
    during = [p.detach().clone() for m in actor_modules(model) for p in m.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(before, during, strict=False))
    assert model.critic.qf0[0].weight.abs().sum() > 0
    model.learn(300, callback=warm, reset_num_timesteps=False)
    after = [p.detach() for m in actor_modules(model) for p in m.parameters()]
    assert warm.done and not all(torch.equal(a, b) for a, b in zip(before, after, strict=False))


def test_behaviour_cloning_learns_the_direct_expert():
    env = small_env(n=4, action_mode="direct")
    model = make_model("td3", env)
    expert = InversionExpert("direct")
    obs, act = collect_expert_data(env, expert, 800)
    losses = behaviour_clone(model, obs, act, epochs=30)
    assert losses[-1] < 0.2 * losses[0]
    pred = model.predict(obs[:100], deterministic=True)[0]
    assert np.abs(pred - act[:100]).mean() < 0.05


def test_incremental_expert_cancels_the_model_mismatch():
    """The correction is -B_d^-1 (mismatch) with B_d from ``dynamics.B`` of the design model; zero on the
    nominal aircraft; on the paper's off-nominal case it cuts the tracking error of the inversion law."""
    from inversion_gym.agents.suite import Method, baseline_method, run_method, summarise

    from inversion_gym.dynamics import B
    from inversion_gym.envs import ManeuverEnv
    from inversion_gym.envs.config import EnvConfig

    scale = (20.0, 20.0, 20.0)
    expert = IncrementalExpert(scale)
    env = ManeuverEnv(uncertainty="uniform", observe_mismatch=True, residual_scale_deg=scale)
    obs, info = env.reset(seed=2)
    design = info["design_params"]
    for _ in range(40):
        obs, *_ = env.step(expert.predict(obs)[0])
        x = env._s[0:7]
        want = -np.linalg.solve(B(x, design)[:3], obs[36:39].astype(float))
        np.testing.assert_allclose(expert.correction(obs[None])[0], want, rtol=1e-4, atol=1e-7)
        np.testing.assert_allclose(
            expert.predict(obs)[0], np.clip(want / np.radians(scale), -1, 1), rtol=1e-4, atol=1e-6
        )
    assert np.abs(want).max() > 1e-4
    nominal = ManeuverEnv(observe_mismatch=True, residual_scale_deg=scale)
    obs, _ = nominal.reset(seed=0, options={"scenario": "nominal"})
    for _ in range(50):
        act = expert.predict(obs)[0]
        assert np.all(act == 0.0)
        obs, *_ = nominal.step(act)
    kw = dict(observe_mismatch=True, residual_scale_deg=scale)
    case = dict(uncertainty="paper")
    base = summarise(run_method(baseline_method(), case, [0], options={"scenario": "offnominal_II"}), "phi_alpha_beta")
    indi = summarise(
        run_method(
            Method("indi", lambda o: expert.predict(o)[0], kw), case, [0], options={"scenario": "offnominal_II"}
        ),
        "phi_alpha_beta",
    )
    assert indi["departures"] == base["departures"] == 0
    assert indi["rms_error_deg"] < 0.4 * base["rms_error_deg"]
    with pytest.raises(ValueError, match="observe_mismatch=True"):
        expert.predict(np.zeros(36, np.float32))
    with pytest.raises(ValueError, match="needs action_mode='residual' and observe_mismatch=True"):
        make_expert("incremental", EnvConfig())
    with pytest.raises(ValueError, match="unknown expert 'pid'"):
        make_expert("pid", EnvConfig())
    assert isinstance(make_expert("inversion", EnvConfig(action_mode="direct")), InversionExpert)


@pytest.mark.slow
def test_train_cli_pretrains_on_the_incremental_expert(tmp_path):
    train = str(ROOT / "train.py")
    common = [
        "--algo",
        "sac",
        "--env",
        "InversionGym/PhiAlphaBeta-v0",
        "--n-envs",
        "2",
        "--log-folder",
        str(tmp_path),
        "--eval-freq",
        "-1",
        "--no-progress",
        "--env-kwargs",
        "uncertainty:uniform",
        "observe_mismatch:true",
        "residual_scale_deg:5",
        "duration:1.0",
    ]
    hyper = ["learning_starts:50", "batch_size:32", "policy_kwargs:{net_arch: [32, 32]}", "warmup_steps:100"]
    proc = _cli(
        train,
        *common,
        "-n",
        "100",
        "--hyperparams",
        *hyper,
        "pretrain:{expert: incremental, samples: 4000, epochs: 60}",
    )
    assert proc.returncode == 0, proc.stderr
    assert "pretrained on 4000 samples of the incremental expert" in proc.stdout
    run = tmp_path / "sac" / "InversionGym-PhiAlphaBeta-v0_1"
    assert load_agent(run / "pretrained.zip")[0].num_timesteps == 0
    model, meta = load_agent(run / "InversionGym-PhiAlphaBeta-v0.zip")
    assert meta["env_kwargs"]["observe_mismatch"] is True
    env = small_env(n=4, seed=99, uncertainty="uniform", observe_mismatch=True, residual_scale_deg=5, duration=1.0)
    expert = IncrementalExpert((5, 5, 5))
    obs, _ = collect_expert_data(env, expert, 400)
    want = expert.predict(obs)[0]
    got = model.predict(obs, deterministic=True)[0]
    assert np.abs(want).mean() > 0.01
    assert np.abs(got - want).mean() < 0.5 * np.abs(want).mean()  # cloned, and the warm-up held it
    _one_line_error(
        _cli(train, *common, "-n", "10", "--hyperparams", "pretrain:{expert: pid}"), "pretrain: unknown expert 'pid'"
    )
    _one_line_error(
        _cli(train, *common, "-n", "10", "--hyperparams", "pretrain:{samples: 10}"), "pretrain must be a mapping"
    )


@pytest.mark.slow
def test_train_cli_starts_from_a_saved_agent(tmp_path):
    """``pretrain: {expert: ZIP}`` starts the actor as the saved agent's, exactly; a saved agent of another
    observation width or architecture is a one-line error."""
    shipped = AGENTS_DIR / "retired" / "sac_residual_phi_alpha_beta.zip"
    train = str(ROOT / "train.py")
    common = ["--algo", "sac", "--env", "InversionGym/PhiAlphaBeta-v0", "--n-envs", "2", "--log-folder", str(tmp_path)]
    common += ["--eval-freq", "-1", "--no-progress", "-n", "100", "--env-kwargs", "duration:1.0"]
    hyper = [
        "learning_starts:50",
        "batch_size:32",
        "warmup_steps:100",
        f"pretrain:{{expert: {shipped}, anchor_steps: 2}}",
    ]
    proc = _cli(train, *common, "observe_mismatch:true", "--hyperparams", *hyper)
    assert proc.returncode == 0, proc.stderr
    assert "the actor is a copy of" in proc.stdout
    copied = load_agent(tmp_path / "sac" / "InversionGym-PhiAlphaBeta-v0_1" / "pretrained.zip")[0]
    teacher = load_agent(shipped)[0]
    obs = np.random.default_rng(3).uniform(-2, 2, (256, 39)).astype(np.float32)
    want = teacher.predict(obs, deterministic=True)[0]
    assert np.abs(want).mean() > 1e-3
    np.testing.assert_array_equal(copied.predict(obs, deterministic=True)[0], want)
    _one_line_error(_cli(train, *common, "--hyperparams", *hyper), "observes 39 entries, the env gives 36")
    _one_line_error(
        _cli(train, *common, "observe_mismatch:true", "--hyperparams", *hyper, "policy_kwargs:{net_arch: [32, 32]}"),
        "has another policy architecture",
    )


def test_expert_anchor_pulls_the_actor_to_the_expert():
    """With RL's own learning rate at zero only the anchor moves the actor: toward the direct expert."""
    env = small_env(n=4, action_mode="direct")
    model = ALGOS["sac"](
        "MlpPolicy",
        env,
        seed=0,
        device="cpu",
        learning_rate=0.0,
        learning_starts=50,
        buffer_size=2000,
        batch_size=32,
        policy_kwargs=dict(net_arch=[32, 32]),
    )
    expert = InversionExpert("direct")
    obs, act = collect_expert_data(small_env(n=4, seed=5, action_mode="direct"), expert, 400)

    def gap():
        return float(np.mean((model.predict(obs, deterministic=True)[0] - act) ** 2))

    before = gap()
    anchor = ExpertAnchor(expert, steps=4, start=100, batch_size=64, learning_rate=1e-3)
    model.learn(600, callback=anchor)
    assert anchor.losses and gap() < 0.3 * before
    ppo = make_model("ppo", small_env())
    with pytest.raises(ValueError, match="ExpertAnchor needs an off-policy algorithm"):
        ppo.learn(64, callback=ExpertAnchor(expert))


def test_parse_kv_is_typed_and_safe():
    got = parse_kv(["a:1", "b:0.5", "c:[1, 2]", "d:{x: 1}", "e:text", "f:true"], "--x")
    assert got == {"a": 1, "b": 0.5, "c": [1, 2], "d": {"x": 1}, "e": "text", "f": True}
    assert parse_kv(["g:__import__('os').system('echo hi')"], "--x")["g"] == "__import__('os').system('echo hi')"
    for bad in ("novalue", "k:", ":v", "k:[1, 2"):
        with pytest.raises(CLIError):
            parse_kv([bad], "--x")


def _cli(*args, cwd=ROOT, timeout=600):
    return cli.run(*args, cwd=cwd)


def _one_line_error(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.slow
def test_cli_errors_are_one_line(tmp_path):
    bad_yml = tmp_path / "bad.yml"
    bad_yml.write_text("default: [unclosed\n")
    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(b"not a zip")
    train, ev = str(ROOT / "train.py"), str(ROOT / "evaluate.py")
    _one_line_error(_cli(train, "--algo", "dqn", "-n", "10"), "unknown algorithm 'dqn'")
    _one_line_error(_cli(train, "--algo", "sac", "--hyperparams", "learning_rate"), "malformed pair 'learning_rate'")
    _one_line_error(_cli(train, "--algo", "sac", "--env-kwargs", "task"), "malformed pair 'task'")
    _one_line_error(_cli(train, "--algo", "sac", "--conf-file", str(bad_yml)), "invalid yml")
    _one_line_error(_cli(train, "--algo", "sac", "--env", "CartPole-v9"), "'CartPole-v9' is not an inversion_gym env")
    _one_line_error(_cli(train, "--algo", "sac", "--env-kwargs", "task:roll", "-n", "10"), "unknown task 'roll'")
    _one_line_error(
        _cli(train, "--algo", "sac", "--hyperparams", "not_a_param:1", "-n", "10", "--log-folder", str(tmp_path)),
        "invalid hyperparameter",
    )
    _one_line_error(
        _cli(ev, "suite", "--agent", str(tmp_path / "missing.zip"), "--episodes", "1"), "model file not found"
    )
    _one_line_error(_cli(ev, "suite", "--agent", str(corrupt), "--episodes", "1"), "corrupt model file")
    _one_line_error(_cli(ev, "suite", "--faults", "stuck:wing", "--episodes", "1"), "unknown fault surface 'wing'")
    _one_line_error(_cli(ev, "suite", "--seed", "5", "--episodes", "1"), "--seed must be >=")
    _one_line_error(_cli(ev, "suite", "--baseline", "pid", "--episodes", "1"), "unknown non-learned method 'pid'")
    _one_line_error(
        _cli(ev, "suite", "--envelope", "lambda:[1,2]", "--episodes", "1"), "envelope: unknown key(s) ['lambda']"
    )


@pytest.mark.slow
def test_train_cli_saves_run_and_resume_continues_the_count(tmp_path):
    train = str(ROOT / "train.py")
    common = [
        "--algo",
        "sac",
        "--env",
        "InversionGym/PhiAlphaBeta-v0",
        "--env-kwargs",
        "duration:0.2",
        "--hyperparams",
        "pretrain:null",
        "learning_starts:50",
        "batch_size:32",
        "policy_kwargs:{net_arch: [32, 32]}",
        "--n-envs",
        "2",
        "--log-folder",
        str(tmp_path),
        "--eval-episodes",
        "2",
        "--n-eval-envs",
        "2",
        "--no-progress",
    ]
    proc = _cli(
        train,
        *common,
        "-n",
        "400",
        "--eval-freq",
        "200",
        "--save-freq",
        "200",
        "--save-replay-buffer",
        "-tb",
        str(tmp_path / "tb"),
    )
    assert proc.returncode == 0, proc.stderr
    run = tmp_path / "sac" / "InversionGym-PhiAlphaBeta-v0_1"
    for name in (
        "InversionGym-PhiAlphaBeta-v0.zip",
        "best_model.zip",
        "config.yml",
        "args.yml",
        "rl_model_200_steps.zip",
        "rl_model_replay_buffer_200_steps.pkl",
        "evaluations.npz",
    ):
        assert (run / name).is_file(), name
    assert any((tmp_path / "tb" / "InversionGym-PhiAlphaBeta-v0_1").glob("events.out.tfevents*"))  # as the run
    logged = re.findall(r"total_timesteps \| (\d+)", proc.stdout)
    twice = {x for x in logged if logged.count(x) > 1}
    assert logged and twice <= {"200", "400"}  # one block per log interval (and the evaluations' own)
    model, meta = load_agent(run / "InversionGym-PhiAlphaBeta-v0.zip")
    assert model.num_timesteps == 400 and meta["env_kwargs"]["duration"] == 0.2 and meta["algo"] == "sac"
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    buffer = run / "rl_model_replay_buffer_200_steps.pkl"
    resume = ["--resume", str(run / "rl_model_200_steps.zip"), "--replay-buffer", str(buffer)]
    proc = _cli(train, *common, "-n", "600", *resume, "--eval-freq", "200")
    assert proc.returncode == 0, proc.stderr
    assert "replay buffer restored" in proc.stdout
    resumed = tmp_path / "sac" / "InversionGym-PhiAlphaBeta-v0_2"  # a new run folder; the old one untouched
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before
    with np.load(resumed / "evaluations.npz") as ev:  # the resumed run continues the history
        assert ev["timesteps"].tolist() == [200, 400, 400, 600] and len(ev["results"]) == 4
    model, _ = load_agent(resumed / "InversionGym-PhiAlphaBeta-v0.zip")
    assert model.num_timesteps == 600
    kept, recorded = (yaml.safe_load((r / "config.yml").read_text()) for r in (resumed, run))
    assert kept == {**recorded, "n_timesteps": 600}  # the run's settings, to its new total
    # a second run gets the next number
    proc = _cli(train, *common, "-n", "100", "--eval-freq", "-1", "--save-freq", "50")
    second = tmp_path / "sac" / "InversionGym-PhiAlphaBeta-v0_3"
    assert proc.returncode == 0 and second.is_dir()
    assert list(second.glob("rl_model_*_steps.zip")) and not list(second.glob("*.pkl"))  # buffers only when asked


def test_runs_started_together_get_their_own_folders(tmp_path, monkeypatch):
    """Two runs that scanned for the next number before either made its folder still get two folders: the
    second finds N taken at mkdir and moves on (a scan that is stale by then is what a race gives)."""
    from inversion_gym.agents import experiment as train

    monkeypatch.setattr(train, "highest_run", lambda base, name: 0)  # both scans saw no run
    first = train.next_run_dir(tmp_path, "sac", "InversionGym/PhiAlphaBeta-v0")
    second = train.next_run_dir(tmp_path, "sac", "InversionGym/PhiAlphaBeta-v0")
    assert first.name == "InversionGym-PhiAlphaBeta-v0_1" and second.name == "InversionGym-PhiAlphaBeta-v0_2"
    assert first.is_dir() and second.is_dir() and not any(first.iterdir())


def test_hyperparameter_files_have_defaults_and_named_recipes():
    import yaml

    for algo in ALGOS:
        table = yaml.safe_load((HYPERPARAMS / f"{algo}.yml").read_text())
        assert "default" in table
        assert not any(entry.get("env_kwargs") for entry in table.values())  # a plain id flies gym.make's env
    for recipe in ("sac_residual_phi_alpha_beta", "sac_direct"):
        table = yaml.safe_load((HYPERPARAMS / f"{recipe}.yml").read_text())
        assert table["InversionGym/PhiAlphaBeta-v0"]["env_kwargs"]["uncertainty"] == "uniform"
    shipped = load_agent(AGENTS_DIR / "retired" / "sac_residual_phi_alpha_beta.zip")[1]["env_kwargs"]
    recipe = yaml.safe_load((HYPERPARAMS / "sac_residual_phi_alpha_beta.yml").read_text())
    assert recipe["InversionGym/PhiAlphaBeta-v0"]["env_kwargs"] == shipped  # the recipe is the shipped agent's


def test_each_task_ships_the_agent_of_its_recipe():
    """Each compensated recipe's agent is kept under the recipe's name (the algorithm and the base), records
    the recipe's env id and settings, and is a residual on its base; the uncompensated ones are retired, and
    so is each compensated one whose twin on the attitude filter ships in its place."""
    replaced = {env_id.replace("FilteredCompensated", "Compensated") for env_id in inversion_gym.FILTERED_AGENTS}
    for env_id, kwargs in inversion_gym.COMPENSATED_AGENTS.items():
        recipes = [p for p in HYPERPARAMS.glob("sac_compensated_incremental_*.yml") if env_id in p.read_text()]
        (recipe,) = [p for p in recipes if not p.stem.endswith("_short")]
        path = AGENTS_DIR / ("retired" if env_id in replaced else "pretrained") / f"{recipe.stem}.zip"
        assert path.is_file() and (path in PRETRAINED) == (env_id not in replaced), (env_id, path)
        retired = AGENTS_DIR / "retired" / f"{recipe.stem.replace('sac_compensated_', 'sac_')}.zip"
        assert retired.is_file() and load_agent(retired)[1]["env_id"] == env_id.replace("Compensated", "")
        model, meta = load_agent(path)
        assert meta["algo"] == "sac" and meta["env_id"] == env_id and recipe.stem.startswith("sac_compensated_")
        assert meta["env_kwargs"] == yaml.safe_load(recipe.read_text())[env_id]["env_kwargs"] == kwargs
        assert kwargs["saturation"].split("+")[-1] in recipe.stem
        assert kwargs.get("action_mode", "residual") == "residual"
    assert not any("sac_residual_" in p.name for p in PRETRAINED)  # the specialists are retired


def test_the_sequence_agent_is_its_recipe_on_the_sequences_cells():
    """Each sequence agent (on the lag-compensated base, retired; on the filtered base, shipped) is kept under
    its recipe's name, records the recipe's id and settings, is scored on the protocol's sequence cells, and
    flies a sequence (its observation holds the sequence's entries)."""
    from inversion_gym.agents.benchmark import agent_tasks, load_protocol

    filtered = {k: v for k, v in inversion_gym.FILTERED_AGENTS.items() if "sequence" in v}
    replaced = set(inversion_gym.SEQUENCE_AGENTS) if filtered else set()  # the filtered one replaced them
    for env_id, kwargs in {**inversion_gym.SEQUENCE_AGENTS, **filtered}.items():
        (recipe,) = [p for p in HYPERPARAMS.glob("sac_*_sequence.yml") if f"{env_id}:" in p.read_text()]
        path = AGENTS_DIR / ("retired" if env_id in replaced else "pretrained") / f"{recipe.stem}.zip"
        assert path.is_file() and (path in PRETRAINED) == (env_id not in replaced), (env_id, path)
        model, meta = load_agent(path)
        assert meta["algo"] == "sac" and meta["env_id"] == env_id
        assert meta["env_kwargs"] == yaml.safe_load(recipe.read_text())[env_id]["env_kwargs"] == kwargs
        assert agent_tasks(load_protocol(), meta) == ("sequence",)
        env = gym.make(env_id)
        obs, _ = env.reset(seed=1_000_000)
        assert env.observation_space.contains(obs) and model.observation_space.shape == obs.shape
        for _ in range(25):
            obs, reward, terminated, truncated, _ = env.step(model.predict(obs, deterministic=True)[0])
            assert np.isfinite(obs).all() and np.isfinite(reward) and not terminated


def test_the_filtered_agent_is_its_recipe_on_the_attitude_filter():
    """Each agent on the filtered base ships under its recipe's name, records the recipe's id and
    settings (the attitude filter among them), and flies on ``gym.make`` of that id, where the law and the
    policy see the filter's (phi, theta) under sensor noise."""
    from inversion_gym.envs.layout import S

    for env_id, kwargs in inversion_gym.FILTERED_AGENTS.items():
        recipes = [p for p in HYPERPARAMS.glob("sac_filtered_*.yml") if env_id in p.read_text()]
        (recipe,) = [p for p in recipes if not p.stem.endswith("_short")]
        path = AGENTS_DIR / "pretrained" / f"{recipe.stem}.zip"
        assert path in PRETRAINED, (env_id, path.name)
        model, meta = load_agent(path)
        assert meta["algo"] == "sac" and meta["env_id"] == env_id
        assert meta["env_kwargs"] == yaml.safe_load(recipe.read_text())[env_id]["env_kwargs"] == kwargs
        assert kwargs["attitude_filter_s"] == inversion_gym.ATTITUDE_FILTER_S
        env = gym.make(env_id, sensor_noise="typical")
        obs, _ = env.reset(seed=1_000_000)
        s = env.unwrapped._s
        errors = []
        for _ in range(50):
            obs, reward, terminated, truncated, _ = env.step(model.predict(obs, deterministic=True)[0])
            assert np.isfinite(obs).all() and np.isfinite(reward) and not terminated
            errors.append(s[S["measured"]][5:7] - s[S["x"]][5:7])
        assert np.std(errors) < np.radians(0.573) / 5  # the filter's estimate, not the raw attitude


def test_the_full_envelope_agent_carries_its_recipe_and_the_saturation_aware_law():
    """The full-envelope agent is the ensemble of the law-skip DAgger students of iterations 11 to 25
    (docs/saturation.md), flown on the hedged law over the env's default envelope."""
    from inversion_gym.agents.skip import LawSkipEnsembleSACPolicy

    model, meta = load_agent(AGENTS_DIR / "retired" / "sac_residual_phi_alpha_beta_full_envelope.zip")
    kwargs = meta["env_kwargs"]
    assert kwargs["saturation"] == "anti_windup+governor" and "envelope" not in kwargs
    assert kwargs["uncertainty"] == "uniform" and kwargs["spread"] == 0.3 and kwargs["actuators"] == "realistic"
    assert kwargs["observe_command"] is True and kwargs["observe_mismatch"] is True
    assert kwargs.get("action_mode", "residual") == "residual"
    assert isinstance(model.policy, LawSkipEnsembleSACPolicy) and len(model.policy.actor.members) == 15
    assert meta["members"] == [f"student_{i}.zip" for i in range(11, 26)]


@pytest.mark.slow
@pytest.mark.skipif(not PRETRAINED, reason="no shipped agent")
def test_suite_on_the_shipped_agents(tmp_path):
    js, csv_path, plots = tmp_path / "suite.json", tmp_path / "suite.csv", tmp_path / "plots"
    proc = _cli(
        str(ROOT / "evaluate.py"),
        "suite",
        "--agent",
        *map(str, FIRST_DIRECT),
        "--episodes",
        "3",
        "--json",
        str(js),
        "--csv",
        str(csv_path),
        "--plots",
        str(plots),
        "--faults",
        "stuck:aileron:1",
        "--agent-envelope",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    res = json.loads(js.read_text())
    names = ["inversion"] + [p.stem for p in PRETRAINED_PHI_ALPHA_BETA]
    assert sorted(res["methods"]) == sorted(names)
    for name in names:
        m = res["methods"][name]
        assert m["episodes"] == 3 and isinstance(m["departures"], int)
        assert np.isfinite(m["rms_error_deg"]) and np.isfinite(m["nominal_rms_error_deg"])
        assert name in res["faults"]["stuck:aileron:1"]
    assert csv_path.read_text().count("\n") == 1 + 2 * len(names)
    assert (plots / "suite_error_distribution.png").is_file() and (plots / "suite_maneuver.png").is_file()
    assert "| inversion |" in proc.stdout
    # the gated residual agent is the baseline on the nominal aircraft (the 5 % goal)
    base_nominal = res["methods"]["inversion"]["nominal_rms_error_deg"]
    agent = res["methods"]["sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta"]
    assert agent["nominal_rms_error_deg"] <= 1.05 * base_nominal
    # with --agent-envelope the draws follow the first agent's training envelope
    direct = FIRST_DIRECT[0]  # no base law of its own, trained on its own envelope
    trained = load_agent(direct)[1]["env_kwargs"].get("envelope")
    assert trained is not None
    assert res["settings"].get("envelope") == trained
    proc = _cli(
        str(ROOT / "evaluate.py"),
        "suite",
        "--agent",
        str(direct),
        "--episodes",
        "2",
        "--no-plots",
        "--envelope",
        "lambda_c:[1.5,1.5]",
        "--incremental",
        "--json",
        str(js),
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    res = json.loads(js.read_text())
    assert res["settings"]["envelope"] == {"lambda_c": [1.5, 1.5]}
    assert sorted(res["methods"]) == sorted(["inversion", direct.stem, "incremental"])
    # the mismatch canceller changes nothing on the nominal aircraft
    assert (
        res["methods"]["incremental"]["nominal_rms_error_deg"] == res["methods"]["inversion"]["nominal_rms_error_deg"]
    )


def test_the_suite_summary_is_strict_json_when_every_episode_departs():
    from inversion_gym.agents.suite import EpisodeRecord, summarise

    departed = [EpisodeRecord(np.ones(3), 10, 0.1, np.ones(3), np.ones(3), "beta_limit") for _ in range(3)]
    summary = summarise(departed, "phi_alpha_beta")
    assert summary["departures"] == 3 and summary["rms_error_deg_completed_episodes"] is None
    json.dumps(summary, allow_nan=False)  # raises on NaN or inf


def test_the_phi_theta_beta_agent_flies_its_task_and_is_the_law_on_the_nominal_aircraft():
    import yaml
    from inversion_gym.agents.suite import agent_method, baseline_method, evaluate_method

    model, meta = load_agent(AGENTS_DIR / "retired" / "sac_residual_phi_theta_beta.zip")
    recipe = yaml.safe_load((HYPERPARAMS / "sac_residual_phi_theta_beta.yml").read_text())
    assert meta["env_id"] == "InversionGym/PhiThetaBetaAllocationResidual-v0"
    assert meta["env_kwargs"] == recipe["InversionGym/PhiThetaBeta-v0"]["env_kwargs"]
    assert gym.spec(meta["env_id"]).kwargs == {**gym.spec("InversionGym/PhiThetaBeta-v0").kwargs, **meta["env_kwargs"]}
    settings = {"task": "phi_theta_beta", "uncertainty": "uniform", "actuators": "realistic"}
    seeds = [1_000_000, 1_000_001, 1_000_002]
    agent, _ = evaluate_method(agent_method("agent", model, meta), settings, seeds)
    law, _ = evaluate_method(baseline_method("anti_windup+allocation"), settings, seeds)
    assert meta["env_kwargs"]["saturation"] == "anti_windup+allocation"
    assert agent["episodes"] == 3 and np.isfinite(agent["rms_error_deg"])
    # the gate holds the residual at zero where the design model is right: the law's own nominal flight
    assert agent["nominal_rms_error_deg"] == law["nominal_rms_error_deg"]
    assert agent["rms_error_deg"] != law["rms_error_deg"]  # and acts where it is not


def test_the_p_alpha_beta_agent_flies_its_task_and_is_the_law_on_the_nominal_aircraft():
    import yaml
    from inversion_gym.agents.suite import agent_method, baseline_method, evaluate_method

    model, meta = load_agent(AGENTS_DIR / "retired" / "sac_residual_p_alpha_beta.zip")
    recipe = yaml.safe_load((HYPERPARAMS / "sac_residual_p_alpha_beta.yml").read_text())
    assert meta["env_id"] == "InversionGym/PAlphaBetaAllocationResidual-v0"
    assert meta["env_kwargs"] == recipe["InversionGym/PAlphaBeta-v0"]["env_kwargs"]
    assert gym.spec(meta["env_id"]).kwargs == {**gym.spec("InversionGym/PAlphaBeta-v0").kwargs, **meta["env_kwargs"]}
    assert meta["env_kwargs"]["saturation"] == "allocation"
    settings = {"task": "p_alpha_beta", "uncertainty": "uniform", "actuators": "realistic"}
    # three held-out draws whose aircraft cannot reach the commanded roll rate with full aileron
    seeds = [1_000_026, 1_000_067, 1_000_080]
    agent, _ = evaluate_method(agent_method("agent", model, meta), settings, seeds)
    paper, _ = evaluate_method(baseline_method("inversion"), settings, seeds)
    assert agent["episodes"] == 3 and agent["departures"] == paper["departures"] == 0
    assert agent["nominal_rms_error_deg"] == paper["nominal_rms_error_deg"]  # the gate: the law where it is right
    assert agent["rms_error_deg"] < 0.6 * paper["rms_error_deg"]  # the sideslip the paper's rudder lets go
    assert agent["rms_error_deg_per_output"][0] <= paper["rms_error_deg_per_output"][0]  # p error no worse


def test_the_fullroll_agent_carries_its_recipe_with_the_training_disturbances():
    import yaml

    meta = load_agent(AGENTS_DIR / "retired" / "sac_residual_phi_alpha_beta_fullroll.zip")[1]
    recipe = yaml.safe_load((HYPERPARAMS / "sac_residual_phi_alpha_beta_fullroll.yml").read_text())
    assert meta["env_kwargs"] == recipe["InversionGym/PhiAlphaBeta-v0"]["env_kwargs"]
    assert meta["env_kwargs"]["turbulence"] == "moderate" and meta["env_kwargs"]["sensor_noise"] == "typical"


def test_the_fullroll_agent_beats_the_paper_law_in_turbulence_with_sensor_noise():
    """On the narrowed profile under moderate turbulence with the typical sensors (its training disturbances),
    four held-out draws: no departures and a pooled error below 0.9x the paper's law's (measured 0.78x)."""
    from inversion_gym.agents.suite import agent_method, baseline_method, evaluate_method

    model, meta = load_agent(AGENTS_DIR / "retired" / "sac_residual_phi_alpha_beta_fullroll.zip")
    assert meta["env_kwargs"]["saturation"] == "anti_windup+governor"
    settings = {"task": "phi_alpha_beta", "uncertainty": "uniform", "actuators": "realistic"}
    settings.update(envelope={"phi": [-180, 180], "lambda_c": [1, 1.5]}, turbulence="moderate", sensor_noise="typical")
    seeds = list(range(1_000_000, 1_000_004))
    agent, _ = evaluate_method(agent_method("agent", model, meta), settings, seeds)
    paper, _ = evaluate_method(baseline_method("inversion"), settings, seeds)
    assert agent["departures"] == paper["departures"] == 0
    assert agent["rms_error_deg"] < 0.9 * paper["rms_error_deg"]


@pytest.mark.parametrize("path", PRETRAINED, ids=lambda p: p.stem)
def test_every_shipped_zip_flies_with_plain_sb3_on_gym_make_of_its_id(path):
    """Stable-Baselines3's own load and ``gym.make`` of the recorded id alone fly the agent as the project's
    loader does (the id's settings are the training env's: the plain task id's with the recorded kwargs). The
    gated composite records the plain task id and its settings: ``gym.make`` of that id with them."""
    from stable_baselines3 import SAC

    env_id = json.loads(zipfile.ZipFile(path).read("data"))["inversion_gym_meta"]["env_id"]
    model = SAC.load(path, device="cpu")
    agent, reference = inversion_gym.agents.load(path)
    meta = load_agent(path)[1]
    extra = {k: v for k, v in meta["env_kwargs"].items() if k != "task"} if meta["algo"] == "gated" else {}
    assert (env_id == "InversionGym/PhiAlphaBeta-v0") == bool(extra)
    env = gym.make(env_id, **extra)
    task_id = {"phi_alpha_beta": "InversionGym/PhiAlphaBeta-v0", "phi_theta_beta": "InversionGym/PhiThetaBeta-v0"}
    task_id["p_alpha_beta"] = "InversionGym/PAlphaBeta-v0"
    spec = {**gym.spec(env_id).kwargs, **extra}
    plain = task_id[spec["task"]] if "task" in spec else "InversionGym/Sequence-v0"
    assert spec == {**gym.spec(plain).kwargs, **meta["env_kwargs"]}
    obs, _ = env.reset(seed=1_000_000)
    ref_obs, _ = reference.reset(seed=1_000_000)
    for _ in range(20):
        action = model.predict(obs, deterministic=True)[0]
        np.testing.assert_array_equal(action, agent.predict(ref_obs, deterministic=True)[0])
        obs, *_ = env.step(action)
        ref_obs, *_ = reference.step(action)
        np.testing.assert_array_equal(obs, ref_obs)


def test_a_zip_on_an_env_of_another_width_names_the_env_to_fly_it_on():
    path = AGENTS_DIR / "retired" / "sac_residual_phi_alpha_beta.zip"
    with pytest.raises(CLIError) as err:
        inversion_gym.agents.load(path, observe_mismatch=False)
    message = str(err.value)
    assert "observes 39 entries" in message and "gives 36" in message and "\n" not in message
    assert message.endswith("gym.make('InversionGym/PhiAlphaBetaAuthorityResidual-v0')")


def test_each_agents_label_says_where_its_zip_is():
    """The docs' label of an agent says shipped where its zip is in agents/pretrained and retired where it is in
    agents/retired; every shipped zip has a label."""
    from inversion_gym.agents.report import AGENT_LABELS

    for name, text in AGENT_LABELS.items():
        if "(shipped)" in text:
            assert (AGENTS_DIR / "pretrained" / f"{name}.zip").is_file(), name
        elif "(retired" in text:
            assert (AGENTS_DIR / "retired" / f"{name}.zip").is_file(), name
    assert {p.stem for p in PRETRAINED} <= {n for n, t in AGENT_LABELS.items() if "(shipped)" in t}


@pytest.mark.slow
def test_the_same_command_trains_the_same_weights(tmp_path):
    """A run is reproducible bit for bit: the same command and seed (two conditions side by side, with
    turbulence and sensor noise, the actor pretrained on the expert) gives the same weights, and another
    seed other weights."""
    train = str(ROOT / "train.py")

    def weights(seed: int, folder: str) -> list[torch.Tensor]:
        proc = _cli(
            train, "--algo", "sac", "--env", "InversionGym/PhiAlphaBeta-v0", "--n-envs", "2", "--seed", str(seed),
            "-n", "300", "--eval-freq", "-1", "--no-progress", "--log-folder", str(tmp_path / folder),
            "--env-kwargs", "duration:1.0", "--hyperparams", "learning_starts:100", "batch_size:32",
            "warmup_steps:150", "conditions:[clean, real]", "pretrain:{expert: inversion, samples: 200, epochs: 1}",
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        model = load_agent(
            tmp_path / folder / "sac" / "InversionGym-PhiAlphaBeta-v0_1" / "InversionGym-PhiAlphaBeta-v0.zip"
        )[0]
        return [p.detach().clone() for p in model.policy.parameters()]

    first, again, other = weights(3, "a"), weights(3, "b"), weights(4, "c")
    assert all(torch.equal(x, y) for x, y in zip(first, again, strict=True))
    assert not all(torch.equal(x, y) for x, y in zip(first, other, strict=True))
