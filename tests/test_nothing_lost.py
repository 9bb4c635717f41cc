"""Nothing lost: training that survives its own errors, resume that takes the run's settings or refuses,
outputs written before anything is printed, memory bounded by the draws' results, ids that are this
project's, step counting, masked resets, the turbulence's extremes, threads and the one-line errors.
Each case is one that failed before its fix (docs/robustness.md lists them)."""

import json
import os
import pickle
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from inversion_gym.agents import cli, suite
from inversion_gym.agents.errors import CLIError
from inversion_gym.agents.files import write_text_atomic

from inversion_gym.envs import ManeuverEnv, ManeuverVectorEnv
from inversion_gym.envs.sb3 import SB3VecEnv, make_sb3_vec_env
from inversion_gym.plotting import panel_series
from tests import cli as run_cli

ROOT = Path(__file__).resolve().parents[1]
ENV = "InversionGym/PhiAlphaBeta-v0"
TINY = [
    "--algo",
    "sac",
    "--env",
    ENV,
    "--env-kwargs",
    "duration:0.2",
    "--hyperparams",
    "pretrain:null",
    "learning_starts:50",
    "batch_size:32",
    "policy_kwargs:{net_arch: [32, 32]}",
    "--eval-episodes",
    "2",
    "--n-eval-envs",
    "2",
    "--no-progress",
]


def _one_line(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-500:], proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A finished run of 200 steps with two evaluations: its folder."""
    logs = tmp_path_factory.mktemp("logs")
    proc = run_cli.run("train.py", *TINY, "-n", "200", "--eval-freq", "100", "--log-folder", logs)
    assert proc.returncode == 0, proc.stderr
    return logs / "sac" / "InversionGym-PhiAlphaBeta-v0_1"


def _snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


# ---- 1. training survives its own errors -----------------------------------------------------------------
@pytest.mark.slow
def test_a_sequence_env_trains_evaluates_flies_in_the_suite_and_enjoys(tmp_path):
    argv = ["--algo", "sac", "--env", "InversionGym/Sequence-v0", "-n", "300", "--eval-freq", "200"]
    argv += ["--eval-episodes", "2", "--n-eval-envs", "2", "--hyperparams", "learning_starts:100"]
    proc = run_cli.run("train.py", *argv, "--log-folder", tmp_path, "--no-progress")
    assert proc.returncode == 0, proc.stderr
    run = tmp_path / "sac" / "InversionGym-Sequence-v0_1"
    zip_path = run / "InversionGym-Sequence-v0.zip"
    with np.load(run / "evaluations.npz") as ev:
        assert ev["timesteps"].tolist() == [200]
    # the suite flies it on sequences (its task), and names the env for a zip of another width
    proc = run_cli.run("evaluate.py", "suite", "--agent", zip_path, "--episodes", "2", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert "task sequence" in proc.stdout and "| InversionGym-Sequence-v0 |" in proc.stdout
    proc = run_cli.run("evaluate.py", "enjoy", "--agent", zip_path, "--episodes", "1")
    assert proc.returncode == 0 and "(sequence," in proc.stdout, proc.stdout


def test_the_suite_refuses_an_agent_whose_width_is_not_the_flown_envs(tmp_path):
    from inversion_gym.agents import evaluation

    class Model:
        observation_space = gym.spaces.Box(-1, 1, (40,))

    meta = {"env_id": "InversionGym/PhiAlphaBeta-v0", "env_kwargs": {}}
    with pytest.raises(CLIError, match=r"--agent a: it observes 40 entries, the suite's env gives 36; it flies on"):
        evaluation._check_width("a", Model(), meta, {"task": "phi_alpha_beta"})
    assert evaluation._agent_task({"env_id": "InversionGym/Sequence-v0", "env_kwargs": {}}) == "sequence"
    assert evaluation._agent_task({"env_id": "InversionGym/PAlphaBeta-v0", "env_kwargs": {}}) == "p_alpha_beta"


def test_an_unexpected_error_in_training_saves_what_was_trained_then_propagates(tmp_path, monkeypatch):
    calls = [0]
    step_wait = SB3VecEnv.step_wait

    def failing(self):
        calls[0] += 1
        if calls[0] == 100:  # the 100th step of the two training envs: 198 steps trained
            raise RuntimeError("a fault in the env")
        return step_wait(self)

    monkeypatch.setattr(SB3VecEnv, "step_wait", failing)
    with pytest.raises(RuntimeError, match="a fault in the env"):
        cli.train_main([*TINY, "-n", "400", "--n-envs", "2", "--eval-freq", "-1", "--log-folder", str(tmp_path)])
    run = tmp_path / "sac" / "InversionGym-PhiAlphaBeta-v0_1"
    saved = list(run.glob("error_*_steps.zip"))
    assert len(saved) == 1 and not (run / "InversionGym-PhiAlphaBeta-v0.zip").exists()
    from inversion_gym.agents.loading import load_agent

    model, meta = load_agent(saved[0])
    assert saved[0].name == f"error_{model.num_timesteps}_steps.zip" and model.num_timesteps == 198
    assert meta["env_id"] == ENV


# ---- 2 to 5. resume takes the run's settings or refuses -------------------------------------------------
@pytest.mark.parametrize(
    "extra, culprit",
    [
        (["--eval-episodes", "3"], "--eval-episodes"),
        (["--seed", "7"], "--seed"),
        (["--env-kwargs", "duration:0.3"], "--env-kwargs"),
        (["--n-eval-envs", "3"], "--n-eval-envs"),
    ],
)
def test_resume_refuses_a_setting_other_than_the_runs_and_changes_nothing(tiny_run, tmp_path, extra, culprit):
    before = _snapshot(tiny_run)
    argv = [*TINY, "-n", "400", "--resume", tiny_run / "InversionGym-PhiAlphaBeta-v0.zip", "--log-folder", tmp_path]
    if extra[0] in argv:  # replace the flag's value
        at = argv.index(extra[0])
        argv[at + 1] = extra[1]
    else:
        argv += extra
    _one_line(run_cli.run("train.py", *argv), culprit)
    assert _snapshot(tiny_run) == before and not any(tmp_path.iterdir())


def _copy_run(run: Path, to: Path, drop=()) -> Path:
    to.mkdir()
    for p in run.iterdir():
        if p.name not in drop:
            (to / p.name).write_bytes(p.read_bytes())
    return to


def test_resume_refuses_a_run_without_its_record_or_with_a_damaged_history(tiny_run, tmp_path):
    zip_name = "InversionGym-PhiAlphaBeta-v0.zip"
    bare = _copy_run(tiny_run, tmp_path / "bare", drop=("config.yml",))
    _one_line(run_cli.run("train.py", *TINY, "-n", "400", "--resume", bare / zip_name), "config.yml")
    damaged = _copy_run(tiny_run, tmp_path / "damaged")
    data = (damaged / "evaluations.npz").read_bytes()
    (damaged / "evaluations.npz").write_bytes(data[: len(data) // 2])
    _one_line(run_cli.run("train.py", *TINY, "-n", "400", "--resume", damaged / zip_name), "evaluations.npz")


def test_resume_never_unpickles_a_file_not_named_and_writes_a_new_folder(tiny_run, tmp_path):
    zip_name = "InversionGym-PhiAlphaBeta-v0.zip"
    run = _copy_run(tiny_run, tmp_path / "copied")
    marker = tmp_path / "pickle-ran"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    (run / "replay_buffer.pkl").write_bytes(pickle.dumps(Payload()))
    before = _snapshot(run)
    logs = tmp_path / "MYLOGS"
    proc = run_cli.run("train.py", *TINY, "-n", "300", "--resume", run / zip_name, "--log-folder", logs)
    assert proc.returncode == 0, proc.stderr
    assert not marker.exists()  # the pickle beside the zip was never loaded
    assert _snapshot(run) == before  # the resumed run's folder is untouched
    resumed = logs / "sac" / "InversionGym-PhiAlphaBeta-v0_1"
    assert (resumed / zip_name).is_file() and "for 100 steps" in proc.stdout
    # a total at or below what the zip has trained is refused
    _one_line(run_cli.run("train.py", *TINY, "-n", "200", "--resume", run / zip_name, "--log-folder", logs), "-n")


# ---- 6. outputs survive a closed pipe -----------------------------------------------------------------------
@pytest.mark.slow
def test_outputs_are_written_before_the_table_and_a_closed_pipe_is_not_an_error(tmp_path):
    py = sys.executable
    commands = {
        "paper": (f"{py} evaluate.py paper --no-figures --json {tmp_path}/p.json", ["p.json"]),
        "suite": (
            f"{py} evaluate.py suite --episodes 3 --no-plots --json {tmp_path}/s.json --csv {tmp_path}/s.csv",
            ["s.json", "s.csv"],
        ),
    }
    for command, files in commands.values():
        proc = subprocess.run(
            f"set -o pipefail; {command} | head -1",
            shell=True,
            executable="/bin/bash",
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 0 and "BrokenPipe" not in proc.stderr, proc.stderr
        for name in files:
            assert (tmp_path / name).stat().st_size > 0
    assert len(json.loads((tmp_path / "p.json").read_text())) == 9


# ---- 7. memory bounded by the draws' results; SIGINT honoured ------------------------------------------------
def _peak_kb(draws: int) -> float:
    method = suite.baseline_method()
    tracemalloc.start()
    suite.run_method(method, {"task": "phi_alpha_beta", "duration": 2.0}, list(range(draws)), trace=0)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 1024


def test_the_suites_memory_grows_only_by_the_draws_results(monkeypatch):
    monkeypatch.setattr(suite, "SUITE_CHUNK", 16)
    _peak_kb(16)  # compiled and warm
    small, large = _peak_kb(32), _peak_kb(256)
    # a row view of each step's (N, 7) arrays kept all N draws' histories: 224 more draws x 200 steps x 3
    # arrays x 7 x 8 B = 7.5 MB; each draw's results are well under 2 KB
    assert large - small < 224 * 2.0, (small, large)


@pytest.mark.slow
def test_an_interrupted_suite_stops_within_seconds(tmp_path):
    # compiled first, with as many draws as the batched kernel's parallel step needs (a fresh cache compiles for
    # seconds in C, where no signal is seen), so that it is the flying that is interrupted
    warm = run_cli.run("evaluate.py", "suite", "--episodes", "64", "--no-plots")
    assert warm.returncode == 0, warm.stderr
    proc = subprocess.Popen(
        [sys.executable, "evaluate.py", "suite", "--episodes", "50000", "--no-plots"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        # Ctrl-C reaches it as in a terminal (a background job's children start with SIGINT ignored)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    time.sleep(8.0)
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    waited = time.perf_counter() - sent
    assert proc.returncode == 130 and "interrupted" in err and waited < 5.0, (proc.returncode, waited, err)


# ---- 8. only this project's ids ---------------------------------------------------------------------------------
def test_ids_that_are_not_this_projects_are_refused(tmp_path):
    _one_line(run_cli.run("train.py", "--algo", "sac", "--env", "Pendulum-v1", "--log-folder", tmp_path), "Pendulum-v1")
    assert not any(tmp_path.iterdir())
    with pytest.raises(ValueError, match=r"env_id 'CartPole-v1' is not an inversion_gym env"):
        make_sb3_vec_env("CartPole-v1")


# ---- 10. a masked reset leaves the other sub-envs' streams alone ----------------------------------------------
def test_a_masked_reset_with_a_seed_reseeds_only_the_masked_sub_envs():
    kwargs = {"task": "phi_alpha_beta", "uncertainty": "uniform"}
    ours = ManeuverVectorEnv(2, **kwargs)
    theirs = gym.vector.SyncVectorEnv([lambda: ManeuverEnv(**kwargs) for _ in range(2)])
    flown = []
    for venv in (ours, theirs):
        venv.reset(seed=100)
        venv.reset(seed=100, options={"reset_mask": np.array([True, False])})
        venv.reset(options={"reset_mask": np.array([False, True])})
        flown.append(np.array([venv.step(np.zeros((2, 3), np.float32))[0] for _ in range(30)]))
    np.testing.assert_allclose(flown[0], flown[1], rtol=0, atol=1e-12)  # sub-env 1: seed 101's second draw
    single = ManeuverEnv(**kwargs)
    single.reset(seed=101)
    single.reset()
    alone = np.array([single.step(np.zeros(3))[0] for _ in range(30)])
    np.testing.assert_allclose(flown[0][:, 1], alone, rtol=0, atol=1e-12)
    reseeded = ManeuverEnv(**kwargs)
    reseeded.reset(seed=101)  # what the old masked reset flew: seed 101's first draw
    first = np.array([reseeded.step(np.zeros(3))[0] for _ in range(30)])
    assert np.abs(first - alone).max() > 1e-3


# ---- 11. turbulence at the ends of its ranges ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "turbulence",
    [{"level": "light", "wingspan_ft": 1}, {"level": "severe", "airspeed_ft_s": 1e4}],
)
def test_turbulence_at_the_ends_of_its_ranges_gives_finite_gusts_of_the_declared_sigma(turbulence):
    from scipy.integrate import quad_vec
    from scipy.linalg import expm

    from inversion_gym import turbulence as dryden

    turb = ManeuverEnv(turbulence=turbulence, control_dt=1.0).config.turbulence
    ad, ld, c, lp = dryden.discretize(turb, 1.0)
    assert all(np.isfinite(m).all() for m in (ad, ld, c, lp))
    a, b, _ = dryden.shaping_filter(turb)
    w = dryden.NOISE_INTENSITY * b @ b.T
    qd, _ = quad_vec(lambda s: expm(a * s) @ w @ expm(a * s).T, 0.0, 1.0, epsabs=1e-14, epsrel=1e-10)
    np.testing.assert_allclose(ld @ ld.T, qd, rtol=1e-6, atol=1e-9 * np.abs(qd).max())  # the sampled noise
    p = lp @ lp.T
    np.testing.assert_allclose(np.sqrt(np.diag(c @ p @ c.T))[:3], turb.sigma_ft_s, rtol=1e-9)  # the sigma
    np.testing.assert_allclose(ad @ p @ ad.T + ld @ ld.T, p, rtol=1e-7, atol=1e-9 * np.abs(p).max())  # stationary
    env = ManeuverEnv(turbulence=turbulence, control_dt=1.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(3))
    assert np.isfinite(info["gust"]).all() and np.all(np.abs(info["gust"][:3]) < 10 * max(turb.sigma_ft_s))


# ---- 12. steps are counted, not time summed ---------------------------------------------------------------------
def test_a_long_episode_truncates_after_exactly_its_steps():
    from inversion_gym.reference import Reference

    alpha0 = np.radians(1.5)  # hold trim for 1000 s: 1,000,000 control samples in 1000 steps
    env = ManeuverEnv(control_dt=0.001, duration=1000.0, action_repeat=1000)
    env.reset(seed=0, options={"reference": Reference((0, alpha0, 0), (0, alpha0, 0), 1.0)})
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(3))
        steps += 1
        assert not terminated and steps <= 1000
    assert steps == 1000 and info["samples"] == 1_000_000 and info["t"] == pytest.approx(1000.0)


# ---- 13. evaluation seeds stay apart from the held-out draws ------------------------------------------------------
def test_evaluation_seeds_cannot_reach_the_held_out_draws(tmp_path):
    _one_line(run_cli.run("train.py", *TINY, "--seed", "399999", "--log-folder", tmp_path), "--seed")
    _one_line(run_cli.run("train.py", *TINY[:-5], "--n-eval-envs", "65", "--log-folder", tmp_path), "--n-eval-envs")
    assert not any(tmp_path.iterdir())


# ---- 14. threads -------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_two_threads_step_vector_envs_under_the_workqueue_layer():
    script = textwrap.dedent(
        """
        import threading, numpy as np
        from inversion_gym.envs import ManeuverVectorEnv
        out = {}
        def fly(k):
            venv = ManeuverVectorEnv(64, parallel_threshold=1)
            venv.reset(seed=k)
            for _ in range(200):
                obs, *_ = venv.step(np.zeros((64, 3), np.float32))
            out[k] = obs
        threads = [threading.Thread(target=fly, args=(k,)) for k in (0, 0)]
        [t.start() for t in threads]; [t.join() for t in threads]
        assert len(out) == 1 and np.isfinite(out[0]).all()
        print("ok")
        """
    )
    env = {**os.environ, "NUMBA_THREADING_LAYER": "workqueue"}
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and "ok" in proc.stdout, (proc.returncode, proc.stderr[-2000:])


# ---- 15. the one-line errors -------------------------------------------------------------------------------
@pytest.mark.parametrize("interval", ["nan", "inf", "0"])
def test_enjoy_refuses_a_frame_interval_that_is_not_a_duration(interval):
    shipped = ROOT / "agents" / "retired" / "sac_residual_p_alpha_beta.zip"
    _one_line(run_cli.run("evaluate.py", "enjoy", "--agent", shipped, "--frame-interval", interval), "--frame-interval")


def test_the_suite_bounds_its_draws():
    _one_line(run_cli.run("evaluate.py", "suite", "--episodes", "2000000", "--no-plots"), "--episodes must be 1 to")


def test_env_arguments_of_the_wrong_kind_are_one_line():
    with pytest.raises(ValueError, match="sequence") as info:
        ManeuverEnv(sequence={"tasks": 5})
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="parallel_threshold"):
        ManeuverVectorEnv(2, parallel_threshold="x")
    with pytest.raises(ValueError, match="rate_gyro"):
        ManeuverEnv(sensor_noise={"rate_gyro": True})
    env = ManeuverEnv(sensor_noise={"rate_gyro": np.float32(0.1)})  # a numpy number is a number
    assert np.isfinite(env.reset(seed=0)[0]).all()


def test_train_and_optimize_refuse_bad_files_and_choices_before_making_anything(tmp_path):
    listed = tmp_path / "listed.yml"
    listed.write_text(f"{ENV}:\n  - 1\n  - 2\n")
    logs = tmp_path / "logs"
    _one_line(run_cli.run("train.py", *TINY, "--conf-file", listed, "--log-folder", logs), "is a list")
    folder = tmp_path / "a_folder"
    folder.mkdir()
    garbage = tmp_path / "garbage.log"
    garbage.write_text("not a journal {{{\n")
    base = [*TINY, "-optimize", "--n-trials", "1", "-n", "100", "--log-folder", logs]
    _one_line(run_cli.run("train.py", *base, "--storage", folder), "--storage", "a directory")
    _one_line(run_cli.run("train.py", *base, "--storage", garbage), "--storage", "not an Optuna journal file")
    _one_line(run_cli.run("train.py", *base, "--sampler", "bogus"), "--sampler 'bogus'")
    assert not logs.exists() or not list(logs.rglob("study.db"))


# ---- 16. a file the user cannot write is not replaced -------------------------------------------------------------
def test_a_read_only_output_file_is_refused_and_kept(tmp_path):
    path = tmp_path / "results.json"
    path.write_text("kept")
    path.chmod(0o444)
    with pytest.raises(OSError, match="results.json"):
        write_text_atomic(path, "replaced")
    assert path.read_text() == "kept" and (path.stat().st_mode & 0o777) == 0o444
    proc = run_cli.run("evaluate.py", "paper", "--no-figures", "--json", path)
    assert proc.returncode == 2 and "results.json" in proc.stderr and path.read_text() == "kept"


# ---- 17. a sequence's figure labels what each loop commands ----------------------------------------------------
def test_a_sequences_commanded_outputs_are_drawn_under_their_own_names():
    n = 6
    tasks = np.array([0, 0, 1, 1, 2, 2])  # phi_alpha_beta, phi_theta_beta, p_alpha_beta
    ref = np.arange(3 * n, dtype=float).reshape(n, 3) / 100  # rad: the active task's (z1, z2, z3)
    x, u, yc, err = np.zeros((n, 7)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    panels = panel_series(x, u, yc, err, "sequence", ref, tasks)
    drawn = {label: (k, y) for k, panel in enumerate(panels) for y, label, _ in panel}
    deg = np.degrees(ref)
    nan = np.nan
    expected = {
        "phi_c": (2, [deg[0, 0], deg[1, 0], deg[2, 0], deg[3, 0], nan, nan]),
        "theta_c": (2, [nan, nan, deg[2, 1], deg[3, 1], nan, nan]),
        "alpha_c": (3, [deg[0, 1], deg[1, 1], nan, nan, deg[4, 1], deg[5, 1]]),
        "beta_c": (3, list(deg[:, 2])),
        "p* profile": (0, [nan, nan, nan, nan, deg[4, 0], deg[5, 0]]),
    }
    for label, (panel, values) in expected.items():
        assert drawn[label][0] == panel, label
        np.testing.assert_array_equal(drawn[label][1], values)


def test_a_sequence_envs_frame_says_which_loop_flies():
    env = ManeuverEnv(sequence="random", duration=12.0, render_mode="rgb_array")
    env.reset(seed=1)
    for _ in range(5):
        env.step(np.zeros(3))
    assert env.render().shape[2] == 3
    figure = env._figure()
    assert "flying" in figure._clock.get_text() and "sequence" in env._caption()
    labels = {line.get_label() for ax in figure.fig.axes for line in ax.get_lines()}
    assert {"phi_c", "theta_c", "alpha_c", "beta_c", "p* profile"} <= labels


# ---- the resumed run's record ---------------------------------------------------------------------------------
def test_a_resumed_run_records_the_settings_it_took(tiny_run, tmp_path):
    proc = run_cli.run(
        "train.py",
        *TINY[:2],
        "--env",
        ENV,
        "-n",
        "300",
        "--no-progress",
        "--resume",
        tiny_run / "InversionGym-PhiAlphaBeta-v0.zip",
        "--log-folder",
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    resumed = tmp_path / "sac" / "InversionGym-PhiAlphaBeta-v0_1"
    recorded = yaml.safe_load((tiny_run / "args.yml").read_text())
    taken = yaml.safe_load((resumed / "args.yml").read_text())
    for key in ("seed", "eval_episodes", "n_eval_envs"):
        assert taken[key] == recorded[key], key
    assert yaml.safe_load((resumed / "config.yml").read_text())["env_kwargs"] == {"duration": 0.2}
