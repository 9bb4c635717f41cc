"""Atmospheric turbulence: the Dryden forms of MIL-F-8785C for the linear gusts (u_g, v_g, w_g) and the
rotary gusts (p_g, q_g, r_g), as shaping filters driven by white noise and sampled exactly.

Spectra (MIL-F-8785C, Sec. 3.7.2; temporal frequency omega in rad/s, one-sided, so that
``sigma^2 = integral_0^inf Phi(omega) d omega``; V the airspeed, b the wingspan):

* ``Phi_u = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)``
* ``Phi_v = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v omega / V)^2) / (1 + (L_v omega / V)^2)^2`` (w likewise)
* ``Phi_p = sigma_w^2 / (V L_w) * 0.8 (pi L_w / (4 b))^(1/3) / (1 + (4 b omega / (pi V))^2)``
* ``Phi_q = (omega / V)^2 / (1 + (4 b omega / (pi V))^2) Phi_w``, ``Phi_r = (omega / V)^2 / (1 + (3 b omega /
  (pi V))^2) Phi_v`` (q_g = dw_g/dx, r_g = -dv_g/dx along the flight path: frozen turbulence).

Scales and intensities: above 2000 ft the field is isotropic, ``L_u = L_v = L_w = 1750 ft`` and
``sigma_u = sigma_v = sigma_w`` read from the high-altitude probability-of-exceedance chart (MIL-F-8785C
Fig. 7; ``POE_TABLE`` is its digitised form as JSBSim's FGWinds carries it), linearly interpolated in
altitude: light 1e-2, moderate 1e-3, severe 1e-5. Below 1000 ft, ``L_w = h``, ``L_u = L_v = h / (0.177 +
0.000823 h)^1.2``, ``sigma_w = 0.1 W_20`` and ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``
with the wind at 20 ft ``W_20`` = 15, 30, 45 kt; between, both are interpolated linearly in altitude.

The filters form one linear system (``shaping_filter``: 8 states driven by 4 unit white noises of intensity
pi, the ``u``, ``v``, ``w`` and ``p`` channels; q and r share w's and v's noise). ``discretize`` samples
it exactly at a step dt (the Van Loan integral of the noise covariance), so that the sampled gusts have
the continuous process's covariance at the sample times; the env holds each sample over its control
step. ``gaussian`` draws the noise from a counter-based generator (SplitMix64 of an episode key, the sample
index and the channel), so that a gust record depends on its key alone, whichever env or thread flies it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np
import scipy.linalg
from numba import njit

from .jit import kernel
from .packing import Layout
from .validation import choice, number

__all__ = [
    "Turbulence",
    "LEVELS",
    "POE_TABLE",
    "dryden_psd",
    "shaping_filter",
    "discretize",
    "stationary_covariance",
    "gust_record",
    "GUST_NAMES",
    "GUST_OUT",
    "PACKED",
]

#: info["gust"] entries: ft/s, then rad/s.
GUST_NAMES = ("u_g", "v_g", "w_g", "p_g", "q_g", "r_g")
#: The gust the filters give (``gust_output``, info["gust"]).
GUST_OUT = Layout(
    "gust",
    tuple((name, 1, "ft/s" if name in ("u_g", "v_g", "w_g") else "rad/s") for name in GUST_NAMES),
)
#: Filter states: u (1), v (2), w (2), p (1), q (1), r (1); white-noise channels u, v, w, p.
NG_STATE, NG_NOISE, NG_OUT = 8, 4, GUST_OUT.size
#: Intensity of the unit white noises: with the one-sided spectra above, |H(j omega)|^2 = Phi(omega)
#: needs noise of two-sided intensity pi (variance = (1 / pi) * pi * integral_0^inf Phi).
NOISE_INTENSITY = math.pi

#: MIL-F-8785C Fig. 7, high-altitude turbulence intensity sigma (ft/s) against altitude (ft), one row per
#: probability of exceedance; the digitised chart as JSBSim's FGWinds.cpp carries it.
POE_ALTITUDES_FT = (500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0, 65000.0, 75000.0)
POE_TABLE = {
    2e-1: (3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    1e-1: (4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    1e-2: (6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0),
    1e-3: (8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0),
    1e-4: (11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1, 8.2, 7.9, 4.9, 3.2),
    1e-5: (15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2),
    1e-6: (18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2, 23.1, 17.5, 10.7, 8.4),
}
#: Severity levels: (probability of exceedance at high altitude, wind at 20 ft in kt at low altitude).
LEVELS = {"light": (1e-2, 15.0), "moderate": (1e-3, 30.0), "severe": (1e-5, 45.0)}
KNOT_FT_S = 1.6878099
HIGH_ALTITUDE_FT, LOW_ALTITUDE_FT, HIGH_ALTITUDE_SCALE_FT = 2000.0, 1000.0, 1750.0
#: The lowest height the low-altitude forms are evaluated at (their scales vanish at the ground): the
#: height of the spec's reference wind W_20.
MIN_ALTITUDE_FT = 20.0
#: Flight conditions of the parameter file: airspeed ft/s, altitude ft (condition II is at sea level).
CONDITION_AIR = {"I": (933.2, 20000.0), "II": (781.5, 0.0)}
#: The wingspan the rotary gusts use by default: the parameter file has none; the data match an F-4-like
#: airplane, and an F-4's span is 38.4 ft.
DEFAULT_WINGSPAN_FT = 38.4


def _low_altitude(h: float, w20_kt: float) -> tuple[float, float, float, float]:
    """(sigma_u = sigma_v, sigma_w, L_u = L_v, L_w) of the low-altitude forms at h ft."""
    h = max(h, MIN_ALTITUDE_FT)
    k = 0.177 + 0.000823 * h
    sigma_w = 0.1 * w20_kt * KNOT_FT_S
    return sigma_w / k**0.4, sigma_w, h / k**1.2, h


def _high_altitude(h: float, poe: float) -> float:
    return float(np.interp(h, POE_ALTITUDES_FT, POE_TABLE[poe]))


@dataclasses.dataclass(frozen=True)
class Turbulence:
    """A Dryden turbulence field at a flight condition: intensities (ft/s) and scales (ft) of the u, v, w
    gusts, the airspeed (ft/s) and the wingspan (ft) of the rotary gusts. ``Turbulence.parse`` builds one
    from a level name, a sigma or a mapping."""

    sigma_ft_s: tuple[float, float, float]
    scale_ft: tuple[float, float, float]
    airspeed_ft_s: float = CONDITION_AIR["I"][0]
    wingspan_ft: float = DEFAULT_WINGSPAN_FT
    label: str = ""

    def __post_init__(self):
        for name in ("sigma_ft_s", "scale_ft"):
            values = tuple(float(v) for v in getattr(self, name))
            if len(values) != 3:
                raise ValueError(f"turbulence {name} must be three numbers (u, v, w), got {getattr(self, name)!r}")
            for axis, v in zip("uvw", values, strict=True):
                number(f"turbulence {name}[{axis}]", v, low=0.0, high=1e4, low_open=name == "scale_ft")
            object.__setattr__(self, name, values)
        number("turbulence airspeed_ft_s", self.airspeed_ft_s, low=1.0, high=1e4)
        number("turbulence wingspan_ft", self.wingspan_ft, low=0.1, high=1e3)

    @classmethod
    def at(
        cls,
        level: str | float,
        airspeed_ft_s: float | None = None,
        altitude_ft: float | None = None,
        wingspan_ft: float = DEFAULT_WINGSPAN_FT,
        condition: str = "I",
    ) -> Turbulence:
        """The field of MIL-F-8785C at a level ("light", "moderate", "severe") or a sigma (ft/s, the same on
        every axis) at the altitude (ft) and airspeed (ft/s), by default those of ``condition``."""
        choice("turbulence condition", condition, tuple(CONDITION_AIR))
        v0, h0 = CONDITION_AIR[condition]
        v = v0 if airspeed_ft_s is None else number("turbulence airspeed_ft_s", airspeed_ft_s, low=1.0, high=1e4)
        h = h0 if altitude_ft is None else number("turbulence altitude_ft", altitude_ft, low=0.0, high=1e5)
        if isinstance(level, str):
            choice("turbulence", level, tuple(LEVELS))
            poe, w20 = LEVELS[level]
            sig_hi = _high_altitude(h, poe)
            su, sw, lu, lw = _low_altitude(min(h, LOW_ALTITUDE_FT), w20)
            label = level
        else:
            sig_hi = number("turbulence sigma (ft/s)", level, low=0.0, high=1e3, low_open=True)
            su = sw = sig_hi
            _, _, lu, lw = _low_altitude(min(h, LOW_ALTITUDE_FT), 0.0)
            label = f"sigma {sig_hi:g} ft/s"
        high = (sig_hi, sig_hi, HIGH_ALTITUDE_SCALE_FT, HIGH_ALTITUDE_SCALE_FT)
        low = (su, sw, lu, lw)
        f = min(max((h - LOW_ALTITUDE_FT) / (HIGH_ALTITUDE_FT - LOW_ALTITUDE_FT), 0.0), 1.0)
        s_uv, s_w, l_uv, l_w = (lo + f * (hi - lo) for lo, hi in zip(low, high, strict=True))
        return cls((s_uv, s_uv, s_w), (l_uv, l_uv, l_w), v, wingspan_ft, label)

    @classmethod
    def parse(cls, spec) -> Turbulence | None:
        """None for None or "none"; a level name or a sigma (ft/s) at condition I; a mapping of ``at``'s
        arguments (``level`` required); or a Turbulence."""
        if spec is None or isinstance(spec, Turbulence):
            return spec
        if isinstance(spec, str):
            return None if spec == "none" else cls.at(spec)
        if isinstance(spec, (int, float)) and not isinstance(spec, bool):
            return cls.at(float(spec))
        if isinstance(spec, Mapping):
            keys = ("level", "airspeed_ft_s", "altitude_ft", "wingspan_ft", "condition")
            unknown = sorted(set(spec) - set(keys))
            if unknown or "level" not in spec:
                raise ValueError(f"turbulence mapping needs 'level' and takes only {list(keys)}, got {sorted(spec)}")
            return cls.at(**dict(spec))
        raise ValueError(
            f"turbulence must be 'none', one of {list(LEVELS)}, a sigma in ft/s or a mapping, got {spec!r}"
        )


def dryden_psd(turb: Turbulence, omega) -> np.ndarray:
    """The six one-sided Dryden spectra of MIL-F-8785C at omega (rad/s), (6, n): (ft/s)^2 per rad/s for u,
    v, w; (rad/s)^2 per rad/s for p, q, r."""
    w = np.asarray(omega, dtype=float)
    (su, sv, sw), (lu, lv, lw), v, b = turb.sigma_ft_s, turb.scale_ft, turb.airspeed_ft_s, turb.wingspan_ft
    phi_u = su**2 * 2 * lu / (math.pi * v) / (1 + (lu * w / v) ** 2)

    def lateral(s, ell):
        x = (ell * w / v) ** 2
        return s**2 * ell / (math.pi * v) * (1 + 3 * x) / (1 + x) ** 2

    phi_v, phi_w = lateral(sv, lv), lateral(sw, lw)
    phi_p = sw**2 / (v * lw) * 0.8 * (math.pi * lw / (4 * b)) ** (1 / 3) / (1 + (4 * b * w / (math.pi * v)) ** 2)
    phi_q = (w / v) ** 2 / (1 + (4 * b * w / (math.pi * v)) ** 2) * phi_w
    phi_r = (w / v) ** 2 / (1 + (3 * b * w / (math.pi * v)) ** 2) * phi_v
    return np.stack([phi_u, phi_v, phi_w, phi_p, phi_q, phi_r])


def _series(a1, b1, c1, a2, b2, c2, d2):
    """State space of system 2 fed by the output of system 1 (both SISO, system 1 strictly proper)."""
    n1, n2 = a1.shape[0], a2.shape[0]
    a = np.block([[a1, np.zeros((n1, n2))], [b2 @ c1, a2]])
    b = np.vstack([b1, np.zeros((n2, 1))])
    c = np.hstack([d2 @ c1, c2])
    return a, b, c


def shaping_filter(turb: Turbulence) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of x' = A x + B n, gust = C x: states (u; v, v'; w, w'; p; q; r), noises (u, v, w, p) of
    intensity ``NOISE_INTENSITY``, outputs ``GUST_NAMES``. Each block realises the transfer function whose
    squared magnitude is its spectrum in ``dryden_psd``."""
    (su, sv, sw), (lu, lv, lw), v, b = turb.sigma_ft_s, turb.scale_ft, turb.airspeed_ft_s, turb.wingspan_ft

    def first_order(gain, tau):  # gain / (1 + tau s)
        return np.array([[-1 / tau]]), np.array([[1.0]]), np.array([[gain / tau]])

    def lateral(s, ell):  # s sqrt(L / (pi V)) (1 + sqrt(3) T s) / (1 + T s)^2, T = L / V
        t = ell / v
        k = s * math.sqrt(ell / (math.pi * v))
        a = np.array([[0.0, 1.0], [-1 / t**2, -2 / t]])
        c = np.array([[k / t**2, k * math.sqrt(3) / t]])
        return a, np.array([[0.0], [1.0]]), c

    au, bu, cu = first_order(su * math.sqrt(2 * lu / (math.pi * v)), lu / v)
    av, bv, cv = lateral(sv, lv)
    aw, bw, cw = lateral(sw, lw)
    kp = sw * math.sqrt(0.8 / v) * (math.pi / (4 * b)) ** (1 / 6) / lw ** (1 / 3)
    ap, bp, cp = first_order(kp, 4 * b / (math.pi * v))
    # q = (s / V) / (1 + T_q s) w, r = -(s / V) / (1 + T_r s) v: (s / V) / (1 + T s) = (1 / (V T)) (1 - 1 / (1 + T s))
    tq, tr = 4 * b / (math.pi * v), 3 * b / (math.pi * v)
    q_a, q_b, q_c = np.array([[-1 / tq]]), np.array([[1.0]]), np.array([[-1 / (v * tq * tq)]])
    r_a, r_b, r_c = np.array([[-1 / tr]]), np.array([[1.0]]), np.array([[1 / (v * tr * tr)]])
    aq, _, cq = _series(aw, bw, cw, q_a, q_b, q_c, np.array([[1 / (v * tq)]]))
    ar, _, cr = _series(av, bv, cv, r_a, r_b, r_c, np.array([[-1 / (v * tr)]]))
    a = np.zeros((NG_STATE, NG_STATE))
    bm = np.zeros((NG_STATE, NG_NOISE))
    c = np.zeros((NG_OUT, NG_STATE))
    a[0:1, 0:1], bm[0:1, 0:1], c[0, 0:1] = au, bu, cu[0]
    a[1:3, 1:3], bm[1:3, 1:2], c[1, 1:3] = av, bv, cv[0]
    a[3:5, 3:5], bm[3:5, 2:3], c[2, 3:5] = aw, bw, cw[0]
    a[5:6, 5:6], bm[5:6, 3:4], c[3, 5:6] = ap, bp, cp[0]
    # q: state 6 driven by w's states (aq's lower-left block); r: state 7 by v's
    a[6, 3:5], a[6, 6] = aq[2, 0:2], aq[2, 2]
    c[4, 3:5], c[4, 6] = cq[0, 0:2], cq[0, 2]
    a[7, 1:3], a[7, 7] = ar[2, 0:2], ar[2, 2]
    c[5, 1:3], c[5, 7] = cr[0, 0:2], cr[0, 2]
    return a, bm, c


def stationary_covariance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """P of A P + P A^T + pi B B^T = 0: the filter states' stationary covariance."""
    return scipy.linalg.solve_continuous_lyapunov(a, -NOISE_INTENSITY * b @ b.T)


def _factor(m: np.ndarray) -> np.ndarray:
    """A square root L (L L^T = m) of a symmetric positive semi-definite matrix."""
    vals, vecs = np.linalg.eigh(0.5 * (m + m.T))
    return vecs * np.sqrt(np.clip(vals, 0.0, None))


#: Van Loan's block exponential holds e^{-A dt}, which grows as e^{|lambda| dt}: beyond this |lambda|_max dt
#: (fast rotary gusts of a tiny wingspan, a huge airspeed, a long control step) its product loses the
#: digits it should keep, and the noise covariance is taken from the stationary one instead.
VAN_LOAN_MAX = 1.0


def discretize(turb: Turbulence, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Ad, Ld, C, Lp) of the exact sampling at dt: x_{k+1} = Ad x_k + Ld e_k with e_k unit normal
    (Ld Ld^T = Qd = integral_0^dt e^{A s} pi B B^T e^{A^T s} ds), gust_k = C x_k, and Lp a square root of the
    stationary covariance P (the initial state x_0 = Lp e). Qd by Van Loan's method where the filter's
    fastest pole times dt is at most ``VAN_LOAN_MAX``, else as P - Ad P Ad^T (the same integral for a stable
    A, without exponentials that grow)."""
    a, b, c = shaping_filter(turb)
    n = a.shape[0]
    p = stationary_covariance(a, b)
    if np.abs(np.linalg.eigvals(a)).max() * dt <= VAN_LOAN_MAX:
        m = np.zeros((2 * n, 2 * n))
        m[:n, :n], m[:n, n:], m[n:, n:] = -a, NOISE_INTENSITY * b @ b.T, a.T
        e = scipy.linalg.expm(m * dt)
        ad = e[n:, n:].T
        qd = ad @ e[:n, n:]
    else:
        ad = scipy.linalg.expm(a * dt)
        qd = p - ad @ p @ ad.T
    if not (np.isfinite(ad).all() and np.isfinite(qd).all()):
        raise ValueError(
            f"turbulence {turb.label!r} at airspeed_ft_s {turb.airspeed_ft_s:g}, wingspan_ft {turb.wingspan_ft:g} "
            f"cannot be sampled every {dt:g} s (its filter's exponential is not finite)"
        )
    return ad, _factor(qd), c, _factor(p)


# ---- the counter-based normal generator and the sampled filter (numba) --------------------------------
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11, _S32 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11), np.uint64(32)
_TWO_M53 = 2.0**-53


@kernel
def _mix(z):
    """SplitMix64's finaliser (Steele, Lea & Flood, 2014)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@kernel
def _uniform(key, counter, channel):
    """A uniform in (0, 1] from the key, the sample counter and a channel (two 32-bit halves)."""
    h = _mix(key + _GOLDEN * (counter * np.uint64(64) + channel + np.uint64(1)))
    return (float(h >> _S11) + 1.0) * _TWO_M53


@kernel
def gaussian(key_hi, key_lo, counter, channel):
    """A standard normal (Box-Muller) determined by the 64-bit key (two 32-bit halves as floats), the
    sample counter and the channel (< 32)."""
    key = (np.uint64(key_hi) << _S32) | np.uint64(key_lo)
    n, ch = np.uint64(counter), np.uint64(2 * channel)
    u1 = _uniform(key, n, ch)
    u2 = _uniform(key, n, ch + np.uint64(1))
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@kernel
def gust_start(xg, lp, key_hi, key_lo):
    """x_0 = Lp e: the filter's state drawn from its stationary distribution (counter 0)."""
    for i in range(NG_STATE):
        acc = 0.0
        for j in range(NG_STATE):
            acc += lp[i * NG_STATE + j] * gaussian(key_hi, key_lo, 0, NG_NOISE + j)
        xg[i] = acc


@kernel
def gust_step(xg, ad, ld, key_hi, key_lo, k, noise, old):
    """x_{k+1} = Ad x_k + Ld e_k with e_k drawn at counter k + 1, in place (``noise``, ``old`` are
    NG_STATE scratch)."""
    for i in range(NG_STATE):
        noise[i] = gaussian(key_hi, key_lo, k + 1, i)
        old[i] = xg[i]
    for i in range(NG_STATE):
        acc = 0.0
        for j in range(NG_STATE):
            acc += ad[i * NG_STATE + j] * old[j] + ld[i * NG_STATE + j] * noise[j]
        xg[i] = acc


@kernel
def gust_output(xg, c, out):
    """gust = C x into out (NG_OUT,)."""
    for i in range(NG_OUT):
        acc = 0.0
        for j in range(NG_STATE):
            acc += c[i * NG_STATE + j] * xg[j]
        out[i] = acc


#: The sampled filters as the env kernel reads them (``packed``), each matrix flattened row-major.
PACKED = Layout(
    "turbulence.packed",
    (
        ("ad", NG_STATE * NG_STATE, "Ad: the filters' state transition over a control step"),
        ("ld", NG_STATE * NG_STATE, "Ld: the step's noise factor (Ld Ld^T its covariance)"),
        ("c", NG_OUT * NG_STATE, "C: the gust from the filters' state"),
        ("lp", NG_STATE * NG_STATE, "Lp: a square root of the stationary covariance"),
    ),
)


def packed(turb: Turbulence, dt: float) -> np.ndarray:
    """(Ad, Ld, C, Lp) flattened row-major, the env kernel's turbulence constants (``PACKED``)."""
    return np.concatenate([m.ravel() for m in discretize(turb, dt)])


def gust_record(turb: Turbulence, dt: float, n: int, key: int) -> np.ndarray:
    """(n, 6) gusts at the samples 0, dt, ..., as the env draws them for an episode key."""
    ad, ld, c, lp = (m.ravel() for m in discretize(turb, dt))
    hi, lo = float(key >> 32), float(key & 0xFFFFFFFF)
    return _record(ad, ld, c, lp, hi, lo, n)


@njit(cache=True, error_model="numpy")
def _record(ad, ld, c, lp, hi, lo, n):
    out = np.empty((n, NG_OUT))
    xg, noise, old = np.empty(NG_STATE), np.empty(NG_STATE), np.empty(NG_STATE)
    gust_start(xg, lp, hi, lo)
    for k in range(n):
        gust_output(xg, c, out[k])
        gust_step(xg, ad, ld, hi, lo, k, noise, old)
    return out
