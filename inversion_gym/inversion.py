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

from .aircraft import AP
from .dynamics import NX, U, X, control_derivatives, drift_trig_kernel, trig
from .jit import kernel
from .packing import Layout
from .reference import RV
from .saturation import BETA_FLOOR_DEG, SAT
from .validation import number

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
    "GAINS",
    "ALPHA_SLOT",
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
OUTPUT_INDEX = np.array([[X.phi, X.alpha, X.beta], [X.phi, X.theta, X.beta], [X.p, X.alpha, X.beta]], dtype=np.int64)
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

    def packed(self, singular_tol: float) -> np.ndarray:
        """The gains and the singular-set tolerance as the kernels read them (``GAINS``)."""
        return np.append(self.array, singular_tol)


#: The law's gains as the kernels read them (``Gains.packed``).
GAINS = Layout(
    "Gains.packed",
    (
        ("lambda1", 1, "inner-loop gain of p, 1/s"),
        ("lambda2", 1, "of q"),
        ("lambda3", 1, "of r"),
        ("lambda0", 1, "the roll-rate integral's gain of Eq. (31)"),
        ("mu1", 1, "outer-loop gain 2 zeta wn"),
        ("mu0", 1, "outer-loop integral gain wn^2"),
        ("singular_tol", 1, "nearness below which a singular set is reached"),
    ),
)


# ---------------------------------------------------------------------------------------------------
# Kernels
# ---------------------------------------------------------------------------------------------------
@kernel
def z_tilde(task, x, ref):
    """The output error z - z_c of the task's three outputs (``OUTPUT_INDEX``) against the reference values
    ``ref`` (slots 0-2), as a tuple; for the p task slot 0 is p - p_c."""
    return (
        x[OUTPUT_INDEX[task, 0]] - ref[RV.value],
        x[OUTPUT_INDEX[task, 1]] - ref[RV.value + 1],
        x[OUTPUT_INDEX[task, 2]] - ref[RV.value + 2],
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
    e1 = z_tilde(task, stages[0:NX], ref_start)
    e2 = z_tilde(task, stages[NX : 2 * NX], ref_mid)
    e3 = z_tilde(task, stages[2 * NX : 3 * NX], ref_mid)
    e4 = z_tilde(task, stages[3 * NX : 4 * NX], ref_end)
    for j in range(3):
        xi[XI_SLOT[task, j]] += h / 6.0 * (e1[j] + 2.0 * e2[j] + 2.0 * e3[j] + e4[j])


@kernel
def outer_kernel(task, x, xi, ref, P, gains, fd, yc, ycd, xid, sphi, cphi, sth, cth):
    """Outer loop: (yc, yc_dot, xi_dot) into the output arrays; returns (status, nearness of G). On the
    singular set (status M1 or M2) yc and yc_dot are zero.

    ``ref`` (9,) is the reference at the present time (``reference_kernel``); ``fd`` the design-model
    drift f(x), whose kinematic rows are x' along the design model; then sin, cos of phi and theta.
    Scalar code, no allocation.
    """
    beta = x[X.beta]
    dalpha = x[X.alpha] - P[AP.alpha0]
    sa = P[AP.sin_alpha0] + dalpha
    ca = P[AP.cos_alpha0]
    gv = P[AP.g_over_V]
    mu1, mu0 = gains[GAINS.mu1], gains[GAINS.mu0]
    alphad, betad, phid, thetad = fd[X.alpha], fd[X.beta], fd[X.phi], fd[X.theta]
    r0, r1, r2 = ref[RV.rate], ref[RV.rate + 1], ref[RV.rate + 2]  # the references' rates
    a0, a1, a2 = ref[RV.accel], ref[RV.accel + 1], ref[RV.accel + 2]  # and second derivatives
    integrator_rate(task, x, ref, xid)
    zt0, zt1, zt2 = z_tilde(task, x, ref)

    if task == TASK_P_ALPHA_BETA:  # Eqs. (35), (39); G3 = diag(1, -cos alpha0) is regular on M
        pc, pcd = ref[RV.value], r0
        h31 = P[AP.z_alpha] * dalpha + gv * (cth * cphi - P[AP.cos_theta0]) - pc * beta
        h32 = P[AP.y_beta] * beta + gv * cth * sphi + pc * sa
        dh31 = P[AP.z_alpha] * alphad - pc * betad - gv * sth * cphi * thetad - gv * cth * sphi * phid - beta * pcd
        dh32 = pc * alphad + P[AP.y_beta] * betad - gv * sth * sphi * thetad + gv * cth * cphi * phid + sa * pcd
        yc[0] = pc
        yc[1] = -h31 + r1 - mu1 * zt1 - mu0 * xi[0]
        yc[2] = (-h32 + r2 - mu1 * zt2 - mu0 * xi[1]) / (-ca)
        ycd[0] = pcd
        ycd[1] = -dh31 + a1 - mu1 * (alphad - r1) - mu0 * zt1
        ycd[2] = (-dh32 + a2 - mu1 * (betad - r2) - mu0 * zt2) / (-ca)
        return STATUS_OK, 1.0

    sec_th = 1.0 / cth
    tan_th = sth * sec_th
    sec2_th = sec_th * sec_th
    # G = [[1, g01, g02], [g10, g11, g12], [g20, 0, g22]] and its Lie derivative Gd (same pattern).
    g01, g02 = tan_th * sphi, tan_th * cphi  # row phi' (Eqs. 8, 22)
    d01 = sec2_th * thetad * sphi + tan_th * cphi * phid
    d02 = sec2_th * thetad * cphi - tan_th * sphi * phid
    g20, g22, d20 = sa, -ca, alphad  # row beta'
    h2 = P[AP.y_beta] * beta + gv * cth * sphi
    hd2 = P[AP.y_beta] * betad - gv * sth * sphi * thetad + gv * cth * cphi * phid
    if task == TASK_PHI_ALPHA_BETA:  # Eq. (8), row alpha' = [-beta, 1, 0]
        zd1 = alphad
        h1 = P[AP.z_alpha] * dalpha + gv * (cth * cphi - P[AP.cos_theta0])
        hd1 = P[AP.z_alpha] * alphad - gv * sth * cphi * thetad - gv * cth * sphi * phid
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
    if not nearness >= gains[GAINS.singular_tol]:  # also catches NaN; no command on the singular set
        for i in range(3):
            yc[i] = 0.0
            ycd[i] = 0.0
        return (STATUS_M1 if task == TASK_PHI_ALPHA_BETA else STATUS_M2), nearness
    inv_det = 1.0 / det
    i00, i01, i02 = c00 * inv_det, -(g01 * g22) * inv_det, (g01 * g12 - g02 * g11) * inv_det
    i10, i11, i12 = c01 * inv_det, (g22 - g02 * g20) * inv_det, (g02 * g10 - g12) * inv_det
    i20, i21, i22 = c02 * inv_det, (g01 * g20) * inv_det, (g11 - g01 * g10) * inv_det
    # v = -h + zc' - mu1 z~ - mu0 w and its derivative along the design model (Eqs. 12, 21, 25, 30)
    v0 = r0 - mu1 * zt0 - mu0 * xi[0]
    v1 = -h1 + r1 - mu1 * zt1 - mu0 * xi[1]
    v2 = -h2 + r2 - mu1 * zt2 - mu0 * xi[2]
    y0 = i00 * v0 + i01 * v1 + i02 * v2
    y1 = i10 * v0 + i11 * v1 + i12 * v2
    y2 = i20 * v0 + i21 * v1 + i22 * v2
    w0 = a0 - mu1 * (phid - r0) - mu0 * zt0 - (d01 * y1 + d02 * y2)
    w1 = -hd1 + a1 - mu1 * (zd1 - r1) - mu0 * zt1 - (d10 * y0 + d11 * y1 + d12 * y2)
    w2 = -hd2 + a2 - mu1 * (betad - r2) - mu0 * zt2 - d20 * y0
    yc[0], yc[1], yc[2] = y0, y1, y2
    ycd[0] = i00 * w0 + i01 * w1 + i02 * w2
    ycd[1] = i10 * w0 + i11 * w1 + i12 * w2
    ycd[2] = i20 * w0 + i21 * w1 + i22 * w2
    return STATUS_OK, nearness


@kernel
def lateral_nearness(b_pa, b_pr, b_ra, b_rr, P):
    """Nearness of D1's lateral rows to singular: their determinant over its trim value (set M, Eq. 5,
    without the elevator's factor)."""
    return abs((b_pa * b_rr - b_pr * b_ra) / (P[AP.l_da] * P[AP.n_dr] - P[AP.n_da] * P[AP.l_dr]))


@kernel
def solve_lateral(b_pa, b_pr, b_ra, b_rr, w0, w2, u):
    """Eq. (6)'s (p, r) rows: (aileron, rudder) into u's da, dr from the wanted roll and yaw accelerations
    (w0, w2) less the drift, ``D1_lat^-1 (w0, w2)``."""
    inv_det = 1.0 / (b_pa * b_rr - b_pr * b_ra)
    u[U.da] = (b_rr * w0 - b_pr * w2) * inv_det
    u[U.dr] = (b_pa * w2 - b_ra * w0) * inv_det


@kernel
def inner_kernel(task, x, xi, yc, ycd, P, gains, fd, u):
    """Inner loop, Eq. (6) (Eq. 31 for the p task): u into ``u``; returns (status, nearness of D1).

    D1 (Eq. 4) is the (p, q, r) rows of the design model's B(x) (``dynamics.control_derivatives``)."""
    b_pa, b_pr, b_qe, b_ra, b_rr, _, _, _ = control_derivatives(x, P)
    nearness = lateral_nearness(b_pa, b_pr, b_ra, b_rr, P)
    if not nearness >= gains[GAINS.singular_tol]:
        u[U.da] = u[U.dr] = u[U.de] = 0.0
        return STATUS_M, nearness
    w0 = -fd[X.p] + ycd[0] - gains[GAINS.lambda1] * (x[X.p] - yc[0])
    if task == TASK_P_ALPHA_BETA:
        w0 -= gains[GAINS.lambda0] * xi[XI_SLOT[task, 0]]
    w1 = -fd[X.q] + ycd[1] - gains[GAINS.lambda2] * (x[X.q] - yc[1])
    w2 = -fd[X.r] + ycd[2] - gains[GAINS.lambda3] * (x[X.r] - yc[2])
    solve_lateral(b_pa, b_pr, b_ra, b_rr, w0, w2, u)
    u[U.de] = w1 / b_qe
    return STATUS_OK, nearness


#: The slot of alpha in the reference of the tasks that track it (``RV``).
ALPHA_SLOT = 1


@kernel
def protect_attitude(task, x, ref, sat):
    """The attitude option (``inversion_gym.saturation``) on the law's reference ``ref`` (9,), in place, at
    state x: beyond |theta| = theta_on the alpha reference moves by -k sgn(theta) cos(phi) (|theta| -
    theta_on) and its rate by that expression's rate along Eq. (1)'s kinematics. Returns whether it acted
    (never without the option, within theta_on, or for the (phi, theta, beta) task, which commands theta)."""
    if not sat[SAT.attitude] > 0.0 or task == TASK_PHI_THETA_BETA:
        return False
    theta = x[X.theta]
    excess = abs(theta) - sat[SAT.theta_on]
    if not excess > 0.0:
        return False
    sign = 1.0 if theta > 0.0 else -1.0
    sphi, cphi, sth, cth = math.sin(x[X.phi]), math.cos(x[X.phi]), math.sin(theta), math.cos(theta)
    thetad = x[X.q] * cphi - x[X.r] * sphi  # Eq. (1)
    phid = x[X.p] + sth / cth * (x[X.q] * sphi + x[X.r] * cphi)
    k = sat[SAT.attitude_gain]
    ref[RV.value + ALPHA_SLOT] -= k * sign * cphi * excess
    ref[RV.rate + ALPHA_SLOT] -= k * sign * (cphi * sign * thetad - sphi * phid * excess)
    return True


_BETA_FLOOR = math.radians(BETA_FLOOR_DEG)


@kernel
def reconfigures(task, sat):
    """Whether the reconfiguration option applies to the task: the tasks that track alpha."""
    return sat[SAT.reconfigure] > 0.0 and task != TASK_PHI_THETA_BETA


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
    ca, gv, k, lam = P[AP.cos_alpha0], P[AP.g_over_V], sat[SAT.reconfigure_gain], sat[SAT.reconfigure_rate_gain]
    q, alpha, beta, phi, theta = x[X.q], x[X.alpha], x[X.beta], x[X.phi], x[X.theta]
    sphi, cphi, sth, cth = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    drift_trig_kernel(x, P, fd, sphi, cphi, sth, cth)
    b_pa, b_pr, b_qe, b_ra, b_rr, _, _, _ = control_derivatives(x, P)
    qd = fd[X.q] + b_qe * surfaces[U.de]  # the design model's q' at the measured elevator
    alphad, betad, phid, thetad = fd[X.alpha], fd[X.beta], fd[X.phi], fd[X.theta]
    dalpha = alpha - P[AP.alpha0]
    sa = P[AP.sin_alpha0] + dalpha
    band = sat[SAT.alpha_band]
    alpha_r = min(max(ref[RV.value + ALPHA_SLOT], -band), band)
    v_a, v_ad = -k * (alpha - alpha_r), -k * alphad
    if abs(v_a) > sat[SAT.alpha_rate]:
        v_a, v_ad = math.copysign(sat[SAT.alpha_rate], v_a), 0.0
    grav = gv * (cth * cphi - P[AP.cos_theta0])
    num = q + P[AP.z_alpha] * dalpha + grav - v_a
    numd = qd + P[AP.z_alpha] * alphad - gv * (sth * cphi * thetad + cth * sphi * phid) - v_ad
    hold = sat[SAT.beta_hold]
    if beta * hold > 0.0 and abs(beta) >= _BETA_FLOOR:
        pc, pcd = num / beta, (numd * beta - num * betad) / (beta * beta)
    else:
        floor = math.copysign(_BETA_FLOOR, hold)
        pc, pcd = num / floor, numd / floor
    if abs(pc) > sat[SAT.roll_rate_max]:
        pc, pcd = math.copysign(sat[SAT.roll_rate_max], pc), 0.0
    side = P[AP.y_beta] * beta + gv * cth * sphi
    rc = (side + pc * sa + k * (beta - hold)) / ca
    rcd = (
        P[AP.y_beta] * betad + gv * (cth * cphi * phid - sth * sphi * thetad) + pcd * sa + pc * alphad + k * betad
    ) / ca
    yc[0], yc[1], yc[2] = pc, q, rc
    ycd[0], ycd[1], ycd[2] = pcd, qd, rcd
    nearness = lateral_nearness(b_pa, b_pr, b_ra, b_rr, P)
    u[U.de] = 0.0
    if not nearness >= gains[GAINS.singular_tol]:
        u[U.da] = u[U.dr] = 0.0
        return STATUS_M, nearness
    w0 = -fd[X.p] + pcd - lam * (x[X.p] - pc)
    w2 = -fd[X.r] + rcd - lam * (x[X.r] - rc)
    solve_lateral(b_pa, b_pr, b_ra, b_rr, w0, w2, u)
    return STATUS_OK, nearness


@kernel
def control_given_ref(task, x, xi, ref, P, gains, u, yc, ycd, xid, fd):
    """Outer then inner loop with the reference evaluated into ``ref`` (9,: values, first, second derivatives);
    ``gains`` = (lambda1, lambda2, lambda3, lambda0, mu1, mu0, singular_tol); ``fd`` (7,) is work (receives the
    design drift). Returns (status, nearness of D1, nearness of G); on a singular status u is zero."""
    sphi, cphi, sth, cth = trig(x)
    return control_given_trig(task, x, xi, ref, P, gains, u, yc, ycd, xid, fd, sphi, cphi, sth, cth)


@kernel
def control_given_trig(task, x, xi, ref, P, gains, u, yc, ycd, xid, fd, sphi, cphi, sth, cth):
    """``control_given_ref`` given sin, cos of phi and theta at x."""
    drift_trig_kernel(x, P, fd, sphi, cphi, sth, cth)
    status, near_g = outer_kernel(task, x, xi, ref, P, gains, fd, yc, ycd, xid, sphi, cphi, sth, cth)
    if status != STATUS_OK:
        u[U.da] = u[U.dr] = u[U.de] = 0.0
        return status, 1.0, near_g
    status, near_d = inner_kernel(task, x, xi, yc, ycd, P, gains, fd, u)
    return status, near_d, near_g
