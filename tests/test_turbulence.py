"""Turbulence and moving air: the Dryden field of MIL-F-8785C and how gusts enter Eq. (1)."""

import math
from pathlib import Path

import numpy as np
import pytest

from inversion_gym.turbulence import Turbulence

DATA = Path(__file__).parent / "data"


def test_still_air_flies_the_trajectories_recorded_before_turbulence_existed():
    import tests.data.still_air_trajectories as recorded

    golden = np.load(DATA / "still_air_trajectories.npz")
    for name, kwargs in recorded.CONFIGS.items():
        for extra in ({}, {"turbulence": "none"}, {"turbulence": "none", "sensor_noise": "none"}):
            got = recorded.record({**kwargs, **extra})
            for key, value in got.items():
                np.testing.assert_array_equal(value, golden[f"{name}/{key}"], err_msg=f"{name} {key}")


# ---- the field: MIL-F-8785C's numbers and spectra ------------------------------------------------------
def test_intensities_at_condition_I_are_the_high_altitude_chart_read_at_20000_ft():
    # MIL-F-8785C Fig. 7 at 15,000 and 25,000 ft: 1e-2 (4.6, 2.7), 1e-3 (8.0, 6.6), 1e-5 (22.1, 20.0) ft/s
    for level, (at15, at25) in {"light": (4.6, 2.7), "moderate": (8.0, 6.6), "severe": (22.1, 20.0)}.items():
        t = Turbulence.at(level)
        assert t.sigma_ft_s == pytest.approx((0.5 * (at15 + at25),) * 3, abs=1e-12)
        assert t.scale_ft == (1750.0, 1750.0, 1750.0)
        assert t.airspeed_ft_s == 933.2


def test_low_altitude_forms_below_1000_ft():
    h, w20 = 500.0, 30 * 1.6878099  # moderate: W_20 = 30 kt
    t = Turbulence.at("moderate", altitude_ft=h, airspeed_ft_s=781.5)
    k = 0.177 + 0.000823 * h
    assert t.sigma_ft_s == pytest.approx((0.1 * w20 / k**0.4, 0.1 * w20 / k**0.4, 0.1 * w20))
    assert t.scale_ft == pytest.approx((h / k**1.2, h / k**1.2, h))
    mid = Turbulence.at("moderate", altitude_ft=1500.0)  # halfway between the 1000 ft and 2000 ft fields
    lo, hi = Turbulence.at("moderate", altitude_ft=1000.0), Turbulence.at("moderate", altitude_ft=2000.0)
    assert mid.scale_ft == pytest.approx(tuple(0.5 * (a + b) for a, b in zip(lo.scale_ft, hi.scale_ft, strict=True)))


@pytest.mark.parametrize("turb", [Turbulence.at("moderate"), Turbulence.at("severe", condition="II")])
def test_filter_realises_the_spectra(turb):
    """The state-space filter's |H|^2 is the spectrum of MIL-F-8785C: the stationary variance of each output
    equals the spectrum's integral, and sigma^2 for the linear gusts."""
    from scipy.signal import ss2tf

    from inversion_gym.turbulence import NOISE_INTENSITY, dryden_psd, shaping_filter, stationary_covariance

    a, b, c = shaping_filter(turb)
    w = np.logspace(-4, 3, 2000)
    psd = dryden_psd(turb, w)
    noise_of_output = (0, 1, 2, 3, 2, 1)  # q is driven by w's noise, r by v's
    for i, j in enumerate(noise_of_output):
        num, den = ss2tf(a, b[:, j : j + 1], c[i : i + 1], np.zeros((1, 1)))
        h = np.polyval(num[0], 1j * w) / np.polyval(den, 1j * w)
        np.testing.assert_allclose(np.abs(h) ** 2 * NOISE_INTENSITY / math.pi, psd[i], rtol=1e-6)
    var = np.diag(c @ stationary_covariance(a, b) @ c.T)
    np.testing.assert_allclose(var[:3], np.square(turb.sigma_ft_s), rtol=1e-9)
    dense = np.logspace(-6, 5, 400_000)
    np.testing.assert_allclose(var, np.trapezoid(dryden_psd(turb, dense), dense, axis=1), rtol=2e-3)


@pytest.mark.slow
@pytest.mark.parametrize("turb", [Turbulence.at("moderate"), Turbulence.at("light", condition="II")])
def test_sampled_gusts_have_the_dryden_spectra_and_the_declared_sigma(turb):
    from scipy.signal import welch

    from inversion_gym.turbulence import dryden_psd, gust_record

    dt = 0.005
    rec = gust_record(turb, dt, 2_000_000, key=20261215)  # 10,000 s
    freq, pxx = welch(rec.T, fs=1 / dt, nperseg=2**14)
    for lo, hi in [(0.05, 0.2), (0.2, 1.0), (1.0, 5.0), (5.0, 20.0)]:
        band = (freq >= lo) & (freq < hi)
        # samples of a process have its spectrum folded at the sampling rate: sum over the aliases
        # 2 pi (f + k / dt); the short scales of the low-altitude field fold power into the rising q and r
        omega = 2 * math.pi * (freq[band][None, :] + np.arange(-4000, 4001)[:, None] / dt)
        model = (
            dryden_psd(turb, np.abs(omega).ravel()).reshape(6, *omega.shape).sum(axis=1) * 2 * math.pi
        )  # one-sided, per Hz
        ratio = pxx[:, band].mean(axis=1) / model.mean(axis=1)
        np.testing.assert_allclose(ratio, 1.0, atol=0.2, err_msg=f"band {lo}-{hi} Hz")
    np.testing.assert_allclose(rec[:, :3].std(axis=0), turb.sigma_ft_s, rtol=0.05)


def test_gust_records_depend_on_the_key_alone():
    from inversion_gym.turbulence import gust_record

    t = Turbulence.at("severe")
    a, b, c = (gust_record(t, 0.005, 500, key) for key in (1, 1, 2))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert np.all(np.isfinite(gust_record(t, 0.005, 10, 2**63 - 1)))


def test_bad_turbulence_is_refused_with_its_name():
    import gymnasium as gym

    import inversion_gym  # noqa: F401

    for bad, words in [
        ("stormy", "turbulence"),
        (-1.0, "sigma"),
        (float("nan"), "sigma"),
        ({"level": "light", "wingspan": 3}, "wingspan"),
        ({"level": "light", "altitude_ft": -5}, "altitude_ft"),
    ]:
        with pytest.raises(ValueError, match=words):
            gym.make("InversionGym/PhiAlphaBeta-v0", turbulence=bad)


# ---- how gusts enter Eq. (1) -------------------------------------------------------------------------
def _eq1_split(x, u, par, xa):
    """An independent rendering of Eq. (1) (MODEL.md) as aerodynamic terms at the air-relative state xa and
    kinematic/inertial terms at x."""
    p, q, r, alpha, beta, phi, theta = x
    pa, qa, ra, alphaa, betaa = xa[:5]
    P = par.as_dict()
    da = alpha - P["alpha0"]
    daa = alphaa - P["alpha0"]
    grav = P["g_over_V"] * (math.cos(theta) * math.cos(phi) - math.cos(P["theta0"]))
    m_q = P["mbar_q"] - P["m_alphadot"]
    aero = np.array(
        [
            P["l_beta"] * betaa
            + P["l_q"] * qa
            + P["l_r"] * ra
            + (P["l_betaalpha"] * betaa + P["l_ralpha"] * ra) * daa
            + P["l_p"] * pa
            + (P["l_da"] + P["l_alphada"] * daa) * u[0]
            + P["l_dr"] * u[1],
            P["mbar_alpha"] * daa + m_q * qa + P["mbar_de"] * u[2],
            P["n_beta"] * betaa
            + P["n_r"] * ra
            + P["n_p"] * pa
            + P["n_palpha"] * pa * daa
            + P["n_q"] * qa
            + (P["n_da"] + P["n_alphada"] * daa) * u[0]
            + P["n_dr"] * u[1],
            P["z_alpha"] * daa + P["z_de"] * u[2],
            P["y_beta"] * betaa + P["y_da"] * u[0] + P["y_dr"] * u[1],
            0.0,
            0.0,
        ]
    )
    kin = np.array(
        [
            -P["i1"] * q * r,
            P["m_alphadot"] * q + P["i2"] * p * r - P["m_alphadot"] * p * beta + P["m_alphadot"] * grav,
            -P["i3"] * p * q,
            q - p * beta + grav,
            p * (math.sin(P["alpha0"]) + da)
            - r * math.cos(P["alpha0"])
            + P["g_over_V"] * math.cos(theta) * math.sin(phi),
            p + q * math.tan(theta) * math.sin(phi) + r * math.tan(theta) * math.cos(phi),
            q * math.cos(phi) - r * math.sin(phi),
        ]
    )
    return aero, kin


def test_a_constant_gust_moves_the_aerodynamic_terms_to_the_air_relative_angles_and_rates():
    from inversion_gym.aircraft import load_condition
    from inversion_gym.dynamics import state_derivative, xdot_air_kernel

    plant = load_condition("I")
    rng = np.random.default_rng(5)
    v = 933.2
    for _ in range(20):
        x = rng.normal(0, [1.0, 0.3, 0.3, 0.15, 0.08, 1.0, 0.5])
        u = rng.normal(0, 0.2, 3)
        gust_si = rng.normal(0, [0.05, 0.03, 0.03, 20.0, 20.0])  # p_g, q_g, r_g rad/s, w_g, v_g ft/s
        gust = np.array([*gust_si[:3], gust_si[3] / v, gust_si[4] / v])
        xa = x.copy()
        xa[:3] -= gust[:3]
        xa[3] -= gust[3]  # alpha - w_g / V
        xa[4] -= gust[4]  # beta - v_g / V
        aero, kin = _eq1_split(x, u, plant, xa)
        still_aero, still_kin = _eq1_split(x, u, plant, x)
        np.testing.assert_allclose(still_aero + still_kin, state_derivative(x, u, plant), rtol=1e-12, atol=1e-12)
        out, scratch = np.empty(7), np.empty(7)
        xdot_air_kernel(x, u, gust, plant.array, out, scratch)
        np.testing.assert_allclose(out, aero + kin, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(out[5:], state_derivative(x, u, plant)[5:])  # kinematics see no gust


def test_a_vertical_gust_is_an_angle_of_attack_change_to_the_aerodynamics():
    """A steady updraft w_g acts on the aerodynamics as alpha - w_g / V: alpha' changes by -z_alpha w_g / V
    and q' by -m_alpha-bar w_g / V; the roll and yaw rows through the alpha-dependent derivatives."""
    from inversion_gym.aircraft import load_condition
    from inversion_gym.dynamics import xdot_air_kernel

    plant = load_condition("I")
    x = np.array([0.0, 0.0, 0.0, plant.alpha0, 0.0, 0.0, 0.0])
    out, still, scratch = np.empty(7), np.empty(7), np.empty(7)
    xdot_air_kernel(x, np.zeros(3), np.zeros(5), plant.array, still, scratch)
    xdot_air_kernel(x, np.zeros(3), np.array([0, 0, 0, 0.01, 0]), plant.array, out, scratch)
    assert out[3] - still[3] == pytest.approx(-plant.z_alpha * 0.01, rel=1e-12)
    assert out[1] - still[1] == pytest.approx(-plant.mbar_alpha * 0.01, rel=1e-12)
    np.testing.assert_array_equal(out[[0, 2, 4, 5, 6]], still[[0, 2, 4, 5, 6]])  # beta = p = r = 0


# ---- the env ---------------------------------------------------------------------------------------------
def _fly(env, seed, steps=400):
    obs, info = env.reset(seed=seed)
    gusts, rewards = [info["gust"].copy()], []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        gusts.append(info["gust"].copy())
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(gusts), np.array(rewards)


def test_env_gusts_are_the_episode_keys_record_and_seeded():
    import gymnasium as gym

    import inversion_gym  # noqa: F401
    from inversion_gym.turbulence import gust_record

    env = gym.make("InversionGym/PhiAlphaBeta-v0", turbulence="moderate")
    gusts, rewards = _fly(env, seed=11)
    key = env.unwrapped._batch.episodes[0].noise_key
    reference = env.unwrapped._batch.episodes[0].reference
    np.testing.assert_array_equal(gusts, gust_record(Turbulence.at("moderate"), 0.005, len(gusts), key))
    again, rewards_again = _fly(env, seed=11)
    np.testing.assert_array_equal(again, gusts)
    np.testing.assert_array_equal(rewards_again, rewards)
    other, _ = _fly(env, seed=12)
    assert not np.allclose(other[:10], gusts[:10])
    still = gym.make("InversionGym/PhiAlphaBeta-v0")
    _, still_rewards = _fly(still, seed=11)
    assert not np.array_equal(still_rewards, rewards)  # the gusts move the aircraft
    assert still.unwrapped._batch.episodes[0].reference == reference  # the same maneuver as in still air


def test_vector_sub_env_i_draws_the_gusts_of_a_single_env_seeded_seed_plus_i():
    import gymnasium as gym

    import inversion_gym  # noqa: F401

    kwargs = dict(turbulence="severe", uncertainty="uniform", actuators="realistic")
    venv = gym.make_vec("InversionGym/Maneuver-v0", num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    venv.reset(seed=40)
    rows = []
    for _ in range(50):
        _, _, _, _, info = venv.step(np.zeros((3, 3), np.float32))
        rows.append(info["gust"].copy())
    rows = np.array(rows)
    for i in range(3):
        single, _ = _fly(gym.make("InversionGym/Maneuver-v0", **kwargs), seed=40 + i, steps=50)
        np.testing.assert_array_equal(rows[:, i], single[1:])


def test_severe_turbulence_never_returns_nan():
    import gymnasium as gym

    import inversion_gym  # noqa: F401

    env = gym.make("InversionGym/PhiAlphaBeta-v0", turbulence=200.0, uncertainty="uniform", actuators="realistic")
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(1600):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert np.all(np.isfinite(obs)) and np.isfinite(reward) and np.all(np.isfinite(info["gust"]))
            if terminated or truncated:
                break
