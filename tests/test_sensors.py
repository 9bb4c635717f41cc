"""Sensor errors: the law and the observation see measured values, the score the true ones."""

import math

import gymnasium as gym
import numpy as np
import pytest

import inversion_gym  # noqa: F401
from inversion_gym.envs.layout import OBS, S
from inversion_gym.sensors import TYPICAL, SensorNoise


def test_typical_is_the_cited_table():
    typical = SensorNoise.parse("typical")
    # ISRN Aerospace Engineering 2014, 409408, Table 3: rate gyros 0.14 deg/s, attitude 0.573 deg, alpha/beta 0.1
    assert typical.noise_deg == (0.14, 0.14, 0.14, 0.1, 0.1, 0.573, 0.573)
    assert TYPICAL == {"rate_gyro": 0.14, "air_data": 0.1, "attitude": 0.573}
    # NASA GTM T-2, flight 3 (GTM_DesignSim NoiseParams_T2.m): MIDG rate biases -0.0057, -0.0115, -0.0286 deg/s,
    # theta -0.09 deg, phi 0; alpha and beta vanes 0
    assert typical.bias_deg == (0.0057, 0.0115, 0.0286, 0.0, 0.0, 0.0, 0.09)
    assert SensorNoise.parse("none") is None
    only = SensorNoise.parse({"attitude": (0.5, 0.2)})
    assert only.noise_deg == (0, 0, 0, 0, 0, 0.5, 0.5) and only.bias_deg == (0, 0, 0, 0, 0, 0.2, 0.2)


@pytest.mark.parametrize("bad", ["loud", {"gps": 1.0}, {"attitude": -1.0}, {"attitude": (1.0,)}, 3.0])
def test_bad_sensor_noise_is_refused_with_its_name(bad):
    with pytest.raises(ValueError, match="sensor_noise"):
        gym.make("InversionGym/PhiAlphaBeta-v0", sensor_noise=bad)


def _flight(seed=5, steps=600, **kwargs):
    env = gym.make("InversionGym/PhiAlphaBeta-v0", sensor_noise="typical", **kwargs)
    obs, info = env.reset(seed=seed)
    s = env.unwrapped._s
    rows = {"x": [s[S["x"]].copy()], "m": [s[S["measured"]].copy()], "obs": [obs], "err": [], "u_inv": []}
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        rows["x"].append(s[S["x"]].copy())
        rows["m"].append(s[S["measured"]].copy())
        rows["obs"].append(obs)
        rows["err"].append(info["tracking_error_deg"].copy())
        rows["u_inv"].append(info["u_inv"].copy())
        if terminated or truncated:
            break
    return env, {k: np.array(v) for k, v in rows.items()}


def test_measurements_are_truth_plus_a_constant_bias_plus_white_noise_of_the_declared_sigma():
    typical = SensorNoise.parse("typical")
    sigma, sigma_bias = np.radians(typical.noise_deg), np.radians(typical.bias_deg)
    env, f = _flight(steps=1599)
    err = f["m"] - f["x"]
    bias = env.unwrapped._s[S["sensor_bias"]]
    assert np.all(np.abs(err.mean(axis=0) - bias) < 4 * sigma / math.sqrt(len(err)))
    np.testing.assert_allclose((err - bias).std(axis=0), sigma, rtol=0.1)
    lag1 = [np.corrcoef(e[1:], e[:-1])[0, 1] for e in (err - bias).T]
    assert np.max(np.abs(lag1)) < 0.1  # white
    # the biases over episodes have the declared spread (zero where the source's bias is zero)
    biases = []
    for seed in range(200):
        env.reset(seed=seed)
        biases.append(env.unwrapped._s[S["sensor_bias"]].copy())
    np.testing.assert_allclose(np.std(biases, axis=0), sigma_bias, rtol=0.15)


def test_the_law_sees_the_measured_state_and_the_score_the_true_one():
    from inversion_gym import InversionController
    from inversion_gym.aircraft import load_condition
    from inversion_gym.inversion import z_tilde

    env, f = _flight(steps=200)
    obs_scale = np.array((3.0, 1.0, 1.0, 0.5, 0.25, math.pi, 1.0))
    np.testing.assert_allclose(f["obs"][:, OBS["state"]] * obs_scale, f["m"], rtol=1e-6, atol=1e-6)  # float32
    reference = env.unwrapped._batch.episodes[0].reference
    refs = reference(0.005 * np.arange(1, len(f["err"]) + 1))
    true = np.degrees([z_tilde(0, x, r.ravel()) for x, r in zip(f["x"][1:], refs, strict=True)])
    measured = np.degrees([z_tilde(0, m, r.ravel()) for m, r in zip(f["m"][1:], refs, strict=True)])
    np.testing.assert_allclose(f["err"], true, atol=1e-9)  # the score: errors of the true state
    assert np.max(np.abs(f["err"] - measured)) > 0.05  # ... which the noise is not in
    obs_err = f["obs"][1:, OBS["tracking_error"]].astype(float) * 2.0
    np.testing.assert_allclose(obs_err, measured, atol=1e-4)  # the observation: the measured errors
    # the law: the paper's law at the measured state gives the env's command, at the true state it does not
    law = InversionController(load_condition("I").design_model(), "phi_alpha_beta")
    k = 120
    xi = f["obs"][k, OBS["integrators"]].astype(float) * math.radians(1)
    out = law.command_with_reference(f["m"][k], refs[k - 1], xi)
    np.testing.assert_allclose(out.u, f["u_inv"][k], rtol=1e-3, atol=1e-6)
    out_true = law.command_with_reference(f["x"][k], refs[k - 1], xi)
    assert np.max(np.abs(out_true.u - f["u_inv"][k])) > 100 * np.max(np.abs(out.u - f["u_inv"][k]))


def test_the_mismatch_comes_from_the_measured_rates():
    """On the nominal aircraft the design model's moment equations are exact, so with perfect sensors the
    mismatch is zero. With gyro noise alone it is the low-passed difference quotient of that noise: for white
    noise of sigma s, y_k = (1 - a) y_{k-1} + a (n_k - n_{k-1}) / dt has std s a sqrt(2 / (2 - a)) / dt."""
    from inversion_gym.reference import Reference
    from inversion_gym.sensors import ACCEL_FILTER_TAU_S

    dt, s = 0.005, math.radians(0.14)
    a = 1 - math.exp(-dt / ACCEL_FILTER_TAU_S)
    expected = s * a * math.sqrt(2 / (2 - a)) / dt
    alpha0 = math.radians(1.5)
    hold = Reference((0.0, alpha0, 0.0), (0.0, alpha0, 0.0), 1.5)
    for noise, want in (("none", 0.0), ({"rate_gyro": (0.14, 0.0)}, expected)):
        env = gym.make("InversionGym/PhiAlphaBeta-v0", sensor_noise=noise, observe_mismatch=True)
        obs, _ = env.reset(seed=1, options={"reference": hold})
        mismatch = []
        for _ in range(1600):
            obs, *_ = env.step(np.zeros(3, np.float32))
            mismatch.append(obs[OBS["mismatch"]].astype(float))
        std = np.std(mismatch[100:], axis=0)
        if want == 0.0:
            assert np.max(std) < 1e-6
        else:
            np.testing.assert_allclose(std, want, rtol=0.1)


def test_sensor_noise_is_seeded_and_the_vector_env_draws_what_single_envs_draw():
    kwargs = dict(sensor_noise="typical", uncertainty="uniform", actuators="realistic", turbulence="light")
    venv = gym.make_vec("InversionGym/Maneuver-v0", num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    first, _ = venv.reset(seed=70)
    rows = [first]
    for _ in range(40):
        obs, *_ = venv.step(np.zeros((3, 3), np.float32))
        rows.append(obs)
    rows = np.array(rows)
    for i in range(3):
        env = gym.make("InversionGym/Maneuver-v0", **kwargs)
        single = [env.reset(seed=70 + i)[0]]
        for _ in range(40):
            single.append(env.step(np.zeros(3, np.float32))[0])
        np.testing.assert_array_equal(rows[:, i], np.array(single))
    assert not np.array_equal(rows[:, 0], rows[:, 1])
