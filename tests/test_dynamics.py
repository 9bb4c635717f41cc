import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from inversion_gym.aircraft import AP, PARAM_NAMES
from inversion_gym.dynamics import B, f, rk4_step, state_derivative

from .conftest import random_states


def test_kernel_indices_match_field_order(cond_I):
    """The kernels' offsets (aircraft.AP) pick each field out of AircraftParams.array, and the derived
    entries are the trim angles' sines and cosines."""
    values = cond_I.replace(**{n: float(k + 1) / 7.0 for k, n in enumerate(PARAM_NAMES)})
    for const, name in [
        ("l_beta", "l_beta"),
        ("mbar_alpha", "mbar_alpha"),
        ("n_q", "n_q"),
        ("l_da", "l_da"),
        ("z_de", "z_de"),
        ("y_dr", "y_dr"),
        ("g_over_V", "g_over_V"),
        ("alpha0", "alpha0"),
        ("theta0", "theta0"),
        ("i3", "i3"),
        ("n_alphada", "n_alphada"),
    ]:
        assert PARAM_NAMES[getattr(AP, const)] == name
        assert values.array[getattr(AP, const)] == getattr(values, name)
    for name in PARAM_NAMES:
        assert values.array[getattr(AP, name)] == getattr(values, name)
    assert values.array[AP.sin_alpha0] == math.sin(values.alpha0)
    assert values.array[AP.cos_alpha0] == math.cos(values.alpha0)
    assert values.array[AP.cos_theta0] == math.cos(values.theta0)
    assert AP.size == len(values.array)


def test_steady_state_check_value(cond_I):
    """The parameter file's check value: g/V = 0, alpha0 = 0, de = -0.05, da = dr = 0."""
    params = cond_I.replace(g_over_V=0.0, alpha0=0.0)
    u = np.array([0.0, 0.0, -0.05])

    def residual(v):
        x = np.array([v[0], v[1], v[2], v[3], v[4], 0.0, 0.0])
        return state_derivative(x, u, params)[:5]

    sol = fsolve(residual, np.array([0.0, 0.05, 0.0, 0.06, 0.0]), xtol=1e-14)
    assert np.max(np.abs(residual(sol))) < 1e-12
    expected = [0.0010600, 0.051206, 0.0000580, 0.059606, 0.0000265]
    # the check value is printed to 7, 6, 7, 6, 7 decimals: agree to half a unit of the last printed digit
    half_ulp = np.array([5e-8, 5e-7, 5e-8, 5e-7, 5e-8])
    assert np.all(np.abs(sol - expected) <= half_ulp), sol


def test_f_and_B_split(cond_I):
    rng = np.random.default_rng(0)
    X = random_states(rng, 20)
    U = rng.uniform(-0.3, 0.3, (20, 3))
    full = state_derivative(X, U, cond_I)
    np.testing.assert_allclose(full, f(X, cond_I) + np.einsum("nij,nj->ni", B(X, cond_I), U), rtol=1e-13, atol=1e-13)
    # B is the Jacobian of x' with respect to u (finite differences; x' is affine in u)
    for n in range(3):
        for j in range(3):
            du = np.zeros(3)
            du[j] = 1e-3
            fd = (state_derivative(X[n], U[n] + du, cond_I) - state_derivative(X[n], U[n] - du, cond_I)) / 2e-3
            np.testing.assert_allclose(fd, B(X[n], cond_I)[:, j], rtol=1e-8, atol=1e-10)


def test_equation_terms_by_hand(cond_I):
    """A few rows of Eq. (1) written out independently."""
    P = cond_I
    x = np.array([0.5, 0.1, -0.2, 0.15, 0.05, 0.3, 0.2])
    u = np.array([0.05, -0.02, 0.03])
    p, q, r, a, b, phi, th = x
    da = a - P.alpha0
    grav = P.g_over_V * (math.cos(th) * math.cos(phi) - math.cos(P.theta0))
    xd = state_derivative(x, u, P)
    assert xd[3] == pytest.approx(q - p * b + P.z_alpha * da + grav + P.z_de * u[2], rel=1e-14)
    assert xd[6] == pytest.approx(q * math.cos(phi) - r * math.sin(phi), rel=1e-14)
    qdot = (
        P.mbar_alpha * da + P.mbar_q * q + P.i2 * p * r - P.m_alphadot * p * b + P.m_alphadot * grav + P.mbar_de * u[2]
    )
    assert xd[1] == pytest.approx(qdot, rel=1e-14)


def test_shapes_and_batch_equals_single(cond_I):
    rng = np.random.default_rng(1)
    X = random_states(rng, 5)
    U = rng.uniform(-0.2, 0.2, (5, 3))
    batch = state_derivative(X, U, cond_I)
    assert batch.shape == (5, 7) and B(X, cond_I).shape == (5, 7, 3) and f(X[0], cond_I).shape == (7,)
    for n in range(5):
        np.testing.assert_array_equal(batch[n], state_derivative(X[n], U[n], cond_I))
    with pytest.raises(ValueError, match=r"shape \(7,\) or \(N, 7\)"):
        state_derivative(np.zeros(6), np.zeros(3), cond_I)
    with pytest.raises(ValueError, match="input u"):
        state_derivative(X, np.zeros(3), cond_I)


def test_rk4_is_fourth_order(cond_I):
    x0 = np.array([1.0, 0.1, 0.05, 0.1, 0.02, 0.0, 0.1])
    u = np.array([-0.05, 0.01, -0.02])
    T = 0.2
    exact = solve_ivp(
        lambda t, x: state_derivative(x, u, cond_I), (0, T), x0, rtol=1e-13, atol=1e-13, method="DOP853"
    ).y[:, -1]
    e1 = np.max(np.abs(rk4_step(x0, u, T, cond_I, substeps=10) - exact))
    e2 = np.max(np.abs(rk4_step(x0, u, T, cond_I, substeps=20) - exact))
    assert 12 < e1 / e2 < 20
    X = np.stack([x0, x0])
    np.testing.assert_array_equal(rk4_step(X, np.stack([u, u]), T, cond_I, 10)[1], rk4_step(x0, u, T, cond_I, 10))
