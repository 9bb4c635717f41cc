#!/usr/bin/env python
"""The cold start: wall time from a fresh interpreter to the first ``gym.make``, ``reset`` and ``step`` of
``InversionGym/PhiAlphaBeta-v0`` (goal: 10 s), and of the main job ``evaluate.py paper`` (goal: 60 s), each
with an empty numba cache (a fresh install) and with the cache it left (warm), in fresh processes measured
in one run. Medians of repeats; the breakdown says where the cold start goes. Writes
bench/results/cold_start.json.

    python bench/cold_start.py [--repeats 2]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIRST_STEP = """
import time
t0 = time.perf_counter()
import gymnasium as gym
import inversion_gym
t1 = time.perf_counter()
env = gym.make("InversionGym/PhiAlphaBeta-v0")
t2 = time.perf_counter()
env.reset(seed=0)
t3 = time.perf_counter()
env.step(env.action_space.sample())
t4 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2, t4 - t3)
"""


def first_step(cache: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", FIRST_STEP], env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    imports, make, reset, step = (float(v) for v in out.stdout.split())
    return {"wall_s": wall, "import_s": imports, "make_s": make, "reset_s": reset, "step_s": step}


def main_job(cache: str, out_dir: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    start = time.perf_counter()
    command = [sys.executable, str(ROOT / "evaluate.py"), "paper", "--out", out_dir]
    subprocess.run(command, env=env, capture_output=True, text=True, check=True, cwd=out_dir)
    return time.perf_counter() - start


def median_of(rows: list[dict]) -> dict:
    return {k: statistics.median(r[k] for r in rows) for k in rows[0]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    cold, warm, job_cold, job_warm = [], [], [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
            cold.append(first_step(cache))
            warm.append(first_step(cache))
        with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
            job_cold.append(main_job(cache, out))
            job_warm.append(main_job(cache, out))
    result = {
        "first_step_cold": median_of(cold),
        "first_step_warm": median_of(warm),
        "main_job_cold_s": statistics.median(job_cold),
        "main_job_warm_s": statistics.median(job_warm),
        "goals": {"first_step_cold_s": 10.0, "main_job_cold_s": 60.0},
        "repeats": args.repeats,
        "cpus": os.cpu_count(),
        "load_average_at_end": list(os.getloadavg()),
    }
    result["cold_over_warm_first_step"] = result["first_step_cold"]["wall_s"] / result["first_step_warm"]["wall_s"]
    out = ROOT / "bench" / "results" / "cold_start.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    c, w = result["first_step_cold"], result["first_step_warm"]
    print(
        f"first make/reset/step: cold {c['wall_s']:.1f} s (import {c['import_s']:.1f}, make {c['make_s']:.1f}, "
        f"reset {c['reset_s']:.1f}, step {c['step_s']:.1f}), warm {w['wall_s']:.1f} s; main job: cold "
        f"{result['main_job_cold_s']:.1f} s, warm {result['main_job_warm_s']:.1f} s; written to {out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
