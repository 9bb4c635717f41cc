#!/usr/bin/env python
"""Wall time of the nine Sec. V scenarios (goal: all nine under 10 s). Measures the simulations
in-process (median of repeats, numba cache warm) and `evaluate.py paper --no-figures` end to end, cold
(empty numba cache: compilation included) and warm. Writes bench/results/paper_timing.json.

    python bench/paper_timing.py
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def end_to_end(cache_dir: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, str(ROOT / "evaluate.py"), "paper", "--no-figures"],
        check=True,
        env=env,
        capture_output=True,
        cwd=ROOT,
    )
    return time.perf_counter() - start


def main() -> None:
    from inversion_gym.scenarios import paper_scenarios
    from inversion_gym.simulation import simulate_scenario

    for sc in paper_scenarios():  # compile / load the cache
        simulate_scenario(sc)
    runs = []
    for _ in range(5):
        start = time.perf_counter()
        for sc in paper_scenarios():
            simulate_scenario(sc)
        runs.append(time.perf_counter() - start)
    with tempfile.TemporaryDirectory() as cache:
        cold = end_to_end(cache)
        warm = end_to_end(cache)
    result = {
        "nine_scenarios_in_process_s_median": statistics.median(runs),
        "runs_s": runs,
        "evaluate_paper_cold_cache_s": cold,
        "evaluate_paper_warm_cache_s": warm,
        "target_s": 10.0,
    }
    out = ROOT / "bench" / "results" / "paper_timing.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
