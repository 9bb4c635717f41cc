#!/usr/bin/env python
"""Soak test (not in CI): fuzzed episodes for a number of env steps; counts terminations by reason,
non-finite values (must be 0) and exceptions (must be 0). Writes bench/results/soak.json.

    python bench/soak.py [--steps 100000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import math
import time
import traceback
from collections import Counter
from pathlib import Path

import numpy as np

from inversion_gym import TASKS
from inversion_gym.envs import ManeuverEnv

EXTREMES = np.array([-1e300, -1e6, -1.0, 0.0, 1.0, 1e6, 1e300])


def random_config(rng: np.random.Generator) -> tuple[dict, dict]:
    cfg = {
        "task": str(rng.choice(TASKS)),
        "uncertainty": str(rng.choice(["none", "paper", "uniform"])),
        "spread": float(rng.uniform(0, 0.5)),
        "actuators": str(rng.choice(["ideal", "realistic"])),
        "action_mode": str(rng.choice(["residual", "direct"])),
        "delay_steps": int(rng.integers(0, 4)),
        "action_repeat": int(rng.integers(1, 5)),
        "residual_scale_deg": float(rng.uniform(0, 30)),
        "clip_command": bool(rng.integers(0, 2)),
    }
    options = {}
    if rng.random() < 0.3:
        kind = str(rng.choice(["stuck", "loss_of_effectiveness", "floating"]))
        surface = str(rng.choice(["aileron", "rudder", "elevator"]))
        value = float(rng.uniform(0, 1)) if kind == "loss_of_effectiveness" else float(rng.uniform(-0.4, 0.4))
        options["fault"] = f"{kind}:{surface}:{rng.uniform(0, 4):.3f}:{value}"
    return cfg, options


def random_action(rng: np.random.Generator) -> np.ndarray:
    if rng.random() < 0.2:
        return rng.choice(EXTREMES, size=3)
    return rng.uniform(-2, 2, size=3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "soak.json"))
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    reasons, exceptions, non_finite, episodes, steps = Counter(), [], 0, 0, 0
    start = time.perf_counter()
    while steps < args.steps:
        cfg, options = random_config(rng)
        try:
            env = ManeuverEnv(**cfg)
            obs, _ = env.reset(seed=int(rng.integers(2**31)), options=options)
            episodes += 1
            non_finite += int(not np.all(np.isfinite(obs)))
            while steps < args.steps:
                obs, r, term, trunc, info = env.step(random_action(rng))
                steps += 1
                non_finite += int(not np.all(np.isfinite(obs))) + int(not math.isfinite(r))
                if term or trunc:
                    reasons[info["termination"]] += 1
                    break
        except Exception:  # counted, not hidden
            exceptions.append(traceback.format_exc(limit=3))
            steps += 1
    result = {
        "steps": steps,
        "episodes": episodes,
        "terminations": dict(reasons),
        "non_finite": non_finite,
        "exceptions": len(exceptions),
        "exception_samples": exceptions[:3],
        "seconds": round(time.perf_counter() - start, 2),
        "seed": args.seed,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "exception_samples"}, indent=2))
    print(f"written to {out}")


if __name__ == "__main__":
    main()
