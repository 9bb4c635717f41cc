#!/usr/bin/env python
"""Condense benchmark records (``evaluate.py benchmark --json``) of agents on the test draws and on a second
set into ``docs/results/learning_test.json``: per task and agent, the IQM against each cell's best
non-learned controller [95 % CI], the departures beside the cells' best non-learned controllers', the
departures beyond them and the cells with a higher mean episode RMS.

    python tools/learning_test.py TEST.json SECOND.json [--out PATH]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from inversion_gym.agents.report import worse_than_best, write_json

ROOT = Path(__file__).resolve().parents[1]


def condense(record: dict) -> dict:
    agents = [n for n, m in record["methods"].items() if m["kind"] == "agent"]
    tasks = {}
    for task, agg in record["aggregates"]["tasks"].items():
        cells = [c for c in record["cells"] if c["task"] == task]
        best = sum(c["methods"][c["best_non_learned"]]["departures"] for c in cells)
        rows = {}
        for name in agents:
            mine = [(c["methods"][name], c["methods"][c["best_non_learned"]]) for c in cells]
            rows[name] = {
                "iqm": agg["vs_best_non_learned"][name]["iqm"],
                "iqm_ci95": agg["vs_best_non_learned"][name]["iqm_ci95"],
                "departures": sum(m["departures"] for m, _ in mine),
                "departures_beyond_best": sum(max(m["departures"] - b["departures"], 0) for m, b in mine),
                "cells_higher_mean_rms": sum(worse_than_best(c, name, "mean_episode_rms_error_deg") for c in cells),
                "cells": len(cells),
            }
        tasks[task] = {"best_non_learned_departures": best, "draws": 100 * len(cells), "agents": rows}
    return {
        "seed": record["seed"],
        "episodes": record["episodes"],
        "code_revision": record["code_revision"],
        "tasks": tasks,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("test")
    p.add_argument("second")
    p.add_argument("--out", default=str(ROOT / "docs" / "results" / "learning_test.json"))
    args = p.parse_args(argv)
    sets = [condense(json.loads(Path(f).read_text())) for f in (args.test, args.second)]
    write_json(Path(args.out), {"sets": sets})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
