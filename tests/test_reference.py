import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from inversion_gym.reference import Reference, roll_rate_profile


@pytest.mark.parametrize("lam", [1.5, 2.5, 4.0])
def test_closed_form_matches_integrated_eq40(lam):
    zeta = 0.707
    wn = lam / zeta
    g0, gs = np.array([0.0, 0.026, -0.1]), np.array([6.28, 0.17, 0.05])
    ref = Reference(g0, gs, lam)
    # Pi(s) = (s + lam)(s^2 + 2 zeta wn s + wn^2) = s^3 + a2 s^2 + a1 s + a0
    a2, a1, a0 = lam + 2 * zeta * wn, 2 * zeta * wn * lam + wn**2, lam * wn**2
    ts = np.linspace(0, 6, 61)
    for j in range(3):
        sol = solve_ivp(
            lambda t, e: [e[1], e[2], -a2 * e[2] - a1 * e[1] - a0 * e[0]],
            (0, 6),
            [g0[j] - gs[j], 0.0, 0.0],
            t_eval=ts,
            rtol=1e-12,
            atol=1e-14,
            method="DOP853",
        )
        out = ref(ts)
        np.testing.assert_allclose(out[:, 0, j], gs[j] + sol.y[0], atol=1e-10)
        np.testing.assert_allclose(out[:, 1, j], sol.y[1], atol=1e-9)
        np.testing.assert_allclose(out[:, 2, j], sol.y[2], atol=1e-8)


def test_starts_at_rest_and_rests_before_t0():
    ref = Reference((0.1, 0.2, 0.3), (1.0, 2.0, 3.0), 2.0, t0=1.0)
    for t in (0.0, 0.5, 1.0):
        np.testing.assert_allclose(ref(t), [[0.1, 0.2, 0.3], [0, 0, 0], [0, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(ref(40.0)[0], [1.0, 2.0, 3.0], rtol=1e-12)


def test_roll_rate_profile():
    p_star = math.radians(120)
    t = np.linspace(0, 5, 11)
    pc, pcd = roll_rate_profile(p_star, t)
    np.testing.assert_allclose(pc, p_star * (1 - np.exp(-1.5 * t)), rtol=1e-14)
    h = 1e-6
    fd = (roll_rate_profile(p_star, t[1:] + h)[0] - roll_rate_profile(p_star, t[1:] - h)[0]) / (2 * h)
    np.testing.assert_allclose(pcd[1:], fd, rtol=1e-7)
    ref = Reference((0.0, 0.0, 0.0), (p_star, 0.1, 0.0), 2.5, roll_rate=1.5)
    out = ref(t)
    np.testing.assert_allclose(out[:, 0, 0], pc, rtol=1e-14)
    np.testing.assert_allclose(out[:, 1, 0], pcd, rtol=1e-14)
    np.testing.assert_allclose(out[:, 2, 0], -1.5 * pcd, rtol=1e-14)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(lambda_c=0.0), "lambda_c"),
        (dict(zeta_c=1.2), "zeta_c"),
        (dict(initial=(0, 0)), "initial"),
        (dict(terminal=(0, math.nan, 0)), "terminal"),
        (dict(roll_rate=-1.0), "roll_rate"),
    ],
)
def test_bad_reference(kwargs, match):
    base = dict(initial=(0, 0, 0), terminal=(1, 1, 1), lambda_c=1.0)
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Reference(**base)
