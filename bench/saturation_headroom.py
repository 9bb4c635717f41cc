#!/usr/bin/env python
"""How much a residual agent could add to the saturation-aware law on the default (phi, alpha, beta)
envelope, measured three ways on the validation draws (seed 950,000 on; +-30 %, realistic actuators):

1. *A perfect mismatch canceller*: the combined law (anti-windup and governor) designed on each draw's
   true aircraft instead of condition I, on the same draws and maneuvers: what removing the model
   mismatch alone gives.
2. *Optimal rolls on the roll axis alone*: per draw, the aileron history that minimises the squared roll
   error against the commanded phi_c(t) for phi' = p, p' = l_p p + L(t) da (+ l_dr dr), with the draw's own
   l_p, aileron power (at alpha0, or at the commanded alpha, L = l_da + l_alphada (alpha_c - alpha0)) and,
   in the last variant, the rudder's roll power as a free extra input; the actuators' position and rate
   limits, no lag, no coupling (a convex QP, solved with OSQP at 50 Hz). The episode RMS over the three
   outputs is then at least the roll RMS / sqrt(3) for such a roll-axis controller. It is an estimate of
   what the roll axis allows, not a proof: the coupling terms and the sideslip the rudder makes are left
   out.
3. *Optimal lateral control*: per draw, the (da, dr) histories that minimise the squared phi and beta
   errors against phi_c(t), beta_c(t) on the lateral rows of Eq. (1) (phi, p, r, beta), linear at the
   commanded alpha (dalpha = alpha_c - alpha0 in l_betaalpha, l_ralpha, n_palpha and the aileron
   entries), with the surfaces' position and rate limits and |beta| within a bound (the env's departure
   limit, 5 and 2 deg): a sparse QP in the states and inputs of every sample, solved with Clarabel.
   Alpha's error is taken as zero. Both surfaces roll the aircraft here: the rudder through l_dr and
   through the sideslip it makes (l_beta + l_betaalpha dalpha). Also an estimate: the q products, the
   gravity term and the tan(theta) terms of phi' are left out, and alpha is held for free.

Writes bench/results/saturation_headroom.json. Needs the ``bench`` extra
(``pip install -e ".[bench]"``: osqp, clarabel).

    python bench/saturation_headroom.py [--episodes 100]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KWARGS = {"uncertainty": "uniform", "spread": 0.3, "actuators": "realistic", "saturation": "anti_windup+governor"}
DT = 0.02  # the QP's sample time (the agent's rate)


def _episode_rms(info) -> float:
    return float(np.sqrt(np.mean(np.square(info["rms_error_deg_per_output"]))))


def _fly(env, seed, options=None):
    env.reset(seed=seed, options=options)
    episode = env._batch.episodes[0]
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        if terminated or truncated:
            return episode, info


def _optimal_roll_rms(plant, reference, limits, rates, variant: str, duration: float) -> float:
    """The least roll RMS (deg) a roll-axis controller of ``variant`` reaches against phi_c (see above)."""
    import osqp
    import scipy.sparse as sp
    from scipy.linalg import expm

    n = int(round(duration / DT))
    t = np.arange(n) * DT
    phi_c = reference(t + DT)[:, 0, 0]
    a = np.array([[0.0, 1.0], [0.0, plant.l_p]])
    m = expm(np.block([[a, np.array([[0.0], [1.0]])], [np.zeros((1, 3))]]) * DT)
    ad, bd = m[:2, :2], m[:2, 2]
    unit = np.zeros(n)  # the roll angle's response to a unit roll-acceleration step of one sample
    v = bd.copy()
    for k in range(n):
        unit[k], v = v[0], ad @ v
    g0 = np.zeros((n, n))
    for k in range(n):
        g0[k, : k + 1] = unit[k::-1]
    power = np.full(n, plant.l_da)
    if variant != "aileron":
        power = plant.l_da + plant.l_alphada * (reference(t)[:, 0, 1] - plant.alpha0)
    blocks = [g0 * power[None, :]] + ([g0 * plant.l_dr] if variant == "aileron_rudder" else [])
    g = np.hstack(blocks)
    nu = len(blocks)
    d = sp.eye(n) - sp.eye(n, k=-1)
    cons = sp.vstack([sp.eye(nu * n), sp.block_diag([d] * nu)]).tocsc()
    hi = np.concatenate([np.repeat(limits[:nu], n), np.repeat(rates[:nu] * DT, n)])
    qp = osqp.OSQP()
    qp.setup(sp.csc_matrix(g.T @ g), -(g.T @ phi_c), cons, -hi, hi, verbose=False, eps_abs=1e-8, eps_rel=1e-8)
    u = qp.solve().x
    return math.degrees(float(np.sqrt(np.mean((g @ u - phi_c) ** 2))))


def dynamics_rows(steps, s0, n_unknowns: int):
    """The equality constraints of a QP over the states s_1..s_n and the inputs u_0..u_n-1 (the unknowns'
    first n * nx entries, then n * nu), for s_{k+1} = Ad_k s_k + Bd_k u_k + cd_k with ``steps`` the n
    triples (Ad_k, Bd_k, cd_k) and s_0 given: the sparse matrix (n * nx, n_unknowns) and its right-hand side."""
    import scipy.sparse as sp

    n, nx, nu = len(steps), steps[0][0].shape[0], steps[0][1].shape[1]
    rows, cols, vals = [], [], []
    rhs = np.concatenate([cd for _, _, cd in steps])
    rhs[:nx] += steps[0][0] @ s0
    for k, (ad, bd, _) in enumerate(steps):
        r = nx * k + np.arange(nx)
        rows.append(r), cols.append(r), vals.append(np.ones(nx))
        if k > 0:
            rows.append(np.repeat(r, nx)), cols.append(np.tile(nx * (k - 1) + np.arange(nx), nx))
            vals.append(-ad.ravel())
        rows.append(np.repeat(r, nu)), cols.append(np.tile(nx * n + nu * k + np.arange(nu), nx))
        vals.append(-bd.ravel())
    matrix = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), (nx * n, n_unknowns))
    return matrix, rhs


def solve_qp(weight, target, equalities, equality_rhs, inequalities, inequality_hi):
    """min sum_i weight_i (z_i - target_i)^2 subject to equalities z = rhs and inequalities z <= hi, with
    Clarabel; the solution, or None if Clarabel did not solve it."""
    import clarabel
    import scipy.sparse as sp

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(
        sp.diags(weight).tocsc(),
        -weight * target,
        sp.vstack([equalities, inequalities]).tocsc(),
        np.concatenate([equality_rhs, inequality_hi]),
        [clarabel.ZeroConeT(equalities.shape[0]), clarabel.NonnegativeConeT(inequalities.shape[0])],
        settings,
    )
    solution = solver.solve()
    return np.asarray(solution.x) if str(solution.status) in ("Solved", "AlmostSolved") else None


def _lateral_matrices(plant, dalpha: float) -> tuple[np.ndarray, np.ndarray]:
    """The lateral rows of Eq. (1) at a given dalpha = alpha - alpha0, linear in s = (phi, p, r, beta) and
    (da, dr): the q products, the gravity term and the tan(theta) terms of phi' are left out."""
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[1, 1] = plant.l_p
    a[1, 2] = plant.l_r + plant.l_ralpha * dalpha
    a[1, 3] = plant.l_beta + plant.l_betaalpha * dalpha
    a[2, 1] = plant.n_p + plant.n_palpha * dalpha
    a[2, 2] = plant.n_r
    a[2, 3] = plant.n_beta
    a[3, 1] = math.sin(plant.alpha0) + dalpha
    a[3, 2] = -math.cos(plant.alpha0)
    a[3, 3] = plant.y_beta
    b = np.zeros((4, 2))
    b[1] = plant.l_da + plant.l_alphada * dalpha, plant.l_dr
    b[2] = plant.n_da + plant.n_alphada * dalpha, plant.n_dr
    b[3] = plant.y_da, plant.y_dr
    return a, b


def _optimal_lateral_rms(plant, reference, limits, rates, beta_limit: float, duration: float) -> float:
    """The least episode RMS (deg) of a controller that tracks alpha perfectly and rolls with aileron and
    rudder on the lateral rows (``_lateral_matrices`` at the commanded alpha): the (da, dr) histories that
    minimise the squared phi and beta errors against the commanded phi_c(t), beta_c(t), within the
    surfaces' position and rate limits and |beta| <= ``beta_limit`` (a sparse convex QP in the states and
    inputs of every sample, with Clarabel at 50 Hz). The episode RMS is over the three outputs, alpha's error
    zero."""
    import scipy.sparse as sp
    from scipy.linalg import expm

    n = int(round(duration / DT))
    t = np.arange(n) * DT
    ref = reference(t + DT)
    phi_c, beta_c = ref[:, 0, 0], ref[:, 0, 2]
    dalpha = reference(t)[:, 0, 1] - plant.alpha0
    # unknowns z = (s_1 .. s_n, u_0 .. u_n-1), s = (phi, p, r, beta), u = (da, dr); s_0 = 0 (trim)
    ns, nu = 4 * n, 2 * n
    steps = []
    for k in range(n):
        a, b = _lateral_matrices(plant, dalpha[k])
        m = expm(np.block([[a, b], [np.zeros((2, 6))]]) * DT)
        steps.append((m[:4, :4], m[:4, 4:], np.zeros(4)))
    dynamics, rhs = dynamics_rows(steps, np.zeros(4), ns + nu)
    pick_u = sp.hstack([sp.csc_matrix((nu, ns)), sp.eye(nu)])
    diff = sp.eye(n) - sp.eye(n, k=-1)
    rate = sp.hstack([sp.csc_matrix((nu, ns)), sp.kron(diff, sp.eye(2))])
    pick_beta = sp.csc_matrix((np.ones(n), (np.arange(n), 4 * np.arange(n) + 3)), shape=(n, ns + nu))
    box = sp.vstack([pick_u, rate, pick_beta])
    hi = np.concatenate([np.tile(limits[:2], n), np.tile(rates[:2] * DT, n), np.full(n, beta_limit)])
    weight = np.zeros(ns + nu)
    weight[0:ns:4] = weight[3:ns:4] = 1.0  # phi and beta of every sample
    target = np.zeros(ns + nu)
    target[0:ns:4], target[3:ns:4] = phi_c, beta_c
    z = solve_qp(weight, target, dynamics, rhs, sp.vstack([box, -box]), np.concatenate([hi, hi]))
    if z is None:
        raise RuntimeError("the lateral QP was not solved")
    sq = np.mean((z[0:ns:4] - phi_c) ** 2) + np.mean((z[3:ns:4] - beta_c) ** 2)
    return math.degrees(math.sqrt(sq / 3.0))


def _beta_bounds(cfg) -> tuple[float, ...]:
    """The sideslip bounds (deg) of the lateral QP: the env's departure limit, and two within the commanded
    range of beta where the linear rows hold better."""
    return (cfg.beta_limit_deg, 5.0, 2.0)


def main() -> None:
    import gymnasium as gym
    from inversion_gym.agents.seeds import VALIDATION_SEED

    import inversion_gym  # noqa: F401

    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    env = gym.make("InversionGym/PhiAlphaBeta-v0", **KWARGS).unwrapped
    cfg = env.config
    limits, rates = np.radians(cfg.position_limits_deg), np.radians(cfg.rate_limits_deg_s)
    variants = ("aileron", "aileron_at_alpha_c", "aileron_rudder")
    rows = []
    for seed in range(VALIDATION_SEED, VALIDATION_SEED + args.episodes):
        episode, info = _fly(env, seed)
        true_design = {"plant_params": episode.plant, "design_params": episode.plant.design_model()}
        _, oracle = _fly(env, seed, {**true_design, "reference": episode.reference})
        row = {"seed": seed, "law": _episode_rms(info), "law_roll": float(info["rms_error_deg_per_output"][0])}
        row["law_departed"] = info["termination"] != "time_limit"
        row["oracle"], row["oracle_departed"] = _episode_rms(oracle), oracle["termination"] != "time_limit"
        for variant in variants:
            row[f"roll_{variant}"] = _optimal_roll_rms(
                episode.plant, episode.reference, limits, rates, variant, cfg.duration
            )
        for bound in _beta_bounds(cfg):
            row[f"lateral_beta{bound:g}"] = _optimal_lateral_rms(
                episode.plant, episode.reference, limits, rates, math.radians(bound), cfg.duration
            )
        rows.append(row)
        print(row, flush=True)

    def mean(key):
        return float(np.mean([r[key] for r in rows]))

    summary = {
        "episodes": args.episodes,
        "first_seed": VALIDATION_SEED,
        "env_kwargs": KWARGS,
        "law_mean_episode_rms_deg": mean("law"),
        "law_departures": int(sum(r["law_departed"] for r in rows)),
        "law_mean_roll_rms_deg": mean("law_roll"),
        "oracle_mean_episode_rms_deg": mean("oracle"),
        "oracle_departures": int(sum(r["oracle_departed"] for r in rows)),
        **{f"optimal_roll_{v}_mean_roll_rms_deg": mean(f"roll_{v}") for v in variants},
        **{f"optimal_roll_{v}_episode_rms_bound_deg": mean(f"roll_{v}") / math.sqrt(3) for v in variants},
        **{f"optimal_lateral_beta{b:g}_mean_episode_rms_deg": mean(f"lateral_beta{b:g}") for b in _beta_bounds(cfg)},
        "goal_mean_episode_rms_deg": 0.8 * mean("law"),
        "per_episode": rows,
    }
    out = ROOT / "bench" / "results" / "saturation_headroom.json"
    out.write_text(json.dumps(summary, indent=1, allow_nan=False))
    print({k: v for k, v in summary.items() if k != "per_episode"})


if __name__ == "__main__":
    main()
