"""Where the combined law departs as often as the paper's law under a fault: the departing draws.

For each fault of the fault table, flies the paper's law and the combined law (anti-windup + governor) on
the suite's held-out draws and records every departure: the draw, when and why it ended, the largest
surface deflections of the flight against the position limits (a flight whose surfaces never reach them
is one where the saturation-aware law is the paper's law), and the tracking error at the departure::

    python bench/fault_ties.py [--actuators ideal] [--episodes 50] [--out bench/results/fault_ties_ideal.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

FAULTS = (
    None,
    "stuck:aileron:2",
    "stuck:rudder:2:0.05",
    "loss_of_effectiveness:aileron:1:0.5",
    "loss_of_effectiveness:elevator:1:0.3",
    "floating:rudder:2",
    "floating:elevator:2",
)
LAWS = ("inversion", "anti_windup+governor")


def departures(law: str, fault: str | None, settings: dict, seeds: list[int]) -> list[dict]:
    """Every departure of ``law`` under ``fault`` on ``seeds``, with its flight's trace summarised."""
    from inversion_gym.agents.suite import baseline_method, run_method

    method, options = baseline_method(law), ({"fault": fault} if fault else None)
    rows = []
    for i, r in enumerate(run_method(method, settings, seeds, options=options)):
        if r.termination == "time_limit":
            continue
        flown = run_method(method, settings, [seeds[i]], options=options, trace=0)[0].trace
        rows.append(
            {
                "seed": seeds[i],
                "termination": r.termination,
                "t_s": float(flown["t"][-1]),
                "max_abs_u_deg": np.degrees(np.abs(flown["u"]).max(axis=0)).round(3).tolist(),
                "abs_error_at_end_deg": np.degrees(np.abs(flown["err"][-1])).round(4).tolist(),
            }
        )
    return rows


def main(argv=None) -> None:
    from inversion_gym.envs import EnvConfig

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--actuators", default="ideal", choices=("ideal", "realistic"))
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    settings = {"task": "phi_alpha_beta", "uncertainty": "uniform", "spread": 0.3, "actuators": args.actuators}
    seeds = list(range(args.seed, args.seed + args.episodes))
    result = {
        "settings": {**settings, "episodes": args.episodes, "seed": args.seed},
        "position_limits_deg": list(EnvConfig().position_limits_deg),
        "faults": {str(f or "none"): {law: departures(law, f, settings, seeds) for law in LAWS} for f in FAULTS},
    }
    out = Path(args.out or f"bench/results/fault_ties_{args.actuators}.json")
    out.write_text(json.dumps(result, indent=1))
    for fault, laws in result["faults"].items():
        print(fault, {law: [(d["seed"], d["termination"]) for d in rows] for law, rows in laws.items()})


if __name__ == "__main__":
    main()
