"""The env's ``observe_command`` block: the commanded maneuver of Eq. (40), its distance to go and lambda_c.

Checked against an independent integration of Eq. (40)'s filter (scipy's ``solve_ivp`` on the third-order
ODE from rest), on a governed flight where the law's reference falls behind the commanded one, and with the
option off everything the env returns is unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from inversion_gym.envs.layout import OBS, OBS_COMMAND_SIZE, OBS_DIM, OBS_MISMATCH_SIZE, OBS_SCALE
from inversion_gym.envs.maneuver import ManeuverEnv

GOVERNED = dict(actuators="realistic", saturation="anti_windup+governor", uncertainty="uniform")
SEED = 0  # a default-envelope draw (a 346 deg roll at lambda_c 3) whose roll saturates the ailerons
STEPS = 800


def _fly(**kwargs):
    env = ManeuverEnv(**GOVERNED, **kwargs)
    obs, info = env.reset(seed=SEED)
    rows = [(obs, 0.0, info)]
    for _ in range(STEPS):
        obs, reward, term, trunc, info = env.step(np.zeros(3))
        rows.append((obs, reward, info))
        if term or trunc:
            break
    return env, rows


def _filter_from_rest(initial, terminal, lambda_c, zeta_c, times):
    """Eq. (40), (s + lambda_c)(s^2 + 2 zeta_c wn_c s + wn_c^2)[gamma_c - gamma*] = 0 with wn_c =
    lambda_c / zeta_c, started at rest, integrated numerically: (value, rate, accel) per time and slot."""
    wn = lambda_c / zeta_c
    a2, a1, a0 = lambda_c + 2 * zeta_c * wn, 2 * zeta_c * wn * lambda_c + wn * wn, lambda_c * wn * wn
    out = np.empty((len(times), 3, 3))
    for j in range(3):

        def rhs(_t, y):
            return [y[1], y[2], -a2 * y[2] - a1 * y[1] - a0 * y[0]]

        sol = solve_ivp(
            rhs, (0.0, times[-1]), [initial[j] - terminal[j], 0.0, 0.0], t_eval=times, rtol=1e-11, atol=1e-13
        )
        out[:, 0, j] = sol.y[0] + terminal[j]
        out[:, 1, j], out[:, 2, j] = sol.y[1], sol.y[2]
    return out


def test_the_option_off_changes_nothing_the_env_returns():
    _, plain = _fly()
    _, both = _fly(observe_mismatch=True, observe_command=True)
    _, mismatch = _fly(observe_mismatch=True)
    assert len(plain) == len(both) == len(mismatch) > 100
    for (o0, r0, i0), (o1, r1, i1), (o2, _, _) in zip(plain, both, mismatch, strict=True):
        assert o1.shape == (OBS_DIM + OBS_MISMATCH_SIZE + OBS_COMMAND_SIZE,)
        np.testing.assert_array_equal(o1[:OBS_DIM], o0)
        np.testing.assert_array_equal(o1[: OBS_DIM + OBS_MISMATCH_SIZE], o2)  # the mismatch stays at 36-38
        assert r1 == r0 and i1["rms_error_deg"] == i0["rms_error_deg"]


@pytest.mark.parametrize("mismatch", [False, True])
def test_the_command_block_is_eq_40s_commanded_maneuver(mismatch):
    env, rows = _fly(observe_command=True, observe_mismatch=mismatch)
    ref = env.episode.reference
    at = OBS_DIM + (OBS_MISMATCH_SIZE if mismatch else 0)
    scale = OBS_SCALE[0]
    obs = np.array([r[0] for r in rows], dtype=float)
    assert obs.shape[1] == at + OBS_COMMAND_SIZE
    command = obs[:, at : at + 9] * scale[OBS["command"]]
    to_go = obs[:, at + 9 : at + 12] * scale[OBS["command_to_go"]]
    lam = obs[:, at + 12] * scale[OBS.command_lambda]
    times = np.array([r[2]["t"] for r in rows])
    truth = _filter_from_rest(ref.initial, ref.terminal, ref.lambda_c, ref.zeta_c, times)
    tol = (2e-7 * scale[OBS["command"]]).reshape(3, 3)  # float32 observations
    np.testing.assert_allclose(command.reshape(-1, 3, 3), truth, rtol=2e-7, atol=tol.max())
    np.testing.assert_allclose(to_go, np.asarray(ref.terminal) - truth[:, 0, :], atol=1e-6)
    np.testing.assert_allclose(lam, ref.lambda_c, rtol=1e-6)
    # the draw saturates and the governor holds the law's reference back: the block is not the law's
    law_phi = obs[:, OBS.reference] * scale[OBS.reference]
    lag = np.max(np.abs(law_phi - truth[:, 0, 0]))
    assert lag > math.radians(5.0), f"the governed bank never fell behind the command ({math.degrees(lag):.2f} deg)"
    # and the score is against the block: phi - phi_c from the observed state and command
    phi = obs[:, OBS.state + 5] * scale[OBS.state + 5]
    err = obs[:, OBS.tracking_error] * scale[OBS.tracking_error]
    unclipped = np.abs(obs[:, OBS.tracking_error]) < 9.99  # the observation clips at 10 scales (20 deg)
    assert unclipped.sum() > 100
    np.testing.assert_allclose(err[unclipped], (phi - command[:, 0])[unclipped], atol=2e-5)


def test_the_observation_space_counts_the_block():
    assert ManeuverEnv(observe_command=True).observation_space.shape == (OBS_DIM + OBS_COMMAND_SIZE,)
    assert ManeuverEnv(observe_command=True, sequence="random").observation_space.shape == (
        OBS_DIM + OBS_COMMAND_SIZE + 4,
    )


def test_the_vector_env_writes_the_same_block():
    from inversion_gym.envs.vector import ManeuverVectorEnv

    _, rows = _fly(observe_command=True)
    venv = ManeuverVectorEnv(2, **GOVERNED, observe_command=True)
    obs, _ = venv.reset(seed=[SEED, SEED + 1])
    np.testing.assert_array_equal(obs[0], rows[0][0])
    for k in range(1, 200):
        obs, *_ = venv.step(np.zeros((2, 3)))
        np.testing.assert_array_equal(obs[0], rows[k][0])
    venv.close()


def test_a_saved_agent_may_observe_the_command_and_nothing_wider(tmp_path):
    import gymnasium as gym
    from inversion_gym.agents.errors import CLIError
    from inversion_gym.agents.zips import check_agent_zip
    from stable_baselines3 import SAC

    SAC("MlpPolicy", ManeuverEnv(observe_command=True, observe_mismatch=True), buffer_size=1, device="cpu").save(
        tmp_path / "command.zip"
    )
    assert check_agent_zip(tmp_path / "command.zip") == "sac"
    wider = gym.wrappers.TransformObservation(
        ManeuverEnv(), lambda o: np.append(o, 0.0), gym.spaces.Box(-10.0, 10.0, (OBS_DIM + 1,), np.float32)
    )
    SAC("MlpPolicy", wider, buffer_size=1, device="cpu").save(tmp_path / "wider.zip")
    with pytest.raises(CLIError, match=r"its observation has shape \[37\]"):
        check_agent_zip(tmp_path / "wider.zip")
