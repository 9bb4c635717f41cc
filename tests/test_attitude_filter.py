"""The complementary attitude filter (sensors.complementary_attitude, the env's attitude_filter_s) against
first-order filter theory and an analytic attitude history."""

import math

import gymnasium as gym
import numpy as np
import pytest

import inversion_gym  # noqa: F401
from inversion_gym import ATTITUDE_FILTER_S
from inversion_gym.dynamics import X
from inversion_gym.envs.layout import S
from inversion_gym.sensors import attitude_filter_gain, complementary_attitude

DT = 0.005


def _filtered(phi_m, theta_m, rates, gain, start=(0.0, 0.0)):
    """The filter run over measured attitudes (n,) and the rates at the samples (n + 1, 3), the first before
    the first measured attitude."""
    phi, theta = start
    out = np.empty((len(phi_m), 2))
    for i in range(len(phi_m)):
        phi, theta = complementary_attitude(phi, theta, *rates[i], *rates[i + 1], phi_m[i], theta_m[i], DT, gain)
        out[i] = phi, theta
    return out


def test_white_attitude_noise_is_low_passed_to_the_first_order_variance():
    """On a level, still attitude seen through white noise of variance s^2, the error of a discrete first-order
    low-pass of gain k has variance s^2 k / (2 - k)."""
    gain, s = attitude_filter_gain(DT, 0.1), 0.01
    noise = np.random.default_rng(0).normal(0.0, s, (200_000, 2))
    est = _filtered(noise[:, 0], noise[:, 1], np.zeros((200_001, 3)), gain)[1000:]
    np.testing.assert_allclose(est.var(axis=0), s * s * gain / (2.0 - gain), rtol=0.06)


def test_white_rate_noise_is_integrated_to_its_variance_and_a_rate_bias_to_its_offset():
    """White rate noise w at each sample (a sample's step reads both its ends) leaves (1 - k)^2 dt^2 w^2 / (2 k)
    on the attitude; a constant roll-rate bias b leaves phi off by (1 - k) dt b / k."""
    gain, w, n = attitude_filter_gain(DT, 0.1), 0.02, 200_000
    rates = np.random.default_rng(1).normal(0.0, w, (n + 1, 3))
    est = _filtered(np.zeros(n), np.zeros(n), rates, gain)[1000:]
    expected = (1.0 - gain) ** 2 * DT * DT * w * w / (2.0 * gain)
    np.testing.assert_allclose(est.var(axis=0), expected, rtol=0.06)
    b = 0.003
    held = _filtered(np.zeros(4000), np.zeros(4000), np.tile([b, 0.0, 0.0], (4001, 1)), gain)
    assert held[-1, 0] == pytest.approx((1.0 - gain) * DT * b / gain, rel=1e-9)
    assert held[-1, 1] == pytest.approx(0.0, abs=1e-15)


def test_exact_rates_carry_an_analytic_attitude_history_by_the_euler_kinematics():
    """phi(t), theta(t) and r(t) chosen in closed form, q and p solved from the Euler kinematics of Eq. (1): the
    filter fed their exact rates tracks the history whatever the measured attitude it is pulled toward (here a
    degree off, with almost no pull), to Heun's rule's accuracy."""
    t = np.arange(0, 1601) * DT
    phi, dphi = 1.2 * np.sin(0.9 * t), 1.08 * np.cos(0.9 * t)
    theta, dtheta = 0.3 + 0.4 * np.sin(0.5 * t), 0.2 * np.cos(0.5 * t)
    r = 0.3 * np.sin(t)
    q = (dtheta + r * np.sin(phi)) / np.cos(phi)
    p = dphi - np.tan(theta) * (q * np.sin(phi) + r * np.cos(phi))
    rates = np.column_stack([p, q, r])
    off = math.radians(1.0)
    est = _filtered(phi[1:] + off, theta[1:] + off, rates, attitude_filter_gain(DT, 1e4), start=(phi[0], theta[0]))
    err = np.abs(est - np.column_stack([phi[1:], theta[1:]]))
    assert err.max() < 1e-5 and err.max() < off / 1000
    assert abs(est[-1, 0] - phi[-1] - off * (1 - math.exp(-8.0 / 1e4))) < 1e-5


def _errors(tau, seeds, steps=1599, noise=None):
    """The (phi, theta) the law sees minus the true ones at each sample of a (phi, theta, beta) flight."""
    noise = noise or {"rate_gyro": (0.14, 0.0), "attitude": (0.573, 0.0)}
    env = gym.make("InversionGym/PhiThetaBeta-v0", sensor_noise=noise, attitude_filter_s=tau)
    rows = []
    for seed in seeds:
        env.reset(seed=seed)
        s = env.unwrapped._s
        row = [s[S.measured + X.phi : S.measured + X.theta + 1] - s[S.x + X.phi : S.x + X.theta + 1]]
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(np.zeros(3, np.float32))
            row.append(s[S.measured + X.phi : S.measured + X.theta + 1] - s[S.x + X.phi : S.x + X.theta + 1])
            if terminated or truncated:
                break
        rows.append(np.array(row))
    return np.array(rows)


def test_in_the_env_the_estimate_starts_and_stays_at_the_theorys_spread():
    """In closed loop with typical attitude and gyro noise (no biases), the error of the (phi, theta) the law
    flies has the theory's spread, sqrt(s^2 k / (2 - k) + (1 - k)^2 dt^2 w^2 / (2 k)), from the first sample
    on (the filter starts converged), and is far below the raw attitude noise."""
    tau = 0.5
    gain = attitude_filter_gain(DT, tau)
    s, w = math.radians(0.573), math.radians(0.14)
    spread = math.sqrt(s * s * gain / (2 - gain) + (1 - gain) ** 2 * DT * DT * w * w / (2 * gain))
    err = _errors(tau, range(12))
    np.testing.assert_allclose(err.reshape(-1, 2).std(axis=0), spread, rtol=0.2)
    starts = _errors(tau, range(300), steps=0)[:, 0]
    np.testing.assert_allclose(starts.std(axis=0), spread, rtol=0.15)
    assert err.std() < 0.1 * s
    raw = _errors(None, range(4))
    np.testing.assert_allclose(raw.reshape(-1, 2).std(axis=0), s, rtol=0.1)


def test_the_filter_is_inert_without_sensors_and_flies_the_same_noise():
    """In still air without sensor errors the law sees the true state, filter or not; with them the filter
    changes what the law sees, not the draws (the raw rates are the same)."""
    flights = {}
    for tau in (None, ATTITUDE_FILTER_S):
        env = gym.make("InversionGym/PhiThetaBeta-v0", attitude_filter_s=tau, uncertainty="uniform")
        env.reset(seed=4)
        flights[tau] = [env.step(np.zeros(3, np.float32))[1] for _ in range(200)]
    assert flights[None] == flights[ATTITUDE_FILTER_S]
    rates = {}
    for tau in (None, ATTITUDE_FILTER_S):
        env = gym.make("InversionGym/PhiThetaBeta-v0", sensor_noise="typical", attitude_filter_s=tau)
        env.reset(seed=4)
        s = env.unwrapped._s
        rates[tau] = s[S.measured : S.measured + 3] - s[S.x : S.x + 3]
    np.testing.assert_array_equal(rates[None], rates[ATTITUDE_FILTER_S])


@pytest.mark.parametrize("bad", [0.0, -1.0, "slow", float("nan"), 1e3])
def test_a_bad_filter_time_constant_is_refused_with_its_name(bad):
    with pytest.raises(ValueError, match="attitude_filter_s"):
        gym.make("InversionGym/PhiThetaBeta-v0", attitude_filter_s=bad)


def test_the_filtered_rows_are_their_twins_on_the_filter():
    from inversion_gym.agents.suite import FILTERED, NON_LEARNED, non_learned_method
    from inversion_gym.agents.validation import base_method_name

    name = "compensated+anti_windup+allocation"
    twin, method = non_learned_method(name), non_learned_method(FILTERED + name)
    assert method.env_kwargs == {**twin.env_kwargs, "attitude_filter_s": ATTITUDE_FILTER_S}
    assert FILTERED + name in NON_LEARNED and base_method_name(method.env_kwargs) == FILTERED + name
    assert base_method_name({**method.env_kwargs, "attitude_filter_s": 0.3}) is None
    with pytest.raises(ValueError, match="filtered"):
        non_learned_method(FILTERED + FILTERED + name)
