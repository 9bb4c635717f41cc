"""Saturation-aware options of the inversion law: where the paper's law breaks.

The paper's law assumes the surfaces deliver what it commands. Where a roll asks for more aileron than
there is, the outer integrators wind up and the law's commands run away. Four options, each off by default
(then the law is the paper's, bit for bit), know the surfaces' position limits and nothing more of the
aircraft than the law's own design model:

* **anti-windup** by conditional integration (Astrom & Hagglund, *Advanced PID Control*, 2006, Sec. 3.5):
  the integrators xi hold while the law commands any surface beyond its limit,
  ``e = max_i |u_i| / limit_i > 1``;
* a **reference governor** that slows the Eq. (40) filter while the surfaces saturate: the references run
  on their own time tau, ``tau' = kappa``, and kappa follows ``kappa* = clip(1 - gain (e - 1), 0, 1)``
  with time constant ``T``, ``kappa' = (kappa* - kappa) / T``. The law flies ``z_c(tau)`` with the
  derivatives ``kappa z_c'(tau)`` and ``kappa^2 z_c''(tau)``. A small lag is then caught up: kappa*
  is the governor's target times ``1 + c lag max(1 - |lag| / L, 0)``, lag = t - tau (``governor_catch_up``
  c = 5 /s, ``governor_catch_up_lag`` L = 0.05 s). Under gyro noise the command grazes a limit now and
  then, and without the catch-up each graze adds a few ms to a lag that stays for the rest of the
  maneuver (the nominal maneuver's error with the typical sensor set: 0.254 deg against 0.148 for the
  anti-windup law alone; with the catch-up 0.157). Within the limits a small lag obeys
  ``T lag'' + lag' + c lag = 0``, critically damped at c = 1 / (4 T). A lag beyond L, what a roll beyond
  the aileron's authority builds, is left as it is: catching it up re-accelerates a roll the aircraft
  could not fly (on 100 validation draws of the full (phi, alpha, beta) envelope, catching up every lag
  raised the departures from 1 to 5, L = 0.2 s to 4, L = 0.05 s left them at 1). c = 0 is the governor
  without the catch-up. Without saturation kappa stays 1, tau = t and the law is the paper's. The
  maneuver is still scored against the commanded ``z_c(t)``;
* **prioritized allocation** of the lateral surfaces: Eq. (6) solves the (p, r) rows of D1 for
  (aileron, rudder) together, so the rudder it commands assumes the aileron's yawing moment at the
  commanded aileron. Where that aileron is beyond its limit the aircraft gets the limit instead, and the
  rudder's coordination is wrong by ``B_r,da (da - da_lim)``. With the option the aileron is set to its
  limit and the rudder re-solved from the yaw row alone, ``dr = (w_r - B_r,da da_lim) / B_r,dr``: the yaw
  acceleration, and with it the sideslip, keeps what the law asks, and only the roll loses what the
  aileron cannot give (the daisy-chain idea of Buffington & Enns, "Lyapunov stability analysis of daisy
  chain control allocation", J. Guid. Control Dyn. 19(6), 1996, with roll ranked below yaw). The
  anti-windup and the governor still see the law's command before this step;
* **pitch-attitude protection** (``attitude``) for the tasks that track alpha: a maneuver may command a
  dive or a climb past the env's pitch-angle limit (80 deg, short of the Euler kinematics' singularity
  at 90): inverted at positive alpha the aircraft pulls toward the ground, and theta runs on however well
  the law tracks. Beyond |theta| = theta_on the law flies the alpha reference moved by
  ``dalpha_c = -k sgn(theta) cos(phi) (|theta| - theta_on)``, with its rate from Eq. (1)'s kinematics,
  the direction in which alpha turns theta' = q cos phi - r sin phi away from the limit (an inverted dive
  pushes, an upright one pulls), and the integrators hold. The outer loop tracks the moved reference
  with its own feedback; within theta_on (``theta_on_deg`` = 70 deg) nothing changes. ``attitude_gain``
  k = 3 (deg of alpha per deg of theta). The maneuver is still scored against the commanded alpha;
* **elevator-out reconfiguration** (``reconfigure``) for the tasks that track alpha: a surface monitor
  predicts the elevator's position one control step ahead from its last measured position and the new
  command, with the actuator model (position and rate limits, lag); where the measured position misses
  the prediction by more than ``monitor_tol_deg`` on ``monitor_samples`` samples in a row, the elevator
  has stopped answering (it floats or sticks) and the law latches to ``inversion.elevator_out_law``. That
  law gives up the roll angle and uses the roll rate as its pitch control through the kinematic coupling
  -p beta of alpha' (Eq. 1): it holds the sideslip at ``beta_hold_deg`` and flies alpha toward the
  commanded alpha clipped to +-``alpha_band_deg``, near zero, where the inertial coupling i2 p r of q'
  (r = p tan alpha in a coordinated roll) vanishes. Its gains are ``reconfigure_gain`` (alpha and beta,
  1/s) and ``reconfigure_rate_gain`` (the roll- and yaw-rate loop, 1/s); the commanded alpha rate is
  clipped to ``alpha_rate_deg_s`` and the roll rate to ``roll_rate_max_deg_s``. The integrators hold and
  the maneuver is still scored against the commanded one. The monitor knows the actuator model and
  measures the surface positions, which is what hedging needs too; it never knows the aircraft. With
  healthy actuators the prediction is exact, the monitor never trips and the law is the one without
  the option, bit for bit.

The kernels below are the one implementation that ``InversionController``, the continuous simulation and
the env kernel share.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from .dynamics import U, control_derivatives
from .jit import kernel
from .packing import Layout
from .reference import RV, reference_kernel
from .validation import flag, number, numbers

__all__ = [
    "Saturation",
    "SATURATION_MODES",
    "SATURATION_OPTIONS",
    "LAW_NAMES",
    "SAT",
    "prioritized_allocation",
    "command_excess",
    "governor_target",
    "governor_rate",
    "governed_reference",
    "saturation_response",
    "elevator_monitor",
    "elevator_out",
]

#: The options a mode name joins with "+", in this order.
SATURATION_OPTIONS = ("anti_windup", "governor", "allocation", "attitude", "reconfigure")
#: The named modes (``Saturation.parse`` takes any "+"-joined subset of ``SATURATION_OPTIONS`` in order).
SATURATION_MODES = (
    "none",
    "anti_windup",
    "governor",
    "anti_windup+governor",
    "allocation",
    "anti_windup+allocation",
    "anti_windup+governor+allocation",
    "attitude",
    "anti_windup+governor+attitude",
    "reconfigure",
    "anti_windup+governor+attitude+reconfigure",
)
#: The laws by their mode names, named once: the docs, the reports and the benchmark call each law so.
LAW_NAMES = {
    "none": "the paper's law",
    "anti_windup": "the anti-windup law",
    "governor": "the governed law",
    "anti_windup+governor": "the hedged law",
    "allocation": "the allocation law",
    "anti_windup+allocation": "the anti-windup + allocation law",
    "anti_windup+governor+allocation": "the hedged law with allocation",
    "attitude": "the attitude-protected law",
    "anti_windup+governor+attitude": "the hedged law with attitude protection",
    "reconfigure": "the reconfigured law",
    "anti_windup+governor+attitude+reconfigure": "the hedged law with attitude protection and reconfiguration",
}
#: Layout of ``Saturation.packed`` (angles in rad, rates in rad/s).
SAT = Layout(
    "Saturation.packed",
    (
        ("anti_windup", 1, "1 with the anti-windup, else 0"),
        ("governor", 1, "1 with the reference governor"),
        ("limits", 3, "the surfaces' position limits, rad"),
        ("governor_gain", 1, "the governor's gain"),
        ("governor_time_constant", 1, "its time constant T, s"),
        ("governor_catch_up", 1, "c, the rate at which tau catches up with t within the limits, 1/s"),
        ("governor_catch_up_lag", 1, "L, the lag beyond which it does not catch up, s"),
        ("allocation", 1, "1 with the prioritized allocation"),
        ("attitude", 1, "1 with the pitch-attitude protection"),
        ("theta_on", 1, "theta_on, rad"),
        ("attitude_gain", 1, "k, rad of alpha per rad of theta"),
        ("reconfigure", 1, "1 with the elevator-out reconfiguration"),
        ("beta_hold", 1, "the elevator-out law's sideslip hold, rad"),
        ("alpha_band", 1, "its alpha band, rad"),
        ("alpha_rate", 1, "its alpha rate limit, rad/s"),
        ("roll_rate_max", 1, "its roll-rate limit, rad/s"),
        ("reconfigure_gain", 1, "its alpha and beta gain, 1/s"),
        ("reconfigure_rate_gain", 1, "its rate-loop gain, 1/s"),
        ("monitor_tol", 1, "the surface monitor's tolerance, rad"),
        ("monitor_samples", 1, "its samples in a row"),
    ),
)
#: The fields given in deg/s (the others' angles in deg).
RATES = ("alpha_rate", "roll_rate_max")
#: The elevator-out law keeps |beta| at least this far from zero where it divides by beta (deg).
BETA_FLOOR_DEG = 1.0


@dataclasses.dataclass(frozen=True)
class Saturation:
    """The saturation-aware options of the law (see the module docstring); limits in deg."""

    anti_windup: bool = False
    governor: bool = False
    limits_deg: tuple[float, float, float] = (21.5, 30.0, 25.0)
    governor_gain: float = 1.0
    governor_time_constant: float = 0.05
    governor_catch_up: float = 5.0
    governor_catch_up_lag: float = 0.05
    allocation: bool = False
    attitude: bool = False
    theta_on_deg: float = 70.0
    attitude_gain: float = 3.0
    reconfigure: bool = False
    beta_hold_deg: float = -12.0
    alpha_band_deg: float = 1.0
    alpha_rate_deg_s: float = 10.0
    roll_rate_max_deg_s: float = 220.0
    reconfigure_gain: float = 4.0
    reconfigure_rate_gain: float = 10.0
    monitor_tol_deg: float = 0.1
    monitor_samples: int = 4

    def __post_init__(self) -> None:
        object.__setattr__(self, "anti_windup", flag("Saturation.anti_windup", self.anti_windup))
        object.__setattr__(self, "governor", flag("Saturation.governor", self.governor))
        object.__setattr__(self, "allocation", flag("Saturation.allocation", self.allocation))
        object.__setattr__(self, "attitude", flag("Saturation.attitude", self.attitude))
        object.__setattr__(self, "reconfigure", flag("Saturation.reconfigure", self.reconfigure))
        hold = number("Saturation.beta_hold_deg", self.beta_hold_deg, low=-30.0, high=30.0)
        if abs(hold) < 2.0 * BETA_FLOOR_DEG:
            raise ValueError(
                f"Saturation.beta_hold_deg must be at least {2.0 * BETA_FLOOR_DEG:g} deg from zero, got {hold!r}"
            )
        object.__setattr__(self, "beta_hold_deg", hold)
        positive = {
            "alpha_rate_deg_s": 100.0,
            "roll_rate_max_deg_s": 1000.0,
            "reconfigure_gain": 100.0,
            "reconfigure_rate_gain": 1000.0,
            "monitor_tol_deg": 10.0,
        }
        for name, high in positive.items():
            value = number(f"Saturation.{name}", getattr(self, name), low=0.0, low_open=True, high=high)
            object.__setattr__(self, name, value)
        band = number("Saturation.alpha_band_deg", self.alpha_band_deg, low=0.0, high=20.0)
        object.__setattr__(self, "alpha_band_deg", band)
        samples = number("Saturation.monitor_samples", self.monitor_samples, low=1.0, high=1000.0)
        if samples != int(samples):
            raise ValueError(f"Saturation.monitor_samples must be a whole number, got {self.monitor_samples!r}")
        object.__setattr__(self, "monitor_samples", int(samples))
        theta_on = number("Saturation.theta_on_deg", self.theta_on_deg, low=0.0, high=89.0)
        object.__setattr__(self, "theta_on_deg", theta_on)
        gain = number("Saturation.attitude_gain", self.attitude_gain, low=0.0, low_open=True, high=1e3)
        object.__setattr__(self, "attitude_gain", gain)
        limits = numbers(
            "Saturation.limits_deg", self.limits_deg, 3, "aileron, rudder, elevator", low=0.0, low_open=True, high=90.0
        )
        object.__setattr__(self, "limits_deg", limits)
        object.__setattr__(
            self,
            "governor_gain",
            number("Saturation.governor_gain", self.governor_gain, low=0.0, low_open=True, high=1e6),
        )
        tc = number("Saturation.governor_time_constant", self.governor_time_constant, low=1e-3, high=100.0)
        object.__setattr__(self, "governor_time_constant", tc)
        catch_up = number("Saturation.governor_catch_up", self.governor_catch_up, low=0.0, high=1e3)
        object.__setattr__(self, "governor_catch_up", catch_up)
        small = number("Saturation.governor_catch_up_lag", self.governor_catch_up_lag, low=0.0, low_open=True, high=1e3)
        object.__setattr__(self, "governor_catch_up_lag", small)

    @property
    def active(self) -> bool:
        return any(getattr(self, n) for n in SATURATION_OPTIONS)

    @property
    def name(self) -> str:
        return "+".join(n for n in SATURATION_OPTIONS if getattr(self, n)) or "none"

    @property
    def packed(self) -> np.ndarray:
        """The vector the kernels read (``SAT``)."""
        out = np.empty(SAT.size)
        for name in SATURATION_OPTIONS:
            out[SAT[name]] = float(getattr(self, name))
        out[SAT["limits"]] = np.radians(self.limits_deg)
        out[SAT.governor_gain] = self.governor_gain
        out[SAT.governor_time_constant] = self.governor_time_constant
        out[SAT.governor_catch_up] = self.governor_catch_up
        out[SAT.governor_catch_up_lag] = self.governor_catch_up_lag
        out[SAT.theta_on] = math.radians(self.theta_on_deg)
        out[SAT.attitude_gain] = self.attitude_gain
        for name in ("beta_hold", "alpha_band", "alpha_rate", "roll_rate_max", "monitor_tol"):
            out[SAT[name]] = math.radians(getattr(self, name + ("_deg_s" if name in RATES else "_deg")))
        out[SAT.reconfigure_gain] = self.reconfigure_gain
        out[SAT.reconfigure_rate_gain] = self.reconfigure_rate_gain
        out[SAT.monitor_samples] = float(self.monitor_samples)
        return out

    @classmethod
    def parse(cls, spec, limits_deg=(21.5, 30.0, 25.0)) -> Saturation:
        """From a Saturation, None, a mode name (``"none"`` or a "+"-joined subset of ``SATURATION_OPTIONS`` in
        that order, as in ``SATURATION_MODES``; with these limits), or a mapping of the fields."""
        if isinstance(spec, Saturation):
            return spec
        if spec is None:
            return cls(limits_deg=limits_deg)
        if isinstance(spec, str):
            parts = [] if spec == "none" else spec.split("+")
            if parts != [n for n in SATURATION_OPTIONS if n in parts]:
                raise ValueError(
                    f"unknown saturation {spec!r}; valid choices are 'none' or options of {list(SATURATION_OPTIONS)} "
                    f"joined by '+' in that order, e.g. {list(SATURATION_MODES[1:])}"
                )
            return cls(limits_deg=limits_deg, **{n: True for n in parts})
        if isinstance(spec, Mapping):
            unknown = sorted(set(spec) - {f.name for f in dataclasses.fields(cls)})
            if unknown:
                raise ValueError(
                    f"unknown saturation key(s) {unknown}; valid keys are {[f.name for f in dataclasses.fields(cls)]}"
                )
            return cls(**{"limits_deg": limits_deg, **spec})
        raise ValueError(
            f"saturation must be None, one of {list(SATURATION_MODES)}, a mapping or a Saturation, got {spec!r}"
        )


@kernel
def command_excess(u, sat):
    """e = max_i |u_i| / limit_i: above 1 the law asks a surface for more than it has."""
    e = 0.0
    for i in range(U.size):
        e = max(e, abs(u[i]) / sat[SAT.limits + i])
    return e


@kernel
def governor_target(excess, lag, sat):
    """kappa* at the command excess e and the references' lag ``t - tau`` (s): the governor's
    ``clip(1 - gain (e - 1), 0, 1)`` (1 within the limits, 0 at e >= 1 + 1 / gain) times the catch-up
    ``1 + c lag max(1 - |lag| / L, 0)`` of a lag below L (at most 1 + c L / 4). Continuous in e and lag
    (a jump would chatter); with c = 0 it is the governor's alone."""
    slow = 1.0 if not excess > 1.0 else max(1.0 - sat[SAT.governor_gain] * (excess - 1.0), 0.0)
    small = sat[SAT.governor_catch_up_lag]
    return slow * (1.0 + sat[SAT.governor_catch_up] * lag * max(1.0 - abs(lag) / small, 0.0))


@kernel
def saturation_response(u, lag, sat):
    """What the options make of the law's command u: (e, hold the integrators?, kappa*). The hold is the
    anti-windup's (e > 1); kappa* is the governor's target at the references' lag ``t - tau``
    (``governor_target``)."""
    e = command_excess(u, sat)
    return e, sat[SAT.anti_windup] > 0.0 and e > 1.0, governor_target(e, lag, sat)


@kernel
def prioritized_allocation(u, x, P, sat):
    """The allocation option on the law's surfaces ``u`` at state x, in place: an aileron beyond its limit
    is set to it and the rudder re-solved from the yaw row of D1 (Eq. 4 of the design model ``P``),
    ``dr += B_r,da (da - da_lim) / B_r,dr``, so that B_r,da da + B_r,dr dr is unchanged. A no-op without
    the option or within the limit."""
    limit = sat[SAT.limits + U.da]
    if not (sat[SAT.allocation] > 0.0 and abs(u[U.da]) > limit):
        return
    _, _, _, b_ra, b_rr, _, _, _ = control_derivatives(x, P)
    da = math.copysign(limit, u[U.da])
    u[U.dr] += b_ra * (u[U.da] - da) / b_rr
    u[U.da] = da


@kernel
def elevator_monitor(count, predicted, measured, sat):
    """The reconfiguration's surface monitor at one control sample: the number of samples in a row on
    which the measured elevator position has missed the actuator model's one-step prediction by more than
    the tolerance (0 without the option). The elevator is out once it reaches ``monitor_samples``."""
    if not (sat[SAT.reconfigure] > 0.0 and abs(measured - predicted) > sat[SAT.monitor_tol]):
        return 0.0
    return count + 1.0


@kernel
def elevator_out(count, sat):
    """Whether the monitor's count says the elevator has stopped answering."""
    return sat[SAT.reconfigure] > 0.0 and count >= sat[SAT.monitor_samples]


@kernel
def governor_rate(kappa, target, sat):
    """kappa' = (kappa* - kappa) / T."""
    return (target - kappa) / sat[SAT.governor_time_constant]


@kernel
def advance_governor(tau, kappa, target, dt, sat):
    """(tau, kappa) after dt with the target held: kappa relaxes to it exponentially and tau integrates it."""
    tc = sat[SAT.governor_time_constant]
    decay = math.exp(-dt / tc)
    return tau + target * dt + (kappa - target) * tc * (1.0 - decay), target + (kappa - target) * decay


@kernel
def governed_reference(refp, tau, kappa, out):
    """The reference the governed law flies, into ``out`` (9,): z_c(tau), kappa z_c'(tau), kappa^2 z_c''(tau)."""
    reference_kernel(refp, tau, out)
    for j in range(3):
        out[RV.rate + j] *= kappa
        out[RV.accel + j] *= kappa * kappa
