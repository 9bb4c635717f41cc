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
from numba import njit

from .aircraft import AircraftParams
from .dynamics import (
    ALPHA0,
    COS_ALPHA0,
    COS_THETA0,
    G_OVER_V,
    L_ALPHADA,
    L_DA,
    L_DR,
    MBAR_DE,
    N_ALPHADA,
    N_DA,
    N_DR,
    SIN_ALPHA0,
    Y_BETA,
    Z_ALPHA,
    drift_trig_kernel,
)  # fmt: skip
from .reference import Reference, reference_kernel

__all__ = [
    "TASKS",
    "TASK_OUTPUTS",
    "OUTPUT_INDEX",
    "SINGULAR_SETS",
    "Gains",
    "SingularSetError",
    "InversionController",
    "ControlOutput",
    "control_kernel",
    "task_index",
]

TASKS: tuple[str, ...] = ("phi_alpha_beta", "phi_theta_beta", "p_alpha_beta")
TASK_OUTPUTS: dict[str, tuple[str, ...]] = {
    "phi_alpha_beta": ("phi", "alpha", "beta"),
    "phi_theta_beta": ("phi", "theta", "beta"),
    "p_alpha_beta": ("p", "alpha", "beta"),
}
#: State index of each task's three outputs (rows follow TASKS).
OUTPUT_INDEX = np.array([[5, 3, 4], [5, 6, 4], [0, 3, 4]], dtype=np.int64)
#: Status codes of the kernels: 0 regular, then the singular set reached.
SINGULAR_SETS: tuple[str, ...] = ("", "M", "M1", "M2")
STATUS_OK, STATUS_M, STATUS_M1, STATUS_M2 = 0, 1, 2, 3


def task_index(task: str) -> int:
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; valid tasks are {list(TASKS)}")
    return TASKS.index(task)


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
            value = getattr(self, field.name)
            if not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"Gains.{field.name} must be a finite number >= 0, got {value!r}")
            object.__setattr__(self, field.name, float(value))
        if min(self.lambda1, self.lambda2, self.lambda3, self.mu0) <= 0:
            raise ValueError("Gains: lambda1..3 and mu0 must be > 0")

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
@njit(cache=True, error_model="numpy")
def outer_kernel(task, x, xi, ref, P, gains, fd, yc, ycd, xid, sphi, cphi, sth, cth):
    """Outer loop: (yc, yc_dot, xi_dot) into the output arrays; returns (status, nearness of G).

    ``ref`` (9,) is the reference at the present time (``reference_kernel``); ``fd`` the design-model
    drift f(x), whose kinematic rows are x' along the design model; then sin, cos of phi and theta.
    Scalar code, no allocation.
    """
    p, alpha, beta, phi, theta = x[0], x[3], x[4], x[5], x[6]
    dalpha = alpha - P[ALPHA0]
    sa = P[SIN_ALPHA0] + dalpha
    ca = P[COS_ALPHA0]
    gv = P[G_OVER_V]
    mu1, mu0 = gains[4], gains[5]
    alphad, betad, phid, thetad = fd[3], fd[4], fd[5], fd[6]

    if task == 2:  # (p, alpha, beta): Eqs. (35), (39); G3 = diag(1, -cos alpha0) is regular on M
        pc, pcd = ref[0], ref[3]
        at = alpha - ref[1]
        bt = beta - ref[2]
        h31 = P[Z_ALPHA] * dalpha + gv * (cth * cphi - P[COS_THETA0]) - pc * beta
        h32 = P[Y_BETA] * beta + gv * cth * sphi + pc * sa
        dh31 = (
            P[Z_ALPHA] * alphad - pc * betad - gv * sth * cphi * thetad - gv * cth * sphi * phid - beta * pcd
        )
        dh32 = pc * alphad + P[Y_BETA] * betad - gv * sth * sphi * thetad + gv * cth * cphi * phid + sa * pcd
        yc[0] = pc
        yc[1] = -h31 + ref[4] - mu1 * at - mu0 * xi[0]
        yc[2] = (-h32 + ref[5] - mu1 * bt - mu0 * xi[1]) / (-ca)
        ycd[0] = pcd
        ycd[1] = -dh31 + ref[7] - mu1 * (alphad - ref[4]) - mu0 * at
        ycd[2] = (-dh32 + ref[8] - mu1 * (betad - ref[5]) - mu0 * bt) / (-ca)
        xid[0] = at
        xid[1] = bt
        xid[2] = 0.0
        xid[3] = p - pc
        return STATUS_OK, 1.0

    rc = 1.0 / cth
    tth = sth * rc
    sec2 = rc * rc
    # G = [[1, g01, g02], [g10, g11, g12], [g20, 0, g22]] and its Lie derivative Gd (same pattern).
    g01, g02 = tth * sphi, tth * cphi  # row phi' (Eqs. 8, 22)
    d01 = sec2 * thetad * sphi + tth * cphi * phid
    d02 = sec2 * thetad * cphi - tth * sphi * phid
    g20, g22, d20 = sa, -ca, alphad  # row beta'
    h2 = P[Y_BETA] * beta + gv * cth * sphi
    hd2 = P[Y_BETA] * betad - gv * sth * sphi * thetad + gv * cth * cphi * phid
    if task == 0:  # (phi, alpha, beta): Eq. (8), row alpha' = [-beta, 1, 0]
        z1, zd1 = alpha, alphad
        h1 = P[Z_ALPHA] * dalpha + gv * (cth * cphi - P[COS_THETA0])
        hd1 = P[Z_ALPHA] * alphad - gv * sth * cphi * thetad - gv * cth * sphi * phid
        g10, g11, g12 = -beta, 1.0, 0.0
        d10, d11, d12 = -betad, 0.0, 0.0
    else:  # (phi, theta, beta): Eq. (22), row theta' = [0, cos phi, -sin phi]
        z1, zd1 = theta, thetad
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
        return (STATUS_M1 if task == 0 else STATUS_M2), nearness
    r = 1.0 / det
    i00, i01, i02 = c00 * r, -(g01 * g22) * r, (g01 * g12 - g02 * g11) * r
    i10, i11, i12 = c01 * r, (g22 - g02 * g20) * r, (g02 * g10 - g12) * r
    i20, i21, i22 = c02 * r, (g01 * g20) * r, (g11 - g01 * g10) * r
    # v = -h + zc' - mu1 z~ - mu0 w and its derivative along the design model (Eqs. 12, 21, 25, 30)
    zt0, zt1, zt2 = phi - ref[0], z1 - ref[1], beta - ref[2]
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
    xid[0], xid[1], xid[2], xid[3] = zt0, zt1, zt2, 0.0
    return STATUS_OK, nearness


@njit(cache=True, error_model="numpy")
def inner_kernel(task, x, xi, yc, ycd, P, gains, fd, u):
    """Inner loop, Eq. (6) (Eq. 31 for the p task): u into ``u``; returns (status, nearness of D1)."""
    dalpha = x[3] - P[ALPHA0]
    a = P[L_DA] + P[L_ALPHADA] * dalpha
    b = P[L_DR]
    c = P[N_DA] + P[N_ALPHADA] * dalpha
    d = P[N_DR]
    m = P[MBAR_DE]
    det2 = a * d - b * c
    nearness = abs(det2 / (P[L_DA] * P[N_DR] - P[N_DA] * P[L_DR]))
    if not nearness >= gains[6]:
        u[0] = u[1] = u[2] = 0.0
        return STATUS_M, nearness
    w0 = -fd[0] + ycd[0] - gains[0] * (x[0] - yc[0])
    if task == 2:
        w0 -= gains[3] * xi[3]
    w1 = -fd[1] + ycd[1] - gains[1] * (x[1] - yc[1])
    w2 = -fd[2] + ycd[2] - gains[2] * (x[2] - yc[2])
    r = 1.0 / det2
    u[0] = (d * w0 - b * w2) * r
    u[1] = (a * w2 - c * w0) * r
    u[2] = w1 / m
    return STATUS_OK, nearness


@njit(cache=True, error_model="numpy")
def control_kernel(task, x, xi, t, refp, P, gains, u, yc, ycd, xid, work):
    """Outer then inner loop. ``gains`` = (lambda1, lambda2, lambda3, lambda0, mu1, mu0, singular_tol);
    ``work`` (>= 16,) receives the design drift f(x) in [0:7] and the reference at t in [7:16].

    Returns (status, nearness of D1, nearness of G). On a singular status u is zero.
    """
    reference_kernel(refp, t, work[7:16])
    return control_given_ref(task, x, xi, work[7:16], P, gains, u, yc, ycd, xid, work[0:7])


@njit(cache=True, error_model="numpy")
def control_given_ref(task, x, xi, ref, P, gains, u, yc, ycd, xid, fd):
    """``control_kernel`` with the reference already evaluated into ``ref`` (9,); ``fd`` (7,) is work."""
    sphi, cphi, sth, cth = math.sin(x[5]), math.cos(x[5]), math.sin(x[6]), math.cos(x[6])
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
    xi_dot: np.ndarray  # integrator derivative
    nearness: dict  # {"M": ..., "M1"|"M2": ...} determinant / trim determinant


class InversionController:
    """The inversion law of Fig. 1 with its command selector.

    Holds the design parameters, the active outer loop (``task``), its ``reference`` and the integrator
    state ``xi``. ``command(x, t)`` evaluates the law; the integrators are advanced by whoever integrates
    the plant (``xi_dot`` is returned), and can be read, set and reset. ``switch`` changes the outer loop
    in flight without a jump in the rate command (bumpless transfer).
    """

    def __init__(
        self,
        design_params: AircraftParams,
        task: str = "phi_alpha_beta",
        reference: Reference | None = None,
        gains: Gains | None = None,
        singular_tol: float = 1e-2,
    ):
        if not isinstance(design_params, AircraftParams):
            raise ValueError(f"design_params must be an AircraftParams, got {type(design_params).__name__}")
        if not (isinstance(singular_tol, (int, float)) and 0 < singular_tol < 1):
            raise ValueError(f"singular_tol must lie in (0, 1), got {singular_tol!r}")
        self.design_params = design_params
        self.singular_tol = float(singular_tol)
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
        """Zero the integrators (or set them to ``xi``)."""
        self.xi = np.zeros(4) if xi is None else xi

    # evaluation ---------------------------------------------------------------------------------
    def _evaluate(self, x, ref, xi):
        """The law at state x with the reference values ``ref`` (9,): (status, ControlOutput)."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (7,) or not np.all(np.isfinite(x)):
            raise ValueError(f"state x must be a finite array of shape (7,), got {x!r}")
        xi = self._xi if xi is None else np.asarray(xi, dtype=np.float64)
        u, yc, ycd, xid = np.empty(3), np.empty(3), np.empty(3), np.empty(4)
        status, near_d, near_g = control_given_ref(self.task_id, x, xi, ref, self.design_params.array, self._gains,
                                                   u, yc, ycd, xid, np.empty(7))  # fmt: skip
        g_name = {0: "M1", 1: "M2", 2: "G3"}[self.task_id]
        return status, ControlOutput(u, yc, ycd, xid, {"M": near_d, g_name: near_g})

    def _reference_at(self, t: float) -> np.ndarray:
        ref = np.empty(9)
        reference_kernel(self._refp, float(t), ref)
        return ref

    @staticmethod
    def _checked(status: int, out: ControlOutput, t: float | None) -> ControlOutput:
        if status:
            name = SINGULAR_SETS[status]
            raise SingularSetError(name, out.nearness.get(name, out.nearness["M"]), t)
        return out

    def command(self, x, t: float, xi=None) -> ControlOutput:
        """Evaluate the law at state x, time t (integrators ``xi`` or the held ones).

        Raises ``SingularSetError`` naming the set when D1, G1 or G2 is (near) singular.
        """
        return self._checked(*self._evaluate(x, self._reference_at(t), xi), t)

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
        slots = [0, 1] if task == "p_alpha_beta" else [0, 1, 2]
        rows = [1, 2] if task == "p_alpha_beta" else [0, 1, 2]
        base = self.command(x, t, xi=np.zeros(4)).yc
        jac = np.empty((len(rows), len(slots)))
        for k, s in enumerate(slots):
            e = np.zeros(4)
            e[s] = 1.0
            jac[:, k] = (self.command(x, t, xi=e).yc - base)[rows]
        xi = np.zeros(4)
        xi[slots] = np.linalg.solve(jac, (yc_old - base)[rows])
        self._xi = xi
