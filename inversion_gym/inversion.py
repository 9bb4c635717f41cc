"""The nonlinear-inversion controller, Eqs. (6) to (39).

Inner loop (Sec. III), Eq. (6), and its roll-rate-integral variant, Eq. (31)::

    u = D1^-1 [ -c1(x) + yc_dot - Lambda (y - yc) - (lambda0 * w_p, 0, 0) ]

Outer loops (Sec. IV) produce ``yc = (p_c, q_c, r_c)`` and ``yc_dot`` from the state, the reference and
the integral ``w`` of the tracking error ``z_tilde``:

* ``"phi_alpha_beta"``: Eqs. (8)-(21), z1 = (phi, alpha, beta), ``yc = G1^-1 [-h1 + zc1' - mu1 z1_tilde - mu0 w1]``;
* ``"phi_theta_beta"``: Eqs. (22)-(30), z2 = (phi, theta, beta), same form with h2, G2;
* ``"p_alpha_beta"``:   Eqs. (31)-(39), p_c given, (q_c, r_c) = G3^-1 [-h3(p_c) + zc3' - mu1 z3_tilde - mu0 w3].

``yc_dot`` is analytic: with the design model (y_da = y_dr = z_de = 0) the kinematic rows of Eq. (1) do not
depend on u, so ``dh/dt = L_f h`` and ``dG/dt = L_f G`` (Eqs. 17-20), written out below term by term; then
``yc_dot = G^-1 [v_dot - (L_f G) yc]``, which is Eq. (21) / (30) / (39).

The law reads only the drift f and D1 of the parameters it is given, never y_da, y_dr or z_de, so it is
the design model of whatever ``AircraftParams`` it is built on.

Singular sets: D1 (set M, Eq. 5), G1 (M1, Eq. 9), G2 (M2, Eq. 23). Nearness is the determinant divided by
its trim value; below ``singular_tol`` the controller raises ``SingularSetError`` (or, in the kernels,
returns the set's status code), never NaN or inf.

Integrator vector ``xi`` (4,): for the phi tasks ``(w_1, w_2, w_3, 0)`` = integral of z_tilde; for the
p task ``(w_alpha, w_beta, 0, w_p)`` with ``w_p`` the integral of ``p - p_c`` of Eq. (31).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .aircraft import AircraftParams
from .dynamics import (
    ALPHA0,
    COS_ALPHA0,
    COS_THETA0,
    G_OVER_V,
    L_DA,
    L_DR,
    N_DA,
    N_DR,
    SIN_ALPHA0,
    X_ALPHA,
    X_BETA,
    X_P,
    X_PHI,
    X_Q,
    X_R,
    X_THETA,
    Y_BETA,
    Z_ALPHA,
    control_derivatives,
    drift_trig_kernel,
)
from .jit import kernel
from .reference import Reference, reference_kernel
from .saturation import (
    BETA_FLOOR_DEG,
    SAT_ALPHA_BAND,
    SAT_ALPHA_RATE,
    SAT_ATTITUDE,
    SAT_ATTITUDE_GAIN,
    SAT_BETA_HOLD,
    SAT_RECONFIGURE,
    SAT_RECONFIGURE_GAIN,
    SAT_RECONFIGURE_RATE_GAIN,
    SAT_ROLL_RATE_MAX,
    SAT_THETA_ON,
    Saturation,
    governed_reference,
    governor_rate,
    prioritized_allocation,
    saturation_response,
)
from .validation import flag, number

__all__ = [
    "TASKS",
    "TASK_PHI_ALPHA_BETA",
    "TASK_PHI_THETA_BETA",
    "TASK_P_ALPHA_BETA",
    "OUTPUT_INDEX",
    "XI_SLOT",
    "SINGULAR_SETS",
    "Gains",
    "SingularSetError",
    "InversionController",
    "ControlOutput",
    "control_given_ref",
    "elevator_out_law",
    "protect_attitude",
    "task_index",
    "tracked_slots",
]

TASKS: tuple[str, ...] = ("phi_alpha_beta", "phi_theta_beta", "p_alpha_beta")
#: Task ids (index into TASKS), as the kernels take them.
TASK_PHI_ALPHA_BETA, TASK_PHI_THETA_BETA, TASK_P_ALPHA_BETA = 0, 1, 2
#: State index of each task's three outputs z (rows follow TASKS): (phi, alpha, beta), (phi, theta, beta),
#: (p, alpha, beta).
OUTPUT_INDEX = np.array([[5, 3, 4], [5, 6, 4], [0, 3, 4]], dtype=np.int64)
#: Integrator slot (index into xi) of each output's error: the phi tasks (w_1, w_2, w_3, 0); the p task
#: (w_alpha, w_beta, 0, w_p) with w_p the roll-rate integral of Eq. (31).
XI_SLOT = np.array([[0, 1, 2], [0, 1, 2], [3, 0, 1]], dtype=np.int64)
#: First output slot whose error is a tracked angle: the p task tracks (alpha, beta) and flies p - p_c as
#: a rate (slot 0), so its scores and tracking integrators skip slot 0.
FIRST_TRACKED = np.array([0, 0, 1], dtype=np.int64)
#: Status codes of the kernels: 0 regular, then the singular set reached.
SINGULAR_SETS: tuple[str, ...] = ("", "M", "M1", "M2")
STATUS_OK, STATUS_M, STATUS_M1, STATUS_M2 = 0, 1, 2, 3


def task_index(task: str) -> int:
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; valid tasks are {list(TASKS)}")
    return TASKS.index(task)


def tracked_slots(task: str) -> slice:
    """The output slots scored as tracked angles: all three, or (alpha, beta) for the p task."""
    return slice(int(FIRST_TRACKED[task_index(task)]), 3)


class SingularSetError(RuntimeError):
    """The state reached a singular set of the law in use (M, M1 or M2)."""

    def __init__(self, set_name: str, nearness: float, t: float | None = None):
        self.set_name = set_name
        self.nearness = nearness
        self.t = t
        at = "" if t is None else f" at t = {t:.4g} s"
        super().__init__(f"state reached singular set {set_name}{at}: |det| / |det at trim| = {nearness:.3g}")


@dataclasses.dataclass(frozen=True)
class Gains:
    """Gains of Sec. V: Lambda = diag(lambda1..3), lambda0 of Eq. (31), outer mu1 = 2 zeta wn, mu0 = wn^2."""

    lambda1: float = 5.0
    lambda2: float = 5.0
    lambda3: float = 5.0
    lambda0: float = 0.0
    mu1: float = 2 * 0.707 * 9.0
    mu0: float = 81.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            positive = field.name in ("lambda1", "lambda2", "lambda3", "mu0")
            value = number(f"Gains.{field.name}", getattr(self, field.name), low=0.0, low_open=positive)
            object.__setattr__(self, field.name, value)

    @classmethod
    def paper(cls, task: str) -> Gains:
        """Sec. V: Lambda = diag(5, 5, 5), wn = 9; for (p, alpha, beta) lambda1 = 12.726, lambda0 = 81."""
        task_index(task)
        if task == "p_alpha_beta":
            return cls(lambda1=2 * 0.707 * 9.0, lambda0=81.0)
        return cls()

    @property
    def array(self) -> np.ndarray:
        return np.array([self.lambda1, self.lambda2, self.lambda3, self.lambda0, self.mu1, self.mu0])


# ---------------------------------------------------------------------------------------------------
# Kernels
# ---------------------------------------------------------------------------------------------------
@kernel
def z_tilde(task, x, ref):
    """The output error z - z_c of the task's three outputs (``OUTPUT_INDEX``) against the reference values
    ``ref`` (slots 0-2), as a tuple; for the p task slot 0 is p - p_c."""
    return (
        x[OUTPUT_INDEX[task, 0]] - ref[0],
        x[OUTPUT_INDEX[task, 1]] - ref[1],
        x[OUTPUT_INDEX[task, 2]] - ref[2],
    )


@kernel
def integrator_rate(task, x, ref, out):
    """xi' (4,): each output's error z - z_c in its integrator slot (``XI_SLOT``), the unused slot 0."""
    e = z_tilde(task, x, ref)
    for i in range(4):
        out[i] = 0.0
    for j in range(3):
        out[XI_SLOT[task, j]] = e[j]


@kernel
def integrate_over_rk4_step(task, stages, ref_start, ref_mid, ref_end, h, xi):
    """Advance the integrators xi by one RK4 step of length h, in place, with xi' = z - z_c taken at the
    plant's four RK4 stage states ``stages`` (28,: ``dynamics.rk4_kernel``'s scratch) and the reference at
    t, t + h/2 (twice) and t + h."""
    e1 = z_tilde(task, stages[0:7], ref_start)
    e2 = z_tilde(task, stages[7:14], ref_mid)
    e3 = z_tilde(task, stages[14:21], ref_mid)
    e4 = z_tilde(task, stages[21:28], ref_end)
    for j in range(3):
        xi[XI_SLOT[task, j]] += h / 6.0 * (e1[j] + 2.0 * e2[j] + 2.0 * e3[j] + e4[j])


@kernel
def outer_kernel(task, x, xi, ref, P, gains, fd, yc, ycd, xid, sphi, cphi, sth, cth):
    """Outer loop: (yc, yc_dot, xi_dot) into the output arrays; returns (status, nearness of G).

    ``ref`` (9,) is the reference at the present time (``reference_kernel``); ``fd`` the design-model
    drift f(x), whose kinematic rows are x' along the design model; then sin, cos of phi and theta.
    Scalar code, no allocation.
    """
    beta = x[4]
    dalpha = x[3] - P[ALPHA0]
    sa = P[SIN_ALPHA0] + dalpha
    ca = P[COS_ALPHA0]
    gv = P[G_OVER_V]
    mu1, mu0 = gains[4], gains[5]
    alphad, betad, phid, thetad = fd[3], fd[4], fd[5], fd[6]
    integrator_rate(task, x, ref, xid)
    zt0, zt1, zt2 = z_tilde(task, x, ref)

    if task == TASK_P_ALPHA_BETA:  # Eqs. (35), (39); G3 = diag(1, -cos alpha0) is regular on M
        pc, pcd = ref[0], ref[3]
        h31 = P[Z_ALPHA] * dalpha + gv * (cth * cphi - P[COS_THETA0]) - pc * beta
        h32 = P[Y_BETA] * beta + gv * cth * sphi + pc * sa
        dh31 = P[Z_ALPHA] * alphad - pc * betad - gv * sth * cphi * thetad - gv * cth * sphi * phid - beta * pcd
        dh32 = pc * alphad + P[Y_BETA] * betad - gv * sth * sphi * thetad + gv * cth * cphi * phid + sa * pcd
        yc[0] = pc
        yc[1] = -h31 + ref[4] - mu1 * zt1 - mu0 * xi[0]
        yc[2] = (-h32 + ref[5] - mu1 * zt2 - mu0 * xi[1]) / (-ca)
        ycd[0] = pcd
        ycd[1] = -dh31 + ref[7] - mu1 * (alphad - ref[4]) - mu0 * zt1
        ycd[2] = (-dh32 + ref[8] - mu1 * (betad - ref[5]) - mu0 * zt2) / (-ca)
        return STATUS_OK, 1.0

    sec_th = 1.0 / cth
    tan_th = sth * sec_th
    sec2_th = sec_th * sec_th
    # G = [[1, g01, g02], [g10, g11, g12], [g20, 0, g22]] and its Lie derivative Gd (same pattern).
    g01, g02 = tan_th * sphi, tan_th * cphi  # row phi' (Eqs. 8, 22)
    d01 = sec2_th * thetad * sphi + tan_th * cphi * phid
    d02 = sec2_th * thetad * cphi - tan_th * sphi * phid
    g20, g22, d20 = sa, -ca, alphad  # row beta'
    h2 = P[Y_BETA] * beta + gv * cth * sphi
    hd2 = P[Y_BETA] * betad - gv * sth * sphi * thetad + gv * cth * cphi * phid
    if task == TASK_PHI_ALPHA_BETA:  # Eq. (8), row alpha' = [-beta, 1, 0]
        zd1 = alphad
        h1 = P[Z_ALPHA] * dalpha + gv * (cth * cphi - P[COS_THETA0])
        hd1 = P[Z_ALPHA] * alphad - gv * sth * cphi * thetad - gv * cth * sphi * phid
        g10, g11, g12 = -beta, 1.0, 0.0
        d10, d11, d12 = -betad, 0.0, 0.0
    else:  # (phi, theta, beta): Eq. (22), row theta' = [0, cos phi, -sin phi]
        zd1 = thetad
        h1 = 0.0
        hd1 = 0.0
        g10, g11, g12 = 0.0, cphi, -sphi
        d10, d11, d12 = 0.0, -sphi * phid, -cphi * phid
    # cofactors (g00 = 1, g21 = 0)
    c00 = g11 * g22
    c01 = -(g10 * g22 - g12 * g20)
    c02 = -g11 * g20
    det = c00 + g01 * c01 + g02 * c02
    nearness = abs(det) / ca
    if not nearness >= gains[6]:  # also catches NaN
        return (STATUS_M1 if task == TASK_PHI_ALPHA_BETA else STATUS_M2), nearness
    inv_det = 1.0 / det
    i00, i01, i02 = c00 * inv_det, -(g01 * g22) * inv_det, (g01 * g12 - g02 * g11) * inv_det
    i10, i11, i12 = c01 * inv_det, (g22 - g02 * g20) * inv_det, (g02 * g10 - g12) * inv_det
    i20, i21, i22 = c02 * inv_det, (g01 * g20) * inv_det, (g11 - g01 * g10) * inv_det
    # v = -h + zc' - mu1 z~ - mu0 w and its derivative along the design model (Eqs. 12, 21, 25, 30)
    v0 = ref[3] - mu1 * zt0 - mu0 * xi[0]
    v1 = -h1 + ref[4] - mu1 * zt1 - mu0 * xi[1]
    v2 = -h2 + ref[5] - mu1 * zt2 - mu0 * xi[2]
    y0 = i00 * v0 + i01 * v1 + i02 * v2
    y1 = i10 * v0 + i11 * v1 + i12 * v2
    y2 = i20 * v0 + i21 * v1 + i22 * v2
    w0 = ref[6] - mu1 * (phid - ref[3]) - mu0 * zt0 - (d01 * y1 + d02 * y2)
    w1 = -hd1 + ref[7] - mu1 * (zd1 - ref[4]) - mu0 * zt1 - (d10 * y0 + d11 * y1 + d12 * y2)
    w2 = -hd2 + ref[8] - mu1 * (betad - ref[5]) - mu0 * zt2 - d20 * y0
    yc[0], yc[1], yc[2] = y0, y1, y2
    ycd[0] = i00 * w0 + i01 * w1 + i02 * w2
    ycd[1] = i10 * w0 + i11 * w1 + i12 * w2
    ycd[2] = i20 * w0 + i21 * w1 + i22 * w2
    return STATUS_OK, nearness


@kernel
def lateral_nearness(b_pa, b_pr, b_ra, b_rr, P):
    """Nearness of D1's lateral rows to singular: their determinant over its trim value (set M, Eq. 5,
    without the elevator's factor)."""
    return abs((b_pa * b_rr - b_pr * b_ra) / (P[L_DA] * P[N_DR] - P[N_DA] * P[L_DR]))


@kernel
def solve_lateral(b_pa, b_pr, b_ra, b_rr, w0, w2, u):
    """Eq. (6)'s (p, r) rows: (aileron, rudder) into u[0], u[1] from the wanted roll and yaw accelerations
    (w0, w2) less the drift, ``D1_lat^-1 (w0, w2)``."""
    inv_det = 1.0 / (b_pa * b_rr - b_pr * b_ra)
    u[0] = (b_rr * w0 - b_pr * w2) * inv_det
    u[1] = (b_pa * w2 - b_ra * w0) * inv_det


@kernel
def inner_kernel(task, x, xi, yc, ycd, P, gains, fd, u):
    """Inner loop, Eq. (6) (Eq. 31 for the p task): u into ``u``; returns (status, nearness of D1).

    D1 (Eq. 4) is the (p, q, r) rows of the design model's B(x) (``dynamics.control_derivatives``)."""
    b_pa, b_pr, b_qe, b_ra, b_rr, _, _, _ = control_derivatives(x, P)
    nearness = lateral_nearness(b_pa, b_pr, b_ra, b_rr, P)
    if not nearness >= gains[6]:
        u[0] = u[1] = u[2] = 0.0
        return STATUS_M, nearness
    w0 = -fd[0] + ycd[0] - gains[0] * (x[0] - yc[0])
    if task == TASK_P_ALPHA_BETA:
        w0 -= gains[3] * xi[XI_SLOT[task, 0]]
    w1 = -fd[1] + ycd[1] - gains[1] * (x[1] - yc[1])
    w2 = -fd[2] + ycd[2] - gains[2] * (x[2] - yc[2])
    solve_lateral(b_pa, b_pr, b_ra, b_rr, w0, w2, u)
    u[2] = w1 / b_qe
    return STATUS_OK, nearness


#: The alpha tasks' alpha in a reference (9,: values 0-2, rates 3-5, second derivatives 6-8).
REF_ALPHA, REF_ALPHA_RATE = 1, 4


@kernel
def protect_attitude(task, x, ref, sat):
    """The attitude option (``inversion_gym.saturation``) on the law's reference ``ref`` (9,), in place, at
    state x: beyond |theta| = theta_on the alpha reference moves by -k sgn(theta) cos(phi) (|theta| -
    theta_on) and its rate by that expression's rate along Eq. (1)'s kinematics. Returns whether it acted
    (never without the option, within theta_on, or for the (phi, theta, beta) task, which commands theta)."""
    if not sat[SAT_ATTITUDE] > 0.0 or task == TASK_PHI_THETA_BETA:
        return False
    theta = x[X_THETA]
    excess = abs(theta) - sat[SAT_THETA_ON]
    if not excess > 0.0:
        return False
    sign = 1.0 if theta > 0.0 else -1.0
    sphi, cphi, sth, cth = math.sin(x[X_PHI]), math.cos(x[X_PHI]), math.sin(theta), math.cos(theta)
    thetad = x[X_Q] * cphi - x[X_R] * sphi  # Eq. (1)
    phid = x[X_P] + sth / cth * (x[X_Q] * sphi + x[X_R] * cphi)
    k = sat[SAT_ATTITUDE_GAIN]
    ref[REF_ALPHA] -= k * sign * cphi * excess
    ref[REF_ALPHA_RATE] -= k * sign * (cphi * sign * thetad - sphi * phid * excess)
    return True


#: The elevator's slot in a surface vector (da, dr, de).
U_DE = 2
_BETA_FLOOR = math.radians(BETA_FLOOR_DEG)


@kernel
def reconfigures(task, sat):
    """Whether the reconfiguration option applies to the task: the tasks that track alpha."""
    return sat[SAT_RECONFIGURE] > 0.0 and task != TASK_PHI_THETA_BETA


@kernel
def elevator_out_law(x, ref, P, gains, sat, surfaces, u, yc, ycd, fd):
    """The reconfiguration option's law once the elevator has stopped answering (``inversion_gym.saturation``):
    the surfaces u (elevator commanded to 0), the rate command yc (q_c = q: pitch is not commanded) and
    its rate ycd at state x, with the measured surface positions ``surfaces`` (3,). Returns (status,
    nearness of D1's lateral rows).

    Outer loop, from Eq. (1)'s alpha and beta rows along the design model:
    ``alpha' = q - p beta + z_alpha dalpha + grav`` is flown with p: ``p_c = (q + z_alpha dalpha + grav -
    v_alpha) / beta``, ``v_alpha = -k (alpha - alpha_r)`` clipped to the alpha rate, alpha_r the commanded
    alpha clipped to the band (|beta| kept at least ``BETA_FLOOR_DEG`` on the hold's side, p_c clipped to
    the roll-rate limit); ``beta' = y_beta beta + p (sin alpha0 + dalpha) - r cos alpha0 + (g/V) cos theta
    sin phi`` with r: ``r_c = (y_beta beta + p_c (sin alpha0 + dalpha) + (g/V) cos theta sin phi + k (beta -
    beta_hold)) / cos alpha0``. Their rates are analytic, with x' of the design model at the measured
    surfaces (the elevator's position enters q'). Inner loop: Eq. (6)'s (p, r) rows,
    ``(da, dr) = D1_lat^-1 [-c1 + yc' - lambda (y - yc)]``. Without the elevator the design model's alpha
    and beta errors then decay as exp(-k t) and the rate errors as exp(-lambda t) exactly."""
    ca, gv, k, lam = P[COS_ALPHA0], P[G_OVER_V], sat[SAT_RECONFIGURE_GAIN], sat[SAT_RECONFIGURE_RATE_GAIN]
    q, alpha, beta, phi, theta = x[X_Q], x[X_ALPHA], x[X_BETA], x[X_PHI], x[X_THETA]
    sphi, cphi, sth, cth = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    drift_trig_kernel(x, P, fd, sphi, cphi, sth, cth)
    b_pa, b_pr, b_qe, b_ra, b_rr, _, _, _ = control_derivatives(x, P)
    qd = fd[X_Q] + b_qe * surfaces[U_DE]  # the design model's q' at the measured elevator
    alphad, betad, phid, thetad = fd[X_ALPHA], fd[X_BETA], fd[X_PHI], fd[X_THETA]
    dalpha = alpha - P[ALPHA0]
    sa = P[SIN_ALPHA0] + dalpha
    band = sat[SAT_ALPHA_BAND]
    alpha_r = min(max(ref[REF_ALPHA], -band), band)
    v_a, v_ad = -k * (alpha - alpha_r), -k * alphad
    if abs(v_a) > sat[SAT_ALPHA_RATE]:
        v_a, v_ad = math.copysign(sat[SAT_ALPHA_RATE], v_a), 0.0
    grav = gv * (cth * cphi - P[COS_THETA0])
    num = q + P[Z_ALPHA] * dalpha + grav - v_a
    numd = qd + P[Z_ALPHA] * alphad - gv * (sth * cphi * thetad + cth * sphi * phid) - v_ad
    hold = sat[SAT_BETA_HOLD]
    if beta * hold > 0.0 and abs(beta) >= _BETA_FLOOR:
        pc, pcd = num / beta, (numd * beta - num * betad) / (beta * beta)
    else:
        floor = math.copysign(_BETA_FLOOR, hold)
        pc, pcd = num / floor, numd / floor
    if abs(pc) > sat[SAT_ROLL_RATE_MAX]:
        pc, pcd = math.copysign(sat[SAT_ROLL_RATE_MAX], pc), 0.0
    side = P[Y_BETA] * beta + gv * cth * sphi
    rc = (side + pc * sa + k * (beta - hold)) / ca
    rcd = (P[Y_BETA] * betad + gv * (cth * cphi * phid - sth * sphi * thetad) + pcd * sa + pc * alphad + k * betad) / ca
    yc[0], yc[1], yc[2] = pc, q, rc
    ycd[0], ycd[1], ycd[2] = pcd, qd, rcd
    nearness = lateral_nearness(b_pa, b_pr, b_ra, b_rr, P)
    u[U_DE] = 0.0
    if not nearness >= gains[6]:
        u[0] = u[1] = 0.0
        return STATUS_M, nearness
    w0 = -fd[X_P] + pcd - lam * (x[X_P] - pc)
    w2 = -fd[X_R] + rcd - lam * (x[X_R] - rc)
    solve_lateral(b_pa, b_pr, b_ra, b_rr, w0, w2, u)
    return STATUS_OK, nearness


@kernel
def control_given_ref(task, x, xi, ref, P, gains, u, yc, ycd, xid, fd):
    """Outer then inner loop with the reference evaluated into ``ref`` (9,: values, first, second derivatives);
    ``gains`` = (lambda1, lambda2, lambda3, lambda0, mu1, mu0, singular_tol); ``fd`` (7,) is work (receives the
    design drift). Returns (status, nearness of D1, nearness of G); on a singular status u is zero."""
    sphi, cphi, sth, cth = math.sin(x[5]), math.cos(x[5]), math.sin(x[6]), math.cos(x[6])
    return control_given_trig(task, x, xi, ref, P, gains, u, yc, ycd, xid, fd, sphi, cphi, sth, cth)


@kernel
def control_given_trig(task, x, xi, ref, P, gains, u, yc, ycd, xid, fd, sphi, cphi, sth, cth):
    """``control_given_ref`` given sin, cos of phi and theta at x."""
    drift_trig_kernel(x, P, fd, sphi, cphi, sth, cth)
    status, near_g = outer_kernel(task, x, xi, ref, P, gains, fd, yc, ycd, xid, sphi, cphi, sth, cth)
    if status != STATUS_OK:
        u[0] = u[1] = u[2] = 0.0
        return status, 1.0, near_g
    status, near_d = inner_kernel(task, x, xi, yc, ycd, P, gains, fd, u)
    return status, near_d, near_g


# ---------------------------------------------------------------------------------------------------
# Python interface
# ---------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ControlOutput:
    u: np.ndarray  # surfaces (da, dr, de), rad
    yc: np.ndarray  # rate command (p_c, q_c, r_c), rad/s
    yc_dot: np.ndarray  # its analytic time derivative, rad/s^2
    xi_dot: np.ndarray  # integrator derivative (zero while the anti-windup holds the integrators)
    nearness: dict  # {"M": ..., "M1"|"M2": ...} determinant / trim determinant
    excess: float = 0.0  # max_i |u_i| / limit_i (saturation.command_excess)
    governor_dot: tuple[float, float] | None = None  # (tau', kappa') with the reference governor


class InversionController:
    """The inversion law of Fig. 1 with its command selector.

    Holds the design parameters, the active outer loop (``task``), its ``reference`` and the integrator
    state ``xi``. ``command(x, t)`` evaluates the law; the integrators are advanced by whoever integrates
    the plant (``xi_dot`` is returned), and can be read, set and reset. ``switch`` changes the outer loop
    in flight without a jump in the rate command (bumpless transfer).

    ``saturation`` (``inversion_gym.saturation``): the saturation-aware options; default the paper's law.
    With the reconfiguration option, ``elevator_out`` switches to the elevator-out law. With the governor
    the controller also holds the references' time and rate ``governor_state = (tau, kappa)``, advanced
    like xi by whoever integrates (``governor_dot``).
    """

    def __init__(
        self,
        design_params: AircraftParams,
        task: str = "phi_alpha_beta",
        reference: Reference | None = None,
        gains: Gains | None = None,
        singular_tol: float = 1e-2,
        saturation: Saturation | str | None = None,
    ):
        if not isinstance(design_params, AircraftParams):
            raise ValueError(f"design_params must be an AircraftParams, got {type(design_params).__name__}")
        self.singular_tol = number("singular_tol", singular_tol, low=0.0, high=1.0, low_open=True, high_open=True)
        self.design_params = design_params
        self.saturation = Saturation.parse(saturation)
        self._sat = self.saturation.packed
        self._elevator_out = False
        self._xi = np.zeros(4)
        self._set_task(task, reference, gains)

    def _set_task(self, task: str, reference: Reference | None, gains: Gains | None) -> None:
        self.task_id = task_index(task)
        self.task = task
        self.gains = Gains.paper(task) if gains is None else gains
        roll = task == "p_alpha_beta"
        if reference is None:
            reference = Reference((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, roll_rate=1.5 if roll else 0.0)
        if not isinstance(reference, Reference):
            raise ValueError(f"reference must be a Reference, got {type(reference).__name__}")
        if roll != (reference.roll_rate > 0):
            need = "a roll-rate profile (roll_rate > 0)" if roll else "roll_rate = 0"
            raise ValueError(f"reference for task {task!r} needs {need}, got roll_rate = {reference.roll_rate}")
        self.reference = reference
        self._refp = reference.packed
        self._gains = np.append(self.gains.array, self.singular_tol)
        self._governor = (reference.t0, 1.0)

    # integrator state ---------------------------------------------------------------------------
    @property
    def xi(self) -> np.ndarray:
        """A copy of the integrator state (4,)."""
        return self._xi.copy()

    @xi.setter
    def xi(self, value) -> None:
        value = np.asarray(value, dtype=np.float64)
        if value.shape != (4,) or not np.all(np.isfinite(value)):
            raise ValueError(f"xi must be a finite array of shape (4,), got {value!r}")
        self._xi = value.copy()

    def reset(self, xi=None) -> None:
        """Zero the integrators (or set them to ``xi``); the governor restarts at (t0, 1)."""
        self.xi = np.zeros(4) if xi is None else xi
        self._governor = (self.reference.t0, 1.0)

    @property
    def governor_state(self) -> tuple[float, float]:
        """(tau, kappa): the references' time and its rate (the reference governor's state)."""
        return self._governor

    @governor_state.setter
    def governor_state(self, value) -> None:
        tau, kappa = (number(f"governor_state[{i}]", v) for i, v in enumerate(value))
        self._governor = (tau, number("governor_state[1] (kappa)", kappa, low=0.0, high=1.0))

    @property
    def elevator_out(self) -> bool:
        """Whether the elevator has stopped answering. With the reconfiguration option and a task that
        tracks alpha, the law is then ``elevator_out_law``; the env's surface monitor sets this itself,
        a user of the controller sets it from their own monitor."""
        return self._elevator_out

    @elevator_out.setter
    def elevator_out(self, value) -> None:
        self._elevator_out = flag("elevator_out", value)

    # evaluation ---------------------------------------------------------------------------------
    def _evaluate(self, x, ref, xi, surfaces=None):
        """The law at state x with the reference values ``ref`` (9,): (status, ControlOutput)."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (7,) or not np.all(np.isfinite(x)):
            raise ValueError(f"state x must be a finite array of shape (7,), got {x!r}")
        xi = self._xi if xi is None else np.asarray(xi, dtype=np.float64)
        ref = np.array(ref, dtype=np.float64)
        protected = protect_attitude(self.task_id, x, ref, self._sat)
        u, yc, ycd, xid = np.empty(3), np.empty(3), np.empty(3), np.empty(4)
        g_name = {0: "M1", 1: "M2", 2: "G3"}[self.task_id]
        if self.elevator_out and reconfigures(self.task_id, self._sat):
            surfaces = np.zeros(3) if surfaces is None else np.asarray(surfaces, dtype=np.float64)
            if surfaces.shape != (3,) or not np.all(np.isfinite(surfaces)):
                raise ValueError(f"surfaces must be a finite array of shape (3,), got {surfaces!r}")
            status, near_d = elevator_out_law(
                x, ref, self.design_params.array, self._gains, self._sat, surfaces, u, yc, ycd, np.empty(7)
            )
            xid[:] = 0.0
            nearness = {"M": near_d}
        else:
            status, near_d, near_g = control_given_ref(
                self.task_id, x, xi, ref, self.design_params.array, self._gains, u, yc, ycd, xid, np.empty(7)
            )
            nearness = {"M": near_d, g_name: near_g}
        excess, held, target = saturation_response(u, self._sat)
        prioritized_allocation(u, x, self.design_params.array, self._sat)
        if held or protected:
            xid[:] = 0.0
        governor_dot = None
        if self.saturation.governor:
            kappa = self._governor[1]
            governor_dot = (kappa, governor_rate(kappa, target, self._sat))
        return status, ControlOutput(u, yc, ycd, xid, nearness, excess, governor_dot)

    def _reference_at(self, t: float) -> np.ndarray:
        """The reference the law flies at t: the commanded one, or the governed one at (tau, kappa)."""
        ref = np.empty(9)
        if self.saturation.governor:
            governed_reference(self._refp, self._governor[0], self._governor[1], ref)
        else:
            reference_kernel(self._refp, float(t), ref)
        return ref

    @staticmethod
    def _checked(status: int, out: ControlOutput, t: float | None) -> ControlOutput:
        if status:
            name = SINGULAR_SETS[status]
            raise SingularSetError(name, out.nearness.get(name, out.nearness["M"]), t)
        return out

    def command(self, x, t: float, xi=None, surfaces=None) -> ControlOutput:
        """Evaluate the law at state x, time t (integrators ``xi`` or the held ones). ``surfaces``: the
        measured surface positions (rad), which the elevator-out law reads (``elevator_out``).

        Raises ``SingularSetError`` naming the set when D1, G1 or G2 is (near) singular.
        """
        return self._checked(*self._evaluate(x, self._reference_at(t), xi, surfaces), t)

    def command_with_reference(self, x, reference_values, xi=None) -> ControlOutput:
        """Evaluate the law with the reference given as values: a (3, 3) array of the outputs'
        reference, first and second derivative (rows), as an observation carries them."""
        ref = np.asarray(reference_values, dtype=np.float64)
        if ref.shape != (3, 3) or not np.all(np.isfinite(ref)):
            raise ValueError(f"reference values must be a finite (3, 3) array, got shape {ref.shape}")
        return self._checked(*self._evaluate(x, ref.ravel().copy(), xi), None)

    def margins(self, x, t: float = 0.0) -> dict:
        """Nearness of the state to the singular sets of the active law (1 at trim, 0 on the set)."""
        return self._evaluate(x, self._reference_at(t), None)[1].nearness

    # command selector (Fig. 1) ------------------------------------------------------------------
    def switch(
        self,
        task: str,
        x,
        t: float,
        terminal=None,
        lambda_c: float = 1.5,
        roll_rate: float = 1.5,
        gains: Gains | None = None,
    ) -> None:
        """Switch the outer loop to ``task`` in flight, bumpless.

        The new reference starts at rest at ``t`` from the present outputs (for the p task, from the
        present roll-rate command p_c) and goes to ``terminal`` (default: hold the present values) by
        Eq. (40). The new loop's integrators are chosen so that the rate command y_c is continuous at the
        switch: y_c is affine in them, so they solve a linear system exactly.
        """
        yc_old = self.command(x, t).yc
        x = np.asarray(x, dtype=np.float64)
        new_id = task_index(task)
        initial = x[OUTPUT_INDEX[new_id]].astype(float)
        if task == "p_alpha_beta":
            initial[0] = yc_old[0]
        terminal = initial if terminal is None else terminal
        rate = roll_rate if task == "p_alpha_beta" else 0.0
        self._set_task(task, Reference(initial, terminal, lambda_c, t0=t, roll_rate=rate), gains)
        # The outer integrators drive the rate commands of the tracked outputs: all three, or (q_c, r_c) for
        # the p task, whose p_c is its reference.
        rows = np.arange(3)[tracked_slots(task)]
        slots = XI_SLOT[new_id, rows]
        base = self.command(x, t, xi=np.zeros(4)).yc
        jac = np.empty((len(rows), len(slots)))
        for k, s in enumerate(slots):
            e = np.zeros(4)
            e[s] = 1.0
            jac[:, k] = (self.command(x, t, xi=e).yc - base)[rows]
        xi = np.zeros(4)
        xi[slots] = np.linalg.solve(jac, (yc_old - base)[rows])
        self._xi = xi
