#!/usr/bin/env python
"""Write the generated blocks of README.md and docs/*.md from their sources: the env card from ManeuverEnv's
docstring, every table of numbers from the results files (docs/results/*.json, bench/results/*.json, the
ledger docs/ledger.jsonl), each drawn by ``inversion_gym.agents.report`` (or ``.ledger``). ``--check`` writes
nothing and exits 1 if a block is stale or has no renderer (the tests run it); ``--sources`` writes nothing
and prints every results file the blocks read, one a line.

    python tools/sync_docs.py [--check] [--sources]
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from inversion_gym.agents import ledger, report
from inversion_gym.agents.benchmark import (
    best_agent,
    ceiling_per_cell,
    condition_switch_bound,
    filter_gain,
    selector_bound,
)

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
BENCH = ROOT / "bench" / "results"
LEDGER = ROOT / "docs" / "ledger.jsonl"
FILES = sorted(["README.md", *(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))])
BLOCK = re.compile(
    r"(<!-- generated: (?P<name>[\w-]+) \(tools/sync_docs.py\) -->\n)(?P<body>.*?)(<!-- end: (?P=name) -->)", re.S
)


#: The results files the blocks have read (``--sources``).
READ: set[Path] = set()


def _load(path: Path) -> dict:
    READ.add(path)
    return json.loads(path.read_text())


def _suite(name: str) -> str:
    return report.suite_table(_load(RESULTS / name), f"docs/results/{name}")


def _turbulence(prefix: str) -> str:
    runs = {
        noise: {lvl: _load(RESULTS / f"{prefix}_{lvl}_{noise}.json") for lvl in report.TURBULENCE_LEVELS}
        for noise in ("none", "typical")
    }
    return report.turbulence_table(runs, f"docs/results/{prefix}_*.json")


def _jumps(name: str) -> str:
    data = _load(RESULTS / name)
    return report.jumps_table(data["limit_points"]) + f"\n\nModel: {data['model']} (`docs/results/{name}`)."


def _benchmark() -> dict:
    return _load(RESULTS / "benchmark.json")


def _protocol() -> str:
    import yaml

    path = ROOT / "agents" / "protocols" / f"{_benchmark()['protocol']}.yml"
    READ.add(path)
    return report.protocol_table(yaml.safe_load(path.read_text()))


#: The tasks of the agents' rliable seeds tables (``docs/results/learning_seeds*_{task}.json``).
SEED_TASKS = ("phi", "theta", "p")
#: The same for the agents on the lag-compensated bases, the sequence agent among them.
COMPENSATED_SEED_TASKS = (*SEED_TASKS, "sequence")
#: The same for the agents on the attitude filter.
FILTERED_SEED_TASKS = ("phi", "theta", "sequence")


def _seeds(stem: str) -> str:
    return report.seeds_docs_table(_load(RESULTS / f"{stem}.json"), f"docs/results/{stem}.json")


def _leaderboard_tasks() -> str:
    results = _benchmark()
    blocks = [f"### {task}\n\n" + report.leaderboard_task(results, task) for task in results["aggregates"]["tasks"]]
    return "\n\n".join(blocks)


RENDER = {
    "env-card": report.env_card,
    "suite": lambda: _suite("suite.json"),
    "suite-fullroll": lambda: _suite("suite_fullroll.json"),
    "suite-fullroll-lambda1-3": lambda: _suite("suite_fullroll_lambda1-3.json"),
    "suite-full-envelope": lambda: _suite("suite_full_envelope.json"),
    "suite-full-envelope-narrowed": lambda: _suite("suite_full_envelope_narrowed.json"),
    "suite-sequence": lambda: _suite("suite_sequence.json"),
    "suite-phi-theta-beta": lambda: _suite("suite_phi_theta_beta.json"),
    "suite-p-alpha-beta": lambda: _suite("suite_p_alpha_beta.json"),
    "allocation-p-alpha-beta": lambda: _suite("allocation_p_alpha_beta.json"),
    "allocation-phi-theta-beta": lambda: _suite("allocation_phi_theta_beta.json"),
    "allocation-phi-alpha-beta": lambda: _suite("allocation_phi_alpha_beta.json"),
    "faults": lambda: report.fault_table({a: _load(RESULTS / f"faults_{a}.json") for a in ("realistic", "ideal")}),
    "paper": lambda: report.paper_table(_load(RESULTS / "paper.json")),
    "jumps": lambda: _jumps("jumps.json"),
    "jumps-gravity": lambda: _jumps("jumps_gravity.json"),
    "jumps-timing": lambda: report.jumps_timing(_load(BENCH / "jumps_timing.json")),
    "quickstart": lambda: report.quickstart(
        _load(RESULTS / "quickstart.json"), _load(RESULTS / "quickstart_training.json")
    ),
    "saturation-mpc": lambda: report.mpc_table([_load(p) for p in sorted(RESULTS.glob("mpc_*_*.json"))]),
    "saturation-mpc-narrowed": lambda: report.mpc_narrowed_table(
        _load(RESULTS / "mpc_design_offset_free_narrowed_1000000.json"),
        _load(RESULTS / "suite_full_envelope_narrowed.json"),
    ),
    "sampled-data": lambda: report.sampled_table(_load(BENCH / "sampled_data.json")),
    "speed": lambda: report.speed_table(_load(BENCH / "throughput.json")),
    "turbulence": lambda: _turbulence("turbulence"),
    "turbulence-phi-theta-beta": lambda: _turbulence("turbulence_phi_theta_beta"),
    "turbulence-p-alpha-beta": lambda: _turbulence("turbulence_p_alpha_beta"),
    "turbulence-speed": lambda: report.turbulence_speed(_load(BENCH / "throughput.json")),
    "seeds": lambda: report.seeds_docs_table(_load(RESULTS / "seeds.json"), "docs/results/seeds.json"),
    "optuna-study": lambda: report.optuna_study(_load(RESULTS / "optuna_study.json")),
    "video-timing": lambda: report.video_timing(_load(BENCH / "video_timing.json")),
    "cold-start": lambda: report.cold_start(_load(BENCH / "cold_start.json")),
    **{
        page.removesuffix(".md").replace("_", "-"): (
            lambda areas=areas: READ.add(LEDGER) or ledger.tried_table(ledger.read(LEDGER), areas)
        )
        for page, areas in ledger.TRIED_PAGES.items()
    },
    "leaderboard-headline": lambda: report.leaderboard_headline(_benchmark()),
    "leaderboard-overall": lambda: report.leaderboard_overall(_benchmark()),
    "leaderboard-goal": lambda: report.leaderboard_goal(_benchmark()),
    "leaderboard-goal-second": lambda: report.leaderboard_goal(_load(RESULTS / "benchmark_2.json"), notes=False),
    "leaderboard-tasks": _leaderboard_tasks,
    "leaderboard-commands": lambda: report.leaderboard_commands(_benchmark()),
    "leaderboard-replication": lambda: report.leaderboard_replication(
        _benchmark(), _load(RESULTS / "benchmark_2.json")
    ),
    "leaderboard-protocol": _protocol,
    "compensation": lambda: report.compensation_table(_benchmark(), _load(RESULTS / "benchmark_2.json")),
    "bounds-ceiling-cells": lambda: report.ceiling_cells_table(_benchmark(), ceiling_per_cell),
    "bounds-filter": lambda: report.filter_table(_benchmark(), _load(RESULTS / "benchmark_2.json"), filter_gain),
    "bounds-selector": lambda: report.selector_table(_benchmark(), _load(RESULTS / "benchmark_2.json"), selector_bound),
    "bounds-condition-switch": lambda: report.condition_switch_table(
        _benchmark(), _load(RESULTS / "benchmark_2.json"), condition_switch_bound, best_agent
    ),
    "learning-objective": lambda: report.learning_objective(_load(RESULTS / "learning_objective.json")),
    "planted-bias": lambda: report.planted_bias(_load(RESULTS / "planted_bias.json")),
    "specialists": lambda: report.specialists(_load(RESULTS / "specialists.json")),
    "gated": lambda: report.gated(_load(RESULTS / "gated.json")),
    "learning-runs-filtered": lambda: report.learning_runs(
        _load(RESULTS / "learning_runs_filtered.json"), "docs/results/learning_runs_filtered.json"
    ),
    "learning-runs-v5": lambda: report.learning_runs(
        _load(RESULTS / "learning_runs_v5.json"), "docs/results/learning_runs_v5.json"
    ),
    "learning-bases": lambda: report.learning_bases(_load(RESULTS / "learning_bases.json")),
    "learning-runs": lambda: report.learning_runs(_load(RESULTS / "learning_runs.json")),
    "learning-runs-compensated": lambda: report.learning_runs(
        _load(RESULTS / "learning_runs_compensated.json"), "docs/results/learning_runs_compensated.json"
    ),
    "learning-test": lambda: report.learning_test(_load(RESULTS / "learning_test.json")),
    "bounds-oracle": lambda: report.bounds_oracle(_load(RESULTS / "bounds.json")),
    "bounds-budget": lambda: report.bounds_budget(_load(RESULTS / "bounds.json")),
    "bounds-ceiling": lambda: report.bounds_ceiling(_load(RESULTS / "bounds.json")),
    "bounds-sensors": lambda: report.bounds_sensors(_load(RESULTS / "bounds.json")),
    "bounds-attitude": lambda: report.bounds_attitude(_load(RESULTS / "bounds.json")),
    **{f"learning-seeds-{task}": (lambda task=task: _seeds(f"learning_seeds_{task}")) for task in SEED_TASKS},
    **{
        f"compensated-seeds-{task}": (lambda task=task: _seeds(f"learning_seeds_compensated_{task}"))
        for task in COMPENSATED_SEED_TASKS
    },
    **{
        f"filtered-seeds-{task}": (lambda task=task: _seeds(f"learning_seeds_filtered_{task}"))
        for task in FILTERED_SEED_TASKS
    },
}


def synced(text: str) -> str:
    """``text`` with every generated block rendered anew (``KeyError`` for a block without a renderer)."""

    def block(m: re.Match) -> str:
        return m.group(1) + RENDER[m.group("name")]() + "\n" + m.group(4)

    return BLOCK.sub(block, text)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    check, sources = "--check" in argv, "--sources" in argv
    stale = []
    for name in FILES:
        path = ROOT / name
        text = path.read_text()
        try:
            new = synced(text)
        except KeyError as exc:
            print(f"{name}: the block {exc} has no renderer in tools/sync_docs.py", file=sys.stderr)
            return 1
        if new != text:
            stale.append(name)
            if not (check or sources):
                path.write_text(new)
    if sources:
        print("\n".join(sorted(str(p.relative_to(ROOT)) for p in READ)))
    if check and stale:
        print(f"stale generated blocks in {stale}; run python tools/sync_docs.py", file=sys.stderr)
        return 1
    if not (check or sources):
        print(f"rewrote {stale or 'nothing'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
