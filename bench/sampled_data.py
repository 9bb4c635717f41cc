#!/usr/bin/env python
"""The sampled-data inversion baseline (zero residual) on the three nominal paper scenarios at several
inversion rates, against the continuous-time law. Writes bench/results/sampled_data.json and a
markdown table.

    python bench/sampled_data.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from inversion_gym.envs import ManeuverEnv
from inversion_gym.scenarios import PAPER_TASK_ORDER, scenario
from inversion_gym.simulation import simulate_scenario

TASKS = PAPER_TASK_ORDER
RATES_HZ = (1000, 400, 200, 100, 50)


def run_env(task: str, control_dt: float, action_repeat: int = 1) -> dict:
    env = ManeuverEnv(task=task, control_dt=control_dt, action_repeat=action_repeat)
    env.reset(options={"scenario": "nominal"})
    errs = []
    while True:
        _, _, term, trunc, info = env.step(np.zeros(3, np.float32))
        errs.append(info["tracking_error_deg"])
        if term or trunc:
            break
    return {"max_abs_error": np.abs(np.array(errs)).max(axis=0).round(4).tolist(), "end": info["termination"]}


def main() -> None:
    rows = {}
    for task in TASKS:
        res = simulate_scenario(scenario(task))
        err = np.degrees(np.abs(res.output_error)).max(axis=0)
        rows[task] = {"continuous": err.round(4).tolist()}
        for hz in RATES_HZ:
            rows[task][f"{hz} Hz"] = run_env(task, 1.0 / hz)
        rows[task]["200 Hz, agent 50 Hz"] = run_env(task, 1.0 / 200, action_repeat=4)
    out = Path(__file__).parent / "results" / "sampled_data.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2))
    cols = ["continuous"] + [f"{hz} Hz" for hz in RATES_HZ]
    print("max |error| over 8 s (deg; slot 0 of p_alpha_beta is p - p_c in deg/s)\n")
    print("| task | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    for task in TASKS:
        cells = [str(tuple(rows[task]["continuous"]))]
        cells += [str(tuple(rows[task][c]["max_abs_error"])) for c in cols[1:]]
        print(f"| {task} | " + " | ".join(cells) + " |")
    print(f"\nwritten to {out}")


if __name__ == "__main__":
    main()
