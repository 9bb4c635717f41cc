"""bench/saturation_headroom.py's lateral model against Eq. (1) itself, by finite differences."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from inversion_gym.aircraft import load_condition
from inversion_gym.dynamics import X_BETA, X_P, X_PHI, X_R, state_derivative

_PATH = Path(__file__).resolve().parents[1] / "bench" / "saturation_headroom.py"
_SPEC = importlib.util.spec_from_file_location("saturation_headroom", _PATH)
headroom = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(headroom)

LATERAL = (X_PHI, X_P, X_R, X_BETA)  # the QP's state order


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("dalpha_deg", [0.0, 4.0, 9.0])
def test_lateral_rows_are_the_jacobian_of_eq1(seed, dalpha_deg):
    """At wings level, q = 0, theta = 0 and no gravity (the terms the QP leaves out vanish there), the QP's
    (A, B) at dalpha must be the central-difference Jacobian of Eq. (1)'s (phi, p, r, beta) rows."""
    plant = load_condition("I").perturbed(seed, 0.3).replace(g_over_V=0.0)
    dalpha = np.radians(dalpha_deg)
    x0 = np.zeros(7)
    x0[3] = plant.alpha0 + dalpha
    u0 = np.zeros(3)
    h = 1e-6
    jac_x = np.zeros((4, 4))
    for j, k in enumerate(LATERAL):
        e = np.zeros(7)
        e[k] = h
        d = (state_derivative(x0 + e, u0, plant) - state_derivative(x0 - e, u0, plant)) / (2 * h)
        jac_x[:, j] = d[list(LATERAL)]
    jac_u = np.zeros((4, 2))
    for j in range(2):
        e = np.zeros(3)
        e[j] = h
        d = (state_derivative(x0, u0 + e, plant) - state_derivative(x0, u0 - e, plant)) / (2 * h)
        jac_u[:, j] = d[list(LATERAL)]
    a, b = headroom._lateral_matrices(plant, dalpha)
    np.testing.assert_allclose(a, jac_x, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b, jac_u, rtol=1e-6, atol=1e-6)
