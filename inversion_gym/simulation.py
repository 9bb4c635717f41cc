"""Closed-loop simulation (Fig. 1) of the continuous-time law.

The controller is evaluated inside the ODE right-hand side (continuous time), and the plant, with its
integrators, is integrated by scipy's ``solve_ivp`` (DOP853, tight tolerances). The sampled-data loop of the
environments is in ``inversion_gym.envs.kernel``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from .aircraft import AircraftParams
from .dynamics import trig, xdot_kernel
from .inversion import OUTPUT_INDEX, SINGULAR_SETS, Gains, SingularSetError, task_index, tracked_slots
from .law import law_at_sample
from .packing import Layout
from .reference import Reference, reference_kernel
from .saturation import SAT, Saturation, governor_rate
from .scenarios import Scenario, initial_state

__all__ = ["SimResult", "simulate", "simulate_scenario"]


# ---------------------------------------------------------------------------------------------------
# Continuous-time closed loop
# ---------------------------------------------------------------------------------------------------
#: The closed loop's state s: the aircraft's x, the integrators and, with the governor, (tau, kappa).
SIM = Layout(
    "closed-loop state",
    (
        ("x", 7, "the aircraft state"),
        ("xi", 4, "the law's integrators"),
        ("tau", 1, "the references' time (with the governor only)"),
        ("kappa", 1, "its rate (with the governor only)"),
    ),
)


@njit(cache=True, error_model="numpy")
def _law_at(task, t, s, refp, Pdesign, gains, sat, u, yc, ycd, xid):
    """The law (``law.law_at_sample``) at the closed-loop state s (``SIM``) and time t; the governor, if on,
    at s's (tau, kappa). Returns (status, nearness of the set reached, kappa*)."""
    commanded, law_ref, fd, surfaces = np.empty(9), np.empty(9), np.empty(7), np.zeros(3)
    reference_kernel(refp, t, commanded)
    x, xi = s[SIM.x : SIM.x + 7], s[SIM.xi : SIM.xi + 4]
    tau, kappa = (s[SIM.tau], s[SIM.kappa]) if sat[SAT.governor] > 0.0 else (t, 1.0)
    sphi, cphi, sth, cth = trig(x)
    status, near_d, near_g, _, _, target = law_at_sample(
        task,
        x,
        xi,
        commanded,
        refp,
        t,
        tau,
        kappa,
        True,
        Pdesign,
        gains,
        sat,
        False,
        surfaces,
        sphi,
        cphi,
        sth,
        cth,
        law_ref,
        u,
        yc,
        ycd,
        xid,
        fd,
    )  # no surface faults here: the elevator is never out
    return status, near_d if status == 1 else near_g, target


@njit(cache=True, error_model="numpy")
def _rhs_kernel(task, t, s, refp, Pplant, Pdesign, gains, sat, out):
    """s' of the closed loop: Eq. (1) under the law, the integrators and, with the governor, (tau, kappa)."""
    u, yc, ycd, xid = np.empty(3), np.empty(3), np.empty(3), np.empty(4)
    status, nearness, target = _law_at(task, t, s, refp, Pdesign, gains, sat, u, yc, ycd, xid)
    xd = np.empty(7)
    xdot_kernel(s[SIM.x : SIM.x + 7], u, Pplant, xd)
    out[SIM.x : SIM.x + 7] = xd
    out[SIM.xi : SIM.xi + 4] = xid
    if sat[SAT.governor] > 0.0:
        out[SIM.tau] = s[SIM.kappa]
        out[SIM.kappa] = governor_rate(s[SIM.kappa], target, sat)
    return status, nearness


@njit(cache=True, error_model="numpy")
def _samples_kernel(task, ts, S, refp, Pdesign, gains, sat, U, YC, YCD, REF):
    """The law's command at the samples; REF the commanded reference."""
    xid = np.empty(4)
    for k in range(ts.shape[0]):
        _law_at(task, ts[k], S[k], refp, Pdesign, gains, sat, U[k], YC[k], YCD[k], xid)
        reference_kernel(refp, ts[k], REF[k])


@dataclasses.dataclass(frozen=True)
class SimResult:
    """Samples of a closed-loop run. Angles in rad, rates in rad/s."""

    task: str
    t: np.ndarray  # (n,)
    x: np.ndarray  # (n, 7) state
    xi: np.ndarray  # (n, 4) integrators
    u: np.ndarray  # (n, 3) surfaces
    yc: np.ndarray  # (n, 3) rate command
    yc_dot: np.ndarray  # (n, 3)
    ref: np.ndarray  # (n, 3, 3) reference value, first and second derivative per output slot
    tau: np.ndarray | None = None  # (n,) the references' time under the governor (else None: tau = t)

    @property
    def outputs(self) -> np.ndarray:
        """The task's three outputs (n, 3)."""
        return self.x[:, OUTPUT_INDEX[task_index(self.task)]]

    @property
    def output_error(self) -> np.ndarray:
        """z - z_c for the task's three outputs (for the p task slot 0 is p - p_c)."""
        return self.outputs - self.ref[:, 0, :]

    @property
    def tracking_error(self) -> np.ndarray:
        """The task's tracked-angle errors: (phi, alpha|theta, beta) or (alpha, beta) for the p task."""
        return self.output_error[:, tracked_slots(self.task)]

    @property
    def rate_error(self) -> np.ndarray:
        """y - y_c, (p, q, r)."""
        return self.x[:, :3] - self.yc

    def summary(self) -> dict:
        """The maxima over the run, in degrees (the ``evaluate.py paper --json`` record)."""
        deg = np.degrees
        return {
            "max_abs_error_deg": deg(np.abs(self.tracking_error).max(axis=0)).tolist(),
            "max_abs_u_deg": deg(np.abs(self.u).max(axis=0)).tolist(),
            "max_abs_rate_error_deg_s": deg(np.abs(self.rate_error).max(axis=0)).tolist(),
        }


def simulate(
    plant: AircraftParams,
    design: AircraftParams,
    task: str,
    reference: Reference,
    duration: float = 8.0,
    sample_dt: float = 1e-3,
    x0=None,
    xi0=None,
    gains: Gains | None = None,
    singular_tol: float = 1e-2,
    rtol: float = 1e-11,
    atol: float = 1e-12,
    saturation: Saturation | str | None = None,
) -> SimResult:
    """Integrate the continuous closed loop (plant, design-model controller) with DOP853.

    ``saturation``: the law's saturation-aware options (``inversion_gym.saturation``; default the
    paper's law). With the governor, the result's ``tau`` is the references' time and ``ref`` stays the
    commanded maneuver. Raises ``SingularSetError`` if the trajectory reaches a singular set of the law.
    """
    sat = Saturation.parse(saturation)
    tid = task_index(task)
    gains = Gains.paper(task) if gains is None else gains
    g = gains.packed(singular_tol)
    refp, satp = reference.packed, sat.packed
    parts = [
        initial_state(plant.alpha0) if x0 is None else np.asarray(x0, float),
        np.zeros(4) if xi0 is None else np.asarray(xi0, float),
    ]
    if sat.governor:
        parts.append(np.array([reference.t0, 1.0]))  # tau, kappa
    s0 = np.concatenate(parts)
    Pp, Pd = plant.array, design.array

    def rhs(t, s):
        out = np.empty(len(s0))
        status, nearness = _rhs_kernel(tid, t, s, refp, Pp, Pd, g, satp, out)
        if status:
            raise SingularSetError(SINGULAR_SETS[status], nearness, t)
        return out

    ts = reference.t0 + np.arange(int(round(duration / sample_dt)) + 1) * sample_dt
    sol = solve_ivp(rhs, (ts[0], ts[-1]), s0, method="DOP853", t_eval=ts, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"closed-loop integration failed: {sol.message}")
    S = np.ascontiguousarray(sol.y.T)
    m = len(ts)
    U, YC, YCD, REF = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 9))
    _samples_kernel(tid, ts, S, refp, Pd, g, satp, U, YC, YCD, REF)
    tau = S[:, SIM.tau].copy() if sat.governor else None
    return SimResult(task, ts, S[:, SIM["x"]], S[:, SIM["xi"]], U, YC, YCD, REF.reshape(m, 3, 3), tau)


def simulate_scenario(sc: Scenario, **kwargs) -> SimResult:
    return simulate(sc.plant, sc.design, sc.task, sc.reference, duration=sc.duration, **kwargs)
