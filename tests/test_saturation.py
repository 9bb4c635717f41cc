"""The saturation-aware options of the law (inversion_gym.saturation)."""

import math
import re

import numpy as np
import pytest

from inversion_gym import InversionController, Reference
from inversion_gym.aircraft import load_condition
from inversion_gym.envs import ManeuverEnv
from inversion_gym.envs.layout import OBS, OBS_SCALE, S
from inversion_gym.saturation import SATURATION_MODES, Saturation
from inversion_gym.scenarios import paper_reference, scenario
from inversion_gym.simulation import simulate, simulate_scenario

D = math.pi / 180
MODES = SATURATION_MODES[1:]
#: A roll the surfaces cannot follow: 360 deg at lambda_c 3 asks for about 450 deg/s.
HARD_ROLL = Reference((0.0, D * 1.5, 0.0), (2 * math.pi, D * 5, 0.0), 3.0)


def fly(env, n, options=None, action=np.zeros(3)):
    obs, info = env.reset(seed=0, options=options)
    rows = [(obs, info, env.state, env._s[S["xi"]].copy())]
    for _ in range(n):
        obs, _, term, trunc, info = env.step(action)
        rows.append((obs, info, env.state, env._s[S["xi"]].copy()))
        if term or trunc:
            break
    return rows


def test_option_off_is_the_paper_law_bit_for_bit():
    for kw in ({"actuators": "realistic", "uncertainty": "uniform"}, {"task": "p_alpha_beta"}):
        plain = fly(ManeuverEnv(**kw), 600)
        off = fly(ManeuverEnv(saturation=Saturation(), **kw), 600)
        named = fly(ManeuverEnv(saturation="none", **kw), 600)
        for a, b, c in zip(plain, off, named, strict=True):
            np.testing.assert_array_equal(a[0], b[0])
            np.testing.assert_array_equal(a[2], b[2])
            np.testing.assert_array_equal(a[2], c[2])
            assert a[1]["rms_error_deg"] == b[1]["rms_error_deg"]
    sc = scenario("phi_alpha_beta", "offnominal_II")
    a, b = simulate_scenario(sc), simulate_scenario(sc, saturation="none")
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.parametrize("mode", MODES)
def test_without_saturation_every_option_is_the_paper_law(mode):
    """Ideal actuators and the nominal maneuver (max |aileron| 20.7 deg < 21.5): nothing saturates, so each
    option flies the paper's law (to 1e-9 deg), and the exactness with the design model still holds."""
    paper = fly(ManeuverEnv(), 1600, {"scenario": "nominal"})
    aware = fly(ManeuverEnv(saturation=mode), 1600, {"scenario": "nominal"})
    assert len(paper) == len(aware) == 1601
    for a, b in zip(paper, aware, strict=True):
        np.testing.assert_allclose(b[2], a[2], rtol=0, atol=1e-9 * D)
        assert b[1]["reference_time"] == pytest.approx(b[1]["t"], abs=1e-12)
    sc = scenario("phi_alpha_beta")
    exact = simulate(sc.design, sc.design, "phi_alpha_beta", sc.reference, saturation=mode)
    assert np.degrees(np.abs(exact.output_error)).max() < 1e-6


def test_anti_windup_holds_the_integrators_only_while_a_surface_saturates():
    rows = fly(ManeuverEnv(saturation="anti_windup", actuators="realistic"), 300, {"reference": HARD_ROLL})
    lim = np.radians([21.5, 30.0, 25.0])
    held = moved = 0
    for before, after in zip(rows[:-1], rows[1:], strict=False):
        saturated = np.any(np.abs(after[1]["u_inv"]) > lim)  # the command that step flew
        if saturated:
            np.testing.assert_array_equal(after[3], before[3])
            held += 1
        else:
            moved += not np.array_equal(after[3], before[3])
    assert held > 20 and moved > 5
    # the paper's law winds up on the same roll: its integrators move on every step
    paper = fly(ManeuverEnv(actuators="realistic"), 300, {"reference": HARD_ROLL})
    assert all(not np.array_equal(a[3], b[3]) for a, b in zip(paper[:-1], paper[1:], strict=False))


NO_CATCH_UP = {"governor": True, "governor_catch_up": 0.0}


def test_governor_slows_the_reference_only_while_a_surface_saturates():
    rows = fly(ManeuverEnv(saturation=NO_CATCH_UP, actuators="realistic"), 400, {"reference": HARD_ROLL})
    lag = np.array([r[1]["t"] - r[1]["reference_time"] for r in rows])
    assert lag[0] == 0.0 and lag[-1] > 0.1  # the roll was slowed
    assert np.all(np.diff(lag) >= -1e-12)  # without the catch-up tau never runs ahead of t
    for sat in ("governor", NO_CATCH_UP):
        calm = fly(ManeuverEnv(saturation=sat, actuators="realistic"), 400, {"scenario": "nominal"})
        assert max(abs(r[1]["t"] - r[1]["reference_time"]) for r in calm) < 1e-9


def test_the_governors_lag_decays_as_its_critically_damped_equation_says():
    """Within the limits, kappa' = (1 + c lag (1 - lag / L) - kappa) / T and lag' = 1 - kappa give
    T lag'' + lag' + c lag (1 - lag / L) = 0 for a lag below L: the continuous closed loop's lag after its
    last saturated sample, by finite differences of t - tau. Without the catch-up the lag stays."""
    design = load_condition("I").design_model()
    roll = Reference((0.0, D * 1.5, 0.0), (math.pi, D * 5, 0.0), 3.0)
    lim = np.radians(Saturation().limits_deg)
    h = 1e-3
    for catch_up, stays in ((5.0, False), (0.0, True)):
        sat = {"governor": True, "anti_windup": True, "governor_catch_up": catch_up}
        r = simulate(design, design, "phi_alpha_beta", roll, duration=2.0, sample_dt=h, saturation=sat)
        lag = r.t - r.tau
        last = np.flatnonzero(np.any(np.abs(r.u) > lim, axis=1)).max()
        assert 0.1 < r.t[last] < 1.0 and lag[last] > 5e-3  # the roll saturated, and the governor slowed it
        if stays:
            assert lag[-1] >= lag[last] and lag[-1] == pytest.approx(lag.max(), abs=1e-12)  # it never decreases
            continue
        window = slice(last + 20, last + 600)
        d1 = (lag[2:] - lag[:-2])[window] / (2 * h)
        d2 = (lag[2:] - 2 * lag[1:-1] + lag[:-2])[window] / h**2
        small = Saturation().governor_catch_up_lag
        assert lag[last] < small
        mid = lag[1:-1][window]
        residual = 0.05 * d2 + d1 + catch_up * mid * (1.0 - np.abs(mid) / small)
        assert np.abs(residual).max() < 1e-3 * catch_up * lag[last]
        assert abs(lag[-1]) < 1e-3 * lag[last]  # caught up


def test_the_governor_keeps_up_under_gyro_noise():
    """The nominal maneuver with the typical sensor set: the noisy command grazes the limits now and then.
    Without the catch-up each graze adds to the references' lag and the governed law's error is far above
    the anti-windup law's alone; with it the two are close."""

    def nominal(sat):
        env = ManeuverEnv(saturation=sat, actuators="realistic", sensor_noise="typical")
        return fly(env, 2000, {"scenario": "nominal"})[-1][1]["rms_error_deg"]

    alone = nominal("anti_windup")
    caught_up = nominal("anti_windup+governor")
    lagging = nominal({**NO_CATCH_UP, "anti_windup": True})
    assert lagging > 1.5 * alone and caught_up < 1.1 * alone


def test_the_score_is_against_the_commanded_maneuver():
    """A governor that all but freezes the reference: the law tracks its frozen reference well, and the
    score (reward, errors, RMS) is against the commanded maneuver, so it is large."""
    sat = {"governor": True, "governor_gain": 1e6, "governor_time_constant": 0.01}
    env = ManeuverEnv(saturation=sat, actuators="realistic")
    rows = fly(env, 400, {"reference": HARD_ROLL})
    t = np.array([r[1]["t"] for r in rows])
    x = np.array([r[2] for r in rows])
    commanded = HARD_ROLL(t)[:, 0, :]  # z_c(t), an independent evaluation of Eq. (40)
    err_cmd = np.degrees(x[:, [5, 3, 4]] - commanded)
    np.testing.assert_allclose([r[1]["tracking_error_deg"] for r in rows], err_cmd, atol=1e-9)
    assert rows[-1][1]["rms_error_deg"] == pytest.approx(np.sqrt(np.mean(err_cmd[1:] ** 2)), rel=1e-9)
    assert rows[-1][1]["rms_error_deg"] > 20.0
    law_ref = np.array([r[0][OBS["reference"]] * OBS_SCALE[0, OBS["reference"]] for r in rows])
    err_law = np.degrees(x[:, [5, 3, 4]] - law_ref)
    assert np.sqrt(np.mean(err_law**2)) < 0.2 * rows[-1][1]["rms_error_deg"]


def test_controller_carries_the_options():
    design = load_condition("I").design_model()
    ctrl = InversionController(design, "phi_alpha_beta", paper_reference("phi_alpha_beta"), saturation="governor")
    x = np.array([0.0, 0.0, 0.0, D * 1.5, 0.0, -1.0, 0.0])  # a 57 deg roll error: far beyond the aileron
    out = ctrl.command(x, 0.0)
    assert out.excess > 1.0 and out.governor_dot[0] == 1.0 and out.governor_dot[1] < 0.0
    held = InversionController(design, "phi_alpha_beta", paper_reference("phi_alpha_beta"), saturation="anti_windup")
    assert np.all(held.command(x, 0.0).xi_dot == 0.0)
    assert np.any(
        InversionController(design, "phi_alpha_beta", paper_reference("phi_alpha_beta")).command(x, 0.0).xi_dot
    )
    with pytest.raises(ValueError, match="unknown saturation 'hedge'"):
        ManeuverEnv(saturation="hedge")


def test_the_suite_flies_the_saturation_aware_laws_as_baselines():
    from inversion_gym.agents.suite import BASELINES, baseline_method, evaluate_method

    settings = {"task": "phi_alpha_beta", "uncertainty": "uniform", "actuators": "realistic"}
    seeds = list(range(950_000, 950_040))
    paper, _ = evaluate_method(baseline_method("inversion"), settings, seeds)
    aware, _ = evaluate_method(baseline_method("anti_windup+governor"), settings, seeds)
    assert paper["departures"] >= 4 and aware["departures"] < paper["departures"]
    assert aware["nominal_rms_error_deg"] == pytest.approx(paper["nominal_rms_error_deg"], rel=1e-9)
    assert set(BASELINES) == {"inversion", *MODES}
    with pytest.raises(ValueError, match="unknown baseline 'pid'"):
        baseline_method("pid")


def _rate_derivatives(x, u, params):
    """d(p, q, r)/dt of Eq. (1) at (x, u): ``dynamics.state_derivative`` (its B(x) is checked against finite
    differences in test_dynamics), not the allocation's own formula."""
    from inversion_gym.dynamics import state_derivative

    return np.asarray(state_derivative(x, u, params))[:3]


def test_allocation_keeps_the_yaw_row_and_gives_up_only_roll():
    """At a state where the paper's law asks for more aileron than there is, the allocation sets the aileron
    to its limit and changes the rudder so that the design model's yaw and pitch accelerations (Eq. 1 with
    the design parameters) equal the paper's law's, while the roll acceleration falls short."""
    design = load_condition("I").design_model()
    ref = Reference((0.0, D * 1.5, 0.0), (D * 250, D * 5, 0.0), 3.0, roll_rate=3.0)
    x = np.array([D * 20, 0.0, 0.0, D * 1.5, D * 0.5, 0.0, 0.0])
    paper = InversionController(design, "p_alpha_beta", ref).command(x, 0.5)
    alloc = InversionController(design, "p_alpha_beta", ref, saturation="allocation").command(x, 0.5)
    assert abs(paper.u[0]) > D * 21.5  # the law's aileron is beyond its limit ...
    assert alloc.u[0] == pytest.approx(math.copysign(D * 21.5, paper.u[0]), abs=1e-15)  # ... the allocation's at it
    assert alloc.u[1] != paper.u[1] and alloc.u[2] == paper.u[2]
    np.testing.assert_array_equal(alloc.yc, paper.yc)
    np.testing.assert_array_equal(alloc.xi_dot, paper.xi_dot)  # no anti-windup: the integrators are the law's
    assert alloc.excess == paper.excess > 1.0  # the other options see the law's command
    xd_paper = _rate_derivatives(x, paper.u, design)
    xd_alloc = _rate_derivatives(x, alloc.u, design)
    np.testing.assert_allclose(xd_alloc[1:], xd_paper[1:], rtol=1e-12, atol=1e-12)
    assert abs(xd_alloc[0]) < abs(xd_paper[0]) - 1.0  # rad/s^2: the roll loses what the aileron cannot give
    # within the limit the allocation is the law
    calm = Reference((0.0, D * 1.5, 0.0), (D * 30, D * 1.5, 0.0), 3.0, roll_rate=3.0)
    x_calm = np.array([0.0, 0.0, 0.0, D * 1.5, 0.0, 0.0, 0.0])
    a = InversionController(design, "p_alpha_beta", calm).command(x_calm, 0.0)
    b = InversionController(design, "p_alpha_beta", calm, saturation="allocation").command(x_calm, 0.0)
    assert 0.0 < abs(a.u[0]) < D * 21.5
    np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.parametrize("p_star_deg, saturates", [(150.0, False), (250.0, True)])
def test_allocation_cuts_the_sideslip_of_a_roll_the_ailerons_cannot_follow(p_star_deg, saturates):
    """A roll-rate hold on the nominal aircraft with realistic actuators. At 150 deg/s the aileron stays
    within its limit (max 16.8 deg) and the allocation flies the paper's law bit for bit; at 250 deg/s the
    aileron sits at its limit and the allocation cuts the sideslip error (paper's law 0.074 deg RMS, with
    the allocation 0.025 when this was written), the p error no worse."""
    ref = Reference((0.0, D * 1.5, 0.0), (D * p_star_deg, D * 10, 0.0), 2.5, roll_rate=3.0)
    kw = {"task": "p_alpha_beta", "actuators": "realistic"}
    paper = fly(ManeuverEnv(**kw), 2000, {"reference": ref})
    alloc = fly(ManeuverEnv(saturation="allocation", **kw), 2000, {"reference": ref})
    assert len(paper) == len(alloc) == 1601 and alloc[-1][1]["termination"] == "time_limit"
    err_paper = np.array([r[1]["tracking_error_deg"] for r in paper[1:]])
    err_alloc = np.array([r[1]["tracking_error_deg"] for r in alloc[1:]])
    u_max = max(abs(r[1]["u_applied"][0]) for r in paper[1:])
    rms_paper, rms_alloc = np.sqrt(np.mean(err_paper**2, 0)), np.sqrt(np.mean(err_alloc**2, 0))
    if not saturates:
        assert u_max < D * 21.5
        np.testing.assert_array_equal(err_alloc, err_paper)
        return
    assert u_max == pytest.approx(D * 21.5)
    assert rms_alloc[2] < 0.5 * rms_paper[2]  # sideslip
    assert rms_alloc[0] <= rms_paper[0] and rms_alloc[1] <= 1.05 * rms_paper[1]


def test_saturation_modes_parse_as_ordered_option_sets():
    assert Saturation.parse("anti_windup+allocation") == Saturation(anti_windup=True, allocation=True)
    assert Saturation.parse("anti_windup+governor+allocation").name == "anti_windup+governor+allocation"
    assert Saturation.parse("none") == Saturation()
    for bad in ("allocation+anti_windup", "anti_windup+anti_windup", "hedge", ""):
        with pytest.raises(ValueError, match=re.escape(f"unknown saturation {bad!r}")):
            Saturation.parse(bad)


#: A commanded inverted dive (phi -175 deg, alpha 9.2 deg) that carries theta past the env's -80 deg limit
#: at 7.56 s, whatever the law: with ideal actuators the paper's law tracks it within 0.04 deg until then.
DIVE = 1_000_036
DRAWN = {"uncertainty": "uniform", "spread": 0.3, "actuators": "ideal"}


def _fly_draw(seed, **kwargs):
    env = ManeuverEnv(**DRAWN, **kwargs)
    env.reset(seed=seed)
    rows = []
    while True:
        obs, _, term, trunc, info = env.step(np.zeros(3))
        law_ref = obs[OBS["reference"]] * OBS_SCALE[0, OBS["reference"]]
        rows.append((env.state, info, law_ref))
        if term or trunc:
            return env, rows


def test_attitude_protection_keeps_a_commanded_dive_within_the_pitch_limit():
    """The paper's law departs at the theta limit on the commanded dive; with the attitude option the same
    draw flies to the end and |theta| stays below 80 deg. Within |theta| = 70 deg the flight is the paper
    law's, bit for bit; beyond it the law's alpha reference leaves the commanded one, which is scored."""
    _, paper = _fly_draw(DIVE)
    assert paper[-1][1]["termination"] == "theta_limit"
    env, aware = _fly_draw(DIVE, saturation="attitude")
    assert aware[-1][1]["termination"] == "time_limit"
    theta = np.array([r[0][6] for r in aware])
    assert np.abs(theta).max() < D * 78.0
    first = int(np.argmax(np.abs(theta) > D * 70.0))
    assert first > 0
    for a, b in zip(paper[:first], aware[:first], strict=True):
        np.testing.assert_array_equal(a[0], b[0])
    commanded = env.episode.reference(np.array([r[1]["t"] for r in aware]))[:, 0, :]
    law_alpha = np.array([r[2][1] for r in aware])
    np.testing.assert_allclose(law_alpha[:first], commanded[:first, 1], atol=1e-6)
    assert np.abs(law_alpha[first:] - commanded[first:, 1]).min() > 1e-4 and law_alpha[-1] < commanded[-1, 1] - D * 3
    alpha = np.array([r[0][3] for r in aware])
    tracked = np.array([r[1]["tracking_error_deg"][1] for r in aware])
    np.testing.assert_allclose(tracked, np.degrees(alpha - commanded[:, 1]), atol=1e-9)


def test_the_continuous_simulation_and_the_controller_carry_the_attitude_protection():
    """The same draw in the continuous closed loop: the paper's law passes -80 deg, the protected law
    stays within it; the controller moves only the alpha channel's reference, and only beyond theta_on."""
    env = ManeuverEnv(**DRAWN)
    env.reset(seed=DIVE)
    ep = env.episode
    paper = simulate(ep.plant, ep.design, "phi_alpha_beta", ep.reference, singular_tol=1e-6)
    aware = simulate(ep.plant, ep.design, "phi_alpha_beta", ep.reference, saturation="attitude", singular_tol=1e-6)
    assert np.degrees(paper.x[:, 6]).min() < -80.0
    assert -78.0 < np.degrees(aware.x[:, 6]).min()
    ctrl = {
        name: InversionController(ep.design, "phi_alpha_beta", ep.reference, saturation=name)
        for name in ("none", "attitude")
    }
    deep = np.array([0.0, D * 2.0, 0.0, D * 9.0, 0.0, D * -175.0, D * -75.0])
    shallow = deep.copy()
    shallow[6] = D * -60.0
    a, b = ctrl["none"].command(shallow, 7.0), ctrl["attitude"].command(shallow, 7.0)
    np.testing.assert_array_equal(a.u, b.u)
    a, b = ctrl["none"].command(deep, 7.0), ctrl["attitude"].command(deep, 7.0)
    assert b.u[2] - a.u[2] != 0.0 and np.all(b.xi_dot == 0.0) and np.any(a.xi_dot != 0.0)
    for bad, name in (({"theta_on_deg": 95.0}, "theta_on_deg"), ({"attitude_gain": -1.0}, "attitude_gain")):
        with pytest.raises(ValueError, match=f"Saturation.{name}"):
            ManeuverEnv(saturation={"attitude": True, **bad})
    theta_task = InversionController(ep.design, "phi_theta_beta", ep.reference, saturation="attitude")
    plain = InversionController(ep.design, "phi_theta_beta", ep.reference)
    np.testing.assert_array_equal(theta_task.command(deep, 7.0).u, plain.command(deep, 7.0).u)
