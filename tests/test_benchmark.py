"""The benchmark (agents.benchmark, evaluate.py benchmark): its cells are the suite's, its aggregates rliable's
and scipy's, its score never ranks a departure above a completed flight, its protocol is recorded."""

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from inversion_gym.agents import benchmark as B
from inversion_gym.agents import report
from scipy.stats import trim_mean

from . import cli

ROOT = Path(__file__).resolve().parents[1]
P_AGENT = ROOT / "agents" / "retired" / "sac_residual_p_alpha_beta.zip"
#: The conditions the tests fly: still air, a disturbed one and two faults under it.
CONDITIONS = ("clean", "real", "stuck_aileron", "floating_elevator")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The protocol's (p, alpha, beta) cells on 3 draws, with the shipped p-task agent, written as JSON."""
    out = tmp_path_factory.mktemp("bench")
    args = ["benchmark", "--tasks", "p_alpha_beta", "--quick", "--episodes", 3, "--no-ceiling", "--no-cache"]
    args += ["--conditions", *CONDITIONS]
    args += ["--agent", P_AGENT, "--json", out / "b.json", "--md", out / "b.md", "--plot", out / "b.png"]
    run = cli.run("evaluate.py", *args)
    assert run.returncode == 0, run.stderr
    return json.loads((out / "b.json").read_text()), out, run


def test_the_record_names_its_protocol_draws_and_rows(small):
    results, out, run = small
    protocol = B.load_protocol()
    assert results["protocol"] == B.LATEST_PROTOCOL == "v5" and results["protocol_digest"] == protocol.digest
    assert results["episodes"] == 3 and results["seed"] == 1_000_000 and results["protocol_draws"] is False
    assert [c["condition"] for c in results["cells"]] == list(CONDITIONS) == results["conditions"]
    names = set(protocol.non_learned) | {"sac_residual_p_alpha_beta"}
    for cell in results["cells"]:
        assert set(cell["methods"]) == names
        for m in cell["methods"].values():
            for key in ("departures", "mean_episode_rms_error_deg", "median_episode_rms_error_deg", "rms_error_deg"):
                assert np.isfinite(m[key])
            assert len(m["normalised_scores"]) == 3 and np.isfinite(m["vs_best_non_learned"])
    assert results["methods"]["sac_residual_p_alpha_beta"]["kind"] == "agent"
    assert all(results["methods"][n]["compute_per_control_step_s"] > 0 for n in names)
    assert (out / "b.png").is_file() and (out / "b_compute.png").is_file()
    assert "| `inversion` (non-learned) |" in run.stdout and "p_alpha_beta" in (out / "b.md").read_text()


def test_a_cells_numbers_are_the_suites_for_the_same_draws(small, tmp_path):
    """evaluate.py suite on the same draws, condition and fault gives every number of the cells (the nominal
    scenario on as many draws as the protocol flies, here all 3)."""
    results, _, _ = small
    assert results["nominal_draws"] == 3
    flags = ["--task", "p_alpha_beta", "--episodes", 3, "--turbulence", "moderate", "--sensor-noise", "typical"]
    flags += ["--nominal-draws", 3]
    flags += ["--baseline", "anti_windup+governor", "allocation", "--no-plots", "--agent", P_AGENT]
    flags += ["--faults", "stuck:aileron:2", "floating:elevator:2"]
    run = cli.run("evaluate.py", "suite", *flags, "--json", tmp_path / "s.json")
    assert run.returncode == 0, run.stderr
    suite = json.loads((tmp_path / "s.json").read_text())
    cells = {c["condition"]: c["methods"] for c in results["cells"]}
    compared = 0
    for condition, rows in (("real", suite["methods"]), ("stuck_aileron", suite["faults"]["stuck:aileron:2"])):
        for name in ("inversion", "anti_windup+governor", "allocation", "sac_residual_p_alpha_beta"):
            for key in ("rms_error_deg", "mean_episode_rms_error_deg", "median_episode_rms_error_deg", "departures"):
                assert cells[condition][name][key] == rows[name][key], (condition, name, key)
                compared += 1
    for name in ("inversion", "anti_windup+governor", "sac_residual_p_alpha_beta"):
        assert cells["real"][name]["nominal_rms_error_deg"] == suite["methods"][name]["nominal_rms_error_deg"]
    floating = suite["faults"]["floating:elevator:2"]
    assert cells["floating_elevator"]["inversion"]["rms_error_deg"] == floating["inversion"]["rms_error_deg"]
    assert compared == 32
    assert len(cells) == len(CONDITIONS)


def test_the_aggregates_are_rliables_and_scipys_on_the_per_draw_scores(small):
    from rliable import library, metrics

    results, _, _ = small
    agg = results["aggregates"]["tasks"]["p_alpha_beta"]["methods"]
    for name in ("inversion", "sac_residual_p_alpha_beta", "incremental"):
        matrix = np.array([c["methods"][name]["normalised_scores"] for c in results["cells"]]).T  # (draws, cells)
        assert agg[name]["iqm"] == pytest.approx(trim_mean(matrix.ravel(), 0.25), rel=1e-12)
        assert agg[name]["mean"] == pytest.approx(matrix.mean(), rel=1e-12)
        departed = sum(c["methods"][name]["departures"] for c in results["cells"])
        assert agg[name]["departure_rate"] == pytest.approx(departed / matrix.size)
        taus = np.array(results["aggregates"]["tasks"]["p_alpha_beta"]["thresholds"])
        np.testing.assert_allclose(agg[name]["profile"], [(matrix <= t).mean() for t in taus])
        lo, hi = agg[name]["iqm_ci95"]
        assert lo <= agg[name]["iqm"] <= hi
    # the intervals: rliable's stratified bootstrap over each cell's draws, with the record's seed and replications

    def stats(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    for name in agg:
        matrix = np.array([c["methods"][name]["normalised_scores"] for c in results["cells"]]).T
        with B.seeded_numpy(results["seed"]):
            _, intervals = library.get_interval_estimates(
                {name: matrix}, stats, reps=results["aggregates"]["bootstrap_reps"], random_state=None
            )
        np.testing.assert_allclose(agg[name]["iqm_ci95"], intervals[name][:, 0])
        np.testing.assert_allclose(agg[name]["mean_ci95"], intervals[name][:, 1])


def test_the_scores_against_the_law_and_the_best_non_learned_row(small):
    results, _, _ = small
    for cell in results["cells"]:
        law = cell["methods"]["inversion"]
        assert all(s in (1.0, 10.0) for s in law["normalised_scores"])  # itself: 1, or a departure
        best = cell["methods"][cell["best_non_learned"]]
        assert best["vs_best_non_learned"] == 1.0
        others = [m for n, m in cell["methods"].items() if m["kind"] == "non_learned"]
        assert all(
            (m["departures"], m["mean_episode_rms_error_deg"])
            >= (best["departures"], best["mean_episode_rms_error_deg"])
            for m in others
        )


def test_the_leaderboards_rows_and_commands(small):
    """The headline shows per task the agent and the non-learned method of lowest IQM (found here from the
    JSON), the paper's law, and the command of each row; the Markdown file holds every task's table."""
    from inversion_gym.agents import report

    results, out, _ = small
    agg = results["aggregates"]["tasks"]["p_alpha_beta"]["methods"]
    learned_free = [n for n in agg if results["methods"][n]["kind"] == "non_learned"]
    best = min(learned_free, key=lambda n: agg[n]["iqm"])
    lines = report.leaderboard_headline(results).splitlines()[2:]
    names = [line.split("|")[2].strip() for line in lines]
    assert names[:2] == ["`sac_residual_p_alpha_beta` (agent)", f"`{best}` (non-learned)"]
    assert "`inversion` (non-learned)" in names and len(names) == len(set(names))
    commands = report.leaderboard_commands(results)
    assert f"`python evaluate.py benchmark --agent {P_AGENT}`" in commands
    rows = len(B.load_protocol().non_learned)
    assert f"| the {rows} non-learned rows | p_alpha_beta | `python evaluate.py benchmark` |" in commands
    assert "**p_alpha_beta**\n\n| method |" in (out / "b.md").read_text()


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0, 1e4, allow_nan=False), st.booleans(), st.floats(0, 1e4, allow_nan=False), st.booleans()),
        min_size=2,
        max_size=20,
    )
)
def test_a_departed_draw_never_scores_better_than_a_completed_one(draws):
    rms, departed, ref, ref_departed = (np.array(v) for v in zip(*draws, strict=True))
    scores = B.score(rms, departed, ref, ref_departed)
    assert np.all(np.isfinite(scores)) and np.all(scores >= 0) and np.all(scores <= 10.0)
    if departed.any() and (~departed).any():
        assert scores[departed].min() >= scores[~departed].max()
    assert np.all(scores[departed] == 10.0)
    assert np.all(scores[~departed & ref_departed] <= 1.0)


def test_the_score_is_the_ratio_to_the_reference():
    s = B.score([0.5, 2.0, 50.0, 1.0], [False, False, False, True], [1.0, 1.0, 1.0, 1.0], [False] * 4)
    np.testing.assert_allclose(s, [0.5, 2.0, 10.0, 10.0])


def test_a_changed_protocol_setting_changes_the_recorded_protocol(monkeypatch, tmp_path):
    """The digest is the protocol file's content: one changed setting is another digest, and the cells and
    cached rows follow it."""
    from importlib import resources

    original = resources.files("inversion_gym.agents").joinpath("protocols/v1.yml").read_text()
    first = B.load_protocol()
    changed = original.replace("spread: 0.3", "spread: 0.2")
    assert changed != original

    class Fake:
        def __init__(self, text):
            self.text = text

        def joinpath(self, _):
            return self

        def read_text(self):
            return self.text

    monkeypatch.setattr(B.resources, "files", lambda _: Fake(changed))
    second = B.load_protocol()
    assert second.digest != first.digest and second.common["spread"] == 0.2
    cell_a, cell_b = first.cells(["p_alpha_beta"])[0], second.cells(["p_alpha_beta"])[0]
    assert B._cache_path(tmp_path, "non_learned", cell_a, "inversion", 1, 2, "r") != B._cache_path(
        tmp_path, "non_learned", cell_b, "inversion", 1, 2, "r"
    )


def test_the_cache_is_keyed_by_the_code_and_reused(tmp_path):
    """A cached non-learned row is the row the same run computes, and is reused without flying again."""
    protocol = B.load_protocol()
    kwargs = dict(tasks=["phi_theta_beta"], episodes=2, ceiling=False, cache=tmp_path, workers=1, reps=50)
    kwargs["conditions"] = ["clean", "stuck_rudder"]
    first = B.run_benchmark(protocol, [], **kwargs)
    files = list(tmp_path.rglob("*.json"))
    assert len(files) == len(protocol.non_learned) * 2
    before = {f: f.stat().st_mtime_ns for f in files}
    second = B.run_benchmark(protocol, [], **kwargs)
    assert {f: f.stat().st_mtime_ns for f in files} == before
    for a, b in zip(first["cells"], second["cells"], strict=True):
        assert a["methods"]["inversion"]["episode_rms_deg"] == b["methods"]["inversion"]["episode_rms_deg"]
    assert B.code_revision() in str(first["code_revision"])


def test_the_cached_ceiling_mode_flies_no_mpc_and_records_the_cells_it_has(tmp_path, monkeypatch):
    """``ceiling="cached"`` takes the ceiling's cached cells and leaves the others out, saying which."""
    protocol = B.load_protocol()
    clean, real = protocol.cells(["phi_alpha_beta"], ["clean", "real"])
    seed, episodes = int(protocol.draws["test_seed"]), 2
    seeds = [seed, seed + 1]
    row = B.run_cell(B._law_method("inversion"), clean, seeds, protocol.scored_task(clean.task))
    planted = B._cache_path(tmp_path, "ceiling", clean, "offset_free_mpc", seed, episodes, B.ceiling_revision(protocol))
    planted.parent.mkdir(parents=True, exist_ok=True)
    planted.write_text(json.dumps(row))

    def no_mpc(*args, **kwargs):
        raise AssertionError("the cached mode started an MPC flight")

    monkeypatch.setattr(B, "run_ceiling_cell", no_mpc)
    kwargs = dict(tasks=["phi_alpha_beta"], conditions=["clean", "real"], episodes=episodes, workers=1, reps=50)
    results = B.run_benchmark(protocol, [], ceiling="cached", cache=tmp_path, **kwargs)
    assert results["methods"]["offset_free_mpc"]["cells"] == [clean.key]
    by_key = {c["condition"]: c["methods"] for c in results["cells"]}
    assert "offset_free_mpc" in by_key["clean"] and "offset_free_mpc" not in by_key["real"]
    assert by_key["clean"]["offset_free_mpc"]["episode_rms_deg"] == row["episode_rms_deg"]
    assert results["aggregates"]["tasks"]["phi_alpha_beta"]["methods"]["offset_free_mpc"]["cells"] == 1
    assert "on 1 of 2 cells" in report.leaderboard_headline(results)


@pytest.mark.parametrize(
    "extra, culprit",
    [
        (["--tasks", "roll"], "--tasks"),
        (["--baseline", "pid"], "--baseline"),
        (["--episodes", "0"], "--episodes"),
        (["--seed", "5"], "--seed"),
        (["--workers", "0"], "--workers"),
        (["--protocol", "v9"], "protocol"),
        (["--json", "."], "--json"),
        (["--agent", "missing.zip"], "model file not found"),
        (["--ceiling-from", "missing.json"], "--ceiling-from missing.json"),
        (["--ceiling-from", "missing.json", "--no-ceiling"], "--ceiling-from"),
        (["--agents-from", "missing.json"], "--agents-from missing.json"),
        (["--conditions", "clean", "windy"], "--conditions: unknown condition(s) ['windy']"),
    ],
)
def test_bad_benchmark_arguments_are_one_line(extra, culprit, tmp_path):
    run = cli.run("evaluate.py", "benchmark", "--no-progress", *extra, cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and culprit in lines[0] and "Traceback" not in run.stderr
    assert run.stdout == ""


def test_the_condition_names_are_the_protocol_files(tmp_path):
    """``all`` (alone or listed) is every condition of the protocol file, read here with PyYAML, in its order;
    a subset keeps the order given; a wrong value is refused in one line naming the caller's field."""
    import yaml

    protocol = B.load_protocol()
    listed = list(
        yaml.safe_load((Path(B.__file__).parent / "protocols" / f"{protocol.version}.yml").read_text())["conditions"]
    )
    assert len(listed) == 9 and listed[0] == "clean"
    assert protocol.condition_names("all") == protocol.condition_names(["all"]) == listed
    assert protocol.condition_names(("severe", "clean")) == ["severe", "clean"]
    for wrong, message in (
        (["clean", "windy"], r"field: unknown condition\(s\) \['windy'\]"),
        ("clean", "field must be 'all' or a list"),
        ([], "field must be 'all' or a list"),
        ({"clean": 1}, "field must be 'all' or a list"),
    ):
        with pytest.raises(B.CLIError, match=message):
            protocol.condition_names(wrong, "field")


def test_an_agent_of_another_task_is_refused(tmp_path):
    run = cli.run("evaluate.py", "benchmark", "--no-progress", "--tasks", "phi_theta_beta", "--agent", P_AGENT)
    assert run.returncode == 2 and "none of the tasks flown" in run.stderr


def test_the_agents_tasks():
    protocol = B.load_protocol()
    assert B.agent_tasks(protocol, {"env_kwargs": {"task": "phi_alpha_beta"}}) == (
        "phi_alpha_beta",
        "phi_alpha_beta_authority",
    )
    assert B.agent_tasks(protocol, {"env_id": "InversionGym/PAlphaBeta-v0", "env_kwargs": {}}) == ("p_alpha_beta",)
    assert B.agent_tasks(protocol, {"env_id": "InversionGym/Sequence-v0", "env_kwargs": {}}) == ("sequence",)


def _goal_cell(condition: str, agent: tuple[int, float], nominal: tuple[float, float] = (0.10, 0.10)) -> dict:
    best = {"departures": 1, "mean_episode_rms_error_deg": 0.5}
    mine = {"departures": agent[0], "mean_episode_rms_error_deg": agent[1], "nominal_rms_error_deg": nominal[0]}
    base = {"departures": 1, "mean_episode_rms_error_deg": 0.6, "nominal_rms_error_deg": nominal[1]}
    return {
        "task": "p_alpha_beta",
        "condition": condition,
        "best_non_learned": "law",
        "methods": {"law": best, "me": mine, "held+law": base},
    }


def _goal_results(cells, iqm, nominal) -> dict:
    return {
        "methods": {
            "law": {"kind": "non_learned"},
            "held+law": {"kind": "non_learned"},
            "me": {"kind": "agent", "base": "held+law"},
            "mpc": {"kind": "ceiling"},
        },
        "cells": [_goal_cell(c, a, n) for c, a, n in zip(("clean", "real"), cells, nominal, strict=True)],
        "aggregates": {
            "tasks": {
                "p_alpha_beta": {
                    "methods": {"me": {"cells": 2}, "law": {"cells": 2}, "mpc": {"cells": 2}},
                    "vs_best_non_learned": {
                        "me": {"iqm": iqm[0], "iqm_ci95": iqm[1]},
                        "mpc": {"iqm": 0.4, "iqm_ci95": [0.3, 0.5]},
                    },
                }
            }
        },
    }


def _goal_columns(results) -> list[str]:
    from inversion_gym.agents.report import leaderboard_goal

    row = next(line for line in leaderboard_goal(results).splitlines() if "`me`" in line)
    return [c.strip() for c in row.strip("|").split("|")]


EVEN = [(0.10, 0.10), (0.10, 0.10)]


@pytest.mark.parametrize(
    "cells, iqm, nominal, met, counts",
    [
        ([(1, 0.4), (0, 0.3)], (0.7, [0.6, 0.9]), EVEN, "yes", ("0 of 2", "0 of 2", "0 of 2")),
        ([(1, 0.4), (0, 0.3)], (0.7, [0.6, 1.0]), EVEN, "no", ("0 of 2", "0 of 2", "0 of 2")),  # not shown better
        ([(1, 0.4), (0, 0.3)], (0.85, [0.8, 0.9]), EVEN, "no", ("0 of 2", "0 of 2", "0 of 2")),
        ([(2, 0.4), (0, 0.6)], (0.7, [0.6, 0.9]), EVEN, "no", ("1 of 2 (clean)", "1 of 2 (real)", "0 of 2")),
        # 0.106 is 6 % above its base's 0.100, 0.104 4 %: only the real cell fails the nominal check
        (
            [(1, 0.4), (0, 0.3)],
            (0.7, [0.6, 0.9]),
            [(0.104, 0.1), (0.106, 0.1)],
            "no",
            ("0 of 2", "0 of 2", "1 of 2 (real)"),
        ),
    ],
)
def test_the_goal_table_checks_each_part_of_the_goal(cells, iqm, nominal, met, counts):
    results = _goal_results(cells, iqm, nominal)
    cols = _goal_columns(results)
    assert cols[3:7] == [*counts, met]
    assert cols[7] == f"{(1 - iqm[0]) / 0.6:.0%}"  # (1 - 0.7) / (1 - 0.4) of the way to the ceiling
    assert cols[8] == "-"  # no vs-base aggregate on this board
    results["aggregates"]["tasks"]["p_alpha_beta"]["vs_base"] = {"me": {"iqm": 0.97, "iqm_ci95": [0.95, 0.99]}}
    assert _goal_columns(results)[8] == "0.97 [0.95, 0.99]"


def test_a_ceiling_no_better_than_the_best_non_learned_closes_no_distance():
    """A ceiling at or above 1 against each cell's best (as the MPC within authority) gives no share of the
    way to it ("-"), and an agent above 1 beside a ceiling below 1 has closed none."""
    results = _goal_results([(1, 0.4), (0, 0.3)], (0.7, [0.6, 0.9]), EVEN)
    results["aggregates"]["tasks"]["p_alpha_beta"]["vs_best_non_learned"]["mpc"]["iqm"] = 1.24
    assert _goal_columns(results)[7] == "-"
    results = _goal_results([(1, 0.4), (0, 0.3)], (1.01, [1.0, 1.02]), EVEN)
    assert _goal_columns(results)[7] == "none"


def test_without_its_base_row_the_goal_is_not_shown():
    results = _goal_results([(1, 0.4), (0, 0.3)], (0.7, [0.6, 0.9]), EVEN)
    for cell in results["cells"]:
        del cell["methods"]["held+law"]
    cols = _goal_columns(results)
    assert cols[5:7] == ["-", "no"]  # the nominal check cannot be made, so the goal is not met


def _row(rms, departed, kind="non_learned"):
    rms, departed = np.asarray(rms, float), np.asarray(departed, bool)
    return {
        "kind": kind,
        "episode_rms_deg": rms.tolist(),
        "departed": departed.tolist(),
        "departures": int(departed.sum()),
        "mean_episode_rms_error_deg": float(rms.mean()),
        "episodes": len(rms),
    }


def test_the_filter_gain_scores_each_cells_best_against_its_best_unfiltered_row():
    """Two cells: in one the filtered twin halves every draw's error, in the other (still air) it flies as its
    twin does. Scored against the best unfiltered row, the first cell's draws score 0.5 and the second's 1, so
    that the IQM over the 40 draws is 0.75 with no spread; only the first counts as won by a filtered row."""
    ones, none = np.ones(20), np.zeros(20, bool)
    cells = [
        {
            "task": "t",
            "condition": "real",
            "best_non_learned": "filtered+law",
            "methods": {"law": _row(ones, none), "filtered+law": _row(ones / 2, none), "me": _row(ones, none, "agent")},
        },
        {
            "task": "t",
            "condition": "clean",
            "best_non_learned": "filtered+law",
            "methods": {"law": _row(ones, none), "filtered+law": _row(ones, none), "other": _row(3 * ones, none)},
        },
    ]
    results = {"cells": cells, "aggregates": {"tasks": {"t": {}}}, "seed": 1, "episodes": 20}
    gain = B.filter_gain(results, "t")
    assert [c["unfiltered"] for c in gain["cells"]] == ["law", "law"]
    assert gain["iqm"] == pytest.approx(0.75) and gain["iqm_ci95"] == pytest.approx([0.75, 0.75])
    row = report.filter_table(results, results, B.filter_gain).splitlines()[2]
    assert row.startswith("| 1 | t | 1 of 2 | 0 (0) | 0.5 | 0.75 [0.75, 0.75] |")


def test_the_leaderboard_lists_every_agent_each_cells_best_and_the_best_rows():
    """Of twelve non-learned rows ranked by IQM, the table keeps the paper's law, the cell's best (ranked last
    here) and the best ``SHOWN_NON_LEARNED`` of the rest, beside every agent, and says how many it leaves out."""
    names = [f"law{i}" for i in range(12)]
    results = {
        "methods": {**{n: {"kind": "non_learned"} for n in names}, "inversion": {"kind": "non_learned"}},
        "scoring": {"reference": "inversion"},
    }
    results["methods"]["me"] = {"kind": "agent"}
    ranked = ["me", *names, "inversion"]
    shown, left = report._shown(results, ranked, [{"best_non_learned": "law11"}])
    assert shown == ["me", *names[: report.SHOWN_NON_LEARNED], "law11", "inversion"]
    assert left == 12 - report.SHOWN_NON_LEARNED - 1


def test_each_row_flies_at_its_own_rate():
    """The benchmark holds a law's zero residual over four control steps (the law at every step, bit for bit)
    and flies the incremental expert, plain, compensated, filtered or both, at every control step (200 Hz):
    holding its correction over four steps flies it otherwise."""
    from inversion_gym.agents.suite import COMPENSATED, FILTERED, Method, run_method

    protocol = B.load_protocol()
    for name in protocol.non_learned:
        inner = name.removeprefix(FILTERED).removeprefix(COMPENSATED)
        repeat = B._law_method(name).env_kwargs.get("action_repeat", 1)
        assert repeat == (1 if inner.startswith("incremental") else 4), name
    suite = {"task": "phi_theta_beta", **protocol.common, "turbulence": "moderate", "sensor_noise": "typical"}
    seeds = [950_000, 950_001]
    for name in ("anti_windup+allocation", "compensated+held+incremental+anti_windup+allocation"):
        law = B._law_method(name)
        every = Method(name, law.predict, {**law.env_kwargs, "action_repeat": 1})
        a, b = run_method(law, suite, seeds), run_method(every, suite, seeds)
        assert all(np.array_equal(x.rms_per_output, y.rms_per_output) for x, y in zip(a, b, strict=True)), name
    expert = B._law_method("compensated+incremental+anti_windup+allocation")
    held = Method("held", expert.predict, {**expert.env_kwargs, "action_repeat": 4})
    a, b = run_method(expert, suite, seeds), run_method(held, suite, seeds)
    assert not all(np.array_equal(x.rms_per_output, y.rms_per_output) for x, y in zip(a, b, strict=True))


def test_an_agent_is_scored_against_its_own_base(small):
    """An agent whose zero action flies a row of the board (its base) records that row, and each draw's score
    against it is the agent's episode RMS over the base's on the same draw (``score``, computed here from the
    cells' per-draw numbers); its task's IQM against the base is scipy's 25 % trimmed mean of those scores."""
    results, _, _ = small
    name = "sac_residual_p_alpha_beta"
    assert results["methods"][name]["base"] == "allocation"
    assert all("base" not in m for n, m in results["methods"].items() if m["kind"] != "agent")
    pooled = []
    for cell in results["cells"]:
        agent, base = cell["methods"][name], cell["methods"]["allocation"]
        for rms, dep, ref, ref_dep in zip(
            agent["episode_rms_deg"], agent["departed"], base["episode_rms_deg"], base["departed"], strict=True
        ):
            pooled.append(10.0 if dep else (min(rms / ref, 1.0) if ref_dep else min(rms / ref, 10.0)))
    got = results["aggregates"]["tasks"]["p_alpha_beta"]["vs_base"][name]
    assert got["iqm"] == pytest.approx(trim_mean(pooled, 0.25), rel=1e-9)
    assert got["iqm_ci95"][0] <= got["iqm"] <= got["iqm_ci95"][1]


def test_the_ceiling_per_cell_scores_each_draw_against_the_cells_best():
    """Cell by cell, the ceiling's and the task's best agent's IQM against the cell's best row is scipy's 25 %
    trimmed mean of the board's per-draw scores against that row (here the ratios written out, a departure
    scoring 10); cells without the ceiling are left out, and of two agents the one with the lower task IQM is
    shown."""
    best_rms = np.array([1.0, 2.0, 1.0, 4.0, 1.0, 1.0, 2.0, 1.0])
    mpc_rms = np.array([0.5, 0.4, 0.3, 2.0, 0.9, 0.1, 1.0, 0.2])
    mpc_departed = np.zeros(8, bool)
    mpc_departed[3] = True
    me_rms = best_rms * 0.9
    by_hand = np.where(mpc_departed, 10.0, mpc_rms / best_rms)
    flown = {
        "law": _row(best_rms, np.zeros(8, bool)),
        "mpc": {**_row(mpc_rms, mpc_departed, kind="ceiling"), "vs_best_non_learned_scores": by_hand.tolist()},
        "me": {**_row(me_rms, np.zeros(8, bool), kind="agent"), "vs_best_non_learned_scores": [0.9] * 8},
        "other": {**_row(best_rms * 2, np.zeros(8, bool), kind="agent"), "vs_best_non_learned_scores": [2.0] * 8},
    }
    cells = [
        {"task": "phi_alpha_beta", "condition": "clean", "best_non_learned": "law", "methods": flown},
        {"task": "phi_alpha_beta", "condition": "real", "best_non_learned": "law", "methods": {"law": flown["law"]}},
    ]
    results = {
        "methods": {n: {"kind": m["kind"]} for n, m in flown.items()},
        "cells": cells,
        "aggregates": {
            "tasks": {
                "phi_alpha_beta": {
                    "vs_best_non_learned": {"me": {"iqm": 0.9}, "other": {"iqm": 2.0}, "mpc": {"iqm": 0.5}},
                }
            }
        },
    }
    (line,) = B.ceiling_per_cell(results, "phi_alpha_beta")
    assert line["condition"] == "clean" and line["agent"] == "me"
    assert line["ceiling_iqm"] == pytest.approx(trim_mean(by_hand, 0.25), rel=1e-12)
    assert line["agent_iqm"] == pytest.approx(0.9, rel=1e-12)
    assert line["ceiling_departures"] == 1 and line["best_mean"] == pytest.approx(1.625)
    assert "| phi_alpha_beta | clean | `law`: 1.62 (0) |" in report.ceiling_cells_table(
        {**results, "seed": 1_000_000, "episodes": 8}, B.ceiling_per_cell
    )


def test_each_rows_scores_against_the_cells_best_are_its_per_draw_ratios(small):
    """A row's per-draw scores against its cell's best non-learned row (what the goal and the ceiling tables
    aggregate) are its episode RMS over the best row's on the same draw, written out here: 10 for a
    departure, at most 10, and at most 1 where the best row departed."""
    results, _, _ = small
    checked = 0
    for cell in results["cells"]:
        best = cell["methods"][cell["best_non_learned"]]
        ref, ref_departed = np.asarray(best["episode_rms_deg"]), np.asarray(best["departed"])
        for name, m in cell["methods"].items():
            ratio = np.minimum(np.asarray(m["episode_rms_deg"]) / np.maximum(ref, 1e-6), 10.0)
            ratio = np.where(ref_departed, np.minimum(ratio, 1.0), ratio)
            expected = np.where(np.asarray(m["departed"]), 10.0, ratio)
            np.testing.assert_allclose(m["vs_best_non_learned_scores"], expected, rtol=1e-12, err_msg=name)
            checked += 1
    assert checked > len(results["cells"])


def test_protocol_v5_is_v4_with_ten_nominal_flights():
    """Version 5 flies version 4's cells, draws, rows, ceiling and scoring; only the nominal scenario's flights
    change, ten a row (one before), never more than the draws flown."""
    v4, v5 = B.load_protocol("v4"), B.load_protocol("v5")
    assert v4.digest != v5.digest
    for field in ("common", "tasks", "conditions", "non_learned", "ceiling", "scoring"):
        assert getattr(v5, field) == getattr(v4, field), field
    assert v5.draws == {**v4.draws, "nominal_draws": 10}
    assert [B.nominal_flights(v4, 100), B.nominal_flights(v5, 100), B.nominal_flights(v5, 3)] == [1, 10, 3]


def test_the_nominal_error_pools_the_flights_on_the_first_draws():
    """Under turbulence and sensor noise the nominal error of ``nominal_draws`` flights is the RMS pooled over
    the single flights flown one by one on those draws' seeds (pooled by hand here from their records), and
    one flight is the first draw's."""
    from inversion_gym.agents.suite import evaluate_method, run_method

    protocol = B.load_protocol()
    (cell,) = protocol.cells(["phi_theta_beta"], ["real"])
    method = B._law_method("inversion")
    seeds = [1_000_000 + i for i in range(4)]
    pooled, _ = evaluate_method(method, cell.settings, seeds, options=cell.options, nominal_draws=3)
    nominal = {**cell.settings, "uncertainty": "none"}
    flights = [run_method(method, nominal, [s], options={"scenario": "nominal"})[0] for s in seeds[:3]]
    rms = np.array([f.rms_tracked for f in flights])
    samples = np.array([f.tracked_errors for f in flights], dtype=float)
    assert np.ptp(rms) > 0.01 * rms.mean()  # the noise draws differ
    assert pooled["nominal_rms_error_deg"] == pytest.approx(np.sqrt(np.sum(rms**2 * samples) / samples.sum()))
    assert pooled["nominal_episodes"] == 3 and pooled["nominal_departures"] == 0
    one, _ = evaluate_method(method, cell.settings, seeds, options=cell.options)
    assert one["nominal_rms_error_deg"] == pytest.approx(rms[0]) and one["nominal_episodes"] == 1
    with pytest.raises(ValueError, match="nominal_draws"):
        evaluate_method(method, cell.settings, seeds, options=cell.options, nominal_draws=0)


def _board_with_a_planted_ceiling(tmp_path):
    """A two-cell board of 2 draws whose ceiling row (the paper's law's numbers, planted in the cache) is on
    the clean cell alone; returns (protocol, the row planted, the board)."""
    protocol = B.load_protocol()
    clean = protocol.cells(["phi_alpha_beta"], ["clean"])[0]
    seed = int(protocol.draws["test_seed"])
    row = B.run_cell(B._law_method("inversion"), clean, [seed, seed + 1], protocol.scored_task(clean.task))
    planted = B._cache_path(tmp_path, "ceiling", clean, "offset_free_mpc", seed, 2, B.ceiling_revision(protocol))
    planted.parent.mkdir(parents=True, exist_ok=True)
    planted.write_text(json.dumps(row))
    kwargs = dict(tasks=["phi_alpha_beta"], conditions=["clean", "real"], episodes=2, workers=1, reps=50)
    return protocol, row, B.run_benchmark(protocol, [], ceiling="cached", cache=tmp_path, **kwargs), kwargs


def test_the_ceiling_rows_of_an_earlier_board_fly_as_flown(tmp_path, monkeypatch):
    """``ceiling_rows_from`` gives back the row a board recorded, without what the board added to it, and a
    run given those rows flies no MPC and scores them as the board did."""
    protocol, row, board, kwargs = _board_with_a_planted_ceiling(tmp_path)
    rows = B.ceiling_rows_from(board, protocol, board["seed"], board["episodes"])
    assert list(rows) == ["phi_alpha_beta/clean"] and rows["phi_alpha_beta/clean"] == row

    def no_mpc(*args, **kwargs):
        raise AssertionError("a run given the ceiling's rows started an MPC flight")

    monkeypatch.setattr(B, "run_ceiling_cell", no_mpc)
    again = B.run_benchmark(protocol, [], ceiling=True, cache=None, ceiling_from=board, **kwargs)
    was, now = board["cells"][0]["methods"]["offset_free_mpc"], again["cells"][0]["methods"]["offset_free_mpc"]
    assert (
        now["normalised_scores"] == was["normalised_scores"]
        and now["vs_best_non_learned"] == was["vs_best_non_learned"]
    )
    assert "offset_free_mpc" not in again["cells"][1]["methods"]
    assert again["ceiling_revision"] == B.ceiling_revision(protocol)


def test_a_cell_the_earlier_board_lacks_takes_the_cached_ceiling_row(tmp_path, monkeypatch):
    """Given a board whose ceiling flew the clean cell alone, a run takes that cell's row from the board and
    the real cell's from the cache (a row planted there, another law's numbers), flying no MPC; without a
    cached row the cell is left out."""
    protocol, row, board, kwargs = _board_with_a_planted_ceiling(tmp_path)
    real = protocol.cells(["phi_alpha_beta"], ["real"])[0]
    seed = int(protocol.draws["test_seed"])
    other = B.run_cell(B._law_method("anti_windup+governor"), real, [seed, seed + 1], protocol.scored_task(real.task))
    planted = B._cache_path(tmp_path, "ceiling", real, "offset_free_mpc", seed, 2, B.ceiling_revision(protocol))
    planted.write_text(json.dumps(other))

    def no_mpc(*args, **kwargs):
        raise AssertionError("a run given the ceiling's rows started an MPC flight")

    monkeypatch.setattr(B, "run_ceiling_cell", no_mpc)
    again = B.run_benchmark(protocol, [], ceiling=True, cache=tmp_path, ceiling_from=board, **kwargs)
    clean_row, real_row = (c["methods"]["offset_free_mpc"] for c in again["cells"])
    assert clean_row["episode_rms_deg"] == row["episode_rms_deg"]
    assert real_row["episode_rms_deg"] == other["episode_rms_deg"] != row["episode_rms_deg"]
    planted.unlink()
    bare = B.run_benchmark(protocol, [], ceiling=True, cache=tmp_path, ceiling_from=board, **kwargs)
    assert "offset_free_mpc" not in bare["cells"][1]["methods"]


def test_the_ceiling_rows_of_other_draws_or_cells_are_refused(tmp_path):
    protocol, _, board, _ = _board_with_a_planted_ceiling(tmp_path)
    with pytest.raises(B.CLIError, match="its draws are 2 from seed 1000000, not 2 from 2000000"):
        B.ceiling_rows_from(board, protocol, 2_000_000, 2)
    changed = json.loads(json.dumps(board))
    changed["cells"][0]["settings"]["spread"] = 0.2
    with pytest.raises(B.CLIError, match="cell phi_alpha_beta/clean differs"):
        B.ceiling_rows_from(changed, protocol, board["seed"], 2)
    changed["ceiling_revision"] = "another"
    with pytest.raises(B.CLIError, match="other MPC settings"):
        B.ceiling_rows_from(changed, protocol, board["seed"], 2)
    for cell in board["cells"]:
        cell["methods"].pop("offset_free_mpc", None)
    with pytest.raises(B.CLIError, match="holds no offset_free_mpc row"):
        B.ceiling_rows_from(board, protocol, board["seed"], 2)


def test_the_switch_among_the_laws_scores_each_draw_by_its_best_row():
    """Two cells of three laws and an agent. Draw by draw the switch scores the lowest of the laws' scores
    against the cell's best row (written out here: 10 for a departure, at most 1 where the best row departed),
    never the agent's, and departs only where all three laws depart; its IQM is scipy's 25 % trimmed mean of
    those sixteen scores."""
    best = np.array([1.0, 2.0, 1.0, 4.0, 1.0, 1.0, 2.0, 1.0])
    a, b = best * np.array([0.5, 1.2, 0.9, 2.0, 3.0, 0.7, 1.1, 0.8]), best * 1.5
    gone = np.zeros(8, bool)
    a_gone, b_gone, best_gone = gone.copy(), gone.copy(), gone.copy()
    a_gone[[1, 4]] = b_gone[[1, 4, 6]] = best_gone[[1, 3]] = True

    def scored(rms, departed, vs_best):  # a board row with its scores against the cell's best, by hand
        return {**_row(rms, departed), "vs_best_non_learned_scores": vs_best}

    law = {
        "best": scored(best, best_gone, [1, 10, 1, 10, 1, 1, 1, 1]),
        "a": scored(a, a_gone, [0.5, 10, 0.9, 1, 10, 0.7, 1.1, 0.8]),
        "b": scored(b, b_gone, [1.5, 10, 1.5, 1, 10, 1.5, 10, 1.5]),
    }
    agent = {**_row(best * 0.01, gone, kind="agent"), "vs_best_non_learned_scores": [0.01] * 8}
    real_rows = {  # a is the best row: b flies 1.5 / a's ratios, at most 1 where a departed (draws 1 and 4)
        "a": scored(a, a_gone, [1, 10, 1, 1, 10, 1, 1, 1]),
        "b": scored(b, b_gone, [3, 10, 1.5 / 0.9, 0.75, 10, 1.5 / 0.7, 10, 1.875]),
    }
    cells = [
        {"task": "t", "condition": "clean", "best_non_learned": "best", "methods": {**law, "me": agent}},
        {"task": "t", "condition": "real", "best_non_learned": "a", "methods": real_rows},
    ]
    for cell in cells:  # the scores written out are the board's (benchmark.score against the cell's best)
        ref = cell["methods"][cell["best_non_learned"]]
        for m in (m for m in cell["methods"].values() if m["kind"] == "non_learned"):
            by_score = B.score(m["episode_rms_deg"], m["departed"], ref["episode_rms_deg"], ref["departed"])
            assert by_score == pytest.approx(m["vs_best_non_learned_scores"], rel=1e-12)
    results = {"cells": cells, "aggregates": {"tasks": {"t": {}}}, "seed": 7, "episodes": 8}
    clean = [0.5, 10.0, 0.9, 1.0, 1.0, 0.7, 1.0, 0.8]  # draw 1: all three depart; draw 3: the best row departed
    real = [1.0, 10.0, 1.0, 0.75, 10.0, 1.0, 1.0, 1.0]  # b / a = 1.5 / a's ratios: below 1 on draw 3 only
    bound = B.selector_bound(results, "t")
    assert bound["iqm"] == pytest.approx(trim_mean(clean + real, 0.25), rel=1e-12)
    assert bound["median"] == pytest.approx(np.median(clean + real))
    assert bound["cells"] == [{"condition": "clean", "departures": (1, 2)}, {"condition": "real", "departures": (2, 2)}]
    row = report.selector_table(results, results, B.selector_bound).splitlines()[2]
    assert row.startswith(f"| 7 | t | {trim_mean(clean + real, 0.25):.3g} ") and row.endswith("| - |")
    assert B.selector_bound(results, "t", with_ceiling=True) is None  # the ceiling flies no cell
    mpc = np.array([0.2, 10.0, 2.0, 0.5, 10.0, 3.0, 0.1, 2.0])
    for cell in cells:  # a ceiling on both cells, departing on draws 1 and 4: only with_ceiling counts it
        cell["methods"]["mpc"] = {**_row(mpc, mpc == 10.0, kind="ceiling"), "vs_best_non_learned_scores": mpc}
    assert B.selector_bound(results, "t")["iqm"] == bound["iqm"]
    top = B.selector_bound(results, "t", with_ceiling=True)
    assert top["iqm"] == pytest.approx(
        trim_mean(np.minimum(clean, mpc).tolist() + np.minimum(real, mpc).tolist(), 0.25)
    )
    assert [c["departures"][0] for c in top["cells"]] == [1, 2]  # draw 1 departs everywhere; draw 4 of real too
    del cells[1]["methods"]["mpc"]
    assert B.selector_bound(results, "t", with_ceiling=True) is None  # not on every cell


def _board(seed, cells, agent_iqm=None):
    """A board of hand-written cells (``{condition: (best row, {name: row})}``) on task t."""
    kinds = {n: m["kind"] for _, rows in cells.values() for n, m in rows.items()}
    vs_best = {n: {"iqm": agent_iqm} for n, k in kinds.items() if k == "agent"}
    return {
        "protocol_digest": "d",
        "seed": seed,
        "episodes": 4,
        "cells": [
            {"task": "t", "condition": cond, "best_non_learned": best, "methods": rows}
            for cond, (best, rows) in cells.items()
        ],
        "methods": {n: {"kind": k} for n, k in kinds.items()},
        "aggregates": {"tasks": {"t": {"vs_best_non_learned": vs_best}}},
    }


def test_the_condition_switch_flies_each_cells_best_row_of_the_other_board():
    """On the choosing board row a is best in still air (the lower mean) and b with the fault (fewer
    departures); on the scored board b is best in both. The switch flies a in still air, scored as a against
    b there (written out: 0.5, 2, 1, and 10 for a's departure), and b with the fault (10 where b departs, else
    1); it departs more and has a higher mean in still air only. The agent departs more with the fault, its
    mean higher there too. Two boards of one protocol and other draws, or a refusal in one line."""
    f, t = False, True

    def scored_row(rms, departed, vs_best, kind="non_learned"):
        return {**_row(rms, departed, kind), "vs_best_non_learned_scores": vs_best}

    chosen = _board(
        1,
        {
            "clean": ("a", {"a": scored_row([1] * 4, [f] * 4, [1] * 4), "b": scored_row([2] * 4, [f] * 4, [2] * 4)}),
            "fault": (
                "b",
                {
                    "a": scored_row([1] * 4, [t, t, f, f], [10, 10, 0.5, 0.5]),
                    "b": scored_row([2] * 4, [f] * 4, [1] * 4),
                },
            ),
        },
    )

    clean = {
        "a": scored_row([0.5, 2, 1, 3], [f, f, f, t], [0.5, 2, 1, 10]),
        "b": scored_row([1] * 4, [f] * 4, [1] * 4),
        "me": scored_row([0.1] * 4, [f] * 4, [0.1] * 4, "agent"),
    }
    fault = {
        "a": scored_row([1] * 4, [t, t, f, f], [10, 10, 0.5, 0.5]),
        "b": scored_row([2] * 4, [t, f, f, f], [10, 1, 1, 1]),
        "me": scored_row([5, 5, 5, 0.1], [t, t, t, f], [10, 10, 10, 0.05], "agent"),
    }
    scored = _board(2, {"clean": ("b", clean), "fault": ("b", fault)}, agent_iqm=0.5)
    for cell in scored["cells"] + chosen["cells"]:  # the scores written out are benchmark.score's against the best
        ref = cell["methods"][cell["best_non_learned"]]
        for m in cell["methods"].values():
            by_score = B.score(m["episode_rms_deg"], m["departed"], ref["episode_rms_deg"], ref["departed"])
            assert by_score == pytest.approx(m["vs_best_non_learned_scores"], rel=1e-12)
    bound = B.condition_switch_bound(chosen, scored, "t")
    assert bound["iqm"] == pytest.approx(trim_mean([0.5, 2, 1, 10, 10, 1, 1, 1], 0.25), rel=1e-12)
    assert [(c["row"], c["is_best"], c["departures"]) for c in bound["cells"]] == [
        ("a", False, (1, 0)),
        ("b", True, (1, 1)),
    ]
    assert bound["departing_more"] == ["clean"] and bound["higher_mean"] == ["clean"]
    assert bound["cells"][0]["mean"] == pytest.approx((1.625, 1.0))
    row = report.condition_switch_table(scored, chosen, B.condition_switch_bound, B.best_agent).splitlines()[2]
    assert row.startswith("| 1 | 2 | t | ") and "| 1 of 2 | 1: clean 1 (0) | 1 (1.62) | 1, 1 |" in row
    with pytest.raises(B.CLIError, match="both boards fly the draws from seed 2"):
        B.condition_switch_bound(scored, scored, "t")
    with pytest.raises(B.CLIError, match=r"other protocols \(e and d\)"):
        B.condition_switch_bound({**chosen, "protocol_digest": "e"}, scored, "t")
    chosen["cells"].pop()
    with pytest.raises(B.CLIError, match="has no cell t/fault"):
        B.condition_switch_bound(chosen, scored, "t")


def test_the_switch_among_the_committed_boards_laws_is_no_worse_than_any_one_of_them():
    """On the committed boards a switch that may fly any non-learned row on each draw scores, by the IQM, no
    higher than the best single non-learned row of the board's own aggregates, on every task."""
    for name in ("benchmark.json", "benchmark_2.json"):
        results = json.loads((ROOT / "docs" / "results" / name).read_text())
        for task, agg in results["aggregates"]["tasks"].items():
            rows = agg["vs_best_non_learned"]
            single = min(v["iqm"] for n, v in rows.items() if results["methods"][n]["kind"] == "non_learned")
            assert B.selector_bound(results, task)["iqm"] <= single + 1e-12, (name, task)


def _two_agent_board():
    """A board of two zero-residual "agents" on two laws (two draws of two cells, no ceiling)."""
    from inversion_gym.agents.suite import Method, zero_action

    protocol = B.load_protocol()
    agents = [
        (name, Method(name, zero_action, {"saturation": law}), ("phi_alpha_beta",), f"fly {name}")
        for name, law in (("agent_b", "anti_windup"), ("agent_a", "anti_windup+governor"))
    ]
    kwargs = dict(tasks=["phi_alpha_beta"], conditions=["clean", "real"], episodes=2, workers=1, reps=50)
    return protocol, agents, kwargs, B.run_benchmark(protocol, agents, ceiling=False, cache=None, **kwargs)


def test_an_earlier_boards_agents_keep_their_rows_without_flying(monkeypatch):
    """``agents_from``: a run that flies one agent again takes the other from the board, unflown, with the
    rows and scores the board recorded; agents are listed by name."""
    protocol, agents, kwargs, board = _two_agent_board()
    assert list(board["methods"])[-2:] == ["agent_a", "agent_b"]
    flown = []
    evaluate_method = B.evaluate_method  # run_cell's own source is part of the code revision: watch what it calls

    def watched(method, *args, **kw):
        flown.append(method.name)
        return evaluate_method(method, *args, **kw)

    monkeypatch.setattr(B, "evaluate_method", watched)
    again = B.run_benchmark(protocol, agents[:1], ceiling=False, cache=None, agents_from=board, **kwargs)
    assert set(flown) - set(protocol.non_learned) == {"agent_b"}
    assert list(again["methods"])[-2:] == ["agent_a", "agent_b"]
    assert again["methods"]["agent_a"]["command"] == "fly agent_a"
    for was, now in zip(board["cells"], again["cells"], strict=True):
        for name in ("agent_a", "agent_b"):
            assert now["methods"][name]["episode_rms_deg"] == was["methods"][name]["episode_rms_deg"]
            assert (
                now["methods"][name]["vs_best_non_learned_scores"] == was["methods"][name]["vs_best_non_learned_scores"]
            )
    task = again["aggregates"]["tasks"]["phi_alpha_beta"]["vs_best_non_learned"]
    assert (
        task["agent_a"]["iqm"]
        == board["aggregates"]["tasks"]["phi_alpha_beta"]["vs_best_non_learned"]["agent_a"]["iqm"]
    )


def test_an_earlier_boards_agents_of_other_draws_code_or_protocol_are_refused():
    protocol, _, kwargs, board = _two_agent_board()
    rev = B.code_revision()
    with pytest.raises(B.CLIError, match="its draws are 2 from seed 1000000, not 2 from 2000000"):
        B.agent_rows_from(board, protocol, 2_000_000, 2, rev, set())
    with pytest.raises(B.CLIError, match="flown with other code"):
        B.agent_rows_from(board, protocol, board["seed"], 2, "another", set())
    changed = {**board, "protocol_digest": "another"}
    with pytest.raises(B.CLIError, match="another protocol"):
        B.agent_rows_from(changed, protocol, board["seed"], 2, rev, set())
    changed = json.loads(json.dumps(board))
    changed["cells"][0]["settings"]["spread"] = 0.2
    with pytest.raises(B.CLIError, match="cell phi_alpha_beta/clean differs"):
        B.agent_rows_from(changed, protocol, board["seed"], 2, rev, set())
    assert set(B.agent_rows_from(board, protocol, board["seed"], 2, rev, {"agent_a"})) == {"agent_b"}
