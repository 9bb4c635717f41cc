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
from .dynamics import xdot_kernel
from .inversion import OUTPUT_INDEX, SINGULAR_SETS, Gains, SingularSetError, control_kernel, task_index, tracked_slots
from .reference import Reference, reference_kernel
from .scenarios import Scenario, initial_state

__all__ = ["SimResult", "simulate", "simulate_scenario"]


# ---------------------------------------------------------------------------------------------------
# Continuous-time closed loop
# ---------------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _rhs_kernel(task, t, s, refp, Pplant, Pdesign, gains, out):
    u, yc, ycd, xid, work = np.empty(3), np.empty(3), np.empty(3), np.empty(4), np.empty(16)
    x = s[:7]
    status, near_d, near_g = control_kernel(task, x, s[7:], t, refp, Pdesign, gains, u, yc, ycd, xid, work)
    xd = np.empty(7)
    xdot_kernel(x, u, Pplant, xd)
    out[:7] = xd
    out[7:] = xid
    return status, near_d if status == 1 else near_g


@njit(cache=True, error_model="numpy")
def _samples_kernel(task, ts, S, refp, Pdesign, gains, U, YC, YCD, REF, STATUS):
    xid, work = np.empty(4), np.empty(16)
    for k in range(ts.shape[0]):
        st, nd, ng = control_kernel(
            task, S[k, :7], S[k, 7:], ts[k], refp, Pdesign, gains, U[k], YC[k], YCD[k], xid, work
        )
        STATUS[k] = st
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
) -> SimResult:
    """Integrate the continuous closed loop (plant, design-model controller) with DOP853.

    Raises ``SingularSetError`` if the trajectory reaches a singular set of the law.
    """
    tid = task_index(task)
    gains = Gains.paper(task) if gains is None else gains
    g = np.append(gains.array, singular_tol)
    refp = reference.packed
    s0 = np.concatenate(
        [
            initial_state(plant.alpha0) if x0 is None else np.asarray(x0, float),
            np.zeros(4) if xi0 is None else np.asarray(xi0, float),
        ]
    )
    Pp, Pd = plant.array, design.array
    t0 = reference.t0

    def rhs(t, s):
        out = np.empty(11)
        status, nearness = _rhs_kernel(tid, t, s, refp, Pp, Pd, g, out)
        if status:
            raise SingularSetError(SINGULAR_SETS[status], nearness, t)
        return out

    n = int(round(duration / sample_dt))
    ts = t0 + np.arange(n + 1) * sample_dt
    sol = solve_ivp(rhs, (t0, ts[-1]), s0, method="DOP853", t_eval=ts, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"closed-loop integration failed: {sol.message}")
    S = np.ascontiguousarray(sol.y.T)
    m = len(ts)
    U, YC, YCD = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3))
    REF, STATUS = np.empty((m, 9)), np.empty(m, dtype=np.int64)
    _samples_kernel(tid, ts, S, refp, Pd, g, U, YC, YCD, REF, STATUS)
    return SimResult(task, ts, S[:, :7], S[:, 7:], U, YC, YCD, REF.reshape(m, 3, 3))


def simulate_scenario(sc: Scenario, **kwargs) -> SimResult:
    return simulate(sc.plant, sc.design, sc.task, sc.reference, duration=sc.duration, **kwargs)
