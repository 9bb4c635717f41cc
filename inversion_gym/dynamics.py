"""The aircraft model, Eq. (1): x' = f(x) + B(x) u.

State ``x = [p, q, r, alpha, beta, phi, theta]`` (rad/s, rad), input ``u = [da, dr, de]`` (rad).

The kernels (``*_kernel``) are numba-compiled scalar code taking the parameter vector
``AircraftParams.array``; the public functions accept ``AircraftParams`` and both single ``(7,)``/``(3,)``
and batched ``(N, 7)``/``(N, 3)`` arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .aircraft import AP, AircraftParams
from .jit import kernel
from .packing import Layout

__all__ = [
    "f",
    "B",
    "state_derivative",
    "rk4_step",
    "STATE_NAMES",
    "INPUT_NAMES",
    "SURFACES",
    "X",
    "U",
    "GUST",
    "RK4",
    "trig",
]

STATE_NAMES = ("p", "q", "r", "alpha", "beta", "phi", "theta")
INPUT_NAMES = ("da", "dr", "de")
#: The control surfaces, in the order of u.
SURFACES = ("aileron", "rudder", "elevator")
#: The state x of Eq. (1).
X = Layout(
    "x",
    (
        ("p", 1, "roll rate, rad/s"),
        ("q", 1, "pitch rate, rad/s"),
        ("r", 1, "yaw rate, rad/s"),
        ("alpha", 1, "angle of attack, rad"),
        ("beta", 1, "sideslip, rad"),
        ("phi", 1, "bank angle, rad"),
        ("theta", 1, "pitch angle, rad"),
    ),
)
#: The surfaces u of Eq. (1): the one definition of the surface indices.
U = Layout("u", tuple((name, 1, f"{surface}, rad") for name, surface in zip(INPUT_NAMES, SURFACES, strict=True)))
NX, NU = X.size, U.size
#: The gust as Eq. (1) reads it (``air_state_kernel``): the air's rotation and its velocity over V, body axes.
GUST = Layout(
    "gust",
    (
        ("p", 1, "p_g, rad/s"),
        ("q", 1, "q_g, rad/s"),
        ("r", 1, "r_g, rad/s"),
        ("w", 1, "w_g / V, rad"),
        ("v", 1, "v_g / V, rad"),
    ),
)


@kernel
def trig(x):
    """(sin phi, cos phi, sin theta, cos theta) at x."""
    return math.sin(x[X.phi]), math.cos(x[X.phi]), math.sin(x[X.theta]), math.cos(x[X.theta])


@kernel
def drift_kernel(x, P, out):
    """f(x) of Eq. (1) into ``out`` (7,)."""
    drift_trig_kernel(x, P, out, *trig(x))


@kernel
def drift_trig_kernel(x, P, out, sphi, cphi, sth, cth):
    """``drift_kernel`` given sin, cos of phi and theta (so that callers can share them)."""
    drift_air_trig_kernel(x, x, P, out, sphi, cphi, sth, cth)


@kernel
def drift_air_trig_kernel(x, xa, P, out, sphi, cphi, sth, cth):
    """f of Eq. (1) in moving air: the aerodynamic terms at the air-relative state ``xa`` (p, q, r, alpha,
    beta relative to the air; ``air_state_kernel``), the kinematic and inertial terms at x. The pitch
    row's alpha-dot terms (mbar_q = m_q + m_alphadot, and -m_alphadot p beta) are kinematic: M_alphadot
    multiplies the kinematic alpha' = q - p beta + ...; the gust's own rate w_g'/V is left out. With
    ``xa`` x this is ``drift_trig_kernel``, bit for bit."""
    p, q, r, alpha, beta = x[X.p], x[X.q], x[X.r], x[X.alpha], x[X.beta]
    pa, qa, ra, betaa = xa[X.p], xa[X.q], xa[X.r], xa[X.beta]
    dalpha = alpha - P[AP.alpha0]
    dalphaa = xa[X.alpha] - P[AP.alpha0]
    tth = sth / cth
    gv = P[AP.g_over_V]
    grav = gv * (cth * cphi - P[AP.cos_theta0])
    out[X.p] = (
        P[AP.l_beta] * betaa
        + P[AP.l_q] * qa
        + P[AP.l_r] * ra
        + (P[AP.l_betaalpha] * betaa + P[AP.l_ralpha] * ra) * dalphaa
        + P[AP.l_p] * pa
        - P[AP.i1] * q * r
    )
    out[X.q] = (
        P[AP.mbar_alpha] * dalphaa
        + P[AP.mbar_q] * q
        + P[AP.i2] * p * r
        - P[AP.m_alphadot] * p * beta
        + P[AP.m_alphadot] * grav
        + (P[AP.mbar_q] - P[AP.m_alphadot]) * (qa - q)
    )
    out[X.r] = (
        P[AP.n_beta] * betaa
        + P[AP.n_r] * ra
        + P[AP.n_p] * pa
        + P[AP.n_palpha] * pa * dalphaa
        - P[AP.i3] * p * q
        + P[AP.n_q] * qa
    )
    out[X.alpha] = q - p * beta + P[AP.z_alpha] * dalphaa + grav
    out[X.beta] = P[AP.y_beta] * betaa + p * (P[AP.sin_alpha0] + dalpha) - r * P[AP.cos_alpha0] + gv * cth * sphi
    out[X.phi] = p + q * tth * sphi + r * tth * cphi
    out[X.theta] = q * cphi - r * sphi


@kernel
def air_state_kernel(x, gust, xa):
    """The air-relative state into ``xa``: ``gust`` = (p_g, q_g, r_g, w_g / V, v_g / V) (rad/s, rad), the
    air's rotation and velocity in body axes; the aircraft moves relative to the air at p - p_g, ...,
    alpha - w_g / V, beta - v_g / V (small angles); phi and theta are copied."""
    for i in range(3):  # p, q, r
        xa[X.p + i] = x[X.p + i] - gust[GUST.p + i]
    xa[X.alpha] = x[X.alpha] - gust[GUST.w]
    xa[X.beta] = x[X.beta] - gust[GUST.v]
    xa[X.phi] = x[X.phi]
    xa[X.theta] = x[X.theta]


@kernel
def control_derivatives(x, P):
    """The entries of B(x) that Eq. (1) makes nonzero, as a tuple: (B_p,da, B_p,dr, B_q,de, B_r,da, B_r,dr,
    B_alpha,de, B_beta,da, B_beta,dr). Rows (p, q, r) are the decoupling matrix D1 of Eq. (4); only the
    aileron entries depend on the state (through dalpha)."""
    dalpha = x[X.alpha] - P[AP.alpha0]
    return (
        P[AP.l_da] + P[AP.l_alphada] * dalpha,
        P[AP.l_dr],
        P[AP.mbar_de],
        P[AP.n_da] + P[AP.n_alphada] * dalpha,
        P[AP.n_dr],
        P[AP.z_de],
        P[AP.y_da],
        P[AP.y_dr],
    )


@kernel
def input_matrix_kernel(x, P, out):
    """B(x) of Eq. (1) into ``out`` (7, 3)."""
    b_pa, b_pr, b_qe, b_ra, b_rr, b_ae, b_ba, b_br = control_derivatives(x, P)
    out[:] = 0.0
    out[X.p, U.da], out[X.p, U.dr] = b_pa, b_pr
    out[X.q, U.de] = b_qe
    out[X.r, U.da], out[X.r, U.dr] = b_ra, b_rr
    out[X.alpha, U.de] = b_ae
    out[X.beta, U.da], out[X.beta, U.dr] = b_ba, b_br


@kernel
def xdot_trig_kernel(x, u, P, out, sphi, cphi, sth, cth):
    """``xdot_kernel`` given sin, cos of phi and theta."""
    xdot_air_trig_kernel(x, x, u, P, out, sphi, cphi, sth, cth)


@kernel
def xdot_air_trig_kernel(x, xa, u, P, out, sphi, cphi, sth, cth):
    """x' of Eq. (1) in moving air (``drift_air_trig_kernel``); B's aileron entries see the air-relative
    alpha."""
    drift_air_trig_kernel(x, xa, P, out, sphi, cphi, sth, cth)
    b_pa, b_pr, b_qe, b_ra, b_rr, b_ae, b_ba, b_br = control_derivatives(xa, P)
    out[X.p] += b_pa * u[U.da] + b_pr * u[U.dr]
    out[X.q] += b_qe * u[U.de]
    out[X.r] += b_ra * u[U.da] + b_rr * u[U.dr]
    out[X.alpha] += b_ae * u[U.de]
    out[X.beta] += b_ba * u[U.da] + b_br * u[U.dr]


@kernel
def xdot_air_kernel(x, u, gust, P, out, xa):
    """x' = f + B u in moving air into ``out`` (7,); ``gust`` as ``air_state_kernel`` reads it, ``xa``
    (7,) scratch for the air-relative state."""
    air_state_kernel(x, gust, xa)
    xdot_air_trig_kernel(x, xa, u, P, out, *trig(x))


@kernel
def xdot_kernel(x, u, P, out):
    """x' = f(x) + B(x) u into ``out`` (7,)."""
    xdot_trig_kernel(x, u, P, out, *trig(x))


#: The flat RK4 scratch of ``rk4_kernel``.
RK4 = Layout(
    "RK4 scratch",
    (
        ("stages", 4 * NX, "the four stage states at which the slopes are taken (t, t + h/2, t + h/2, t + h)"),
        ("slopes", 4 * NX, "the four slopes"),
        ("air", NX, "the air-relative state (moving air only)"),
    ),
)


@kernel
def rk4_kernel(x, u, h, P, W):
    """One classical RK4 step of Eq. (1) with u held, advancing x (7,) in place.

    ``W`` (``RK4.size``,) is scratch; on return ``W[RK4.stages + 7 k : ... + 7]`` holds the state at which
    slope k was taken (at t, t + h/2, t + h/2, t + h) and ``W[RK4.slopes + 7 k : ... + 7]`` the slope, so
    that a caller can integrate quantities driven by the state (the controller's integrators) with the
    same stages.
    """
    rk4_trig_kernel(x, u, h, P, W, *trig(x))


@kernel
def rk4_trig_kernel(x, u, h, P, W, sphi, cphi, sth, cth):
    """``rk4_kernel`` given sin, cos of phi and theta at x (the first slope's), e.g. from the law."""
    rk4_air_trig_kernel(x, u, W, h, P, W, sphi, cphi, sth, cth, False)


@kernel
def rk4_air_trig_kernel(x, u, gust, h, P, W, sphi, cphi, sth, cth, moving):
    """``rk4_trig_kernel`` in moving air (``moving``): the gust (as ``air_state_kernel`` reads it) held over
    the step; in still air ``gust`` is not read."""
    st, sl = RK4.stages, RK4.slopes
    x1, x2, x3, x4 = W[st : st + NX], W[st + NX : st + 2 * NX], W[st + 2 * NX : st + 3 * NX], W[st + 3 * NX : sl]
    k1, k2, k3, k4 = W[sl : sl + NX], W[sl + NX : sl + 2 * NX], W[sl + 2 * NX : sl + 3 * NX], W[sl + 3 * NX : RK4.air]
    xa = W[RK4.air : RK4.air + NX]
    for i in range(NX):
        x1[i] = x[i]
    if moving:
        air_state_kernel(x1, gust, xa)
        xdot_air_trig_kernel(x1, xa, u, P, k1, sphi, cphi, sth, cth)
    else:
        xdot_trig_kernel(x1, u, P, k1, sphi, cphi, sth, cth)
    for i in range(NX):
        x2[i] = x[i] + 0.5 * h * k1[i]
    _slope(x2, u, gust, P, k2, xa, moving)
    for i in range(NX):
        x3[i] = x[i] + 0.5 * h * k2[i]
    _slope(x3, u, gust, P, k3, xa, moving)
    for i in range(NX):
        x4[i] = x[i] + h * k3[i]
    _slope(x4, u, gust, P, k4, xa, moving)
    for i in range(NX):
        x[i] = x1[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@kernel
def _slope(x, u, gust, P, out, xa, moving):
    if moving:
        xdot_air_kernel(x, u, gust, P, out, xa)
    else:
        xdot_kernel(x, u, P, out)


@njit(cache=True, error_model="numpy")
def _batched_xdot(X, U, P, out):
    for n in range(X.shape[0]):
        xdot_kernel(X[n], U[n], P, out[n])


@njit(cache=True, error_model="numpy")
def _batched_drift(X, P, out):
    for n in range(X.shape[0]):
        drift_kernel(X[n], P, out[n])


@njit(cache=True, error_model="numpy")
def _batched_B(X, P, out):
    for n in range(X.shape[0]):
        input_matrix_kernel(X[n], P, out[n])


@njit(cache=True, error_model="numpy")
def _batched_rk4(X, U, dt, P, substeps, out):
    h = dt / substeps
    W = np.empty(RK4.size)
    for n in range(X.shape[0]):
        out[n] = X[n]
        for _ in range(substeps):
            rk4_kernel(out[n], U[n], h, P, W)


def _as_states(x) -> tuple[np.ndarray, bool]:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1 and x.shape[0] == 7:
        return x[None, :], True
    if x.ndim == 2 and x.shape[1] == 7:
        return np.ascontiguousarray(x), False
    raise ValueError(f"state x must have shape (7,) or (N, 7), got {x.shape}")


def _as_inputs(u, n: int, single: bool) -> np.ndarray:
    u = np.asarray(u, dtype=np.float64)
    want = (3,) if single else (n, 3)
    if u.shape == want:
        return u[None, :] if single else np.ascontiguousarray(u)
    raise ValueError(f"input u must have shape {want} to match x, got {u.shape}")


def _params_array(params: AircraftParams) -> np.ndarray:
    if not isinstance(params, AircraftParams):
        raise ValueError(f"params must be an AircraftParams, got {type(params).__name__}")
    return params.array


def f(x, params: AircraftParams) -> np.ndarray:
    """The drift f(x) of Eq. (1): shape (7,) or (N, 7)."""
    X, single = _as_states(x)
    out = np.empty_like(X)
    _batched_drift(X, _params_array(params), out)
    return out[0] if single else out


def B(x, params: AircraftParams) -> np.ndarray:
    """The input matrix B(x) of Eq. (1): shape (7, 3) or (N, 7, 3)."""
    X, single = _as_states(x)
    out = np.empty((X.shape[0], 7, 3))
    _batched_B(X, _params_array(params), out)
    return out[0] if single else out


def state_derivative(x, u, params: AircraftParams) -> np.ndarray:
    """x' = f(x) + B(x) u, Eq. (1), for x (7,) with u (3,), or x (N, 7) with u (N, 3)."""
    X, single = _as_states(x)
    U = _as_inputs(u, X.shape[0], single)
    out = np.empty_like(X)
    _batched_xdot(X, U, _params_array(params), out)
    return out[0] if single else out


def rk4_step(x, u, dt: float, params: AircraftParams, substeps: int = 1) -> np.ndarray:
    """Advance Eq. (1) by ``dt`` with u held, in ``substeps`` classical RK4 steps."""
    X, single = _as_states(x)
    U = _as_inputs(u, X.shape[0], single)
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite number, got {dt!r}")
    out = np.empty_like(X)
    _batched_rk4(X, U, float(dt), _params_array(params), int(substeps), out)
    return out[0] if single else out
