#!/usr/bin/env python
"""Collect training runs' validation records (each run's ``selection.json``, written by the in-run selection
or by ``python -m inversion_gym.agents.validation RUN_DIR``) into ``docs/results/learning_runs.json``.

    python tools/learning_runs.py NAME=RUN_DIR [NAME=RUN_DIR ...] [--out PATH]

NAME is the recipe and seed a run was made with (``sac_incremental_reconfigure_phi_alpha_beta/seed1``); a
NAME ending in ``seedN`` is refused where the run's ``args.yml`` records another training seed.
Where a run has its start among its candidates (step 0: with a zero-initialised residual, its base law), each
candidate also gets ``nominal_within_5_percent_of_start``: its nominal error within 5 % of the start's in
every cell.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import yaml
from inversion_gym.agents.report import NOMINAL_TOLERANCE, write_json

ROOT = Path(__file__).resolve().parents[1]


def _training_seed(folder: Path) -> int | None:
    """The seed a run was trained with, from its ``args.yml`` (train.py's record of its flags), if it has one:
    a run's folder number (``_N``) counts runs, not seeds."""
    args = folder / "args.yml"
    if not args.is_file():
        return None
    seed = yaml.safe_load(args.read_text()).get("seed")
    return None if seed is None else int(seed)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="NAME=RUN_DIR")
    p.add_argument("--out", default=str(ROOT / "docs" / "results" / "learning_runs.json"))
    args = p.parse_args(argv)
    runs, seeds, episodes = [], set(), set()
    for item in args.runs:
        name, _, folder = item.partition("=")
        if not folder:
            p.error(f"{item!r}: give NAME=RUN_DIR")
        trained = _training_seed(Path(folder))
        named = re.search(r"seed(\d+)$", name)
        if named and trained is not None and int(named.group(1)) != trained:
            p.error(f"{item!r}: the run in {folder} was trained with seed {trained}, not {named.group(1)}")
        record = json.loads((Path(folder) / "selection.json").read_text())
        config = (Path(folder) / "config.yml").read_text() if (Path(folder) / "config.yml").is_file() else ""
        start = next((c for c in record["candidates"] if c["steps"] == 0), None)
        for c in record["candidates"]:
            c["nominal_within_5_percent_of_start"] = (
                None
                if start is None
                else all(
                    cell["nominal_rms_deg"] <= NOMINAL_TOLERANCE * start["cells"][key]["nominal_rms_deg"]
                    for key, cell in c["cells"].items()
                )
            )
        seeds.add(record["validation_seed"])
        episodes.add(record["episodes"])
        runs.append(
            {
                "name": name,
                "selected_steps": record["selected_steps"],
                "selected_admissible": record["selected_admissible"],
                "candidates": record["candidates"],
                "config": config,
            }
        )
    if len(seeds) != 1 or len(episodes) != 1:
        p.error(f"the runs were validated on different draws: seeds {sorted(seeds)}, episodes {sorted(episodes)}")
    write_json(Path(args.out), {"seed": seeds.pop(), "episodes": episodes.pop(), "runs": runs})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
