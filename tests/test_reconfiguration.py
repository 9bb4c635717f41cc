"""The elevator-out reconfiguration (saturation option ``reconfigure``): the surface monitor and the law that
pitches the aircraft through the roll coupling once the elevator has stopped answering."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from inversion_gym import InversionController, Reference
from inversion_gym.aircraft import load_condition
from inversion_gym.dynamics import state_derivative
from inversion_gym.envs import ManeuverEnv
from inversion_gym.saturation import Saturation

D = math.pi / 180
DRAWN = {"uncertainty": "uniform", "spread": 0.3, "actuators": "ideal"}
COMBINED = "anti_windup+governor+attitude"
RECONFIGURED = "anti_windup+governor+attitude+reconfigure"
#: A validation draw the hedged law loses to the floating elevator (alpha limit at 3.3 s) and the
#: reconfigured law flies to the end.
LOST_DRAW = 950_005


def _controller(design, saturation=RECONFIGURED):
    ref = Reference((0.0, D * 1.5, 0.0), (0.0, D * 5.0, 0.0), 1.5)
    ctrl = InversionController(design, "phi_alpha_beta", ref, saturation=saturation)
    ctrl.elevator_out = True
    return ctrl


def _trailing(x, design):
    """A floating elevator that trails the flow at once: de = -dalpha."""
    return np.array([0.0, 0.0, -(x[3] - design.alpha0)])


def test_the_elevator_out_law_is_exact_on_the_design_model():
    """The aircraft is the design model and its elevator trails the flow. Started on the law's rate command,
    the elevator-out law makes alpha and beta decay to their targets as exp(-k t) and keeps the roll and yaw
    rates on their commands: the closed form, to integration error."""
    design = load_condition("I")
    plant = design.replace(z_de=0.0, y_da=0.0, y_dr=0.0)  # the design model: the law reads nothing else
    sat = Saturation.parse(RECONFIGURED)
    ctrl = _controller(design)
    k = sat.reconfigure_gain
    alpha_r, beta_h = D * sat.alpha_band_deg, D * sat.beta_hold_deg  # commanded 5 deg: the band's edge
    x0 = np.array([0.0, D * 2.0, 0.0, D * 2.0, D * -9.0, D * 20.0, D * 5.0])
    out = ctrl.command(x0, 1.0, surfaces=_trailing(x0, design))
    x0[0], x0[2] = out.yc[0], out.yc[2]  # the commands do not depend on p and r

    def rhs(t, x):
        surfaces = _trailing(x, design)
        u = ctrl.command(x, 1.0 + t, surfaces=surfaces).u
        return state_derivative(x, np.array([u[0], u[1], surfaces[2]]), plant)

    ts = np.linspace(0.0, 1.5, 31)
    sol = solve_ivp(rhs, (0.0, 1.5), x0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=ts)
    assert sol.success
    x = sol.y.T
    np.testing.assert_allclose(x[:, 3] - alpha_r, (x0[3] - alpha_r) * np.exp(-k * ts), rtol=0, atol=1e-7 * D)
    np.testing.assert_allclose(x[:, 4] - beta_h, (x0[4] - beta_h) * np.exp(-k * ts), rtol=0, atol=1e-7 * D)
    rates = np.array(
        [ctrl.command(xt, 1.0 + t, surfaces=_trailing(xt, design)).yc for t, xt in zip(ts, x, strict=True)]
    )
    np.testing.assert_allclose(x[:, 0], rates[:, 0], rtol=0, atol=1e-7 * D)
    np.testing.assert_allclose(x[:, 2], rates[:, 2], rtol=0, atol=1e-7 * D)
    assert np.abs(np.degrees(x[:, 0])).max() > 20.0  # the roll rate did the pitching


def test_the_elevator_out_laws_rates_are_the_commands_time_derivatives():
    """y_c' of the elevator-out law against a central difference of y_c along the design model's x' at the
    measured surfaces (the elevator held where it is)."""
    design = load_condition("I")
    plant = design.replace(z_de=0.0, y_da=0.0, y_dr=0.0)
    ctrl = _controller(design)
    x = np.array([D * 40.0, D * 3.0, D * 4.0, D * 3.0, D * -11.0, D * 50.0, D * 10.0])
    surfaces = np.array([D * 5.0, D * -4.0, D * -2.0])
    out = ctrl.command(x, 2.0, surfaces=surfaces)
    xdot = state_derivative(x, np.array([out.u[0], out.u[1], surfaces[2]]), plant)
    h = 1e-6
    ahead = ctrl.command(x + h * xdot, 2.0 + h, surfaces=surfaces).yc
    behind = ctrl.command(x - h * xdot, 2.0 - h, surfaces=surfaces).yc
    np.testing.assert_allclose(out.yc_dot, (ahead - behind) / (2 * h), rtol=1e-6, atol=1e-9)
    assert out.u[2] == 0.0 and out.yc[1] == x[1] and np.all(out.xi_dot == 0.0)


def _flight(seed, saturation, fault="floating:elevator:2", actuators="ideal"):
    env = ManeuverEnv(**{**DRAWN, "actuators": actuators}, saturation=saturation)
    env.reset(seed=seed, options={"fault": fault} if fault else None)
    rows = []
    while True:
        _, _, term, trunc, info = env.step(np.zeros(3))
        rows.append((env.state, info, float(info["elevator_out"])))
        if term or trunc:
            return rows


@pytest.mark.parametrize("actuators", ["ideal", "realistic"])
def test_with_healthy_surfaces_the_monitor_never_trips(actuators):
    """No fault, on a draw that saturates the ailerons: the reconfigured law is the hedged law bit for bit,
    and so it is under a floating rudder and a weakened elevator, whose positions the monitor predicts."""
    for fault in (None, "floating:rudder:2", "loss_of_effectiveness:elevator:1:0.3"):
        a = _flight(1_000_004, COMBINED, fault, actuators)
        b = _flight(1_000_004, RECONFIGURED, fault, actuators)
        assert len(a) == len(b)
        assert max(r[2] for r in b) == 0.0
        for ra, rb in zip(a, b, strict=True):
            np.testing.assert_array_equal(ra[0], rb[0])


def test_the_monitor_finds_a_floating_or_stuck_elevator_and_the_law_flies_the_draw():
    """The floating elevator: the hedged law departs at the alpha limit; the monitor trips within 0.1 s of
    the fault, and the reconfigured law flies to the end with |beta| within the env's 15 deg. Until the trip
    the flight is the hedged law's bit for bit; the score stays against the commanded maneuver."""
    lost = _flight(LOST_DRAW, COMBINED)
    assert lost[-1][1]["termination"] == "alpha_limit"
    flown = _flight(LOST_DRAW, RECONFIGURED)
    assert flown[-1][1]["termination"] == "time_limit"
    t = np.array([r[1]["t"] for r in flown])
    tripped = np.array([r[2] for r in flown])
    first = int(np.argmax(tripped > 0))
    assert 2.0 < t[first] < 2.1 and tripped[first:].min() == 1.0
    for a, b in zip(lost[:first], flown[:first], strict=True):
        np.testing.assert_array_equal(a[0], b[0])
    beta = np.degrees([r[0][4] for r in flown])
    assert np.abs(beta).max() < 15.0 and np.abs(beta[-100:] + 12.0).max() < 2.0
    assert flown[-1][1]["rms_error_deg"] > 10.0  # the roll angle is given up, and that is scored
    stuck = _flight(LOST_DRAW, RECONFIGURED, fault="stuck:elevator:2")
    assert max(r[2] for r in stuck) == 1.0


def test_the_reconfiguration_leaves_the_theta_task_alone_and_checks_its_settings():
    design = load_condition("I")
    ref = Reference((0.0, 0.0, 0.0), (D * 30.0, D * 10.0, 0.0), 1.5)
    plain = InversionController(design, "phi_theta_beta", ref)
    aware = InversionController(design, "phi_theta_beta", ref, saturation="reconfigure")
    aware.elevator_out = True
    x = np.array([0.0, D * 2.0, 0.0, D * 3.0, D * -1.0, D * 10.0, D * 5.0])
    np.testing.assert_array_equal(aware.command(x, 1.0).u, plain.command(x, 1.0).u)
    for bad, name in (
        ({"beta_hold_deg": 0.5}, "beta_hold_deg"),
        ({"monitor_samples": 2.5}, "monitor_samples"),
        ({"roll_rate_max_deg_s": 0.0}, "roll_rate_max_deg_s"),
        ({"alpha_band_deg": -1.0}, "alpha_band_deg"),
    ):
        with pytest.raises(ValueError, match=f"Saturation.{name}"):
            ManeuverEnv(saturation={"reconfigure": True, **bad})
    with pytest.raises(ValueError, match="elevator_out"):
        aware.elevator_out = 1
    with pytest.raises(ValueError, match="surfaces"):
        _controller(design).command(x, 1.0, surfaces=[0.0, np.nan, 0.0])
