"""Sensor errors: each measured state is the true one plus a constant bias drawn per episode plus white noise
drawn per sample (both Gaussian), the noise from the same counter-based generator as the gusts
(``turbulence.gaussian``, channels ``NOISE_CHANNEL`` and ``BIAS_CHANNEL`` on).

``"typical"``: the noise standard deviations of the sensor set of Table 3 of "Designing Stipulated Gains of
Aircraft Stability and Control Augmentation Systems for Semiglobal Trajectories Tracking" (ISRN Aerospace
Engineering, Hindawi, 2014, article 409408): rate gyros 0.14 deg/s, attitude gyros 0.573 deg, angle of
attack and sideslip 0.1 deg. That table gives noise only. The biases' standard deviations are the
magnitudes of the biases that NASA estimated by data compatibility analysis from flight 3 of its T-2
Generic Transport Model, for the aircraft's MIDG inertial unit and its vanes (``NoiseParams_T2.m`` of
NASA's open GTM_DesignSim): p 0.0057, q 0.0115, r 0.0286 deg/s, theta 0.09 deg, and 0 for phi, alpha and
beta (the vanes' biases were removed by the upwash calibration). A per-episode bias drawn with those
magnitudes as standard deviations is this project's reading of one flight's estimates.

The angular accelerations that incremental control needs are not measured: they are the measured rates
differentiated over each control step and low-passed (first order, ``accel_filter_tau_s``), and the design
model's prediction they are compared with passes through the same filter, so that the two stay in step
(the synchronisation of Sieberling, Chu and Mulder 2010).

A flight computer need not fly the attitude gyros' raw output: ``complementary_attitude`` is a complementary
filter that carries its estimate of (phi, theta) over each sample by the Euler kinematics of Eq. (1) from the
measured rates and pulls it toward the measured attitude with a time constant tau (the env's
``attitude_filter_s``). The attitude noise reaches the estimate low-passed, the gyro noise integrated and
high-passed; a gyro bias b leaves an offset of about b tau.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from .jit import kernel
from .validation import number

__all__ = [
    "SensorNoise",
    "SENSORS",
    "TYPICAL",
    "TYPICAL_BIAS_DEG",
    "NOISE_CHANNEL",
    "BIAS_CHANNEL",
    "complementary_attitude",
    "euler_rates",
    "attitude_filter_gain",
]

#: Measured quantities, in state order (p, q, r, alpha, beta, phi, theta): the group each belongs to.
SENSORS = ("rate_gyro", "rate_gyro", "rate_gyro", "air_data", "air_data", "attitude", "attitude")
GROUPS = ("rate_gyro", "air_data", "attitude")
#: Noise standard deviation per group (deg/s for the rate gyros, deg otherwise), ISRN 2014 Table 3.
TYPICAL = {"rate_gyro": 0.14, "air_data": 0.1, "attitude": 0.573}
#: Bias standard deviation per measured state (p, q, r deg/s; alpha, beta, phi, theta deg): the magnitudes of
#: NASA's flight-estimated biases of the GTM T-2 (flight 3; MIDG unit for rates and attitude, vanes for alpha
#: and beta).
TYPICAL_BIAS_DEG = (0.0057, 0.0115, 0.0286, 0.0, 0.0, 0.0, 0.09)
#: Channels of turbulence.gaussian: the per-sample noise of state i is NOISE_CHANNEL + i at the sample's
#: counter, its bias BIAS_CHANNEL + i at counter 0 (the gusts use channels 0 to 15).
NOISE_CHANNEL, BIAS_CHANNEL = 16, 24
#: Time constant of the low-pass of the measured angular accelerations, s.
ACCEL_FILTER_TAU_S = 0.02


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Noise and bias standard deviations per measured state (p, q, r in deg/s; alpha, beta, phi, theta in
    deg), and the time constant of the angular-acceleration filter (s)."""

    noise_deg: tuple[float, ...]
    bias_deg: tuple[float, ...]
    accel_filter_tau_s: float = ACCEL_FILTER_TAU_S
    label: str = ""

    def __post_init__(self):
        for name in ("noise_deg", "bias_deg"):
            values = tuple(getattr(self, name))
            if len(values) != 7:
                raise ValueError(f"sensor_noise {name} must hold 7 numbers (p, q, r, alpha, beta, phi, theta)")
            values = tuple(number(f"sensor_noise {name}", v, low=0.0, high=90.0) for v in values)
            object.__setattr__(self, name, values)
        number("sensor_noise accel_filter_tau_s", self.accel_filter_tau_s, low=1e-4, high=10.0)

    @classmethod
    def groups(cls, spec: Mapping, label: str = "") -> SensorNoise:
        """From {group: noise} or {group: (noise, bias)} (deg/s or deg), missing groups noiseless, plus an
        optional ``accel_filter_tau_s``."""
        spec = dict(spec)
        tau = spec.pop("accel_filter_tau_s", ACCEL_FILTER_TAU_S)
        unknown = sorted(set(spec) - set(GROUPS))
        if unknown:
            raise ValueError(f"sensor_noise: unknown sensor(s) {unknown}; valid are {list(GROUPS)}")
        noise, bias = {}, {}
        for group, value in spec.items():
            where = f"sensor_noise[{group!r}]"
            if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
                noise[group] = bias[group] = number(where, value, low=0.0, high=90.0)
                continue
            try:
                items = () if isinstance(value, (str, bytes)) else tuple(value)
            except TypeError:
                items = ()
            if len(items) != 2:
                raise ValueError(f"{where} must be a noise sigma or (noise, bias), got {value!r}")
            noise[group], bias[group] = (number(f"{where}[{i}]", v, low=0.0, high=90.0) for i, v in enumerate(items))
        return cls(tuple(noise.get(g, 0.0) for g in SENSORS), tuple(bias.get(g, 0.0) for g in SENSORS), tau, label)

    @classmethod
    def parse(cls, spec) -> SensorNoise | None:
        """None for None or "none"; ``"typical"``; a mapping for ``groups``; or a SensorNoise."""
        if spec is None or isinstance(spec, SensorNoise):
            return spec
        if isinstance(spec, str):
            if spec == "none":
                return None
            if spec == "typical":
                return cls(tuple(TYPICAL[g] for g in SENSORS), TYPICAL_BIAS_DEG, label="typical")
            raise ValueError(f"sensor_noise must be 'none', 'typical' or a mapping of {list(GROUPS)}, got {spec!r}")
        if isinstance(spec, Mapping):
            return cls.groups(spec)
        raise ValueError(f"sensor_noise must be 'none', 'typical' or a mapping of {list(GROUPS)}, got {spec!r}")

    @property
    def noise_rad(self) -> tuple[float, ...]:
        return tuple(math.radians(v) for v in self.noise_deg)

    @property
    def bias_rad(self) -> tuple[float, ...]:
        return tuple(math.radians(v) for v in self.bias_deg)


def attitude_filter_gain(dt: float, tau_s: float) -> float:
    """The complementary filter's pull toward the measured attitude over one sample: 1 - exp(-dt / tau)."""
    return 1.0 - math.exp(-dt / tau_s)


@kernel
def euler_rates(phi, theta, p, q, r):
    """(phi', theta') of Eq. (1)'s Euler kinematics: p + tan(theta) (q sin(phi) + r cos(phi)), q cos(phi) -
    r sin(phi)."""
    sphi, cphi = math.sin(phi), math.cos(phi)
    return p + math.tan(theta) * (q * sphi + r * cphi), q * cphi - r * sphi


@kernel
def complementary_attitude(phi_hat, theta_hat, p0, q0, r0, p1, q1, r1, phi_m, theta_m, dt, gain):
    """One sample of the complementary attitude filter: the estimate (phi, theta) at the new sample.

    The estimate (phi_hat, theta_hat) at the previous sample is carried over the sample ``dt`` by the Euler
    kinematics of Eq. (1) (``euler_rates``) from the measured rates at its two ends, (p0, q0, r0) and
    (p1, q1, r1), by Heun's rule (second order); the prediction then moves by ``gain``
    (``attitude_filter_gain``) toward the measured attitude (phi_m, theta_m). Near level flight, with k the
    gain: white attitude noise of variance s^2 alone leaves an error of variance s^2 k / (2 - k); white rate
    noise of variance w^2 alone, (1 - k)^2 dt^2 w^2 / (2 k); a constant rate bias b, an offset
    (1 - k) dt b / k.
    """
    dphi0, dtheta0 = euler_rates(phi_hat, theta_hat, p0, q0, r0)
    dphi1, dtheta1 = euler_rates(phi_hat + dt * dphi0, theta_hat + dt * dtheta0, p1, q1, r1)
    phi_pred = phi_hat + 0.5 * dt * (dphi0 + dphi1)
    theta_pred = theta_hat + 0.5 * dt * (dtheta0 + dtheta1)
    return phi_pred + gain * (phi_m - phi_pred), theta_pred + gain * (theta_m - theta_pred)
