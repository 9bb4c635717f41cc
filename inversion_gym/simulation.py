"""Closed-loop simulation (Fig. 1) and the nine scenarios of Sec. V.

The controller is evaluated inside the ODE right-hand side (continuous time), and the plant, with its
integrators, is integrated by scipy's ``solve_ivp`` (DOP853, tight tolerances). The ``sampled_*``
kernels are the sampled-data version used by the environments: the inversion runs at a fixed rate, the
surfaces are held between samples and the plant is integrated by RK4 substeps.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from .aircraft import AircraftParams, load_condition
from .dynamics import xdot_kernel
from .inversion import (
    OUTPUT_INDEX,
    SINGULAR_SETS,
    Gains,
    SingularSetError,
    control_kernel,
    task_index,
)  # fmt: skip
from .reference import Reference, reference_kernel

__all__ = [
    "CASES",
    "CASE_CONDITIONS",
    "PAPER_REPORTED",
    "Scenario",
    "SimResult",
    "initial_state",
    "paper_reference",
    "paper_scenarios",
    "scenario",
    "simulate",
    "simulate_scenario",
]

CASES: tuple[str, ...] = ("nominal", "offnominal_II", "offnominal_I")
#: (aircraft flown, controller designed on) for each case of Sec. V.
CASE_CONDITIONS: dict[str, tuple[str, str]] = {
    "nominal": ("I", "I"),
    "offnominal_II": ("II", "I"),
    "offnominal_I": ("I", "II"),
}
_FIG = {
    ("phi_alpha_beta", "nominal"): 2, ("phi_alpha_beta", "offnominal_II"): 3, ("phi_alpha_beta", "offnominal_I"): 4,
    ("p_alpha_beta", "nominal"): 5, ("p_alpha_beta", "offnominal_II"): 6, ("p_alpha_beta", "offnominal_I"): 7,
    ("phi_theta_beta", "nominal"): 8, ("phi_theta_beta", "offnominal_II"): 9, ("phi_theta_beta", "offnominal_I"): 10,
}  # fmt: skip

#: What the paper reports for each scenario (MODEL.md's table): error bounds in deg over the task's
#: error outputs, max |u| (da, dr, de) in deg ("about" or "<"), p error in deg/s, and the words.
PAPER_REPORTED: dict[tuple[str, str], dict] = {
    ("phi_alpha_beta", "nominal"): {"error_deg": (0.06, 0.08, 0.04), "u_deg": (20, 6, 7), "u_kind": "about",
                                    "text": "response about 3 s"},
    ("phi_alpha_beta", "offnominal_II"): {"u_deg": (25, 8, 5), "u_kind": "<", "text": "smooth, oscillatory error, convergent"},
    ("phi_alpha_beta", "offnominal_I"): {"u_deg": (22, 6, 4), "u_kind": "<", "text": ""},
    ("p_alpha_beta", "nominal"): {"error_deg": (0.04, 0.09), "p_error_deg_s": 0.0, "u_deg": (11, 6, 6),
                                  "u_kind": "about", "text": "p error zero"},
    ("p_alpha_beta", "offnominal_II"): {"error_deg": (0.12, 0.08), "p_error_deg_s": 1.8, "u_deg": (12, 6, 3),
                                        "u_kind": "<", "text": "after 5 s (0.038 deg/s, 0.029, 0.0306 deg)"},
    ("p_alpha_beta", "offnominal_I"): {"text": "small oscillatory error"},
    ("phi_theta_beta", "nominal"): {"u_deg": (6, 11, 21), "u_kind": "about", "text": ""},
    ("phi_theta_beta", "offnominal_II"): {"error_deg": (0.8, 0.6, 0.1), "u_deg": (5, 8, 7), "u_kind": "about",
                                          "text": ""},
    ("phi_theta_beta", "offnominal_I"): {"text": "convergent"},
}  # fmt: skip


def initial_state(alpha0: float = math.radians(1.5)) -> np.ndarray:
    """x(0) of Sec. V: zero except alpha(0) = 1.5 deg."""
    x = np.zeros(7)
    x[3] = alpha0
    return x


def paper_reference(task: str, t0: float = 0.0) -> Reference:
    """The Sec. V references: (360, 10, 0) deg at lambda_c 1.5; (60, 40, 0) deg at 2.5; p* 120 deg/s
    with (alpha, beta)* = (10, 0) deg at 2.5. Filters start at rest at the initial outputs."""
    d = math.radians
    if task == "phi_alpha_beta":
        return Reference((0.0, d(1.5), 0.0), (d(360), d(10), 0.0), 1.5, t0=t0)
    if task == "phi_theta_beta":
        return Reference((0.0, 0.0, 0.0), (d(60), d(40), 0.0), 2.5, t0=t0)
    if task == "p_alpha_beta":
        return Reference((0.0, d(1.5), 0.0), (d(120), d(10), 0.0), 2.5, t0=t0, roll_rate=1.5)
    task_index(task)  # raises with the valid choices
    raise AssertionError


@dataclasses.dataclass(frozen=True)
class Scenario:
    task: str
    case: str
    plant: AircraftParams
    design: AircraftParams
    reference: Reference
    duration: float = 8.0

    @property
    def name(self) -> str:
        return f"{self.task}/{self.case}"

    @property
    def figure(self) -> int:
        return _FIG[(self.task, self.case)]


def scenario(task: str, case: str = "nominal") -> Scenario:
    """One of the nine scenarios of Sec. V."""
    task_index(task)
    if case not in CASES:
        raise ValueError(f"unknown case {case!r}; valid cases are {list(CASES)}")
    plant_name, design_name = CASE_CONDITIONS[case]
    return Scenario(task, case, load_condition(plant_name), load_condition(design_name).design_model(),
                    paper_reference(task))  # fmt: skip


def paper_scenarios() -> list[Scenario]:
    """All nine, in the paper's order of tasks (A, C, B as Figs. 2-10) and cases."""
    order = ("phi_alpha_beta", "p_alpha_beta", "phi_theta_beta")
    return [scenario(task, case) for task in order for case in CASES]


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
    return status


@njit(cache=True, error_model="numpy")
def _samples_kernel(task, ts, S, refp, Pdesign, gains, U, YC, YCD, REF, STATUS):
    xid, work = np.empty(4), np.empty(16)
    for k in range(ts.shape[0]):
        st, nd, ng = control_kernel(task, S[k, :7], S[k, 7:], ts[k], refp, Pdesign, gains, U[k], YC[k], YCD[k], xid,
                                    work)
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
        err = self.output_error
        return err[:, 1:] if self.task == "p_alpha_beta" else err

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
    s0 = np.concatenate([initial_state(plant.alpha0) if x0 is None else np.asarray(x0, float),
                         np.zeros(4) if xi0 is None else np.asarray(xi0, float)])  # fmt: skip
    Pp, Pd = plant.array, design.array
    t0 = reference.t0

    def rhs(t, s):
        out = np.empty(11)
        status = _rhs_kernel(tid, t, s, refp, Pp, Pd, g, out)
        if status:
            raise SingularSetError(SINGULAR_SETS[status], 0.0, t)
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

