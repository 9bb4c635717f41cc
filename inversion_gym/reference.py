"""Reference generators of Sec. V: the command filter of Eq. (40) and the roll-rate profile.

Eq. (40): each reference gamma_c obeys ``Pi(s)[gamma_c - gamma*] = 0`` with
``Pi(s) = (s + lambda_c)(s^2 + 2 zeta_c wn_c s + wn_c^2)``, ``wn_c = lambda_c / zeta_c``, started at rest.
Because ``zeta_c * wn_c = lambda_c``, all three poles share the real part ``-lambda_c`` and the solution
from rest is, with ``e0 = gamma_c(0) - gamma*`` and ``wd = wn_c sqrt(1 - zeta_c^2)``,

    gamma_c(t) = gamma* + e0 exp(-lambda_c t) [A + B cos(wd t) + C sin(wd t)],
    A = 1 + k, B = -k, C = lambda_c / wd, k = lambda_c^2 / wd^2,

which gives the value, first and second derivative in closed form (no integration needed).

Roll-rate profile of Sec. V.B: ``p_c(t) = p* (1 - exp(-1.5 t))``; in general
``p_c(t) = p* + (p0 - p*) exp(-a (t - t0))``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .jit import kernel
from .packing import Layout
from .validation import number

__all__ = [
    "Reference",
    "roll_rate_profile",
    "reference_kernel",
    "reference_phase",
    "reference_from_phase",
    "REF",
    "RV",
    "PHASE",
    "ZETA_C",
    "ROLL_RATE",
]

ZETA_C = 0.707
ROLL_RATE = 1.5

#: The packed reference (``Reference.packed``) the kernels read.
REF = Layout(
    "Reference.packed",
    (
        ("initial", 3, "initial values of the three slots"),
        ("terminal", 3, "terminal values gamma*"),
        ("lambda_c", 1, "lambda_c, 1/s"),
        ("zeta_c", 1, "zeta_c"),
        ("t0", 1, "start time, s"),
        ("roll_rate", 1, "the roll-rate profile's constant, 1/s (0: slot 0 is an Eq. (40) filter)"),
        ("wd", 1, "wd = wn_c sqrt(1 - zeta_c^2), derived"),
        ("c", 1, "C = lambda_c / wd of the closed form, derived"),
        ("k", 1, "k = C^2, derived"),
    ),
)
#: The phase of a reference at tau = t - t0 (``reference_phase``), from which ``reference_from_phase`` evaluates it.
PHASE = Layout(
    "reference phase",
    (
        ("decay", 1, "exp(-lambda_c tau)"),
        ("cos", 1, "cos(wd tau)"),
        ("sin", 1, "sin(wd tau)"),
        ("roll_decay", 1, "exp(-roll_rate tau)"),
    ),
)
#: A reference evaluated at one time (``reference_kernel``'s output): the three slots' values, first and
#: second derivatives.
RV = Layout(
    "reference values",
    (
        ("value", 3, "gamma_c of the three slots"),
        ("rate", 3, "their first derivatives"),
        ("accel", 3, "their second derivatives"),
    ),
)


def damped_frequency(lambda_c: float, zeta_c: float) -> float:
    """wd = wn_c sqrt(1 - zeta_c^2) with wn_c = lambda_c / zeta_c (Eq. 40)."""
    return lambda_c / zeta_c * math.sqrt(1.0 - zeta_c * zeta_c)


@kernel
def reference_from_phase(refp, ex, cs, sn, er, out):
    """The reference from its phase at tau = t - t0: ``ex = exp(-lambda_c tau)``, ``cs, sn = cos, sin(wd
    tau)`` and, for the roll-rate slot, ``er = exp(-roll_rate tau)``; into the flat ``out`` (9,):
    values of the three slots, then first derivatives, then second derivatives. The three filters share
    lambda_c, so one phase serves all of them."""
    lam, rate, wd, c, k = refp[REF.lambda_c], refp[REF.roll_rate], refp[REF.wd], refp[REF.c], refp[REF.k]
    g = 1.0 + k - k * cs + c * sn  # A + B cos + C sin with A = 1 + k, B = -k, C = lambda_c / wd
    g1 = wd * (k * sn + c * cs)
    g2 = -wd * wd * (-k * cs + c * sn)
    f0 = ex * g
    f1 = ex * (g1 - lam * g)
    f2 = ex * (g2 - 2.0 * lam * g1 + lam * lam * g)
    for j in range(3):
        e0 = refp[REF.initial + j] - refp[REF.terminal + j]
        out[RV.value + j] = refp[REF.terminal + j] + e0 * f0
        out[RV.rate + j] = e0 * f1
        out[RV.accel + j] = e0 * f2
    if rate > 0.0:
        e0 = refp[REF.initial] - refp[REF.terminal]
        out[RV.value] = refp[REF.terminal] + e0 * er
        out[RV.rate] = -rate * e0 * er
        out[RV.accel] = rate * rate * e0 * er


@kernel
def reference_phase(refp, tau, out):
    """(exp(-lambda_c tau), cos(wd tau), sin(wd tau), exp(-roll_rate tau)) into ``out`` (4,)."""
    wd = refp[REF.wd]
    out[PHASE.decay] = math.exp(-refp[REF.lambda_c] * tau)
    out[PHASE.cos] = math.cos(wd * tau)
    out[PHASE.sin] = math.sin(wd * tau)
    out[PHASE.roll_decay] = math.exp(-refp[REF.roll_rate] * tau)


@kernel
def reference_kernel(refp, t, out):
    """Evaluate a packed reference at time t into the flat ``out`` (9,) (see ``reference_from_phase``).
    Before ``t0`` it rests at its initial value."""
    tau = max(t - refp[REF.t0], 0.0)
    wd = refp[REF.wd]
    reference_from_phase(
        refp,
        math.exp(-refp[REF.lambda_c] * tau),
        math.cos(wd * tau),
        math.sin(wd * tau),
        math.exp(-refp[REF.roll_rate] * tau),
        out,
    )


def _check_triplet(name: str, value) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"Reference.{name} must have 3 entries, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Reference.{name} must be finite, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


@dataclasses.dataclass(frozen=True)
class Reference:
    """Reference trajectories for the three outputs of one outer loop (rad, rad/s).

    Slots follow the task's outputs: (phi, alpha, beta), (phi, theta, beta) or (p, alpha, beta).
    Each slot is an Eq. (40) filter from ``initial`` to ``terminal`` started at rest at ``t0``, except that
    with ``roll_rate > 0`` slot 0 is the roll-rate profile ``p* + (p0 - p*) exp(-roll_rate (t - t0))``.
    """

    initial: tuple[float, float, float]
    terminal: tuple[float, float, float]
    lambda_c: float
    zeta_c: float = ZETA_C
    t0: float = 0.0
    roll_rate: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "initial", _check_triplet("initial", self.initial))
        object.__setattr__(self, "terminal", _check_triplet("terminal", self.terminal))
        bounds = {
            "lambda_c": {"low": 0.0, "low_open": True},
            "t0": {},
            "zeta_c": {"low": 0.0, "high": 1.0, "low_open": True, "high_open": True},
            "roll_rate": {"low": 0.0},
        }
        for name, bound in bounds.items():
            object.__setattr__(self, name, number(f"Reference.{name}", getattr(self, name), **bound))

    @property
    def packed(self) -> np.ndarray:
        """The vector read by ``reference_kernel``."""
        wd = damped_frequency(self.lambda_c, self.zeta_c)
        c = self.lambda_c / wd
        values = [*self.initial, *self.terminal, self.lambda_c, self.zeta_c, self.t0, self.roll_rate, wd, c, c * c]
        return np.array(values, dtype=np.float64)

    def __call__(self, t) -> np.ndarray:
        """(value, first, second derivative) at t: shape (3, 3), or (len(t), 3, 3) for an array of times."""
        packed = self.packed
        times = np.atleast_1d(np.asarray(t, dtype=np.float64))
        out = np.empty((times.size, RV.size))
        for i, ti in enumerate(times):
            reference_kernel(packed, ti, out[i])
        out = out.reshape(times.size, 3, 3)
        return out[0] if np.ndim(t) == 0 else out


def roll_rate_profile(p_star: float, t, rate: float = ROLL_RATE, p0: float = 0.0, t0: float = 0.0):
    """p_c(t), p_c'(t) of Sec. V.B: ``p* + (p0 - p*) exp(-rate (t - t0))`` (paper: p0 = 0, rate 1.5)."""
    tau = np.maximum(np.asarray(t, dtype=np.float64) - t0, 0.0)
    ex = np.exp(-rate * tau)
    return p_star + (p0 - p_star) * ex, -rate * (p0 - p_star) * ex
