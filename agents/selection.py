"""Checkpoint selection on validation draws (seeds apart from training's and from the reported test draws).

``select_checkpoint(run_dir)`` flies every checkpoint of a run (``pretrained.zip``, ``rl_model_*_steps.zip``,
``best_model.zip``) and its ``baseline`` law on the validation draws of the run's own task and envelope, and
picks the lowest ``metric`` (pooled RMS error, or the mean episode RMS) among those that are ``admissible``:
no more departures than the baseline law and a nominal RMS within 5 % of its; a checkpoint that flies the
baseline exactly (saved while the actor was held at zero) is not an agent and is left out. With
``disturbed`` every checkpoint also flies the same draws under moderate turbulence with typical sensors,
and is kept only if there it has no more departures than the paper's law and a lower pooled error. With no
admissible checkpoint the lowest overall is picked, and the record says so. The record is written as the
run's ``selection.json``::

    python -m inversion_gym.agents.selection RUN_DIR [--episodes 50] [--seed 950000] [--baseline NAME]
        [--metric {rms,mean_episode_rms}] [--disturbed] [--copy-to PATH]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from pathlib import Path

import gymnasium as gym

from .errors import CLIError
from .files import write_text_atomic
from .loading import load_agent
from .report import NOMINAL_TOLERANCE
from .seeds import VALIDATION_SEED
from .suite import agent_method, baseline_method, evaluate_method

__all__ = ["admissible", "checkpoints", "select_checkpoint", "METRICS"]

METRICS = ("rms", "mean_episode_rms")


def _scores(method, kwargs, seeds) -> dict:
    res, _ = evaluate_method(method, kwargs, seeds)
    return {
        "rms": res["rms_error_deg"],
        "mean_episode_rms": res["mean_episode_rms_error_deg"],
        "departures": res["departures"],
        "nominal_rms": res["nominal_rms_error_deg"],
    }


def admissible(row: dict, base: dict, disturbed: dict | None = None, paper_disturbed: dict | None = None) -> bool:
    """May a checkpoint with validation ``row`` be picked against the baseline's ``base``? Not if it flies the
    baseline exactly (its actor was still at zero), has more departures or a nominal error above 1.05x; with
    the disturbed rows, not if under them it departs more often than the paper's law or is not below it."""
    if row == base:
        return False
    if paper_disturbed is not None:
        if disturbed["departures"] > paper_disturbed["departures"] or not disturbed["rms"] < paper_disturbed["rms"]:
            return False
    return row["departures"] <= base["departures"] and row["nominal_rms"] <= NOMINAL_TOLERANCE * base["nominal_rms"]


def checkpoints(run_dir: str | Path) -> list[Path]:
    """A run's checkpoints in the order they were saved: the cloned actor, the step-numbered ones, the best."""
    run = Path(run_dir)
    found = [q for q in (run / "pretrained.zip",) if q.is_file()]
    found += sorted(run.glob("rl_model_*_steps.zip"), key=lambda q: int(re.findall(r"\d+", q.name)[0]))
    found += [q for q in (run / "best_model.zip",) if q.is_file()]
    if not found:
        raise CLIError(f"{run}: no checkpoint (pretrained.zip, rl_model_*_steps.zip, best_model.zip)")
    return found


def select_checkpoint(
    run_dir: str | Path,
    episodes: int = 50,
    seed: int = VALIDATION_SEED,
    baseline: str = "inversion",
    metric: str = "rms",
    disturbed: bool = False,
    report=print,
) -> dict:
    """The selection record of a run (see the module docstring), also written as its ``selection.json``;
    ``report(text)`` hears each checkpoint's line."""
    if metric not in METRICS:
        raise CLIError(f"unknown metric {metric!r}; valid choices are {list(METRICS)}")
    run = Path(run_dir)
    ckpts = checkpoints(run)
    seeds = [seed + i for i in range(episodes)]
    meta = load_agent(ckpts[0])[1]
    trained_on = meta.get("env_kwargs") or {}  # the run's task and maneuver envelope
    env_id = meta.get("env_id")
    id_task = gym.spec(env_id).kwargs.get("task") if env_id in gym.registry else None
    kwargs = {
        "task": trained_on.get("task") or id_task or "phi_alpha_beta",
        "uncertainty": "uniform",
        "spread": 0.3,
        "actuators": "realistic",
        "envelope": trained_on.get("envelope"),
    }
    kwargs = {k: v for k, v in kwargs.items() if v is not None}
    disturbed_kwargs = {**kwargs, "turbulence": "moderate", "sensor_noise": "typical"}
    base = _scores(baseline_method(baseline), kwargs, seeds)
    rows = {baseline: base}  # the baseline law's row, under its own name
    paper_disturbed = _scores(baseline_method("inversion"), disturbed_kwargs, seeds) if disturbed else None
    rows_disturbed = {"inversion (the paper's law)": paper_disturbed} if disturbed else {}
    names = [ck.name for ck in ckpts]
    for ck in ckpts:
        model, meta = load_agent(ck)
        r = rows[ck.name] = _scores(agent_method(ck.stem, model, meta), kwargs, seeds)
        line = (
            f"{ck.name:32s} rms {r['rms']:.4g} (base {base['rms']:.4g})  mean episode {r['mean_episode_rms']:.4g} "
            f"(base {base['mean_episode_rms']:.4g})  departures {r['departures']} "
            f"(base {base['departures']})  nominal {r['nominal_rms']:.4f} (base {base['nominal_rms']:.4f})"
        )
        if disturbed:
            d = rows_disturbed[ck.name] = _scores(agent_method(ck.stem, model, meta), disturbed_kwargs, seeds)
            line += (
                f"  disturbed: rms {d['rms']:.4g} departures {d['departures']} (paper's law "
                f"{paper_disturbed['rms']:.4g}, {paper_disturbed['departures']})"
            )
        report(line)
    ok = [k for k in names if admissible(rows[k], base, rows_disturbed.get(k), paper_disturbed)]
    best = min(ok or names, key=lambda k: rows[k][metric])
    record = {
        "baseline": baseline,
        "metric": metric,
        "validation_seed": seed,
        "episodes": episodes,
        "settings": kwargs,
        "rows": rows,
        "disturbed": {"settings": disturbed_kwargs, "rows": rows_disturbed} if disturbed else None,
        "selected": best,
        "selected_meets_constraints": bool(ok),
    }
    write_text_atomic(run / "selection.json", json.dumps(record, indent=2))
    return record


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m inversion_gym.agents.selection",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run_dir")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=VALIDATION_SEED)
    p.add_argument("--copy-to", default=None)
    p.add_argument("--baseline", default="inversion", help="the law whose departures and nominal error bound the pick")
    p.add_argument("--metric", default="rms", choices=METRICS, help="what the pick minimises")
    p.add_argument("--disturbed", action="store_true", help="also require it under turbulence and sensor noise")
    args = p.parse_args(argv)
    try:
        record = select_checkpoint(args.run_dir, args.episodes, args.seed, args.baseline, args.metric, args.disturbed)
    except (CLIError, ValueError) as exc:
        print(f"selection: error: {exc}", file=sys.stderr)
        return 2
    print(f"selected {record['selected']} (meets the constraints: {record['selected_meets_constraints']})")
    if args.copy_to:
        shutil.copy(Path(args.run_dir) / record["selected"], args.copy_to)
        print(f"copied to {args.copy_to}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
