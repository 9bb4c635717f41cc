#!/usr/bin/env python
"""Why every law departs on the same draws under a floating elevator, and whether anything can fly them.

With the fault ``floating:elevator:2`` the elevator carries no hinge moment from t = 2 s and trails the
flow, de = trail x dalpha (trail = -1, through the actuator lag). For each held-out draw this script
measures:

1. **Pitch stability with the elevator trailing.** With de = trail dalpha, Eq. (1)'s pitch rows at
   p = r = beta = 0 become ``[dalpha', q'] = [[z_alpha + trail z_de, 1], [mbar_alpha + trail mbar_de,
   mbar_q]] [dalpha, q]`` (the draw's own aircraft, gravity left out): its largest eigenvalue. Where the
   elevator's stiffness ``|mbar_de|`` exceeds ``|mbar_alpha|`` the trailing elevator makes the aircraft
   pitch-unstable.
2. **What the laws do**: the paper's law and the combined saturation-aware law (anti-windup + governor)
   flown with the fault: how each flight ended and when.
3. **Whether the aileron and rudder can pitch the aircraft at all**: the alpha and q rows of B(x) (Eq. 1)
   have no aileron or rudder entries, so at wings-level flight only roll coupling can pitch it: -p beta in
   alpha', i2 p r - m_alphadot p beta in q'. The script reads these rows off central differences of the
   draw's Eq. (1) at trim.
4. **A sampling oracle** on every draw where the paper's law departs: a receding-horizon planner that
   knows the draw's aircraft, the fault and the maneuver ahead, and plans on exact rollouts of the env
   itself. Every ``--replan`` s it copies the flight's kernel row into ``--samples`` rows, flies each with
   its own aileron and rudder residuals over the next ``--horizon`` s (the mean plan plus Gaussian
   perturbations that hold over a knot), refits the sampling distribution to the best tenth (the
   cross-entropy method, ``--iterations`` rounds), and the flight flies the mean plan's first steps. The
   residuals add to the combined law's command with the surfaces clipped to their position limits, so the
   oracle never commands more deflection than the surfaces have. Its cost: a departure within the horizon
   (1000 per step of the horizon left), |alpha|, |beta| beyond 0.6 of their limits and |theta| beyond 0.85
   of its limit (50 per rad^2), and the squared tracking error against the commanded maneuver (0.001 per
   deg^2). Each draw gets up to ``--attempts`` flights, the knot alternating over ``--knots`` and a new
   sampling seed each. A flight to the end is a flight of the env itself, so it shows that the draw can be
   flown with the elevator floating; a departure shows only that this search found no way. The oracle is
   not a candidate controller: it knows what no law knows.

Writes bench/results/floating_elevator_<actuators>.json::

    python bench/floating_elevator.py [--actuators ideal] [--episodes 50] [--seed 1000000]
        [--samples 1024] [--horizon 1.2] [--iterations 5] [--replan 0.1] [--knots 0.02 0.1]
        [--attempts 3] [--workers 2] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

FAULT = "floating:elevator:2"
TRAIL = -1.0  # the fault's default trail ratio (Fault "floating")
LAWS = ("inversion", "anti_windup+governor")
AGENT_DT = 0.02  # the oracle's step: four 200 Hz control steps
RESIDUAL_SCALE_DEG = 90.0  # a residual that can set each surface anywhere within its limits
SIGMA = 0.35  # the first round's spread of the residuals (x 90 deg)
ELITE = 0.1  # the share of the samples the distribution is refitted to
COST = {"departure": 1e3, "envelope": 50.0, "tracking": 1e-3}
MARGINS = {"alpha": 0.6, "beta": 0.6, "theta": 0.85}  # the cost's soft bounds, as shares of the env's limits


def pitch_eigenvalue(plant, trail: float = TRAIL) -> float:
    """The largest real part of the pitch rows' eigenvalues with the elevator trailing, de = trail dalpha."""
    a = np.array(
        [
            [plant.z_alpha + trail * plant.z_de, 1.0],
            [plant.mbar_alpha + trail * plant.mbar_de, plant.mbar_q],
        ]
    )
    return float(np.linalg.eigvals(a).real.max())


def pitch_rows_of_b(plant) -> dict:
    """d(alpha')/du and d(q')/du at trim (x = (0, 0, 0, alpha0, 0, 0, 0)), by central differences of Eq. (1):
    per surface (aileron, rudder, elevator)."""
    from inversion_gym.dynamics import state_derivative

    x = np.array([0.0, 0.0, 0.0, plant.alpha0, 0.0, 0.0, 0.0])
    h, rows = 1e-6, {"alpha": [], "q": []}
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        d = (state_derivative(x, e, plant) - state_derivative(x, -e, plant)) / (2 * h)
        rows["alpha"].append(float(d[3]))
        rows["q"].append(float(d[1]))
    return rows


def oracle_env_kwargs(actuators: str) -> dict:
    return {
        "uncertainty": "uniform",
        "spread": 0.3,
        "actuators": actuators,
        "saturation": "anti_windup+governor",
        "action_repeat": int(round(AGENT_DT / 0.005)),
        "clip_command": True,
        "clip_inversion": True,
        "residual_scale_deg": (RESIDUAL_SCALE_DEG,) * 3,
    }


def rollout_cost(batch, rows_state, plans, obs, out, limits) -> np.ndarray:
    """Fly rows 1.. of ``batch`` from the kernel row ``rows_state`` with ``plans`` (n, H, 3) and return each
    plan's cost (see the module docstring). Row 0 (the flight) is stepped with zero action and restored."""
    from inversion_gym.dynamics import X_ALPHA, X_BETA, X_THETA
    from inversion_gym.envs import kernel as K
    from inversion_gym.envs.layout import OUT, S

    n, steps = plans.shape[0], plans.shape[1]
    flight = batch.S[0].copy()
    batch.S[1:] = rows_state
    alive, cost = np.ones(n, bool), np.zeros(n)
    action = np.zeros((n + 1, 3))
    for k in range(steps):
        action[1:] = plans[:, k]
        batch.step(action, obs, out, True)
        x = batch.S[1:, S["x"]]
        over = (
            np.maximum(np.abs(x[:, X_ALPHA]) - MARGINS["alpha"] * limits["alpha"], 0.0) ** 2
            + np.maximum(np.abs(x[:, X_BETA]) - MARGINS["beta"] * limits["beta"], 0.0) ** 2
            + np.maximum(np.abs(x[:, X_THETA]) - MARGINS["theta"] * limits["theta"], 0.0) ** 2
        )
        step_cost = COST["envelope"] * over + COST["tracking"] * np.sum(np.square(out[1:, OUT["error"]]), axis=1)
        departed = alive & (out[1:, K.O_TERM] > 0)
        cost += np.where(alive, step_cost, 0.0) + np.where(departed, COST["departure"] * (steps - k), 0.0)
        alive &= ~((out[1:, K.O_TERM] > 0) | (out[1:, K.O_TRUNC] > 0))
    batch.S[0] = flight
    return cost


def fly_oracle(
    seed: int,
    actuators: str,
    samples: int,
    horizon: float,
    iterations: int,
    replan: float,
    knot: float,
    rng_seed: int = 0,
    trace=None,
) -> dict:
    """One flight of the sampling oracle on draw ``seed`` with the floating elevator, its samples drawn from
    ``rng_seed``: how it ended. A list ``trace`` receives the aircraft state x at each step."""
    import gymnasium as gym
    from inversion_gym.agents.suite import parse_faults

    import inversion_gym  # noqa: F401
    from inversion_gym.envs import kernel as K
    from inversion_gym.envs.layout import OUT, TERMINATION_REASONS, S

    fault = parse_faults([FAULT])[0]
    vec = gym.make_vec(
        "InversionGym/PhiAlphaBeta-v0",
        num_envs=samples + 1,
        vectorization_mode="vector_entry_point",
        autoreset_mode="Disabled",
        **oracle_env_kwargs(actuators),
    ).unwrapped
    vec.reset(seed=[seed] * (samples + 1), options={"fault": fault})
    batch, cfg = vec._batch, vec.config
    limits = {k: math.radians(getattr(cfg, f"{k}_limit_deg")) for k in ("alpha", "beta", "theta")}
    obs = np.zeros((samples + 1, cfg.obs_dim), np.float32)
    out = np.zeros((samples + 1, K.NOUT))
    rng = np.random.default_rng(rng_seed)
    steps, every = int(round(horizon / AGENT_DT)), int(round(replan / AGENT_DT))
    hold = max(1, int(round(knot / AGENT_DT)))  # the sampled residuals hold over a knot
    knots = -(-steps // hold)
    start = int(round(fault.time / AGENT_DT))
    mean, plan = np.zeros((steps, 3)), np.zeros((steps, 3))
    action = np.zeros((samples + 1, 3))
    k = 0
    while True:
        if k >= start and (k - start) % every == 0:
            here = batch.S[0].copy()
            spread = np.full((steps, 3), SIGMA)
            for _ in range(iterations):
                noise = rng.standard_normal((samples, knots, 3)).repeat(hold, axis=1)[:, :steps]
                plans = np.clip(mean + spread * noise, -1.0, 1.0)
                plans[0] = mean
                plans[:, :, 2] = 0.0  # the elevator floats: its command does nothing
                best = np.argsort(rollout_cost(batch, here, plans, obs, out, limits))[: max(2, int(ELITE * samples))]
                mean, spread = plans[best].mean(axis=0), plans[best].std(axis=0) + 0.02
            plan = mean
            mean = np.vstack([mean[every:], np.repeat(mean[-1:], every, axis=0)])  # the next round starts here
        action[:] = 0.0
        if k >= start:
            action[0] = plan[(k - start) % every]
        batch.step(action, obs, out, True)
        k += 1
        if trace is not None:
            trace.append(batch.S[0, S["x"]].copy())
        if out[0, K.O_TERM] > 0 or out[0, K.O_TRUNC] > 0:
            return {
                "termination": TERMINATION_REASONS[int(out[0, K.O_REASON])],
                "t_s": round(float(out[0, OUT.t]), 3),
                "rms_error_deg": round(float(out[0, OUT.rms]), 4),
            }


def oracle_attempts(seed: int, options: dict) -> list[dict]:
    """Up to ``options["attempts"]`` flights of the oracle on draw ``seed``, the knot alternating over
    ``options["knots"]`` and the sampling seed 0, 1, ...; they stop at the first that flies to the end. Any
    one that does is a flight of the env itself: these aircraft can fly that draw with the elevator floating."""
    import numba

    numba.set_num_threads(1)
    flights = []
    for i in range(options["attempts"]):
        knot = options["knots"][i % len(options["knots"])]
        args = (options["actuators"], options["samples"], options["horizon"], options["iterations"], options["replan"])
        started = time.perf_counter()
        flight = fly_oracle(seed, *args, knot, rng_seed=i)
        flights.append({**flight, "knot_s": knot, "rng_seed": i, "wall_s": round(time.perf_counter() - started, 1)})
        if flight["termination"] == "time_limit":
            break
    return flights


def law_flights(law: str, settings: dict, seeds: list[int]) -> list[dict]:
    from inversion_gym.agents.suite import baseline_method, parse_faults, run_method

    from inversion_gym.envs import EnvConfig

    dt = EnvConfig().control_dt  # the suite's control step: one sample each
    records = run_method(baseline_method(law), settings, seeds, options={"fault": parse_faults([FAULT])[0]})
    return [{"termination": r.termination, "t_s": round(r.samples * dt, 3)} for r in records]


def _range(values: list[float]) -> list[float] | None:
    return [min(values), max(values)] if values else None


def main(argv=None) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    import gymnasium as gym

    import inversion_gym  # noqa: F401

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--actuators", default="ideal", choices=("ideal", "realistic"))
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--samples", type=int, default=1024)
    parser.add_argument("--horizon", type=float, default=1.2, help="s")
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--replan", type=float, default=0.1, help="s")
    parser.add_argument("--knots", type=float, nargs="+", default=[0.02, 0.1], help="s: the residuals' holds, in turn")
    parser.add_argument("--attempts", type=int, default=3, help="oracle flights per draw at most")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    settings = {"task": "phi_alpha_beta", "uncertainty": "uniform", "spread": 0.3, "actuators": args.actuators}
    seeds = list(range(args.seed, args.seed + args.episodes))
    laws = {law: law_flights(law, settings, seeds) for law in LAWS}
    env = gym.make("InversionGym/PhiAlphaBeta-v0", uncertainty="uniform", spread=0.3).unwrapped
    draws = []
    for i, seed in enumerate(seeds):
        env.reset(seed=seed)
        plant = env.episode.plant
        draws.append(
            {
                "seed": seed,
                "pitch_eigenvalue_per_s": round(pitch_eigenvalue(plant), 4),
                "mbar_alpha": round(plant.mbar_alpha, 4),
                "mbar_de": round(plant.mbar_de, 4),
                "pitch_rows_of_b": pitch_rows_of_b(plant),
                **{law: laws[law][i] for law in LAWS},
            }
        )
    departed = [d for d in draws if d["inversion"]["termination"] != "time_limit"]
    finished = [d for d in draws if d["inversion"]["termination"] == "time_limit"]
    options = {
        k: getattr(args, k) for k in ("actuators", "samples", "horizon", "iterations", "replan", "knots", "attempts")
    }
    started = time.perf_counter()
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=args.workers, mp_context=context) as pool:
        flights = pool.map(oracle_attempts, [d["seed"] for d in departed], [options] * len(departed))
        for d, tries in zip(departed, flights, strict=True):
            d["oracle"] = tries
            print(d["seed"], d["pitch_eigenvalue_per_s"], [(f["termination"], f["t_s"]) for f in tries], flush=True)
    flown = [d for d in departed if d["oracle"][-1]["termination"] == "time_limit"]
    summary = {
        "settings": {
            **settings,
            "fault": FAULT,
            "episodes": args.episodes,
            "seed": args.seed,
            "oracle": {**options, "env_kwargs": oracle_env_kwargs(args.actuators), "cost": COST, "margins": MARGINS},
        },
        "departures": {law: sum(d[law]["termination"] != "time_limit" for d in draws) for law in LAWS},
        "same_draws_depart": sorted(d["seed"] for d in departed)
        == sorted(d["seed"] for d in draws if d["anti_windup+governor"]["termination"] != "time_limit"),
        "departed_eigenvalue_range_per_s": _range([d["pitch_eigenvalue_per_s"] for d in departed]),
        "finished_eigenvalue_range_per_s": _range([d["pitch_eigenvalue_per_s"] for d in finished]),
        "max_abs_lateral_entries_of_pitch_rows": max(
            abs(v) for d in draws for rows in d["pitch_rows_of_b"].values() for v in rows[:2]
        ),
        "oracle_flown_draws": len(departed),
        "oracle_flew_to_the_end": len(flown),
        "oracle_flew_to_the_end_seeds": [d["seed"] for d in flown],
        "oracle_flights": sum(len(d["oracle"]) for d in departed),
        "oracle_wall_s": round(time.perf_counter() - started, 1),
        "draws": draws,
    }
    out = Path(args.out or f"bench/results/floating_elevator_{args.actuators}.json")
    out.write_text(json.dumps(summary, indent=1, allow_nan=False))
    print({k: v for k, v in summary.items() if k != "draws"})


if __name__ == "__main__":
    main()
