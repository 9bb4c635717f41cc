"""Checkpoint selection on the benchmark's validation draws, inside the training run (the recipe's ``select``).

Every ``every`` env steps, at the start (the untrained agent: with a zero-initialised residual, its base law
exactly) and at the end, ``BenchmarkSelection`` flies the live model on the validation draws of every cell of
its tasks (``protocols/v2.yml``: the draws from ``validation_seed``, ``episodes`` a cell; the test draws are
never flown here) beside the protocol's non-learned rows on the same draws (cached as the benchmark caches
them), and scores it as the benchmark does against each cell's best non-learned controller. A candidate is
*admissible* if in every cell it departs no more often than that cell's best non-learned controller and its
nominal scenario's error is within 5 % of its base law's (its env settings flown with a zero action, in the
same run). The run's ``selected_model.zip`` is the admissible candidate with the lowest mean over its
tasks of the IQM against the best non-learned (with none admissible: the fewest excess departures, then a
nominal within 5 % of the base's, then that mean); ``selection.json`` records every candidate, its
per-task IQMs and 95 % intervals, and its per-cell departures beside the best non-learned controller's;
``selection.png`` draws them against the env steps (the run's learning curve on the validation draws,
redrawn at every candidate).

The same selection over the saved checkpoints of a run made without ``select`` (``selection.checkpoints``)::

    python -m inversion_gym.agents.validation RUN_DIR [--episodes 20]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from .benchmark import CACHE, LATEST_PROTOCOL, agent_tasks, load_protocol, run_benchmark
from .errors import CLIError
from .files import write_text_atomic
from .loading import load_agent
from .report import GOAL_IQM, NOMINAL_TOLERANCE
from .selection import checkpoints
from .suite import Method, agent_method, base_method_name, zero_action

__all__ = ["base_method_name", "summarise_candidate", "validate", "learning_curve", "BenchmarkSelection", "main"]

#: The name the base law (the agent's env settings with a zero action) flies under beside a candidate.
BASE = "base (zero action)"


def summarise_candidate(results: dict, name: str, base_nominal: dict | None) -> dict:
    """A candidate's validation record from a ``run_benchmark`` record: per task its IQM against each cell's
    best non-learned controller [95 % CI], per cell its departures beside the best non-learned's and its
    nominal error beside its base's (``base_nominal``: per cell key ``task/condition``, deg), whether it is
    admissible (see the module docstring), its criterion."""
    tasks = {
        task: {"iqm": agg["vs_best_non_learned"][name]["iqm"], "iqm_ci95": agg["vs_best_non_learned"][name]["iqm_ci95"]}
        for task, agg in results["aggregates"]["tasks"].items()
        if name in agg["vs_best_non_learned"]
    }
    cells, excess, nominal_ok = {}, 0, True
    for cell in results["cells"]:
        methods = cell["methods"]
        if name not in methods:
            continue
        me, best = methods[name], methods[cell["best_non_learned"]]
        row = {
            "departures": me["departures"],
            "best_non_learned": cell["best_non_learned"],
            "best_departures": best["departures"],
            "mean_episode_rms_deg": me["mean_episode_rms_error_deg"],
            "best_mean_episode_rms_deg": best["mean_episode_rms_error_deg"],
            "nominal_rms_deg": me["nominal_rms_error_deg"],
        }
        key = f"{cell['task']}/{cell['condition']}"
        if base_nominal is not None and key in base_nominal:
            row["base_nominal_rms_deg"] = base_nominal[key]
            nominal_ok &= bool(me["nominal_rms_error_deg"] <= NOMINAL_TOLERANCE * row["base_nominal_rms_deg"])
        excess += max(me["departures"] - best["departures"], 0)
        cells[key] = row
    criterion = float(np.mean([t["iqm"] for t in tasks.values()]))
    return {
        "tasks": tasks,
        "cells": cells,
        "excess_departures": int(excess),
        "nominal_within_5_percent": bool(nominal_ok),
        "admissible": bool(excess == 0 and nominal_ok),
        "criterion": criterion,
    }


def validate(model, meta: dict, name: str, episodes: int, protocol, base_nominal: dict | None = None):
    """One candidate on the validation draws of its tasks' cells: ``(summarise_candidate``'s record, its base's
    nominal error per cell)``. The base law (the same env settings flown with a zero action, ``BASE``) flies
    beside it unless ``base_nominal`` (a previous call's, for the same settings) is given."""
    tasks = agent_tasks(protocol, meta)
    agent = agent_method(name, model, meta)
    entries = [(name, agent, tasks, "validation")]
    if base_nominal is None:
        entries.append((BASE, Method(BASE, zero_action, agent.env_kwargs), tasks, "zero action"))
    results = run_benchmark(
        protocol,
        entries,
        tasks=list(tasks),
        episodes=episodes,
        seed=int(protocol.draws["validation_seed"]),
        ceiling=False,
        cache=CACHE,
        workers=1,
        reps=200,
    )
    if base_nominal is None:
        base_nominal = {
            f"{c['task']}/{c['condition']}": c["methods"][BASE]["nominal_rms_error_deg"] for c in results["cells"]
        }
    return summarise_candidate(results, name, base_nominal), base_nominal


def learning_curve(record: dict, path: Path):
    """The run's learning curve on the validation draws (a ``selection.json`` record) as a PNG at ``path``:
    per task the IQM against each cell's best non-learned controller and its 95 % interval against the env
    steps (1 = as good, the goal's ``report.GOAL_IQM`` dashed), and below the departures beyond the cells' best; the
    selected candidate marked. Returns the figure."""
    from matplotlib.figure import Figure

    cands = sorted(record["candidates"], key=lambda c: c["steps"])
    steps = np.array([c["steps"] for c in cands], dtype=float)
    fig = Figure(figsize=(7.0, 5.0), constrained_layout=True)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    for task in cands[0]["tasks"] if cands else ():
        iqm = np.array([c["tasks"][task]["iqm"] for c in cands])
        lo, hi = (np.array([c["tasks"][task]["iqm_ci95"][i] for c in cands]) for i in (0, 1))
        (line,) = top.plot(steps, iqm, marker="o", label=task)
        top.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2)
    top.axhline(1.0, color="k", lw=0.8)
    top.axhline(GOAL_IQM, color="k", lw=0.8, ls="--", label=f"goal {GOAL_IQM:g}")
    chosen = record.get("selected_steps")
    if chosen is not None:
        top.axvline(chosen, color="0.5", lw=0.8, ls=":", label="selected")
    top.set_ylabel("IQM vs best non-learned")
    top.set_title(f"validation draws: {record['episodes']} a cell from seed {record['validation_seed']:,}")
    top.legend(fontsize=8)
    bottom.step(steps, [c["excess_departures"] for c in cands], where="post", marker="o")
    bottom.set_ylabel("excess departures")
    bottom.set_xlabel("env steps")
    fig.savefig(path, dpi=100)
    return fig


def _rank(summary: dict) -> tuple:
    """Admissible first; then the fewest excess departures, the nominal check passed, the lowest criterion."""
    return (
        not summary["admissible"],
        summary["excess_departures"],
        not summary["nominal_within_5_percent"],
        summary["criterion"],
    )


class BenchmarkSelection(BaseCallback):
    """The in-run selection (see the module docstring): ``every`` env steps (0: only at the start and the
    end), on ``episodes`` validation draws a cell of the agent's benchmark tasks."""

    def __init__(
        self, run_dir: Path, meta: dict, every: int, episodes: int, protocol: str = LATEST_PROTOCOL, verbose: int = 0
    ):
        super().__init__(verbose)
        self.run_dir = Path(run_dir)
        self.meta = meta
        self.every = int(every)
        self.episodes = int(episodes)
        self.protocol = load_protocol(protocol)
        self.tasks = agent_tasks(self.protocol, meta)
        self.base = base_method_name(meta.get("env_kwargs") or {})
        self.candidates: list[dict] = []
        self.best: dict | None = None
        self._base_nominal: dict | None = None  # the base's, flown at the first evaluation
        self._next = 0

    def _evaluate(self) -> None:
        steps = int(self.model.num_timesteps)
        if self.candidates and self.candidates[-1]["steps"] == steps:
            return
        found, self._base_nominal = validate(
            self.model, self.meta, f"candidate_{steps}_steps", self.episodes, self.protocol, self._base_nominal
        )
        summary = {"steps": steps, **found}
        self.candidates.append(summary)
        if self.best is None or _rank(summary) < _rank(self.best):
            self.best = summary
            self.model.save(self.run_dir / "selected_model.zip")
        self._write()
        if self.verbose:
            per = ", ".join(f"{t} {v['iqm']:.3f}" for t, v in summary["tasks"].items())
            print(
                f"validation at {steps} steps: IQM vs best non-learned {per}; excess departures "
                f"{summary['excess_departures']}; nominal within 5 %: {summary['nominal_within_5_percent']}"
                f"{' (selected)' if self.best is summary else ''}"
            )

    def _write(self) -> None:
        record = {
            "protocol": self.protocol.version,
            "protocol_digest": self.protocol.digest,
            "validation_seed": int(self.protocol.draws["validation_seed"]),
            "episodes": self.episodes,
            "tasks": list(self.tasks),
            "base": self.base,
            "selected_steps": self.best["steps"] if self.best else None,
            "selected_admissible": bool(self.best and self.best["admissible"]),
            "candidates": self.candidates,
        }
        write_text_atomic(self.run_dir / "selection.json", json.dumps(record, indent=2))
        learning_curve(record, self.run_dir / "selection.png")

    def _on_training_start(self) -> None:
        self._evaluate()
        self._next = int(self.model.num_timesteps) + self.every if self.every > 0 else None

    def _on_step(self) -> bool:
        if self._next is not None and self.model.num_timesteps >= self._next:
            self._evaluate()
            self._next += self.every
        return True

    def _on_training_end(self) -> None:
        self._evaluate()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m inversion_gym.agents.validation",
        description="Select a run's checkpoint on the benchmark's validation draws (selected_model.zip, "
        "selection.json).",
    )
    p.add_argument("run_dir")
    p.add_argument("--episodes", type=int, default=20, help="validation draws a cell (default 20)")
    args = p.parse_args(argv)
    try:
        protocol = load_protocol()
        run = Path(args.run_dir)
        candidates, best, base_nominal = [], None, None
        for path in checkpoints(run):
            model, meta = load_agent(path)
            summary = {"checkpoint": path.name, "steps": int(model.num_timesteps)}
            found, base_nominal = validate(model, meta, path.stem, args.episodes, protocol, base_nominal)
            summary.update(found)
            candidates.append(summary)
            per = ", ".join(f"{t} {v['iqm']:.3f}" for t, v in summary["tasks"].items())
            print(f"{path.name}: IQM vs best non-learned {per}; excess departures {summary['excess_departures']}")
            if best is None or _rank(summary) < _rank(best):
                best = summary
    except (CLIError, ValueError) as exc:
        print(f"validation: error: {exc}", file=sys.stderr)
        return 2
    record = {
        "protocol": protocol.version,
        "protocol_digest": protocol.digest,
        "validation_seed": int(protocol.draws["validation_seed"]),
        "episodes": args.episodes,
        "base": base_method_name(meta.get("env_kwargs") or {}),
        "selected": best["checkpoint"],
        "selected_steps": best["steps"],
        "selected_admissible": best["admissible"],
        "candidates": candidates,
    }
    write_text_atomic(run / "selection.json", json.dumps(record, indent=2))
    learning_curve(record, run / "selection.png")
    shutil.copy(run / best["checkpoint"], run / "selected_model.zip")
    print(f"selected {best['checkpoint']} (admissible: {best['admissible']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
