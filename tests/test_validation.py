"""Training across the benchmark's conditions and the in-run selection on its validation draws."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from inversion_gym.agents.benchmark import condition_parts, load_protocol
from inversion_gym.agents.errors import CLIError
from inversion_gym.agents.hyperparams import HYPERPARAMS, check_hyperparams
from inversion_gym.agents.validation import base_method_name, learning_curve, summarise_candidate

import inversion_gym
from inversion_gym.envs.sb3 import make_sb3_concat_env, make_sb3_vec_env

from . import cli

FAULT = {"uncertainty": "uniform", "actuators": "realistic", "fault": "stuck:aileron:0.2"}


def test_a_concatenated_env_steps_each_part_as_alone():
    """Part k's sub-env i is the part's own env, seeded ``seed + offset_k + i``: the same observations,
    rewards and ends as the parts stepped alone."""
    parts = [(2, {"uncertainty": "uniform"}), (3, FAULT)]
    env = make_sb3_concat_env("InversionGym/PhiAlphaBeta-v0", parts, seed=10)
    alone = [make_sb3_vec_env("InversionGym/PhiAlphaBeta-v0", 2, seed=10, **parts[0][1])]
    alone.append(make_sb3_vec_env("InversionGym/PhiAlphaBeta-v0", 3, seed=12, **FAULT))
    assert env.num_envs == 5
    np.testing.assert_array_equal(env.reset(), np.concatenate([a.reset() for a in alone]))
    rng = np.random.default_rng(0)
    for _ in range(60):
        action = rng.uniform(-1, 1, (5, 3)).astype(np.float32)
        obs, rew, done, infos = env.step(action)
        ref = [a.step(action[:2]) for a in alone[:1]] + [alone[1].step(action[2:])]
        np.testing.assert_array_equal(obs, np.concatenate([r[0] for r in ref]))
        np.testing.assert_array_equal(rew, np.concatenate([r[1] for r in ref]))
        np.testing.assert_array_equal(done, np.concatenate([r[2] for r in ref]))
        assert len(infos) == 5
    assert env.get_attr("num_envs", indices=[0, 4]) == [2, 3]


def test_parts_of_other_interfaces_are_refused():
    with pytest.raises(ValueError, match="part 1's spaces"):
        make_sb3_concat_env("InversionGym/PhiAlphaBeta-v0", [(1, {}), (1, {"observe_mismatch": True})])


def test_the_training_conditions_are_the_protocols():
    protocol = load_protocol()
    hyper = {"n_envs": 18, "conditions": "all", "env_kwargs": {"uncertainty": "uniform"}}
    check_hyperparams(hyper)
    parts = condition_parts(hyper)
    assert [n for n, _ in parts] == [2] * 9
    for (_, kwargs), (name, spec) in zip(parts, protocol.conditions.items(), strict=True):
        assert kwargs.get("fault") == spec.get("fault"), name
        assert kwargs.get("turbulence") == (spec.get("env") or {}).get("turbulence"), name
        assert kwargs["uncertainty"] == "uniform"


def test_a_condition_takes_its_own_env_kwargs():
    """``condition_env_kwargs`` reach only their condition's part: the clean part's reward is the documented
    tracking term 1 - mean_i min(|e_i| / s, 1) with its own scale s = 0.05 deg (zero residual, one sample a
    step), computed from the errors a standalone env of the part's seed reports; the other parts keep the
    run's scale."""
    hyper = {
        "n_envs": 9,
        "conditions": "all",
        "condition_env_kwargs": {"clean": {"reward_error_scale_deg": 0.05}},
        "env_kwargs": {"uncertainty": "uniform", "actuators": "realistic", "action_mode": "residual"},
    }
    check_hyperparams(hyper)
    parts = condition_parts(hyper)
    assert [k.get("reward_error_scale_deg") for _, k in parts] == [0.05] + [None] * 8
    env = make_sb3_concat_env("InversionGym/PhiAlphaBeta-v0", parts, seed=3)
    env.reset()
    alone = gym.make("InversionGym/PhiAlphaBeta-v0", **parts[0][1])
    alone.reset(seed=3)
    for _ in range(20):
        _, reward, _, _ = env.step(np.zeros((9, 3), np.float32))
        info = alone.step(np.zeros(3, np.float32))[4]
        expected = 1.0 - np.mean(np.minimum(np.abs(info["tracking_error_deg"]) / 0.05, 1.0))
        assert reward[0] == pytest.approx(expected, rel=1e-6)
    run_scale = 1.0 - np.mean(np.minimum(np.abs(info["tracking_error_deg"]) / 1.0, 1.0))  # the default 1 deg
    assert run_scale - expected > 0.1  # so that the check tells the scales apart


@pytest.mark.parametrize(
    ("hyper", "message"),
    [
        ({"n_envs": 9, "conditions": ["clean", "windy"]}, r"^hyperparameter conditions: unknown.* \['windy'\]"),
        (
            {"n_envs": 9, "conditions": ["clean"], "condition_env_kwargs": {"real": {"turbulence": "severe"}}},
            r"condition_env_kwargs: \['real'\] not among the training conditions \['clean'\]",
        ),
        ({"n_envs": 9, "conditions": ["clean"], "condition_env_kwargs": {"clean": 3}}, "must map condition names"),
        ({"condition_env_kwargs": {"clean": {}}}, "condition_env_kwargs needs conditions"),
        ({"n_envs": 8, "conditions": "all"}, "n_envs 8 must be a multiple of the 9"),
        ({"n_envs": 2, "conditions": "clean"}, "conditions must be 'all' or a list"),
        ({"select": {"episodes": 0}}, "select.episodes"),
        ({"select": {"draws": 3}}, "select must be a mapping of episodes and every"),
    ],
)
def test_bad_conditions_and_selection_are_named(hyper, message):
    with pytest.raises(CLIError, match=message):
        check_hyperparams(hyper)


def test_the_base_is_the_non_learned_method_a_zero_action_flies():
    assert base_method_name({}) == "inversion"
    assert base_method_name({"saturation": "anti_windup+allocation"}) == "anti_windup+allocation"
    assert base_method_name({"saturation": "anti_windup+governor", "incremental_deg": [20, 20, 20]}) == (
        "incremental+anti_windup+governor"
    )
    assert base_method_name({"incremental_deg": [20, 20, 20]}) == "incremental"
    assert base_method_name({"saturation": {"anti_windup": True}}) is None
    held = {"saturation": "anti_windup+allocation", "incremental_deg": [20, 20, 20], "incremental_hold": True}
    assert base_method_name(held) == "held+incremental+anti_windup+allocation"
    assert base_method_name({**held, "incremental_deg": [10, 10, 10]}) is None  # not the rows' bound
    assert base_method_name({"incremental_deg": [20, 20, 20], "lag_compensation": 0.6}) == "compensated+incremental"
    assert base_method_name({"saturation": "anti_windup+governor", "lag_compensation": 0.3}) is None


def _cell(condition, methods, best):
    return {"task": "p_alpha_beta", "condition": condition, "best_non_learned": best, "methods": methods}


def _row(departures, rms, nominal):
    return {"departures": departures, "mean_episode_rms_error_deg": rms, "nominal_rms_error_deg": nominal}


def test_a_candidate_departing_more_than_a_cells_best_is_not_admissible():
    results = {
        "aggregates": {"tasks": {"p_alpha_beta": {"vs_best_non_learned": {"me": {"iqm": 0.9, "iqm_ci95": [0.8, 1]}}}}},
        "cells": [
            _cell("clean", {"me": _row(0, 1.0, 0.1), "law": _row(0, 1.1, 0.1), "best": _row(0, 1.2, 0.2)}, "law"),
            _cell("real", {"me": _row(2, 1.0, 0.104), "law": _row(3, 1.1, 0.1), "best": _row(1, 1.2, 0.2)}, "best"),
        ],
    }
    base_nominal = {"p_alpha_beta/clean": 0.1, "p_alpha_beta/real": 0.1}  # the base law's nominal errors
    got = summarise_candidate(results, "me", base_nominal)
    assert got["excess_departures"] == 1 and not got["admissible"]
    assert got["nominal_within_5_percent"] and got["criterion"] == 0.9
    results["cells"][1]["methods"]["me"] = _row(1, 1.0, 0.106)  # no excess, but the nominal 6 % above the base's
    got = summarise_candidate(results, "me", base_nominal)
    assert got["excess_departures"] == 0 and not got["nominal_within_5_percent"] and not got["admissible"]


def test_with_none_admissible_a_nominal_above_the_base_ranks_after_the_base():
    """With no candidate admissible (each departs once beyond a cell's best), the fewest excess departures
    rank first; among equals one whose nominal is more than 5 % above its base's ranks after the start (the
    base itself, whose nominal is its own), however low its IQM; an admissible one ranks before both."""
    from inversion_gym.agents.validation import _rank

    def candidate(steps, excess, nominal_ok, criterion):
        admissible = excess == 0 and nominal_ok
        return {"steps": steps, "excess_departures": excess, "nominal_within_5_percent": nominal_ok,
                "admissible": admissible, "criterion": criterion}  # fmt: skip

    start = candidate(0, 1, True, 1.005)
    low_but_off_nominal = candidate(250, 1, False, 0.97)
    more_departures = candidate(100, 2, True, 0.90)
    admissible = candidate(300, 0, True, 1.2)
    ranked = sorted([low_but_off_nominal, more_departures, start, admissible], key=_rank)
    assert [c["steps"] for c in ranked] == [300, 0, 250, 100]


def test_every_incremental_recipe_is_its_registered_env():
    """Each incremental agent's recipe trains on its own id, with the id's settings as its env_kwargs (the zip
    records them, and ``gym.make`` of the id flies it)."""
    for env_id, kwargs in inversion_gym.INCREMENTAL_AGENTS.items():
        recipes = [p for p in HYPERPARAMS.glob("sac_incremental_*.yml") if env_id in p.read_text()]
        recipes = [p for p in recipes if not p.stem.endswith("_short")]
        assert len(recipes) == 1, env_id
        entry = yaml.safe_load(recipes[0].read_text())[env_id]
        assert entry["env_kwargs"] == kwargs
        assert entry["conditions"] == "all" and entry["n_envs"] % 9 == 0 and entry["select"]["episodes"] >= 20


def test_the_sequence_recipe_is_its_registered_env_on_the_sequences_best_base():
    """The sequence agent's recipe trains on its own id with the id's settings, on every condition with the
    in-run selection, and its zero action is the protocol's compensated anti-windup + allocation row (the row
    of the fewest departures on the sequence cells' validation draws, docs/actuators.md)."""
    from inversion_gym.agents.benchmark import load_protocol
    from inversion_gym.agents.validation import base_method_name

    for env_id, kwargs in inversion_gym.SEQUENCE_AGENTS.items():
        (recipe,) = [p for p in HYPERPARAMS.glob("sac_compensated_*_sequence.yml") if env_id in p.read_text()]
        entry = yaml.safe_load(recipe.read_text())[env_id]
        assert entry["env_kwargs"] == kwargs and kwargs["sequence"] == "random"
        assert entry["conditions"] == "all" and entry["n_envs"] % 9 == 0 and entry["select"]["episodes"] >= 20
        base = base_method_name(kwargs)
        assert base == "compensated+anti_windup+allocation" and base in load_protocol().non_learned


def test_each_short_variant_is_its_recipe_with_fewer_steps():
    """A short variant changes the run's length, the critic's warm-up and the candidates' spacing and draws,
    nothing else; and it stays within its 15-minute budget's size (at most 60k steps)."""
    shorts = sorted(HYPERPARAMS.glob("sac_incremental_*_short.yml"))
    compensated = sorted(HYPERPARAMS.glob("sac_compensated_incremental_*_short.yml"))
    assert len(shorts) == len(inversion_gym.INCREMENTAL_AGENTS) == len(compensated)
    sequence = sorted(HYPERPARAMS.glob("sac_compensated_*_sequence_short.yml"))
    assert len(sequence) == len(inversion_gym.SEQUENCE_AGENTS)
    filtered = sorted(HYPERPARAMS.glob("sac_filtered_*_short.yml"))
    assert len(filtered) == len(inversion_gym.FILTERED_AGENTS)
    shorts += compensated + sequence + filtered
    for short in shorts:
        full = yaml.safe_load(short.with_name(short.name.replace("_short", "")).read_text())
        got = yaml.safe_load(short.read_text())
        assert list(got) == list(full)
        for env_id, entry in got.items():
            changed = {k for k in entry if entry[k] != full[env_id].get(k)} | (set(full[env_id]) - set(entry))
            assert changed == {"n_timesteps", "warmup_steps", "select"}, (short.name, changed)
            assert entry["n_timesteps"] <= 60_000 and entry["warmup_steps"] < entry["n_timesteps"]
            assert entry["select"]["every"] < entry["n_timesteps"]


def test_the_learning_curve_draws_the_record(tmp_path):
    """The figure's lines are the record's per-task IQMs and excess departures at its candidates' steps."""
    cands = [
        {"steps": s, "tasks": {"p_alpha_beta": {"iqm": q, "iqm_ci95": [q - 0.1, q + 0.1]}}, "excess_departures": d}
        for s, q, d in [(30, 0.9, 1), (0, 1.0, 2), (60, 1.1, 0)]
    ]
    record = {"candidates": cands, "episodes": 2, "validation_seed": 950_000, "selected_steps": 30}
    fig = learning_curve(record, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 1000
    top, bottom = fig.axes
    line = top.get_lines()[0]
    np.testing.assert_array_equal(line.get_xdata(), [0, 30, 60])
    np.testing.assert_array_equal(line.get_ydata(), [1.0, 0.9, 1.1])
    np.testing.assert_array_equal(bottom.get_lines()[0].get_ydata(), [2, 1, 0])


def test_the_run_selects_on_validation_draws_starting_from_its_base(tmp_path):
    """A short run of a recipe on the unheld incremental base: its untrained agent, on the benchmark's
    validation draws, flies that base's non-learned twin (the incremental expert on the hedged law, flown as
    a 200 Hz policy by the benchmark) on every cell."""
    recipe = HYPERPARAMS / "sac_incremental_reconfigure_p_alpha_beta.yml"
    env_id = "InversionGym/PAlphaBetaIncrementalReconfigureResidual-v0"
    args = ["--algo", "sac", "--env", env_id, "--conf-file", recipe, "-n", "270", "-f", tmp_path / "logs"]
    args += ["--env-kwargs", "incremental_hold:false", "saturation:anti_windup+governor"]  # a base with a twin
    args += ["--hyperparams", "select:{episodes: 2, every: 0}", "warmup_steps:90", "learning_starts:90"]
    args += ["pretrain:null"]
    args += ["--eval-freq", "-1", "--no-progress"]
    res = cli.run("train.py", *args, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    run = next((tmp_path / "logs" / "sac").iterdir())
    record = json.loads((run / "selection.json").read_text())
    assert record["validation_seed"] == 950_000 and record["base"] == "incremental+anti_windup+governor"
    assert [c["steps"] for c in record["candidates"]] == [0, 270]
    assert (run / "selected_model.zip").is_file() and (run / "selection.png").is_file()
    cache = tmp_path / "logs" / "benchmark_cache" / "non_learned" / "incremental_anti_windup_governor"
    base_rows = {}
    for path in cache.glob("p_alpha_beta-*.json"):
        base_rows["p_alpha_beta/" + path.stem.split("-")[1]] = json.loads(path.read_text())
    start = record["candidates"][0]["cells"]
    assert len(start) == 9 and sorted(start) == sorted(base_rows)
    for key, cell in start.items():
        base = base_rows[key]
        assert cell["departures"] == base["departures"], key
        assert cell["mean_episode_rms_deg"] == pytest.approx(base["mean_episode_rms_error_deg"], rel=1e-3), key
        assert cell["nominal_rms_deg"] == pytest.approx(base["nominal_rms_error_deg"], rel=1e-3), key


def test_the_runs_table_leaves_out_only_repeats_of_the_candidate_before():
    from inversion_gym.agents.report import learning_runs

    def cand(steps, iqm, deps):
        cells = {"p_alpha_beta/clean": {"departures": deps}}
        return {
            "steps": steps,
            "tasks": {"p_alpha_beta": {"iqm": iqm, "iqm_ci95": [iqm, iqm]}},
            "cells": cells,
            "excess_departures": 0,
        }

    run = {
        "name": "r/seed1",
        "selected_steps": 20,
        "candidates": [cand(0, 1.0, 1), cand(10, 1.0, 1), cand(20, 1.0, 1), cand(30, 0.9, 1)],
    }
    text = learning_runs({"runs": [run], "episodes": 2, "seed": 950_000})
    rows = [line.split("|")[2].strip() for line in text.splitlines() if line.startswith("| `r/seed1`")]
    assert rows == ["0", "20", "30"]  # 10 repeats 0; 20 repeats it too but is the pick
    assert "1 candidates that scored as the one before them" in text


def test_the_filtered_recipe_is_the_compensated_one_on_the_attitude_filter():
    """Each filtered agent's recipe trains on its own id with the id's settings: its compensated twin's recipe,
    entry for entry, with the attitude filter at ATTITUDE_FILTER_S added to its base (and for the sequences,
    whose twin has no incremental correction, the held correction of the sequences' best row as well)."""
    for env_id, kwargs in inversion_gym.FILTERED_AGENTS.items():
        (recipe,) = [
            p for p in HYPERPARAMS.glob("sac_filtered_*.yml") if env_id in p.read_text() and "_short" not in p.stem
        ]
        entry = yaml.safe_load(recipe.read_text())[env_id]
        twin_id = env_id.replace("FilteredCompensated", "Compensated")
        added = {"attitude_filter_s": inversion_gym.ATTITUDE_FILTER_S}
        if twin_id not in inversion_gym.AGENT_ENV_IDS:
            twin_id = twin_id.replace("CompensatedIncremental", "Compensated")
            added.update(incremental_deg=[20, 20, 20], incremental_hold=True)
        (twin_recipe,) = [
            p
            for p in HYPERPARAMS.glob("sac_compensated_*.yml")
            if f"{twin_id}:" in p.read_text() and "_short" not in p.stem
        ]
        twin = yaml.safe_load(twin_recipe.read_text())[twin_id]
        assert entry["env_kwargs"] == kwargs == {**twin["env_kwargs"], **added}
        assert {k: v for k, v in entry.items() if k != "env_kwargs"} == {
            k: v for k, v in twin.items() if k != "env_kwargs"
        }


def test_the_runs_collector_refuses_a_name_with_another_seed(tmp_path):
    """tools/learning_runs.py names a run by its recipe and seed; a folder's number counts runs, not seeds, so
    a NAME's seedN is checked against the seed the run's args.yml records."""
    import subprocess
    import sys

    run = tmp_path / "InversionGym-X-v0_1"
    run.mkdir()
    (run / "args.yml").write_text("algo: sac\nseed: 2\n")
    candidate = {"steps": 0, "tasks": {}, "cells": {}, "excess_departures": 0}
    record = {"validation_seed": 950_000, "episodes": 2, "selected_steps": 0, "selected_admissible": True}
    (run / "selection.json").write_text(json.dumps({**record, "candidates": [candidate]}))
    tool = [sys.executable, str(Path(__file__).resolve().parents[1] / "tools" / "learning_runs.py")]
    out = tmp_path / "runs.json"
    wrong = subprocess.run([*tool, f"r/seed1={run}", "--out", str(out)], capture_output=True, text=True)
    assert wrong.returncode != 0 and "trained with seed 2, not 1" in wrong.stderr and not out.exists()
    right = subprocess.run([*tool, f"r/seed2={run}", "--out", str(out)], capture_output=True, text=True)
    assert right.returncode == 0, right.stderr
    assert json.loads(out.read_text())["runs"][0]["name"] == "r/seed2"


def test_each_recipes_header_command_trains_its_own_entry():
    """A recipe's header gives the one command that makes its agent: ``--env`` is the recipe's own entry and
    ``--conf-file`` the recipe itself, so the command a reader copies trains what the file says."""
    import shlex

    checked = 0
    for recipe in sorted(HYPERPARAMS.glob("sac_*.yml")):
        commands = [line.strip("# ").strip() for line in recipe.read_text().splitlines() if "python train.py" in line]
        if not commands:
            continue
        args = shlex.split(commands[0])
        env_id = args[args.index("--env") + 1]
        assert args[args.index("--conf-file") + 1] == f"agents/hyperparams/{recipe.name}", recipe.name
        assert list(yaml.safe_load(recipe.read_text())) == [env_id], recipe.name
        checked += 1
    assert checked >= 12


def test_the_objective_table_reads_each_runs_start_and_end():
    """A run of two conditions written out: its return falls by 2 % overall, rises in one condition, and the
    table says so with the clean cell's return, the mean RMS and the draws the two agree on."""
    from inversion_gym.agents.report import learning_objective

    def cond(r0, r1, m0, m1):
        return {"return_start": r0, "return_end": r1, "rms_start": m0, "rms_end": m1}

    run = {
        "steps_end": 300_000,
        "draws": 20,
        "return_start": 200.0,
        "return_end": 196.0,
        "agree": 25,
        "compared": 40,
        "conditions": {"clean": cond(300.0, 290.0, 0.1, 0.2), "real": cond(100.0, 102.0, 0.3, 0.2)},
    }
    text = learning_objective({"validation_seed": 950_000, "runs": {"r/seed1": run}})
    row = next(line for line in text.splitlines() if line.startswith("| `r/seed1`"))
    assert row == "| `r/seed1` | 200.0, 196.0 (-2.00 %) | 300.0, 290.0 | 1 of 2 | 0.2, 0.2 | 25 of 40 |"
    assert "after 300,000 steps; 20 validation draws a condition from seed 950,000" in text


def test_the_objective_records_start_is_the_base_laws_return():
    """The committed record's start of the (p, alpha, beta) recipe (a zero residual) is its base law's: the
    recipe's env settings of the clean condition flown with a zero action on the same 20 validation draws earn
    the recorded mean return and mean episode RMS."""
    from gymnasium.vector import AutoresetMode

    from inversion_gym.envs import ManeuverVectorEnv

    record = json.loads((Path(__file__).resolve().parents[1] / "docs/results/learning_objective.json").read_text())
    env_id = "InversionGym/PAlphaBetaCompensatedIncrementalReconfigureResidual-v0"
    hyper = yaml.safe_load((HYPERPARAMS / "sac_compensated_incremental_reconfigure_p_alpha_beta.yml").read_text())
    entry = dict(hyper[env_id])
    check_hyperparams(entry)  # "conditions: all" becomes the protocol's names
    parts = condition_parts(entry)
    kwargs = {**gym.spec(env_id).kwargs, **parts[0][1]}  # the clean condition's
    seeds = [record["validation_seed"] + i for i in range(20)]
    venv = ManeuverVectorEnv(20, autoreset_mode=AutoresetMode.DISABLED, **kwargs)
    venv.reset(seed=seeds)
    done, ret, rms = np.zeros(20, bool), np.zeros(20), np.zeros(20)
    while not done.all():
        _, r, term, trunc, info = venv.step(np.zeros((20, 3), np.float32))
        ret += np.where(done, 0.0, r)
        for i in np.flatnonzero((term | trunc) & ~done):
            rms[i] = info["rms_error_deg"][i]
        done |= term | trunc
    clean = record["runs"]["sac_compensated_incremental_reconfigure_p_alpha_beta/seed1"]["conditions"]["clean"]
    assert ret.mean() == pytest.approx(clean["return_start"], rel=1e-9)
    assert rms.mean() == pytest.approx(clean["rms_start"], rel=1e-9)


def _planted_record() -> dict:
    return json.loads((Path(__file__).resolve().parents[1] / "docs/results/planted_bias.json").read_text())


def _planted_env(record: dict):
    return gym.make("InversionGym/PAlphaBeta-v0", **record["env"])


def test_the_planted_bias_records_references_are_the_envs():
    """The probe's zero residual (the bias alone) and cancelling residual (no net action) flown again on the
    record's evaluation draws give the recorded mean episode RMS of every run."""
    record = _planted_record()
    env = _planted_env(record)
    ev = record["evaluation"]
    for b in {run["bias"] for run in record["runs"]}:
        bias = np.array([b, 0.0, -b], np.float32)
        for action, key in ((bias, "zero_mean_rms_deg"), (np.zeros(3, np.float32), "cancel_mean_rms_deg")):
            rms = []
            for seed in range(ev["first_seed"], ev["first_seed"] + ev["count"]):
                env.reset(seed=seed)
                done = False
                while not done:
                    _, _, term, trunc, info = env.step(action)
                    done = term or trunc
                rms.append(info["rms_error_deg"])
            for run in (r for r in record["runs"] if r["bias"] == b):
                assert run[key] == pytest.approx(np.mean(rms), abs=1e-5), (b, key)


def test_the_planted_bias_one_step_advantage_is_the_branched_flights():
    """One recorded state's one-step advantage, recomputed: the cancelling flight to agent step 50 of draw
    5000, copied, one step of -lambda times the bias, then the cancelling residual to the end (gamma 0.98),
    against lambda = 1; the best multiple lies within 0.1 of the cancelling one, and no action (lambda 0)
    costs more than one step's reward."""
    import copy

    record = _planted_record()
    adv = record["one_step_advantage"]
    env = _planted_env(record)
    bias = np.array([0.4, 0.0, -0.4], np.float32)
    env.reset(seed=5000)
    for _ in range(50):
        env.step(np.zeros(3, np.float32))

    def q(lam):
        branch = copy.deepcopy(env)
        _, ret, term, trunc, _ = branch.step(np.clip(bias - lam * bias, -1, 1).astype(np.float32))
        disc = 0.98
        while not (term or trunc):
            _, r, term, trunc, _ = branch.step(np.zeros(3, np.float32))
            ret += disc * r
            disc *= 0.98
        return ret

    q1 = q(1.0)
    got = [q(lam) - q1 for lam in adv["lambdas"]]
    np.testing.assert_allclose(got, adv["per_state"]["5000.50"], atol=1e-4)
    assert abs(adv["lambdas"][int(np.argmax(got))] - 1.0) <= 0.1 + 1e-9
    assert got[adv["lambdas"].index(0)] < -1.0


def test_the_planted_bias_table_shows_each_run():
    from inversion_gym.agents.report import planted_bias

    run = {
        "algorithm": "td3",
        "bias": 0.4,
        "seed": 3,
        "warmup_steps": 20000,
        "gamma": 0.98,
        "action_repeat": 4,
        "errors_at_reward_scale": True,
        "gradient_steps": 1,
        "steps": 60000,
        "zero_mean_rms_deg": 0.0473,
        "cancel_mean_rms_deg": 0.00563,
        "best_mean_rms_deg": 0.0217,
        "best_steps": 60000,
        "final_mean_rms_deg": 0.0217,
        "critic_argmax_lambda": 1.4,
    }
    adv = {"lambdas": [0, 1], "min": [-2.98, 0.0], "max": [-1.1, 0.0], "states": 9}
    text = planted_bias(
        {"evaluation": {"first_seed": 5000, "count": 10}, "n_envs": 4, "runs": [run], "one_step_advantage": adv}
    )
    row = next(line for line in text.splitlines() if line.startswith("| TD3"))
    assert row == (
        "| TD3, SB3's defaults (lr 1e-3, its own initial actor), normal noise 0.1 | the reward scale | 0.98 | 20 | "
        "20,000 | 0.25 | 0.4 | 3 | 60,000 | "
        "0.0473 | 0.00563 | 0.0217 (60,000) | 0.0217 | 1.4 |"
    )
    assert "| least | -2.98 | 0 |" in text and "10 draws from seed 5,000" in text


def _results(name: str) -> dict:
    """The committed results file ``docs/results/<name>.json``."""
    return json.loads((Path(__file__).resolve().parents[1] / f"docs/results/{name}.json").read_text())


def test_the_specialists_records_law_rows_are_the_envs():
    """The stuck-aileron study's rows of the within-authority cell's best law and of the agent's base, flown
    again straight on gym.make (the cell's settings, the law's, the fault in the reset options, a zero
    residual) on the record's validation draws: the recorded mean episode RMS and departures."""
    from inversion_gym.agents import benchmark as B

    record = _results("specialists")
    v = record["validation"]
    cell = B.load_protocol().cells(tasks=["phi_alpha_beta_authority"], conditions=["stuck_aileron"])[0]
    rows = v["cells"][cell.key]["rows"]
    for label in ("the cell's best non-learned row", "the agent's base"):
        row = rows[label]
        env = gym.make("InversionGym/Maneuver-v0", **{**cell.settings, **B._law_method(row["name"]).env_kwargs})
        rms, departures = [], 0
        for seed in range(v["seed"], v["seed"] + v["episodes"]):
            env.reset(seed=seed, options=cell.options)
            done = False
            while not done:
                _, _, term, trunc, info = env.step(np.zeros(3, np.float32))
                done = term or trunc
            rms.append(info["rms_error_deg"])
            departures += bool(term and info["termination"] != "time_limit")
        assert np.mean(rms) == pytest.approx(row["mean"], rel=1e-9), label
        assert departures == row["departures"], label


def test_the_specialists_tables_show_each_checkpoint_and_test_set():
    """A hand-written record of one cell, one run of two checkpoints and one test set renders a row per
    checkpoint and per test cell, with its mean, departures and IQM."""
    row = {"name": "law", "mean": 10.0, "departures": 2}
    record = {
        "validation": {
            "seed": 950000,
            "episodes": 20,
            "rows": ["the best row"],
            "runs": [{"id": "r", "learner": "SAC", "training": "here", "steps": [100, 200]}],
            "cells": {
                "c": {
                    "rows": {"the best row": row},
                    "runs": {
                        "r": {
                            "100": {"mean": 12.0, "departures": 3, "iqm_vs_best": 1.5},
                            "200": {"mean": 5.0, "departures": 0, "iqm_vs_best": 0.25},
                        }
                    },
                }
            },
        },
        "test": {
            "episodes": 100,
            "students": [{"label": "student"}],
            "sets": [
                {
                    "seed": 1000000,
                    "cells": {
                        "c": {
                            "best": row,
                            "mpc": None,
                            "students": [{"mean": 4.0, "departures": 1, "iqm": 0.5, "iqm_ci95": [0.4, 0.6]}],
                        }
                    },
                }
            ],
        },
    }
    from inversion_gym.agents.report import specialists

    lines = specialists(record).splitlines()
    assert "| the best row `law` | - | - | 10 (2) |" in lines
    assert "| SAC | here | 100 | 12 (3), 1.5 |" in lines and "| SAC | here | 200 | 5 (0), 0.25 |" in lines
    assert "| 1,000,000 | c | `law`: 10 (2) | - | 4 (1), 0.5 [0.4, 0.6] |" in lines


def test_the_gated_composites_env_is_the_agents_until_the_switch():
    """The gated composite's recorded env, flown straight on gym.make: with a zero action it flies the shipped
    agent's base row of the board draw for draw (a stuck aileron within authority, and turbulence with the
    typical sensors on the full envelope: the board's per-draw episode RMS and departures), and the shipped
    agent's action times its residual scale over the env's is the agent itself (the board's per-draw RMS)."""
    from inversion_gym.agents import benchmark as B
    from inversion_gym.agents.loading import load_agent

    record, board = _results("gated"), _results("benchmark")
    env_id, kwargs = record["env"]["env_id"], record["env"]["env_kwargs"]
    cells = {(c["task"], c["condition"]): c for c in board["cells"]}
    model, meta = load_agent(
        Path(inversion_gym.__file__).resolve().parents[1] / f"agents/pretrained/{record['agent']}.zip"
    )
    ratio = np.asarray(meta["env_kwargs"]["residual_scale_deg"]) / np.asarray(kwargs["residual_scale_deg"])
    flights = [("phi_alpha_beta_authority", "stuck_aileron", None), ("phi_alpha_beta", "real", None)]
    flights.append(("phi_alpha_beta", "real", model))
    for task, condition, policy in flights:
        cell = B.load_protocol().cells(tasks=[task], conditions=[condition])[0]
        row = cells[(task, condition)]["methods"][record["agent"] if policy else base_method_name(meta["env_kwargs"])]
        env = gym.make(env_id, **{**cell.settings, **kwargs})
        for i in range(3):
            obs, _ = env.reset(seed=board["seed"] + i, options=cell.options)
            done = False
            while not done:
                action = np.zeros(3) if policy is None else policy.predict(obs, deterministic=True)[0] * ratio
                obs, _, term, trunc, info = env.step(action.astype(np.float32))
                done = term or trunc
            assert info["rms_error_deg"] == pytest.approx(row["episode_rms_deg"][i], rel=1e-6), (task, condition, i)
            assert (info["termination"] != "time_limit") == row["departed"][i]


def test_the_gated_composites_record_keeps_the_agent_where_it_never_switched():
    """In every test cell where the detector never switched, the composite flies the shipped agent: its mean
    and departures are the board's agent's (to the float32 rounding of the rescaled action); with a stuck
    surface it switched on nearly every draw (it cannot see a surface stuck at its limit)."""
    record = _results("gated")
    for seed, sets in record["test"].items():
        for task, t in sets.items():
            for condition, c in t["cells"].items():
                if condition.startswith("stuck"):
                    assert c["latched"] >= 95, (seed, task, condition)
                    continue
                assert c["latched"] == 0, (seed, task, condition)
                assert c["gated_departures"] == c["agent_departures"], (seed, task, condition)
                assert c["gated_mean"] == pytest.approx(c["agent_mean"], rel=0.01), (seed, task, condition)


def test_the_gated_composites_tables_show_each_iteration_cell_and_task():
    """A hand-written record of one task, one stuck cell, two iterations and one test set renders the best row,
    a row per iteration with its labels so far and the pick marked, a row per test cell, the task's IQMs, the
    nominal scenario and the second seed's IQMs."""
    from inversion_gym.agents.report import gated

    best = {"name": "law", "mean": 10.0, "departures": 2}
    record = {
        "specialist": {"labels": [100, 200], "pick": 1},
        "validation": {
            "seed": 950000,
            "episodes": 20,
            "tasks": {
                "t": {
                    "best": {"stuck_aileron": best},
                    "iterations": {
                        "0": {"iqm": 1.5, "cells": {"stuck_aileron": {"mean": 12.0, "departures": 3}}},
                        "1": {"iqm": 0.25, "cells": {"stuck_aileron": {"mean": 4.0, "departures": 0}}},
                    },
                }
            },
        },
        "test": {
            "1000000": {
                "t": {
                    "iqm": 0.9,
                    "iqm_ci95": [0.8, 0.95],
                    "agent_iqm": 1.0,
                    "agent_iqm_ci95": [0.99, 1.01],
                    "departing_more": [],
                    "higher_mean": ["clean"],
                    "cells": {
                        "stuck_aileron": {
                            "best": "law",
                            "best_mean": 10.0,
                            "best_departures": 2,
                            "agent_mean": 11.0,
                            "agent_departures": 3,
                            "gated_mean": 5.0,
                            "gated_departures": 1,
                            "gated_iqm": 0.5,
                            "latched": 99,
                        }
                    },
                }
            }
        },
        "nominal": {"1000000/stuck_aileron": {"base": 5.0, "agent": 5.5, "gated": 3.0}},
        "seeds": {
            "pick_seed_1": 4,
            "test": {
                "1000000": {
                    "t": {
                        "iqm_seed_1": 0.7,
                        "iqm_ci95_seed_1": [0.6, 0.75],
                        "iqm_pooled": 0.8,
                        "iqm_ci95_pooled": [0.7, 0.85],
                        "departing_more_seed_1": ["stuck_rudder"],
                        "cells_seed_1": {"stuck_aileron": {"mean": 6.0, "departures": 1}},
                    }
                }
            },
        },
    }
    lines = gated(record).splitlines()
    assert "| the cells' best rows | - | 10 (2) `law` | - |" in lines
    assert "| 0 | 100 | 12 (3) | 1.5 |" in lines and "| 1 (the pick) | 200 | 4 (0) | 0.25 |" in lines
    assert "| 1,000,000 | t | stuck_aileron | `law`: 10 (2) | 11 (3) | 5 (1), 0.5 | 99 |" in lines
    assert "| 1,000,000 | t | 1 [0.99, 1.01] | 0.9 [0.8, 0.95] | none | clean |" in lines
    assert "| 1,000,000 | stuck_aileron | 5 | 5.5 | 3 |" in lines
    assert "| 1,000,000 | t | 0.9 | 0.7 [0.6, 0.75] | 0.8 [0.7, 0.85] | 6 (1) | stuck_rudder |" in lines
