"""The gated composite (agents.gated): the monitor's rule on hand-written observations, the composite as its
two parts, its zip under plain Stable-Baselines3, its recipe and ``train.py --algo gated``."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from inversion_gym.agents import dagger, gated
from inversion_gym.agents.errors import CLIError
from inversion_gym.agents.loading import load_agent

from inversion_gym.envs.config import Fault
from inversion_gym.envs.layout import OBS

from . import cli

ROOT = Path(__file__).resolve().parents[1]
HYPERPARAMS = ROOT / "agents" / "hyperparams"
BASE = ROOT / "agents" / "pretrained" / "sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta.zip"
RECIPE = HYPERPARAMS / "gated_sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta.yml"
WIDTH = 52


def _obs(t, position, command):
    """One observation row: the time entry, the applied positions and the law's commands (share of the limits)."""
    row = np.zeros(WIDTH, np.float32)
    row[OBS["time"]] = t
    row[OBS["u_prev"]] = position
    row[OBS["u_inv"]] = command
    return row


def _latches(positions, commands, monitor=gated.SurfaceMonitor(), times=None):
    """The monitor's latch after each observation of one row's sequence."""
    state, out = None, []
    for k, (p, c) in enumerate(zip(positions, commands, strict=True)):
        t = (0.01 * k) if times is None else times[k]
        state, latched = gated.watch(monitor, state, _obs(t, p, c)[None, :])
        out.append(bool(latched[0]))
    return out


def _swept(n, start=0.0, step=0.05):
    """An aileron command moving by ``step`` each agent step (rudder and elevator still)."""
    return [(start + step * k, 0.0, 0.0) for k in range(n)]


def test_a_frozen_aileron_under_a_moving_command_latches_on_the_eighth_unchanged_step():
    """The aileron applied at 0.3 from the first observation on: unchanged for the 1st to the 8th step after
    it, while the law's command moves 0.05 a step (0.4 over eight steps > 0.1): latched on the 8th, and for
    good. A moving aileron never latches, nor a frozen one whose command moves 0.065 in all (below 0.1)."""
    frozen = [(0.3, 0.1 * np.sin(k), 0.0) for k in range(14)]
    assert _latches(frozen, _swept(14)) == [False] * 8 + [True] * 6
    moving = [(0.3 + 0.01 * k, 0.0, 0.0) for k in range(14)]
    assert not any(_latches(moving, _swept(14)))
    small = [(0.3, 0.0, 0.0)] * 14
    assert not any(_latches(small, _swept(14, step=0.005)))


def test_a_frozen_surface_at_its_limit_or_a_moved_position_does_not_latch():
    """At its limit the aileron is frozen by saturation, not by a fault: never latched. A position that moves
    once restarts the count: eight unchanged steps from there. The elevator is not watched."""
    at_limit = [(1.0, 0.0, 0.0)] * 14
    assert not any(_latches(at_limit, _swept(14, start=1.0)))
    blip = [(0.3, 0.0, 0.0)] * 5 + [(0.31, 0.0, 0.0)] * 10
    assert _latches(blip, _swept(15)) == [False] * 13 + [True] * 2
    elevator = [(0.3 + 0.01 * k, 0.0, 0.2) for k in range(14)]
    commands = [(0.0, 0.0, 0.05 * k) for k in range(14)]
    assert not any(_latches(elevator, commands))
    rudder = [(0.0, 0.2, 0.0)] * 10
    assert _latches(rudder, [(0.0, 0.05 * k, 0.0) for k in range(10)]) == [False] * 8 + [True] * 2


def test_the_monitor_restarts_a_row_at_its_first_observation_and_on_a_new_batch_size():
    monitor = gated.SurfaceMonitor()
    state = None
    frozen, still = _obs(0.0, (0.3, 0.0, 0.0), (0.0, 0.0, 0.0)), _obs(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for k in range(9):
        a = frozen.copy()
        a[OBS["time"]], a[OBS["u_inv"].start] = 0.01 * k, 0.05 * k
        state, latched = gated.watch(monitor, state, np.stack([a, still]))
    assert latched.tolist() == [True, False]
    restarted = np.stack([frozen, still])
    restarted[1, OBS["time"]] = 0.5
    state, latched = gated.watch(monitor, state, restarted)  # row 0 starts an episode: its latch is cleared
    assert latched.tolist() == [False, False]
    state, latched = gated.watch(monitor, state, restarted[:1])
    assert latched.tolist() == [False] and state.n == 1


@pytest.mark.parametrize(
    "kwargs, culprit",
    [
        ({"surfaces": ("spoiler",)}, "surfaces"),
        ({"agent_steps": 0}, "agent_steps"),
        ({"command_motion": -1.0}, "command_motion"),
        ({"at_limit": 1.5}, "at_limit"),
    ],
)
def test_bad_monitor_settings_name_the_setting(kwargs, culprit):
    with pytest.raises(ValueError, match=culprit):
        gated.SurfaceMonitor(**kwargs)


@pytest.fixture(scope="module")
def composite(tmp_path_factory):
    """The shipped (phi, alpha, beta) agent with a fresh (random-weighted) specialist on its base."""
    folder = tmp_path_factory.mktemp("gated")
    kwargs = dagger.base_env_kwargs(BASE, observe_command=True)
    student = dagger.new_student(3, (32, 32), kwargs)
    for p in student.actor.parameters():  # a specialist whose actions differ from the base agent's
        p.data.normal_(0.0, 0.3)
    student.save(folder / "student.zip")
    path = folder / "composite.zip"
    gated.compose(BASE, folder / "student.zip", gated.SurfaceMonitor()).save(path)
    return path, folder / "student.zip", kwargs


def test_the_composite_flies_the_base_agent_until_the_aileron_sticks_then_the_specialist(composite):
    """On ``gym.make`` of the id and settings the composite records, with the aileron stuck from 0.5 s: each
    action is the base agent's times its residual scale over the specialist's until the monitor (re-run on
    the same observations) latches, then the specialist's, exactly (float32)."""
    path, student_path, kwargs = composite
    model, meta = load_agent(path)
    base, base_meta = load_agent(BASE)
    student, _ = load_agent(student_path)
    assert meta["algo"] == "gated" and meta["env_kwargs"] == kwargs and meta["env_id"] == "InversionGym/PhiAlphaBeta-v0"
    ratio = np.float32(5.0) / np.asarray(kwargs["residual_scale_deg"], np.float32)
    assert base_meta["env_kwargs"]["residual_scale_deg"] == [5, 5, 5]
    env = gym.make(meta["env_id"], **meta["env_kwargs"])
    obs, _ = env.reset(seed=1_000_003, options={"fault": Fault(type="stuck", surface="aileron", time=0.5)})
    state, switched = None, None
    for k in range(60):
        state, latched = gated.watch(gated.SurfaceMonitor(), state, obs[None, :])
        action = model.predict(obs, deterministic=True)[0]
        if latched[0]:
            switched = k if switched is None else switched
            np.testing.assert_array_equal(action, student.predict(obs, deterministic=True)[0])
        else:
            expected = base.predict(obs, deterministic=True)[0] * ratio
            np.testing.assert_allclose(action, expected, rtol=1e-6, atol=1e-7)
        obs, _, terminated, truncated, _ = env.step(action)
        assert np.isfinite(obs).all() and not terminated
    assert switched is not None and 25 <= switched <= 40, switched  # 0.5 s is agent step 25; 8 steps to see it


def test_the_composite_zip_flies_with_plain_sb3(composite):
    """Stable-Baselines3's own ``SAC.load`` gives the composite (its policy holds both actors) and flies the
    project's loader's actions."""
    from stable_baselines3 import SAC

    path, _, kwargs = composite
    plain = SAC.load(path, device="cpu")
    assert type(plain.policy).__name__ == "GatedSACPolicy"
    ours, _ = load_agent(path)
    env = gym.make("InversionGym/PhiAlphaBeta-v0", **kwargs)
    obs, _ = env.reset(seed=1_000_001)
    for _ in range(15):
        action = plain.predict(obs, deterministic=True)[0]
        np.testing.assert_array_equal(action, ours.predict(obs, deterministic=True)[0])
        obs, *_ = env.step(action)


def test_a_specialist_of_another_base_is_refused(composite, tmp_path):
    """A student on the default DAgger env (the hedged law), not on the base agent's: one line naming it."""
    student = dagger.new_student(0, (16, 16), dagger.COMMAND_KWARGS)
    student.save(tmp_path / "other.zip")
    with pytest.raises(CLIError, match="was not trained on the base of"):
        gated.compose(BASE, tmp_path / "other.zip", gated.SurfaceMonitor())


def test_the_short_recipe_is_the_full_one_with_fewer_draws():
    full = yaml.safe_load(RECIPE.read_text())
    short = yaml.safe_load(RECIPE.with_name(RECIPE.stem + "_short.yml").read_text())
    assert list(full) == list(short) == ["InversionGym/PhiAlphaBeta-v0"]
    (f,), (s,) = full.values(), short.values()
    fewer = {"iterations", "episodes", "selection_episodes"}
    assert {k for k in f if f[k] != s[k]} == fewer and all(s[k] < f[k] for k in fewer)
    assert set(f) == set(gated.RECIPE_DEFAULTS)
    assert f["base_agent"] == BASE.stem


@pytest.mark.parametrize(
    "extra, culprit",
    [
        (["--hyperparams", "colour:red"], "unknown gated recipe keys ['colour']"),
        (["--hyperparams", "base_agent:nowhere"], "base_agent 'nowhere'"),
        (["--hyperparams", "monitor:{agent_steps: 0}"], "monitor: monitor agent_steps"),
        (["--env", "InversionGym/PAlphaBeta-v0"], "has no entry for InversionGym/PAlphaBeta-v0"),
        (["-optimize"], "no hyperparameter search"),
        (["--seed", "-1"], "--seed must lie in"),
        (["--hyperparams", "iterations:0"], "iterations must be a positive whole number"),
        (["--hyperparams", "net_arch:[wide]"], "invalid literal"),
        (["--hyperparams", "conditions:[windy]"], "windy"),
        (["--hyperparams", "selection_tasks:[roll]"], "roll"),
    ],
)
def test_bad_gated_runs_are_one_line_and_make_no_folder(extra, culprit, tmp_path):
    args = ["--algo", "gated", "--env", "InversionGym/PhiAlphaBeta-v0", "--conf-file", str(RECIPE)]
    run = cli.run("train.py", *args, "-f", str(tmp_path / "logs"), *extra, cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and culprit in lines[0] and "Traceback" not in run.stderr, run.stderr
    assert not (tmp_path / "logs").exists()


@pytest.mark.slow
def test_train_gated_makes_the_composite_and_selects_it_on_validation_draws(tmp_path):
    """The recipe at its smallest: the DAgger run in the folder, a composite per iteration, each flown on
    the validation draws of the stuck cells, the lowest selected (its mean the lowest recorded) and flying on
    its recorded env."""
    small = ["iterations:2", "episodes:1", "validation_episodes:1", "selection_episodes:1", "workers:1"]
    small += ["net_arch:[16,16]", "epochs:2", "selection_tasks:[phi_alpha_beta]"]
    args = ["--algo", "gated", "--env", "InversionGym/PhiAlphaBeta-v0", "--conf-file", str(RECIPE), "--seed", "0"]
    run = cli.run("train.py", *args, "-f", str(tmp_path / "logs"), "--hyperparams", *small, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    (run_dir,) = (tmp_path / "logs" / "gated").iterdir()
    assert run_dir.name == "InversionGym-PhiAlphaBeta-v0_1"
    history = json.loads((run_dir / "dagger" / "history.json").read_text())["iterations"]
    selection = json.loads((run_dir / "selection.json").read_text())
    assert len(history) == len(selection["iterations"]) == 2 and selection["seed"] == 950_000
    means = [row["mean"] for row in selection["iterations"]]
    assert selection["pick"] == int(np.argmin(means))
    for row in selection["iterations"]:
        assert set(row["cells"]) == {"phi_alpha_beta/stuck_aileron", "phi_alpha_beta/stuck_rudder"}
        assert row["mean"] == pytest.approx(np.mean([c["mean"] for c in row["cells"].values()]))
    picked = run_dir / f"composite_{selection['pick']}.zip"
    assert (run_dir / "selected_model.zip").read_bytes() == picked.read_bytes()
    assert (run_dir / "InversionGym-PhiAlphaBeta-v0.zip").read_bytes() == (run_dir / "composite_1.zip").read_bytes()
    model, meta = load_agent(run_dir / "selected_model.zip")
    assert meta["algo"] == "gated" and meta["env_kwargs"] == dagger.base_env_kwargs(BASE, observe_command=True)
    assert "| iteration |" in run.stdout and "(picked)" in run.stdout


def test_the_shipped_composite_is_its_recipes_with_the_shipped_agent_inside():
    """The shipped composite records its recipe's base agent, the specialist's env on that agent's base, the
    recipe's monitor and the specialist's width; its base actor is the shipped agent's, weight for weight."""
    import torch

    shipped = ROOT / "agents" / "pretrained" / f"{RECIPE.stem}.zip"
    (entry,) = yaml.safe_load(RECIPE.read_text()).values()
    model, meta = load_agent(shipped)
    assert meta["algo"] == "gated" and meta["base_agent"] == entry["base_agent"] == BASE.stem
    assert meta["env_kwargs"] == dagger.base_env_kwargs(BASE, observe_command=True)
    policy = model.policy
    assert policy.monitor == entry["monitor"] and policy.specialist_net_arch == entry["net_arch"]
    base, _ = load_agent(BASE)
    own, theirs = policy.actor.base.state_dict(), base.actor.state_dict()
    assert own.keys() == theirs.keys() and all(torch.equal(own[k], theirs[k]) for k in own)
