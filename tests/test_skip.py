"""agents.skip: the law-skip actor flies its own output as the surface command, and SAC's log-probability
follows the affine change of variables."""

import math

import numpy as np
import pytest
import torch
from inversion_gym.agents.skip import LawSkipActor, LawSkipSACPolicy
from stable_baselines3 import SAC

from inversion_gym.envs import ManeuverEnv
from inversion_gym.envs.config import EnvConfig
from inversion_gym.envs.layout import OBS

U_INV = OBS["u_inv"]

LIMITS_DEG = np.asarray(EnvConfig().position_limits_deg)
KWARGS = {
    "saturation": "anti_windup+governor",
    "actuators": "ideal",
    "uncertainty": "uniform",
    "clip_command": True,
    "clip_inversion": True,
    "residual_scale_deg": [2 * v for v in LIMITS_DEG],
}


def _model(env, seed=0):
    model = SAC(LawSkipSACPolicy, env, seed=seed, device="cpu", buffer_size=1, policy_kwargs={"net_arch": [32]})
    with torch.no_grad():  # a large random output layer, so that d reaches the saturated range too
        model.actor.mu.weight.normal_(0.0, 2.0)
    return model


def test_the_surface_command_is_the_actors_output():
    """With ideal actuators the surfaces the env applies are tanh(mu) times the limits, whatever the law
    commands: the env's residual arithmetic (the compiled kernel) undoes the skip."""
    env = ManeuverEnv(**KWARGS)
    model = _model(env)
    assert isinstance(model.actor, LawSkipActor)
    obs, _ = env.reset(seed=950_003)
    saturated = 0
    for _ in range(200):
        with torch.no_grad():
            mean, _, _ = model.actor.get_action_dist_params(torch.as_tensor(obs[None]))
        d = np.tanh(mean.numpy()[0].astype(float))
        action = model.predict(obs, deterministic=True)[0]
        saturated += bool(np.any(np.abs(obs[U_INV]) > 1.0))
        obs, _, terminated, truncated, info = env.step(action)
        np.testing.assert_allclose(np.degrees(info["u_applied"]), d * LIMITS_DEG, atol=1e-4)
        if terminated or truncated:
            break
    assert saturated > 0  # the law's command left the limits, so the skip's clip was exercised


def test_the_log_probability_shifts_by_the_gain():
    """The same weights in SB3's own actor: the law-skip actor's sample is gain x (d - clip(law)) and its
    log-probability SB3's less sum(log gain)."""
    env = ManeuverEnv(**KWARGS)
    gain = (0.5, 0.25, 0.5)
    model = SAC(
        LawSkipSACPolicy, env, seed=1, device="cpu", buffer_size=1, policy_kwargs={"net_arch": [32], "skip_gain": gain}
    )
    plain = SAC("MlpPolicy", env, seed=1, device="cpu", buffer_size=1, policy_kwargs={"net_arch": [32]})
    plain.actor.load_state_dict(model.actor.state_dict())
    obs = torch.as_tensor(np.stack([env.reset(seed=s)[0] for s in range(8)]))
    obs[:, U_INV] = torch.linspace(-3.0, 3.0, 24).reshape(8, 3)  # some law commands beyond the limits
    torch.manual_seed(5)
    a, logp = model.actor.action_log_prob(obs)
    torch.manual_seed(5)
    d, logp_plain = plain.actor.action_log_prob(obs)
    law = torch.clamp(obs[:, U_INV], -1.0, 1.0)
    torch.testing.assert_close(a, torch.tensor(gain) * (d - law))
    torch.testing.assert_close(logp, logp_plain - sum(math.log(g) for g in gain))


def test_a_saved_student_loads_with_its_gain(tmp_path):
    env = ManeuverEnv(**KWARGS)
    model = SAC(
        LawSkipSACPolicy, env, seed=2, device="cpu", buffer_size=1, policy_kwargs={"skip_gain": (0.5, 0.4, 0.3)}
    )
    model.save(tmp_path / "s.zip")
    loaded = SAC.load(tmp_path / "s.zip", device="cpu")
    assert isinstance(loaded.actor, LawSkipActor) and loaded.actor.skip_gain == (0.5, 0.4, 0.3)
    obs, _ = env.reset(seed=3)
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("gain", [(0.0, 0.5, 0.5), (0.5, -1.0, 0.5)])
def test_a_gain_that_is_not_positive_is_refused(gain):
    with pytest.raises(ValueError, match="skip_gain"):
        SAC(LawSkipSACPolicy, ManeuverEnv(**KWARGS), device="cpu", buffer_size=1, policy_kwargs={"skip_gain": gain})
