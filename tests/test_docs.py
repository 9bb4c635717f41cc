"""The README and docs: their generated blocks agree with the results files and the env's docstring, every
results file is rendered, every page is short, and the ledger follows its schema."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from inversion_gym.agents import ledger, report

ROOT = Path(__file__).resolve().parents[1]
PAGES = ["README.md", *(str(p.relative_to(ROOT)) for p in sorted((ROOT / "docs").glob("*.md")))]
BLOCK = re.compile(
    r"<!-- generated: (?P<name>[\w-]+) \(tools/sync_docs.py\) -->\n(?P<body>.*?)<!-- end: (?P=name) -->", re.S
)


def _sync(*flags) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "tools" / "sync_docs.py"), *flags], capture_output=True, text=True, timeout=300
    )


def test_generated_blocks_are_current_and_every_results_file_is_rendered():
    """Every generated block is current and has a renderer (``--check``), and docs/results holds only what
    the docs render: each of its files is read by a block, or (a figure) shown by a page (``--sources``)."""
    proc = _sync("--check", "--sources")
    assert proc.returncode == 0, proc.stderr
    read = set(proc.stdout.split())
    pages = "".join((ROOT / p).read_text() for p in PAGES)
    for path in sorted((ROOT / "docs" / "results").iterdir()):
        name = str(path.relative_to(ROOT))
        assert name in read or path.name in pages, f"{name} is rendered nowhere"
    assert all((ROOT / name).is_file() for name in read)


@pytest.mark.parametrize("page", PAGES)
def test_every_page_is_short(page):
    limit = 15_000 if page == "README.md" else 25_000
    assert len((ROOT / page).read_bytes()) <= limit


def test_the_env_card_is_the_docstring():
    assert report.env_card() in (ROOT / "docs" / "env.md").read_text()


def test_the_headline_reads_the_benchmark_json():
    """Per task, the README's headline shows the best agent and the best non-learned method of
    docs/results/benchmark.json (by IQM score, picked here from the record's own aggregates)."""
    results = json.loads((ROOT / "docs" / "results" / "benchmark.json").read_text())
    readme = (ROOT / "README.md").read_text()
    for task, agg in results["aggregates"]["tasks"].items():
        for kind, tag in (("agent", "agent"), ("non_learned", "non-learned")):
            names = [n for n in agg["methods"] if results["methods"][n]["kind"] == kind]
            if not names:
                continue
            best = min(names, key=lambda n: agg["methods"][n]["iqm"])
            assert f"| {task} | `{best}` ({tag}) | {agg['methods'][best]['iqm']:.3g} [" in readme, (task, best)


def test_readme_is_a_short_front_door():
    text = (ROOT / "README.md").read_text()
    for phrase in ("issue", "previous stop", "this stop"):
        assert phrase not in text.lower()
    assert "MODEL.md" not in text
    for link in ("docs/model.md", "docs/env.md", "docs/results.md", "docs/paper.md", "docs/robustness.md"):
        assert link in text and (ROOT / link).is_file()
    for link in ("docs/speed.md", "docs/saturation.md", "docs/tried.md"):
        assert link in text and (ROOT / link).is_file()


def test_the_readme_snippets_run():
    text = (ROOT / "README.md").read_text()
    code = "\n".join(re.findall(r"```python\n(.*?)```", text, re.S))
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["summary"]["episodes"] == 20 and namespace["action"].shape == (3,)


@pytest.mark.parametrize("page", sorted(p.name for p in (ROOT / "docs").glob("*.md") if "```python" in p.read_text()))
def test_the_docs_snippets_run(page, tmp_path, monkeypatch):
    """Each page's Python blocks, in order and in one namespace, in an empty folder (what they write goes
    there)."""
    text = (ROOT / "docs" / page).read_text()
    code = "\n".join(re.findall(r"```python\n(.*?)```", text, re.S))
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, page, "exec"), namespace)
    assert "env" in namespace
    namespace["env"].close()


def test_the_ledger_follows_its_schema_and_the_tried_table_is_drawn_from_it():
    entries = ledger.read(ROOT / "docs" / "ledger.jsonl")
    assert len(entries) > 40
    assert {e["verdict"] for e in entries} <= set(ledger.VERDICTS)
    shipped = [e for e in entries if e["verdict"] == "shipped"]
    assert len(shipped) >= 5
    pages = {name: (ROOT / "docs" / name).read_text() for name in ledger.TRIED_PAGES}
    assert sorted(a for areas in ledger.TRIED_PAGES.values() for a in areas) == sorted(ledger.AREAS)
    for e in entries:  # each entry on its area's page, once, and on no other
        for name, text in pages.items():
            count = text.count(f"| {e['id']} | {e['area']} |")
            assert count == (1 if e["area"] in ledger.TRIED_PAGES[name] else 0), (e["id"], name)


GOOD = {"id": "a", "date": "2026-01-02", "area": "ceiling", "what": "w", "numbers": {"x": 1.5}}
GOOD = {**GOOD, "verdict": "tried", "reason": "r"}


@pytest.mark.parametrize(
    "line, culprit",
    [
        ("[1, 2]", "JSON object"),
        ('{"id": "a"}', "missing"),
        (json.dumps({**GOOD, "date": "2026-1-2"}), "date"),
        (json.dumps({**GOOD, "area": "moon"}), "area"),
        (json.dumps({**GOOD, "numbers": {}}), "numbers"),
        (json.dumps({**GOOD, "numbers": {"x": [1]}}), "numbers.x"),
        (json.dumps({**GOOD, "verdict": "won"}), "verdict"),
        (json.dumps({**GOOD, "colour": 1}), "colour"),
        ("not json", "not JSON"),
    ],
)
def test_a_bad_ledger_line_is_one_line_naming_it(tmp_path, line, culprit):
    path = tmp_path / "ledger.jsonl"
    path.write_text(line + "\n")
    with pytest.raises(ValueError) as exc:
        ledger.read(path)
    assert "ledger.jsonl line 1" in str(exc.value) and culprit in str(exc.value) and "\n" not in str(exc.value)


def test_append_adds_a_checked_entry_and_refuses_a_repeated_id(tmp_path):
    path = tmp_path / "ledger.jsonl"
    entry = {
        "id": "a",
        "date": "2026-01-02",
        "area": "ceiling",
        "what": "w",
        "numbers": {"x": 1.5},
        "verdict": "tried",
        "reason": "r",
    }
    ledger.append(path, entry)
    ledger.append(path, {**entry, "id": "b"})
    assert [e["id"] for e in ledger.read(path)] == ["a", "b"]
    with pytest.raises(ValueError, match="used already"):
        ledger.append(path, entry)
    assert [e["id"] for e in ledger.read(path)] == ["a", "b"]


def _v2_boards() -> dict:
    """Protocol v2's best rows per draw set and cell (docs/results/benchmark_v2.json)."""
    record = json.loads((ROOT / "docs" / "results" / "benchmark_v2.json").read_text())
    assert {b["protocol"] for b in record["boards"].values()} == {"v2"}
    return {seed: board["cells"] for seed, board in record["boards"].items()}


def test_the_v2_record_is_the_v2_rows_of_the_committed_board():
    """The committed board flies every v2 row again: on each cell of both draw sets the v2 record's best row
    is the best of the board's v2 rows, with the same departures and the same mean and median episode RMS to a
    part in a million (boards flown on other processors differ in the last bits, which a saturated flight can
    carry to 1e-10: numba compiles for the host's instruction set); but for the compensated incremental
    expert, which v2's board held over four control steps and later boards fly at every step (its numbers
    differ wherever it was the best)."""
    from inversion_gym.agents.benchmark import load_protocol
    from inversion_gym.agents.suite import COMPENSATED

    def at_every_step(row: str) -> bool:
        return row.startswith(COMPENSATED + "incremental")

    v2_rows = [n for n in load_protocol("v2").non_learned if not at_every_step(n)]
    v2 = _v2_boards()
    checked = 0
    for name in ("benchmark.json", "benchmark_2.json"):
        board = json.loads((ROOT / "docs" / "results" / name).read_text())
        assert board["protocol"] != "v2"
        for c in board["cells"]:
            kept = v2[str(board["seed"])][f"{c['task']}/{c['condition']}"]
            row = c["methods"][kept["best_non_learned"]]
            if at_every_step(kept["best_non_learned"]):
                assert row["mean_episode_rms_error_deg"] != pytest.approx(kept["mean_episode_rms_error_deg"], rel=1e-6)
                continue
            assert row["departures"] == kept["departures"], (name, c["task"], c["condition"])
            for key in ("mean_episode_rms_error_deg", "median_episode_rms_error_deg"):
                assert row[key] == pytest.approx(kept[key], rel=1e-6), (name, c["task"], c["condition"], key)
            ranks = {n: (c["methods"][n]["departures"], c["methods"][n]["mean_episode_rms_error_deg"]) for n in v2_rows}
            assert min(ranks, key=ranks.get) == kept["best_non_learned"], (name, c["task"], c["condition"])
            checked += 1
    assert checked >= 45  # of 90 cells


def test_the_bounds_record_scores_against_the_v2_boards_best_rows():
    """docs/results/bounds.json compares each study with the best non-learned row of protocol v2's board of
    the same draws (benchmark_v2.json): its references are that board's, method and numbers, and the error
    budget's "both" flight is its real cell, bit for bit."""
    bounds = json.loads((ROOT / "docs" / "results" / "bounds.json").read_text())
    boards = _v2_boards()
    checked = 0
    for seed, record in bounds["oracle"].items():
        for key, cell in record["cells"].items():
            best = boards[seed][key]
            assert cell["real_best"] == best["best_non_learned"], (seed, key)
            assert cell["real_mean_episode_rms_deg"] == best["mean_episode_rms_error_deg"]
            checked += 1
    for seed, tasks in bounds["error_budget"].items():
        for task, row in tasks.items():
            best = boards[seed][f"{task}/real"]
            assert row["method"] == best["best_non_learned"], (seed, task)
            assert row["both"]["mean_episode_rms_deg"] == best["mean_episode_rms_error_deg"]
            assert row["both"]["departures"] == best["departures"]
            checked += 1
    for seed, cells in bounds["ceiling"].items():
        for key, cell in cells.items():
            best = boards[seed][key]
            assert cell["best_non_learned"] == best["best_non_learned"], (seed, key)
            assert cell["best_mean_episode_rms_deg"] == best["mean_episode_rms_error_deg"]
            checked += 1
    assert checked >= 45 + 5 + 2


def test_the_bounds_sensor_groups_fly_the_boards_real_cell_rows():
    """Each sensor group's study flies the board's best row of the task's real cell, and its noise alone never
    exceeds the whole typical set's error by more than the draws' spread allows (10 %)."""
    bounds = json.loads((ROOT / "docs" / "results" / "bounds.json").read_text())
    for seed, tasks in bounds["sensor_groups"].items():
        assert set(tasks) == set(bounds["error_budget"][seed])
        for task, row in tasks.items():
            budget = bounds["error_budget"][seed][task]
            assert row["method"] == budget["method"], (seed, task)
            for group in ("rate_gyro", "air_data", "attitude"):
                assert row[group]["median_episode_rms_deg"] <= 1.1 * budget["both"]["median_episode_rms_deg"]


def test_the_bounds_attitude_study_flies_the_boards_rows_and_less_noise_never_hurts():
    """The attitude-noise study flies the board's best row of each real cell, and its median error does not
    grow as the attitude noise falls (2 % slack for the draws)."""
    bounds = json.loads((ROOT / "docs" / "results" / "bounds.json").read_text())
    for seed, tasks in bounds["attitude_noise"].items():
        for task, row in tasks.items():
            assert row["method"] == bounds["error_budget"][seed][task]["method"], (seed, task)
            levels = sorted((v for k, v in row.items() if k != "method"), key=lambda v: -v["attitude_noise_deg"])
            medians = [v["median_episode_rms_deg"] for v in levels]
            assert all(b <= 1.02 * a for a, b in zip(medians[:-1], medians[1:], strict=True)), (seed, task, medians)
