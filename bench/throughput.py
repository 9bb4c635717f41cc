#!/usr/bin/env python
"""Step-time and batched-throughput benchmark (issue targets: one env step <= 0.5x Pendulum-v1's,
batched >= 2,000,000 env-steps/s at N = 4096). Writes bench/results/throughput.json.

    python bench/throughput.py [--repeats 15] [--out bench/results/throughput.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np

import inversion_gym  # noqa: F401  (registers the ids)


def single_step_us(env_id: str, steps: int, **kwargs) -> float:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, np.float32)
    for _ in range(100):
        env.step(action)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(action)  # neither env ends within `steps` (Pendulum truncates at 200 only via TimeLimit)
    return (time.perf_counter() - start) / steps * 1e6


def batched_rate(n: int, seconds: float) -> float:
    venv = gym.make_vec("InversionGym/Maneuver-v0", num_envs=n, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    actions = np.zeros((n, 3), np.float32)
    venv.step(actions)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        venv.step(actions)
        steps += 1
    return steps * n / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "throughput.json"))
    args = parser.parse_args()

    ours, pend = [], []
    for _ in range(args.repeats):  # interleaved, so that drift of the machine hits both alike
        pend.append(single_step_us("Pendulum-v1", 150, max_episode_steps=10**6))
        ours.append(single_step_us("InversionGym/Maneuver-v0", 1500))
    result = {
        "machine": {
            "cpu_count": os.cpu_count(),
            "numba_threads": numba.get_num_threads(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "gymnasium": gym.__version__,
        },
        "single_env": {
            "inversion_gym_step_us_median": statistics.median(ours),
            "pendulum_v1_step_us_median": statistics.median(pend),
            "ratio_median": statistics.median(ours) / statistics.median(pend),
            "target_ratio": 0.5,
            "repeats": args.repeats,
            "note": "gym.make for both (OrderEnforcing + PassiveEnvChecker); ours: residual mode, zero action, "
            "inversion baseline at 200 Hz, one RK4 substep",
        },
        "batched_env_steps_per_s": {},
    }
    for n in (1, 64, 1024, 4096):
        rates = [batched_rate(n, 1.0) for _ in range(5)]
        result["batched_env_steps_per_s"][str(n)] = {"median": statistics.median(rates), "runs": rates}
    result["batched_target_at_4096"] = 2_000_000
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    s = result["single_env"]
    print(
        f"single env step: {s['inversion_gym_step_us_median']:.2f} us; Pendulum-v1: "
        f"{s['pendulum_v1_step_us_median']:.2f} us; ratio {s['ratio_median']:.3f} (target <= 0.5)"
    )
    for n, r in result["batched_env_steps_per_s"].items():
        print(f"batched N = {n:>4}: {r['median']:,.0f} env-steps/s")
    print(f"written to {out}")


if __name__ == "__main__":
    main()
