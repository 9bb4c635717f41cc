#!/usr/bin/env python
"""The cold start: wall time from a fresh interpreter to the first ``gym.make``, ``reset`` and ``step`` of
``InversionGym/PhiAlphaBeta-v0`` (goal: 10 s), and of the main job ``evaluate.py paper`` (goal: 60 s), each
with an empty numba cache (a fresh install) and with the cache it left (warm), in fresh processes measured
in one run. A fresh install's env flies interpreted while a background process compiles its kernels
(``jit.Tiered``): the output gives the interpreted steps' cost and when the compiled kernels take over, and,
as the reference, the first step of a process that compiles them itself
(``INVERSION_GYM_BACKGROUND_COMPILE=0``). Medians of repeats. Writes bench/results/cold_start.json.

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
from inversion_gym.envs import kernel
t1 = time.perf_counter()
env = gym.make("InversionGym/PhiAlphaBeta-v0")
t2 = time.perf_counter()
env.reset(seed=0)
t3 = time.perf_counter()
env.step(env.action_space.sample())
t4 = time.perf_counter()
for _ in range(50):
    env.step(env.action_space.sample())
t5 = time.perf_counter()
background = kernel.BACKGROUND._process
if background is not None:
    background.wait()
t6 = time.perf_counter()
env.step(env.action_space.sample())
t7 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2, t4 - t3, (t5 - t4) / 50 * 1e3, t6 - t0, t7 - t6, background is not None)
"""
KEYS = ("import_s", "make_s", "reset_s", "step_s", "next_steps_ms", "compiled_after_s", "first_compiled_step_s")


def first_step(cache: str, background: bool = True) -> dict:
    """One fresh process: its first make, reset and step, the 50 steps after (ms each), when the kernels it
    flies are compiled (the background compile's end, from the interpreter's start) and the step after."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "INVERSION_GYM_BACKGROUND_COMPILE": "1" if background else "0"}
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", FIRST_STEP], env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    *values, started = out.stdout.split()
    row = dict(zip(KEYS, (float(v) for v in values), strict=True))
    first = row["import_s"] + row["make_s"] + row["reset_s"] + row["step_s"]
    return {"first_step_s": first, "wall_s": wall, **row, "background_started": started == "True"}


def main_job(cache: str, out_dir: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    start = time.perf_counter()
    command = [sys.executable, str(ROOT / "evaluate.py"), "paper", "--out", out_dir]
    subprocess.run(command, env=env, capture_output=True, text=True, check=True, cwd=out_dir)
    return time.perf_counter() - start


def median_of(rows: list[dict]) -> dict:
    return {
        k: statistics.median(r[k] for r in rows) if k != "background_started" else all(r[k] for r in rows)
        for k in rows[0]
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    cold, warm, inline, job_cold, job_warm = [], [], [], [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(first_step(cache))
            warm.append(first_step(cache))
        with tempfile.TemporaryDirectory() as cache:  # the reference: compiled in the process itself
            inline.append(first_step(cache, background=False))
        with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
            job_cold.append(main_job(cache, out))
            job_warm.append(main_job(cache, out))
    result = {
        "first_step_cold": median_of(cold),
        "first_step_warm": median_of(warm),
        "first_step_cold_inline": median_of(inline),
        "main_job_cold_s": statistics.median(job_cold),
        "main_job_warm_s": statistics.median(job_warm),
        "goals": {"first_step_cold_s": 10.0, "main_job_cold_s": 60.0},
        "repeats": args.repeats,
        "cpus": os.cpu_count(),
        "load_average_at_end": list(os.getloadavg()),
    }
    c, w, i = result["first_step_cold"], result["first_step_warm"], result["first_step_cold_inline"]
    result["cold_over_warm_first_step"] = c["first_step_s"] / w["first_step_s"]
    result["inline_over_cold_first_step"] = i["first_step_s"] / c["first_step_s"]
    out = ROOT / "bench" / "results" / "cold_start.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(
        f"first make/reset/step: cold {c['first_step_s']:.1f} s (import {c['import_s']:.1f}, make {c['make_s']:.1f}, "
        f"reset {c['reset_s']:.1f}, step {c['step_s']:.1f}; then {c['next_steps_ms']:.1f} ms a step interpreted, "
        f"compiled after {c['compiled_after_s']:.1f} s), warm {w['first_step_s']:.1f} s, compiled in the process "
        f"{i['first_step_s']:.1f} s; main job: cold {result['main_job_cold_s']:.1f} s, warm "
        f"{result['main_job_warm_s']:.1f} s; written to {out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
