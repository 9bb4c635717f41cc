"""The inversion laws, Eqs. (6)-(39): exactness, analytic derivatives, singular sets, command selector."""

import math

import numpy as np
import pytest

from inversion_gym.aircraft import load_condition
from inversion_gym.dynamics import f
from inversion_gym.inversion import TASKS, Gains, SingularSetError
from inversion_gym.law import InversionController
from inversion_gym.scenarios import paper_reference, scenario
from inversion_gym.simulation import simulate, simulate_scenario

DEG = math.pi / 180


@pytest.mark.parametrize("condition", ["I", "II"])
@pytest.mark.parametrize("task", TASKS)
def test_exactness_with_design_model_as_aircraft(task, condition):
    """The paper's remark after Eqs. (16), (29), (38): with the design model as the aircraft and zero
    initial errors, each loop tracks exactly; the error stays at integration level."""
    design = load_condition(condition).design_model()
    res = simulate(design, design, task, paper_reference(task), duration=8.0)
    assert np.degrees(np.abs(res.output_error)).max() < 1e-6
    assert np.degrees(np.abs(res.rate_error)).max() < 1e-6
    # ...while the maneuver is a large one
    assert np.degrees(np.abs(res.x[:, [0, 5]])).max() > 50


def test_exactness_on_a_perturbed_aircraft():
    design = load_condition("I").perturbed(3, 0.3).design_model()
    res = simulate(design, design, "phi_alpha_beta", paper_reference("phi_alpha_beta"))
    assert np.degrees(np.abs(res.output_error)).max() < 1e-6


def _yc(ctrl, x, xi, t):
    return ctrl.command(x, t, xi=xi).yc


@pytest.mark.parametrize("case", ["nominal", "offnominal_II", "offnominal_I"])
@pytest.mark.parametrize("task", TASKS)
def test_analytic_yc_dot_matches_finite_differences(task, case):
    """Eqs. (21), (30), (39) against central differences of y_c along the design-model flow, at states
    of a closed-loop trajectory (off-nominal included)."""
    sc = scenario(task, case)
    res = simulate_scenario(sc)
    ctrl = InversionController(sc.design, task, sc.reference)
    h = 1e-6
    worst = 0.0
    # from t = 0.2 s: the reference is started at rest, so its third derivative jumps at t = 0
    for k in range(200, len(res.t), 400):
        x, xi, t = res.x[k], res.xi[k], res.t[k]
        out = ctrl.command(x, t, xi=xi)
        # x' along the design model: its kinematic rows do not depend on u
        dx = f(x, sc.design)
        plus = _yc(ctrl, x + h * dx, xi + h * out.xi_dot, t + h)
        minus = _yc(ctrl, x - h * dx, xi - h * out.xi_dot, t - h)
        fd = (plus - minus) / (2 * h)
        scale = max(np.abs(out.yc_dot).max(), 1e-3)
        worst = max(worst, np.abs(fd - out.yc_dot).max() / scale)
    assert worst < 1e-5


def test_yc_dot_is_the_time_derivative_along_the_exact_trajectory():
    design = load_condition("I").design_model()
    res = simulate(design, design, "p_alpha_beta", paper_reference("p_alpha_beta"), sample_dt=1e-4, duration=3.0)
    fd = (res.yc[2:] - res.yc[:-2]) / (2e-4)
    np.testing.assert_allclose(fd[::500], res.yc_dot[1:-1][::500], rtol=1e-4, atol=1e-5)


def _state(alpha=1.5 * DEG, beta=0.0, phi=0.0, theta=0.0):
    return np.array([0.0, 0.0, 0.0, alpha, beta, phi, theta])


def test_singular_set_M2_reported(cond_I):
    ctrl = InversionController(cond_I.design_model(), "phi_theta_beta", paper_reference("phi_theta_beta"))
    # det G2 = -(cos(phi) cos(alpha0) + tan(theta) (sin(alpha0) + dalpha)): zero at phi = 90 deg, theta = 0
    with pytest.raises(SingularSetError, match="M2") as info:
        ctrl.command(_state(phi=90 * DEG), 0.0)
    assert info.value.set_name == "M2" and info.value.nearness < 1e-12
    near = ctrl.margins(_state(phi=89.9 * DEG))["M2"]
    assert near == pytest.approx(math.cos(89.9 * DEG), rel=1e-9)
    with pytest.raises(SingularSetError, match="M2"):
        ctrl.command(_state(phi=89.9 * DEG), 0.0)  # near-singular: below the 1e-2 tolerance
    ctrl.command(_state(phi=80 * DEG), 0.0)  # regular


def test_singular_set_M1_reported(cond_I):
    ctrl = InversionController(cond_I.design_model(), "phi_alpha_beta", paper_reference("phi_alpha_beta"))
    alpha, beta, phi = 30 * DEG, 0.1, 150 * DEG
    sa, ca = math.sin(cond_I.alpha0) + alpha - cond_I.alpha0, math.cos(cond_I.alpha0)
    # Eq. (9): cos(alpha0) + tan(theta) [(sin(alpha0) + dalpha) cos(phi) + beta sin(phi) cos(alpha0)] = 0
    theta = math.atan(-ca / (sa * math.cos(phi) + beta * math.sin(phi) * ca))
    with pytest.raises(SingularSetError, match="M1"):
        ctrl.command(_state(alpha=alpha, beta=beta, phi=phi, theta=theta), 0.0)
    assert ctrl.margins(_state(alpha=alpha, beta=beta, phi=phi, theta=theta - 0.2))["M1"] > 1e-2
    # the (phi, theta, beta) law is regular there: M1 belongs to the (phi, alpha, beta) loop only
    other = InversionController(cond_I.design_model(), "phi_theta_beta", paper_reference("phi_theta_beta"))
    other.command(_state(alpha=alpha, beta=beta, phi=phi, theta=theta), 0.0)


def test_singular_set_M_reported(cond_I):
    P = cond_I
    dalpha = -(P.l_da * P.n_dr - P.n_da * P.l_dr) / (P.l_alphada * P.n_dr - P.n_alphada * P.l_dr)
    for task in TASKS:
        ctrl = InversionController(P.design_model(), task, paper_reference(task))
        with pytest.raises(SingularSetError, match=r"\bM\b"):
            ctrl.command(_state(alpha=P.alpha0 + dalpha), 0.0)
        near = ctrl.margins(_state(alpha=P.alpha0 + 0.5 * dalpha))["M"]
        assert near == pytest.approx(0.5, rel=1e-9)  # det D1 is affine in dalpha


def _controller_at(task, t):
    sc = scenario(task, "offnominal_II")
    res = simulate_scenario(sc)
    k = int(round(t / (res.t[1] - res.t[0])))
    ctrl = InversionController(sc.design, task, sc.reference)
    ctrl.xi = res.xi[k]
    return sc, ctrl, res.x[k], res.t[k]


@pytest.mark.parametrize(
    "old,new",
    [
        ("phi_alpha_beta", "phi_theta_beta"),
        ("phi_theta_beta", "p_alpha_beta"),
        ("p_alpha_beta", "phi_alpha_beta"),
        ("phi_alpha_beta", "p_alpha_beta"),
    ],
)
def test_selector_switch_is_bumpless(old, new):
    sc, ctrl, x, t = _controller_at(old, 1.3)
    before = ctrl.command(x, t)
    ctrl.switch(new, x, t)
    after = ctrl.command(x, t)
    assert ctrl.task == new
    assert np.abs(after.yc - before.yc).max() < 1e-9
    # and the new loop flies on from there: simulate it and check it stays regular and converges
    res = simulate(sc.plant, sc.design, new, ctrl.reference, duration=4.0, x0=x, xi0=ctrl.xi)
    assert np.abs(res.yc[0] - before.yc).max() < 1e-9
    assert np.all(np.isfinite(res.x))
    assert np.degrees(np.abs(res.tracking_error[-500:])).max() < 1.0


def test_switch_to_new_target(cond_I):
    design = cond_I.design_model()
    ctrl = InversionController(design, "phi_alpha_beta", paper_reference("phi_alpha_beta"))
    x = np.array([0.0, 0.0, 0.0, 1.5 * DEG, 0.0, 0.0, 0.0])
    ctrl.switch("phi_theta_beta", x, 0.0, terminal=(30 * DEG, 10 * DEG, 0.0), lambda_c=2.5)
    res = simulate(design, design, "phi_theta_beta", ctrl.reference, x0=x, xi0=ctrl.xi, duration=8.0)
    np.testing.assert_allclose(np.degrees(res.x[-1, [5, 6, 4]]), [30, 10, 0], atol=0.05)


def test_integrators_are_state_of_the_controller(cond_I):
    ctrl = InversionController(cond_I, "phi_alpha_beta", paper_reference("phi_alpha_beta"))
    np.testing.assert_array_equal(ctrl.xi, np.zeros(4))
    ctrl.xi = [0.01, 0.0, -0.01, 0.0]
    x = _state(alpha=3 * DEG)
    shifted = ctrl.command(x, 0.5).yc
    ctrl.reset()
    base = ctrl.command(x, 0.5).yc
    assert np.abs(shifted - base).max() > 1e-3
    np.testing.assert_array_equal(ctrl.xi, np.zeros(4))
    with pytest.raises(ValueError, match="xi"):
        ctrl.xi = [np.nan, 0, 0, 0]


def test_gains_default_to_section_V():
    g = Gains.paper("p_alpha_beta")
    assert (g.lambda1, g.lambda2, g.lambda3, g.lambda0) == pytest.approx((12.726, 5, 5, 81))
    assert (g.mu1, g.mu0) == pytest.approx((12.726, 81))
    assert Gains.paper("phi_alpha_beta").lambda1 == 5
    with pytest.raises(ValueError, match="unknown task 'roll'"):
        Gains.paper("roll")
    with pytest.raises(ValueError, match="mu1"):
        Gains(mu1=math.nan)
