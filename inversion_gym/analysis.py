"""Roll coupling: the pseudo-steady rolling states of Eq. (1), continued in aileron, and their limit points.

With the bank and pitch angles frozen, the first five rows of Eq. (1) at fixed elevator ``de`` and rudder
``dr`` are five equations in the five rates and angles ``z = (p, q, r, alpha, beta)`` and the aileron:

    F(z, da) = [pdot, qdot, rdot, alphadot, betadot](z, phi, theta; da, dr, de) = 0.

Their solution set is a curve in (z, da). It is followed by pseudo-arclength continuation (Keller 1977;
Allgower & Georg, *Introduction to Numerical Continuation Methods*, 1990, ch. 2): an Euler predictor
along the unit tangent ``t`` (the null vector of F's 5 x 6 Jacobian), then Newton on F = 0 with
``t . (w - w_predicted) = 0``, the step length grown while Newton converges fast and cut while it does
not. A limit (turning) point of the aileron is where the tangent's aileron component changes sign; it is
located by Brent's method on the arclength, so that the located point lies on the curve. Each point's
stability is the number of eigenvalues of dF/dz with positive real part.

With phi and theta frozen, F is a polynomial of degree two in (z, da), so central differences give its
Jacobian exactly up to rounding (no truncation error); the Jacobian is built from ``dynamics`` alone,
the one implementation of Eq. (1).

PITCON's "aircraft stability problem" (Rheinboldt & Burkardt, ACM TOMS 596, 1983) is this system for
condition I with the gravity terms and alpha0 dropped (``pitcon_model``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .aircraft import AircraftParams, load_condition
from .dynamics import INPUT_NAMES, STATE_NAMES, U, X, state_derivative
from .reference import ROLL_RATE, Reference
from .simulation import SimResult, simulate

__all__ = [
    "PSEUDO_STEADY_NAMES",
    "PITCON_ELEVATORS",
    "PseudoSteady",
    "Branch",
    "LimitPoint",
    "pitcon_model",
    "trim",
    "continue_branch",
    "roll_coupling",
    "aileron_ramp",
    "law_roll",
    "OpenLoopRun",
    "JUMP_ELEVATOR",
    "JUMP_AILERON",
]

#: The unknowns z of F(z, da) = 0: the first five states of Eq. (1).
PSEUDO_STEADY_NAMES = STATE_NAMES[:5]
N_Z = len(PSEUDO_STEADY_NAMES)
#: Index of the aileron in the continuation vector w = (z, da).
W_AILERON = N_Z
#: The elevator settings (rad) of PITCON's aircraft stability runs.
PITCON_ELEVATORS = (-0.05, -0.008, 0.0, 0.05, 0.1)
#: Central-difference step of the Jacobian (exact for F's quadratic terms; only rounding remains).
_FD_STEP = 1e-3


def pitcon_model(condition: str = "I") -> AircraftParams:
    """The condition with g/V = 0 and alpha0 = 0: the reduction PITCON's aircraft problem uses."""
    return load_condition(condition).replace(g_over_V=0.0, alpha0=0.0)


@dataclasses.dataclass(frozen=True)
class PseudoSteady:
    """F(z, da) of the module docstring for one aircraft at fixed elevator, rudder, bank and pitch (rad)."""

    params: AircraftParams
    elevator: float
    rudder: float = 0.0
    phi: float = 0.0
    theta: float = 0.0

    def _states_inputs(self, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        W = np.atleast_2d(W)
        states = np.zeros((len(W), len(STATE_NAMES)))
        states[:, :N_Z] = W[:, :N_Z]
        states[:, X.phi], states[:, X.theta] = self.phi, self.theta
        inputs = np.zeros((len(W), len(INPUT_NAMES)))
        inputs[:, U.da], inputs[:, U.dr], inputs[:, U.de] = W[:, W_AILERON], self.rudder, self.elevator
        return states, inputs

    def residual(self, w) -> np.ndarray:
        """F at w = (p, q, r, alpha, beta, da): shape (5,), or (N, 5) for w of shape (N, 6)."""
        w = np.asarray(w, dtype=np.float64)
        states, inputs = self._states_inputs(w)
        out = state_derivative(states, inputs, self.params)[:, :N_Z]
        return out[0] if w.ndim == 1 else out

    def jacobian(self, w) -> np.ndarray:
        """dF/dw at w: shape (5, 6), columns (p, q, r, alpha, beta, da); central differences (exact here)."""
        w = np.asarray(w, dtype=np.float64)
        steps = _FD_STEP * np.eye(N_Z + 1)
        values = self.residual(np.concatenate([w + steps, w - steps]))
        return ((values[: N_Z + 1] - values[N_Z + 1 :]) / (2 * _FD_STEP)).T

    def unstable_count(self, w) -> int:
        """How many eigenvalues of dF/dz (the frozen-angle linearization) have a positive real part."""
        return int(np.sum(np.linalg.eigvals(self.jacobian(w)[:, :N_Z]).real > 0.0))


@dataclasses.dataclass(frozen=True)
class LimitPoint:
    """A turning point of the aileron along a branch."""

    elevator: float
    aileron: float
    state: tuple[float, ...]  # (p, q, r, alpha, beta), rad and rad/s
    residual: float  # max |F| at the point
    smallest_singular_value: float  # of dF/dz: zero at an exact limit point
    unstable_before: int  # eigenvalues of dF/dz with Re > 0 just before the point along the branch
    unstable_after: int

    def as_dict(self) -> dict:
        return dataclasses.asdict(self) | {"state": list(self.state)}


@dataclasses.dataclass(frozen=True)
class Branch:
    """A continued branch: points ``w`` (n, 6) = (p, q, r, alpha, beta, da), each point's unstable count."""

    elevator: float
    w: np.ndarray
    unstable: np.ndarray
    limit_points: tuple[LimitPoint, ...]

    @property
    def aileron(self) -> np.ndarray:
        return self.w[:, W_AILERON]

    @property
    def stable(self) -> np.ndarray:
        return self.unstable == 0


def _correct(system: PseudoSteady, w_pred, t, anchor, s, tol=1e-12, max_iter=10):
    """Newton on F(w) = 0, t . (w - anchor) = s from w_pred. Returns (w, iterations) or (None, max_iter)."""
    w = w_pred.copy()
    for k in range(1, max_iter + 1):
        J = system.jacobian(w)
        g = np.append(system.residual(w), t @ (w - anchor) - s)
        try:
            dw = np.linalg.solve(np.vstack([J, t]), -g)
        except np.linalg.LinAlgError:
            return None, max_iter
        w = w + dw
        if not np.all(np.isfinite(w)):
            return None, max_iter
        if np.max(np.abs(dw)) <= tol * (1.0 + np.max(np.abs(w))):
            return w, k
    return None, max_iter


def _tangent(system: PseudoSteady, w, previous) -> np.ndarray:
    """The unit null vector of dF/dw at w, oriented along ``previous`` (or with da increasing)."""
    J = system.jacobian(w)
    if previous is None:
        t = np.linalg.svd(J)[2][-1]
        return t if t[W_AILERON] >= 0 else -t
    t = np.linalg.solve(np.vstack([J, previous]), np.append(np.zeros(N_Z), 1.0))
    return t / np.linalg.norm(t)


def trim(system: PseudoSteady, aileron: float = 0.0, z0=None, tol=1e-13) -> np.ndarray:
    """The steady state z at a fixed aileron by Newton from ``z0`` (default: rest at alpha = alpha0);
    returns w (6,)."""
    if z0 is None:
        z0 = np.zeros(N_Z)
        z0[X.alpha] = system.params.alpha0
    z = np.array(z0, dtype=np.float64)
    for _ in range(50):
        w = np.append(z, aileron)
        step = np.linalg.solve(system.jacobian(w)[:, :N_Z], -system.residual(w))
        z = z + step
        if np.max(np.abs(step)) <= tol * (1.0 + np.max(np.abs(z))):
            return np.append(z, aileron)
    raise RuntimeError(f"no steady state found at elevator {system.elevator} and aileron {aileron}")


def _locate_limit_point(system: PseudoSteady, w0, t0, s_end, before, after) -> LimitPoint:
    """The point on the branch between w0 (arclength 0) and s_end where the tangent's da component is 0."""

    def point(s):
        return _correct(system, w0 + s * t0, t0, w0, s, tol=1e-14, max_iter=30)[0]

    def da_slope(s):
        return _tangent(system, point(s), t0)[W_AILERON]

    s_star = brentq(da_slope, 0.0, s_end, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    w = point(s_star)
    return LimitPoint(
        elevator=system.elevator,
        aileron=float(w[W_AILERON]),
        state=tuple(float(v) for v in w[:N_Z]),
        residual=float(np.max(np.abs(system.residual(w)))),
        smallest_singular_value=float(np.linalg.svd(system.jacobian(w)[:, :N_Z], compute_uv=False)[-1]),
        unstable_before=before,
        unstable_after=after,
    )


def continue_branch(
    system: PseudoSteady,
    start,
    direction: int = 1,
    max_aileron: float = 1.0,
    ds: float = 0.01,
    ds_min: float = 1e-8,
    ds_max: float = 0.05,
    max_steps: int = 20000,
    max_turn: float = 0.2,
) -> Branch:
    """Follow the branch through ``start`` (a point w on it) while |da| <= ``max_aileron``.

    ``direction`` +1 starts with da increasing, -1 decreasing. The step grows 1.5x after a Newton
    correction of at most 3 iterations and is halved after a failed one or a tangent that turned by more
    than ``max_turn`` rad. Stops at |da| > max_aileron, back at the start (a closed branch), or at
    ``max_steps``.
    """
    if direction not in (1, -1):
        raise ValueError(f"direction must be 1 or -1, got {direction!r}")
    w = np.asarray(start, dtype=np.float64)
    t = direction * _tangent(system, w, None)
    points, unstable, limits = [w], [system.unstable_count(w)], []
    travelled = 0.0
    for _ in range(max_steps):
        w_new, iterations = _correct(system, w + ds * t, t, w, ds)
        t_new = None if w_new is None else _tangent(system, w_new, t)
        if w_new is None or math.acos(min(1.0, float(t_new @ t))) > max_turn:
            ds *= 0.5
            if ds < ds_min:
                break
            continue
        n_unstable = system.unstable_count(w_new)
        if t_new[W_AILERON] * t[W_AILERON] < 0:
            limits.append(_locate_limit_point(system, w, t, ds, unstable[-1], n_unstable))
        travelled += ds
        w, t = w_new, t_new
        points.append(w)
        unstable.append(n_unstable)
        if abs(w[W_AILERON]) > max_aileron:
            break
        if travelled > 10 * ds_max and np.linalg.norm(w - points[0]) < ds:
            break
        ds = min(ds * 1.5, ds_max) if iterations <= 3 else ds
    return Branch(system.elevator, np.array(points), np.array(unstable), tuple(limits))


def roll_coupling(
    elevators=PITCON_ELEVATORS, params: AircraftParams | None = None, max_aileron: float = 1.0
) -> dict[float, list[Branch]]:
    """For each elevator: the trim at da = 0 continued both ways in aileron; ``params`` default
    ``pitcon_model()``."""
    params = pitcon_model() if params is None else params
    out = {}
    for de in elevators:
        system = PseudoSteady(params, float(de))
        start = trim(system)
        out[float(de)] = [continue_branch(system, start, d, max_aileron=max_aileron) for d in (-1, 1)]
    return out


#: The open-loop jump shown in the docs: at this elevator the trim branch's first limit point is at
#: da = -0.204973 rad; the ramp goes a little past it, to ``JUMP_AILERON``, and holds: the state lingers
#: near the vanished branch (a saddle-node bottleneck), then jumps to the far one (stable there: the far
#: branch's Hopf point lies near da = -0.2103).
JUMP_ELEVATOR, JUMP_AILERON = -0.008, -0.215


@dataclasses.dataclass(frozen=True)
class OpenLoopRun:
    """An open-loop response: times t (n,) and w (n, 6) = (p, q, r, alpha, beta, da)."""

    t: np.ndarray
    w: np.ndarray
    landing: np.ndarray  # the steady state (6,) the run settles on, by Newton from its last sample


def aileron_ramp(
    system: PseudoSteady,
    start,
    aileron_end: float = JUMP_AILERON,
    ramp_time: float = 21.5,
    duration: float = 50.0,
    sample_dt: float = 0.02,
) -> OpenLoopRun:
    """Eq. (1)'s first five rows (phi, theta frozen, which is exact when g/V = 0) from the steady state
    ``start`` while the aileron ramps linearly to ``aileron_end`` over ``ramp_time`` s and then holds."""
    w0 = np.asarray(start, dtype=np.float64)
    a0 = w0[W_AILERON]

    def aileron(t):
        return a0 + (aileron_end - a0) * min(t / ramp_time, 1.0)

    def rhs(t, z):
        return system.residual(np.append(z, aileron(t)))

    ts = np.arange(int(round(duration / sample_dt)) + 1) * sample_dt
    sol = solve_ivp(rhs, (0.0, ts[-1]), w0[:N_Z], method="DOP853", t_eval=ts, rtol=1e-10, atol=1e-12)
    if not sol.success:
        raise RuntimeError(f"open-loop integration failed: {sol.message}")
    w = np.column_stack([sol.y.T, [aileron(t) for t in ts]])
    return OpenLoopRun(ts, w, trim(system, aileron_end, w[-1, :N_Z]))


def law_roll(
    params: AircraftParams, start, roll_rate_to: float, duration: float = 20.0, sample_dt: float = 0.01
) -> SimResult:
    """The paper's law on the (p, alpha, beta) task (Eqs. (35)-(39)), designed on ``params``' design model,
    from the steady state ``start`` (6,): p follows the paper's roll-rate profile (Sec. V.B, ``ROLL_RATE``) to
    ``roll_rate_to`` while alpha and beta are held at their starting values."""
    w0 = np.asarray(start, dtype=np.float64)
    x0 = np.zeros(len(STATE_NAMES))
    x0[:N_Z] = w0[:N_Z]
    held = (w0[X.p], w0[X.alpha], w0[X.beta])
    reference = Reference(initial=held, terminal=(roll_rate_to, held[1], held[2]), lambda_c=1.0, roll_rate=ROLL_RATE)
    return simulate(
        params, params.design_model(), "p_alpha_beta", reference, duration=duration, sample_dt=sample_dt, x0=x0
    )
