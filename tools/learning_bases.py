#!/usr/bin/env python
"""The bases a residual agent may fly on, each with a zero action (the agent's start), on the benchmark's
validation draws, scored as the benchmark scores (``agents.validation.summarise_candidate``) against each
cell's best non-learned controller: writes ``docs/results/learning_bases.json``.

    python tools/learning_bases.py [--episodes 20] [--tasks phi_alpha_beta,phi_alpha_beta_authority,...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from inversion_gym.agents.benchmark import CACHE, load_protocol, run_benchmark
from inversion_gym.agents.report import write_json
from inversion_gym.agents.suite import Method
from inversion_gym.agents.validation import summarise_candidate

ROOT = Path(__file__).resolve().parents[1]
#: The agents' interface (50 Hz steps, the total command clipped, the mismatch observed) with each base.
COMMON = {"action_repeat": 4, "clip_command": True, "observe_mismatch": True}
INCREMENTAL = {"incremental_deg": [20, 20, 20]}
BASES = {
    "hedged": ("anti_windup+governor", {"saturation": "anti_windup+governor"}),
    "incremental_hedged": (
        "incremental+anti_windup+governor (incremental_deg)",
        {**INCREMENTAL, "saturation": "anti_windup+governor"},
    ),
    "reconfigure": (
        "anti_windup+governor+attitude+reconfigure",
        {"saturation": "anti_windup+governor+attitude+reconfigure"},
    ),
    "incremental_held_hedged": (
        "incremental (held) + anti_windup+governor",
        {**INCREMENTAL, "incremental_hold": True, "saturation": "anti_windup+governor"},
    ),
    "incremental_held_reconfigure": (
        "incremental (held) + anti_windup+governor+attitude+reconfigure",
        {**INCREMENTAL, "incremental_hold": True, "saturation": "anti_windup+governor+attitude+reconfigure"},
    ),
    "incremental_held_allocation": (
        "incremental (held) + anti_windup+allocation",
        {**INCREMENTAL, "incremental_hold": True, "saturation": "anti_windup+allocation"},
    ),
}


def _zero(obs):
    return np.zeros((len(obs), 3), np.float32)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--tasks", default="phi_alpha_beta,phi_alpha_beta_authority,phi_theta_beta,p_alpha_beta")
    p.add_argument("--out", default=str(ROOT / "docs" / "results" / "learning_bases.json"))
    args = p.parse_args(argv)
    protocol = load_protocol()
    tasks = args.tasks.split(",")
    seed = int(protocol.draws["validation_seed"])
    agents = [(n, Method(n, _zero, {**COMMON, **kw}), tuple(tasks), "zero action") for n, (_, kw) in BASES.items()]
    results = run_benchmark(
        protocol, agents, tasks=tasks, episodes=args.episodes, seed=seed, ceiling=False, cache=CACHE, workers=1
    )
    bases = {}
    for name, (label, kwargs) in BASES.items():
        s = summarise_candidate(results, name, None)
        bases[name] = {
            "label": label,
            "env_kwargs": {**COMMON, **kwargs},
            "tasks": s["tasks"],
            "departures": sum(c["departures"] for c in s["cells"].values()),
            "excess_departures": s["excess_departures"],
            "cells": s["cells"],
        }
        print(name, {t: round(v["iqm"], 3) for t, v in s["tasks"].items()}, "excess", s["excess_departures"])
    record = {
        "protocol": protocol.version,
        "protocol_digest": protocol.digest,
        "code_revision": results["code_revision"],
        "seed": seed,
        "episodes": args.episodes,
        "tasks": tasks,
        "cells": len(results["cells"]),
        "bases": bases,
    }
    write_json(Path(args.out), record)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
