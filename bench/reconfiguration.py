#!/usr/bin/env python
"""How the elevator-out reconfiguration's settings were chosen, and what it does under a floating elevator.

The saturation option ``reconfigure`` (``inversion_gym.saturation``) latches, once its surface monitor finds
the elevator not answering, to a law that flies alpha through the roll coupling -p beta. Its settings were
chosen here, on validation draws only:

1. **Selection.** Every setting in ``SWEEP`` (overrides of ``FIRST``, the first settings tried) is flown on
   the validation draws with the fault ``floating:elevator:2``, with ideal and with realistic actuators,
   on top of the combined law (anti-windup + governor + attitude). The setting with the fewest departures
   summed over both actuator models (the first listed on a tie) is the option's default.
2. **Report.** The combined law, the combined law with the chosen reconfiguration and the paper's law on
   the validation draws and on separate test draws: departures, how they ended, the mean episode RMS
   error against the commanded maneuver and its spread, and the largest |beta| of each flight.

Writes bench/results/reconfiguration.json::

    python bench/reconfiguration.py [--episodes 50] [--validation-seed 950000] [--test-seed 1000000]
        [--sweep N] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

FAULT = "floating:elevator:2"
ACTUATORS = ("ideal", "realistic")
COMBINED = {"anti_windup": True, "governor": True, "attitude": True}
#: The first settings tried (the option's fields that differ from its defaults).
FIRST = {"alpha_rate_deg_s": 5.0, "roll_rate_max_deg_s": 170.0}
#: The settings tried, as overrides of FIRST, in the order they were tried.
SWEEP = (
    {},
    {"beta_hold_deg": -10.0},
    {"beta_hold_deg": -11.0},
    {"beta_hold_deg": 12.0},
    {"beta_hold_deg": -8.0},
    {"roll_rate_max_deg_s": 120.0},
    {"roll_rate_max_deg_s": 220.0},
    {"reconfigure_rate_gain": 20.0},
    {"reconfigure_rate_gain": 6.0},
    {"reconfigure_gain": 6.0},
    {"reconfigure_gain": 2.5},
    {"alpha_band_deg": 0.0},
    {"alpha_band_deg": 2.0},
    {"alpha_rate_deg_s": 10.0},
    {"monitor_samples": 1},
    {"alpha_rate_deg_s": 10.0, "roll_rate_max_deg_s": 220.0},
    {"alpha_rate_deg_s": 15.0},
    {"alpha_rate_deg_s": 20.0},
    {"alpha_rate_deg_s": 10.0, "reconfigure_rate_gain": 8.0},
    {"alpha_rate_deg_s": 10.0, "reconfigure_rate_gain": 12.0},
    {"alpha_rate_deg_s": 10.0, "beta_hold_deg": -10.0},
    {"alpha_rate_deg_s": 10.0, "reconfigure_gain": 3.0},
)


def flights(saturation: dict | None, actuators: str, seeds: list[int]) -> list[dict]:
    """Each draw flown with the fault and a zero residual on the law with these saturation options (None: the
    paper's law): how it ended and its episode RMS error (deg, tracked angles, against the commanded maneuver)."""
    from inversion_gym.agents.expert import InversionExpert
    from inversion_gym.agents.suite import Method, episode_rms, run_method

    from inversion_gym.envs.config import Fault

    expert = InversionExpert("residual")
    method = Method("law", lambda obs: expert.predict(obs)[0], {} if saturation is None else {"saturation": saturation})
    settings = {"task": "phi_alpha_beta", "uncertainty": "uniform", "spread": 0.3, "actuators": actuators}
    records = run_method(method, settings, seeds, options={"fault": Fault.parse(FAULT)}, trace=None)
    rms = episode_rms(records, "phi_alpha_beta")
    return [
        {"seed": s, "termination": r.termination, "rms_error_deg": round(float(e), 4)}
        for s, r, e in zip(seeds, records, rms, strict=True)
    ]


def max_abs_beta(saturation: dict, actuators: str, seed: int) -> float:
    """The largest |beta| (deg) of one flight, flown in a single env."""
    from inversion_gym.envs import ManeuverEnv

    env = ManeuverEnv(uncertainty="uniform", spread=0.3, actuators=actuators, saturation=saturation)
    env.reset(seed=seed, options={"fault": FAULT})
    worst = 0.0
    while True:
        _, _, term, trunc, _ = env.step(np.zeros(3))
        worst = max(worst, abs(float(env.state[4])))
        if term or trunc:
            return round(float(np.degrees(worst)), 3)


def summary(rows: list[dict]) -> dict:
    rms = np.array([r["rms_error_deg"] for r in rows])
    ends = [r["termination"] for r in rows]
    return {
        "departures": sum(e != "time_limit" for e in ends),
        "terminations": {e: ends.count(e) for e in sorted(set(ends))},
        "mean_episode_rms_deg": round(float(rms.mean()), 3),
        "median_episode_rms_deg": round(float(np.median(rms)), 3),
        "episode_rms_range_deg": [round(float(rms.min()), 3), round(float(rms.max()), 3)],
    }


def main(argv=None) -> None:
    from inversion_gym.saturation import Saturation

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--validation-seed", type=int, default=950_000)
    parser.add_argument("--test-seed", type=int, default=1_000_000)
    parser.add_argument("--sweep", type=int, default=len(SWEEP), help="fly only the first N settings of the sweep")
    parser.add_argument("--out", default="bench/results/reconfiguration.json")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    validation = list(range(args.validation_seed, args.validation_seed + args.episodes))
    test = list(range(args.test_seed, args.test_seed + args.episodes))
    sweep = []
    for overrides in SWEEP[: args.sweep]:
        options = {**COMBINED, "reconfigure": True, **FIRST, **overrides}
        departures = {a: summary(flights(options, a, validation))["departures"] for a in ACTUATORS}
        sweep.append({"overrides": overrides, "departures": departures, "total": sum(departures.values())})
        print(overrides, departures, flush=True)
    chosen = min(sweep, key=lambda r: r["total"])
    chosen_options = {**FIRST, **chosen["overrides"]}
    defaults = Saturation()
    laws = {
        "inversion": None,
        "combined": COMBINED,
        "combined+reconfigure": {**COMBINED, "reconfigure": True},
    }
    report = {}
    for split, seeds in (("validation", validation), ("test", test)):
        for actuators in ACTUATORS:
            for law, options in laws.items():
                rows = flights(options, actuators, seeds)
                if law == "combined+reconfigure":
                    for r in rows:
                        r["max_abs_beta_deg"] = max_abs_beta(options, actuators, r["seed"])
                report.setdefault(split, {}).setdefault(actuators, {})[law] = {**summary(rows), "draws": rows}
    result = {
        "settings": {
            "task": "phi_alpha_beta",
            "uncertainty": "uniform",
            "spread": 0.3,
            "fault": FAULT,
            "episodes": args.episodes,
            "validation_seed": args.validation_seed,
            "test_seed": args.test_seed,
            "first": FIRST,
            "chosen": chosen_options,
            "chosen_is_the_default": all(getattr(defaults, k) == v for k, v in chosen_options.items()),
        },
        "sweep": sweep,
        "report": report,
        "wall_s": round(time.perf_counter() - started, 1),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1, allow_nan=False))
    for split, per in report.items():
        for actuators, laws_ in per.items():
            print(split, actuators, {law: (r["departures"], r["mean_episode_rms_deg"]) for law, r in laws_.items()})


if __name__ == "__main__":
    main()
