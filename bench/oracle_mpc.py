#!/usr/bin/env python
"""Can anything fly the default (phi, alpha, beta) envelope 20 % better than the combined saturation-aware
law? A constructive answer: an oracle model-predictive controller that knows each draw's aircraft.

Every 0.02 s (the agents' rate) it linearises Eq. (1) at the measured state and actuator positions (central
differences of the draw's own model), adds the actuators' first-order lag, and solves a QP over the next
``--horizon`` seconds: the three surface commands that minimise the squared phi, alpha and beta errors
against the commanded maneuver ahead (the Eq. (40) filter from the drawn terminal values), within the
surfaces' position limits and the actuators' rate limits, with soft bounds (a heavily weighted slack) on
|beta| <= ``--beta-limit`` and on theta, 5 deg inside the env's limit (Clarabel). It applies
the first command, through the env's residual mode with a 90 deg residual on the law's clipped command,
and flies the full nonlinear aircraft with realistic actuators; the score is against the commanded
maneuver, as for every method. It knows the true aircraft and the maneuver ahead, which no agent does,
so it is not a candidate controller: it shows what these aircraft can fly on these draws, rolling with
every surface.

With ``--model design`` it plans on the law's design model instead (condition I, what the law knows);
``--offset-free`` adds to every step of the plan the miss of the last step's prediction (the aircraft
state reached minus the one predicted for the surfaces flown): a constant-disturbance estimate, so that a
design-model plan follows the true aircraft without knowing it.

Writes bench/results/mpc_<model>[_offset_free]_<seed>.json. Needs the ``bench`` extra
(``pip install -e ".[bench]"``: clarabel).

    python bench/oracle_mpc.py [--episodes 100] [--seed 950000] [--horizon 0.5] [--beta-limit 5]
        [--model true|design] [--offset-free] [--narrowed]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import yaml
from saturation_headroom import DT, KWARGS, _episode_rms, _fly, dynamics_rows, solve_qp

ROOT = Path(__file__).resolve().parents[1]
#: The narrowed profile of the shipped sac_residual_phi_alpha_beta.zip (rolls to +-180 deg, lambda_c 1 to 1.5),
#: from its recipe.
NARROWED = yaml.safe_load((ROOT / "agents" / "hyperparams" / "sac_residual_phi_alpha_beta.yml").read_text())[
    "InversionGym/PhiAlphaBeta-v0"
]["env_kwargs"]["envelope"]
SCALE_DEG = 90.0  # the residual scale that lets the MPC set every surface anywhere within its limits
THETA_MARGIN_DEG = 5.0  # the pitch angle's soft bound lies this far inside the env's theta limit
SLACK_WEIGHT = 100.0  # the weight of a soft bound's squared slack (rad^2), against 1 on each output error


NX, NU = 7, 3  # Eq. (1): x = (p, q, r, alpha, beta, phi, theta), u = (da, dr, de)
X_ALPHA, X_BETA, X_PHI, X_THETA = 3, 4, 5, 6


def _linearised(plant, x, u):
    """Eq. (1) linearised at the measured state x and surface positions u (central differences):
    x' = A x + B u + c."""
    from inversion_gym.dynamics import state_derivative

    h = 1e-6
    a, b = np.zeros((NX, NX)), np.zeros((NX, NU))
    for j in range(NX):
        e = np.zeros(NX)
        e[j] = h
        a[:, j] = (state_derivative(x + e, u, plant) - state_derivative(x - e, u, plant)) / (2 * h)
    for j in range(NU):
        e = np.zeros(NU)
        e[j] = h
        b[:, j] = (state_derivative(x, u + e, plant) - state_derivative(x, u - e, plant)) / (2 * h)
    return a, b, state_derivative(x, u, plant) - a @ x - b @ u


def discrete_model(plant, x, u_now, tau, dt):
    """The prediction model over one sample dt, linearised at (x, u_now): the state s = (x, actuator
    positions), the inputs the surface commands, which the actuators follow with their first-order lag tau;
    s_next = M[:, :10] s + M[:, 10:13] commands + M[:, 13] (zero-order hold)."""
    from scipy.linalg import expm

    nx = NX + NU
    a, b, c = _linearised(plant, x, u_now)
    block = np.zeros((nx + NU + 1, nx + NU + 1))
    block[:NX, :NX], block[:NX, NX:nx], block[:NX, -1] = a, b, c
    block[NX:nx, NX:nx] = -np.eye(NU) / tau
    block[NX:nx, nx : nx + NU] = np.eye(NU) / tau
    return expm(block * dt)[:nx]


def _mpc_input(
    plant, reference, t, x, u_now, limits, rates, beta_limit, horizon, tau, theta_limit=1e3, m=None, disturbance=None
):
    """The first surface commands of the QP from the measured state x and actuator positions u_now at t, or
    None if the QP was not solved. ``m`` is the prediction model (``discrete_model`` at (x, u_now) if None);
    ``disturbance`` (the state's, per sample) is added to every predicted step (offset-free MPC)."""
    import scipy.sparse as sp

    n = int(round(horizon / DT))
    tk = t + np.arange(n) * DT
    ref = reference(tk + DT)[:, 0, :]  # commanded (phi, alpha, beta) at the predicted samples
    nx = NX + NU
    if m is None:
        m = discrete_model(plant, x, u_now, tau, DT)
    if disturbance is not None:
        m = m.copy()
        m[:NX, -1] += disturbance
    ns, nu = nx * n, NU * n
    bounds = ((X_BETA, beta_limit), (X_THETA, theta_limit))  # soft bounds on the sideslip and the pitch angle
    nb = len(bounds) * n
    nz = ns + nu + nb  # unknowns: the states, the commands and one slack per bound and sample
    step = (m[:, :nx], m[:, nx : nx + NU], m[:, -1])
    dynamics, rhs = dynamics_rows([step] * n, np.concatenate([x, u_now]), nz)
    pick_u = sp.hstack([sp.csc_matrix((nu, ns)), sp.eye(nu), sp.csc_matrix((nu, nb))])
    diff = sp.eye(n) - sp.eye(n, k=-1)
    act_cols = (nx * np.arange(n)[:, None] + NX + np.arange(NU)).ravel()
    pick_act = sp.csc_matrix((np.ones(nu), (np.arange(nu), act_cols)), shape=(nu, nz))
    rate = sp.kron(diff, sp.eye(NU)) @ pick_act  # actuator motion per sample
    box = sp.vstack([pick_u, rate]).tocsc()
    hi = np.concatenate([np.tile(limits, n), np.tile(rates * DT, n)])
    lo = -hi.copy()
    hi[nu : nu + NU] += u_now  # the first rate row is a_1 - a_0
    lo[nu : nu + NU] += u_now
    # |x_k| <= bound + slack_k, slack_k >= 0, the slack's square weighted heavily: soft bounds, so that the QP
    # stays feasible when a state cannot be brought within its bound in time
    soft_rows, soft_hi = [], []
    for i, (slot, bound) in enumerate(bounds):
        pick = sp.csc_matrix((np.ones(n), (np.arange(n), nx * np.arange(n) + slot)), shape=(n, nz))
        slack = sp.csc_matrix((np.ones(n), (np.arange(n), ns + nu + i * n + np.arange(n))), shape=(n, nz))
        soft_rows += [pick - slack, -pick - slack, -slack]
        soft_hi += [np.full(2 * n, bound), np.zeros(n)]
    weight = np.zeros(nz)
    target = np.zeros(nz)
    for j, slot in enumerate((X_PHI, X_ALPHA, X_BETA)):  # the scored outputs, equally weighted
        weight[slot:ns:nx] = 1.0
        target[slot:ns:nx] = ref[:, j]
    weight[ns : ns + nu] = 1e-6  # a touch of input cost keeps the solution unique
    weight[ns + nu :] = SLACK_WEIGHT
    z = solve_qp(
        weight,
        target,
        dynamics,
        rhs,
        sp.vstack([box, -box, *soft_rows]),
        np.concatenate([hi, -lo, *soft_hi]),
    )
    return None if z is None else z[ns : ns + NU]


class MPCController:
    """The MPC as a controller of an env of this package (unwrapped, residual mode on the law's clipped
    command): ``reset(env)`` after each ``env.reset``, ``command(env)`` the surface commands (rad) for the
    next step, ``applied(u)`` the commands the env was given (for the offset-free estimate). Plans on the
    episode's true aircraft (``model="true"``, the oracle) or the law's design model (``"design"``); with
    ``offset_free`` the model's miss of the last step's aircraft states (measured minus predicted) is added
    to every step of the next plan."""

    def __init__(self, limits, rates, beta_limit, horizon, model="true", offset_free=False):
        self.limits, self.rates, self.beta_limit, self.horizon = limits, rates, beta_limit, horizon
        self.model, self.offset_free = model, offset_free
        self.failures = 0

    def reset(self, env) -> None:
        episode = env.episode
        self.plant = episode.plant if self.model == "true" else episode.design
        self.reference = episode.reference
        self.theta = math.radians(env.config.theta_limit_deg - THETA_MARGIN_DEG)
        self.tau = env.config.actuator_tau
        self.failures = 0
        self._predicted = self._step = None

    def law(self, env) -> np.ndarray:
        """The law's command this step, clipped to the position limits (what the residual adds to)."""
        from inversion_gym.envs.layout import S

        return np.clip(env._s[S["u_inv"]], -self.limits, self.limits)

    def command(self, env) -> np.ndarray:
        from inversion_gym.envs.layout import S

        x = env.state
        u_now = env._s[S["actuators"]].copy()
        t = float(env._s[S["t"]][0])
        m = discrete_model(self.plant, x, u_now, self.tau, DT)
        disturbance = x - self._predicted if self.offset_free and self._predicted is not None else None
        u = _mpc_input(
            self.plant,
            self.reference,
            t,
            x,
            u_now,
            self.limits,
            self.rates,
            self.beta_limit,
            self.horizon,
            self.tau,
            self.theta,
            m,
            disturbance,
        )
        if u is None:  # no solution: the law's own surfaces this step
            self.failures += 1
            u = self.law(env)
        self._step = (m, x, u_now)
        return u

    def applied(self, u) -> None:
        """The surface commands the env flew this step: the model's prediction of the next aircraft state
        from them, without the disturbance (its miss is the next disturbance)."""
        m, x, u_now = self._step
        self._predicted = m[:NX, : NX + NU] @ np.concatenate([x, u_now]) + m[:NX, NX + NU : -1] @ u + m[:NX, -1]


def fly(env, seed, limits, rates, beta_limit, horizon, model="true", offset_free=False):
    """One episode of the MPC in ``env``: (the last info, the QP failures)."""
    controller = MPCController(limits, rates, beta_limit, horizon, model, offset_free)
    env.reset(seed=seed)
    controller.reset(env)
    while True:
        law = controller.law(env)
        u = controller.command(env)
        action = ((u - law) / math.radians(SCALE_DEG)).astype(np.float32)
        controller.applied(u)
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info, controller.failures


def _pooled(rows, who: str = "mpc") -> float:
    """The RMS over every tracked sample of every episode, as the suite's pooled RMS (each episode's mean
    square weighted by its samples)."""
    n = np.array([r[f"{who}_samples"] for r in rows], dtype=float)
    sq = np.array([r[who] for r in rows]) ** 2
    return float(np.sqrt((sq * n).sum() / n.sum()))


def main() -> None:
    import gymnasium as gym

    import inversion_gym  # noqa: F401

    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=950_000)
    parser.add_argument("--horizon", type=float, default=0.5)
    parser.add_argument("--beta-limit", type=float, default=5.0)
    parser.add_argument("--out", default=None)
    parser.add_argument(
        "--model",
        default="true",
        choices=("true", "design"),
        help="the model the MPC plans on: the draw's true aircraft (the oracle) or the law's design model",
    )
    parser.add_argument(
        "--offset-free",
        action="store_true",
        help="add the model's miss of the last step to the next plan (a constant-disturbance estimate)",
    )
    parser.add_argument(
        "--narrowed",
        action="store_true",
        help=f"fly the narrowed profile of sac_residual_phi_alpha_beta.zip ({NARROWED}) instead of the default",
    )
    args = parser.parse_args()
    env_kwargs = {**KWARGS, "envelope": NARROWED} if args.narrowed else KWARGS
    kwargs = {
        **env_kwargs,
        "action_repeat": 4,
        "clip_command": True,
        "clip_inversion": True,
        "residual_scale_deg": (SCALE_DEG,) * 3,
    }
    env = gym.make("InversionGym/PhiAlphaBeta-v0", **kwargs).unwrapped
    law_env = gym.make("InversionGym/PhiAlphaBeta-v0", **kwargs).unwrapped
    cfg = env.config
    limits, rates = np.radians(cfg.position_limits_deg), np.radians(cfg.rate_limits_deg_s)
    rows = []
    for seed in range(args.seed, args.seed + args.episodes):
        info, failures = fly(
            env, seed, limits, rates, math.radians(args.beta_limit), args.horizon, args.model, args.offset_free
        )
        _, law_info = _fly(law_env, seed)  # the combined law alone on the same draw
        row = {
            "seed": seed,
            "law": _episode_rms(law_info),
            "law_termination": str(law_info["termination"]),
            "law_samples": int(law_info["samples"]),
            "mpc": _episode_rms(info),
            "mpc_per_output": [float(v) for v in info["rms_error_deg_per_output"]],
            "mpc_samples": int(info["samples"]),
            "mpc_termination": str(info["termination"]),
            "qp_failures": failures,
        }
        rows.append(row)
        print(row, flush=True)
    law = np.array([r["law"] for r in rows])
    mpc = np.array([r["mpc"] for r in rows])
    summary = {
        "episodes": args.episodes,
        "first_seed": args.seed,
        "env_kwargs": env_kwargs,
        "horizon_s": args.horizon,
        "model": args.model,
        "offset_free": args.offset_free,
        "beta_limit_deg": args.beta_limit,
        "law_mean_episode_rms_deg": float(law.mean()),
        "law_median_episode_rms_deg": float(np.median(law)),
        "law_departures": int(sum(r["law_termination"] != "time_limit" for r in rows)),
        "mpc_mean_episode_rms_deg": float(mpc.mean()),
        "mpc_median_episode_rms_deg": float(np.median(mpc)),
        "mpc_departures": int(sum(r["mpc_termination"] != "time_limit" for r in rows)),
        "law_pooled_rms_deg": _pooled(rows, "law"),
        "mpc_pooled_rms_deg": _pooled(rows),
        "mpc_vs_law": float(mpc.mean() / law.mean()),
        "per_episode": rows,
    }
    name = f"mpc_{args.model}{'_offset_free' if args.offset_free else ''}{'_narrowed' if args.narrowed else ''}"
    name += f"_{args.seed}.json"
    out = Path(args.out) if args.out else ROOT / "bench" / "results" / name
    out.write_text(json.dumps(summary, indent=1, allow_nan=False))
    print({k: v for k, v in summary.items() if k != "per_episode"})


if __name__ == "__main__":
    main()
