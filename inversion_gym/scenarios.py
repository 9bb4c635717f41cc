"""The nine scenarios of Sec. V: the aircraft flown, the controller's design model, the references, the
initial state, and what the paper reports for each (the catalogue the simulation and the envs fly)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .aircraft import AircraftParams, load_condition
from .inversion import task_index
from .reference import Reference

__all__ = [
    "CASES",
    "CASE_CONDITIONS",
    "PAPER_REPORTED",
    "PAPER_TASK_ORDER",
    "Scenario",
    "initial_state",
    "paper_reference",
    "paper_scenarios",
    "scenario",
]

#: The tasks in the order of the paper's figures (A, C, B: Figs. 2-4, 5-7, 8-10).
PAPER_TASK_ORDER: tuple[str, ...] = ("phi_alpha_beta", "p_alpha_beta", "phi_theta_beta")
CASES: tuple[str, ...] = ("nominal", "offnominal_II", "offnominal_I")
#: (aircraft flown, controller designed on) for each case of Sec. V.
CASE_CONDITIONS: dict[str, tuple[str, str]] = {
    "nominal": ("I", "I"),
    "offnominal_II": ("II", "I"),
    "offnominal_I": ("I", "II"),
}
_FIG = {
    ("phi_alpha_beta", "nominal"): 2,
    ("phi_alpha_beta", "offnominal_II"): 3,
    ("phi_alpha_beta", "offnominal_I"): 4,
    ("p_alpha_beta", "nominal"): 5,
    ("p_alpha_beta", "offnominal_II"): 6,
    ("p_alpha_beta", "offnominal_I"): 7,
    ("phi_theta_beta", "nominal"): 8,
    ("phi_theta_beta", "offnominal_II"): 9,
    ("phi_theta_beta", "offnominal_I"): 10,
}

#: What the paper reports for each scenario: error bounds in deg over the task's
#: error outputs, max |u| (da, dr, de) in deg ("about" or "<"), p error in deg/s, and the words.
PAPER_REPORTED: dict[tuple[str, str], dict] = {
    ("phi_alpha_beta", "nominal"): {
        "error_deg": (0.06, 0.08, 0.04),
        "u_deg": (20, 6, 7),
        "u_kind": "about",
        "text": "response about 3 s",
    },
    ("phi_alpha_beta", "offnominal_II"): {
        "u_deg": (25, 8, 5),
        "u_kind": "<",
        "text": "smooth, oscillatory error, convergent",
    },
    ("phi_alpha_beta", "offnominal_I"): {"u_deg": (22, 6, 4), "u_kind": "<", "text": ""},
    ("p_alpha_beta", "nominal"): {
        "error_deg": (0.04, 0.09),
        "p_error_deg_s": 0.0,
        "u_deg": (11, 6, 6),
        "u_kind": "about",
        "text": "p error zero",
    },
    ("p_alpha_beta", "offnominal_II"): {
        "error_deg": (0.12, 0.08),
        "p_error_deg_s": 1.8,
        "u_deg": (12, 6, 3),
        "u_kind": "<",
        "text": "after 5 s (0.038 deg/s, 0.029, 0.0306 deg)",
    },
    ("p_alpha_beta", "offnominal_I"): {"text": "small oscillatory error"},
    ("phi_theta_beta", "nominal"): {"u_deg": (6, 11, 21), "u_kind": "about", "text": ""},
    ("phi_theta_beta", "offnominal_II"): {
        "error_deg": (0.8, 0.6, 0.1),
        "u_deg": (5, 8, 7),
        "u_kind": "about",
        "text": "",
    },
    ("phi_theta_beta", "offnominal_I"): {"text": "convergent"},
}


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
    return Scenario(
        task, case, load_condition(plant_name), load_condition(design_name).design_model(), paper_reference(task)
    )


def paper_scenarios() -> list[Scenario]:
    """All nine, in the paper's order of tasks (A, C, B as Figs. 2-10) and cases."""
    return [scenario(task, case) for task in PAPER_TASK_ORDER for case in CASES]
