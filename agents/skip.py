"""A SAC policy whose actor outputs surface commands, flown as a residual on the law: the law skip.

In residual mode (``clip_inversion``) the env flies ``clip(u_inv) + residual_scale * a``. An actor that
imitates or learns a controller which sets the surfaces itself (the MPC of ``agents.mpc``, say)
must then output ``(u - clip(u_inv)) / residual_scale``, which jumps wherever the saturated law's command
jumps. This actor outputs the normalised surface command ``d = tanh(mu) = u / limits`` instead, and the
policy subtracts the law's clipped command, which the observation carries (``u_inv``, divided by the
limits):

    a = skip_gain * (d - clip(u_inv / limits, -1, 1)),    skip_gain = limits / residual_scale.

With a residual scale of twice the limits (``skip_gain`` 0.5) every surface command in the limits is
reachable and ``a`` stays in [-1, 1]. The env is unchanged: the agent is still a residual on the law. The
surface command is exactly ``d`` at the first control step of an agent step; with ``action_repeat`` > 1 the
law's command moves under the held action in the later ones. The map from d to a is affine, so SAC's
log-probability only shifts by ``-sum(log skip_gain)``.

``LawSkipEnsembleSACPolicy`` flies the mean action of several such actors (``members``), for example the
students of successive DAgger iterations (``agents.ensemble``). It is for flying, not for
training: a mean of deterministic actions has no log-probability.
"""

from __future__ import annotations

import math

import torch as th
from stable_baselines3.sac.policies import Actor, SACPolicy
from torch import nn

from inversion_gym.envs.layout import OBS

#: The observation's law-command entries, ``u_inv / limits``.
U_INV = OBS["u_inv"]


def _checked(skip_gain) -> tuple[float, float, float]:
    gain = tuple(float(v) for v in skip_gain)
    if len(gain) != 3 or not all(math.isfinite(g) and g > 0.0 for g in gain):
        raise ValueError(f"skip_gain must be three positive numbers (one per surface), got {skip_gain!r}")
    return gain


class LawSkipActor(Actor):
    """SB3's SAC actor with the law skip of the module docstring (``skip_gain``, one per surface)."""

    def __init__(self, *args, skip_gain=(0.5, 0.5, 0.5), **kwargs):
        super().__init__(*args, **kwargs)
        self.skip_gain = _checked(skip_gain)
        self.register_buffer("_gain", th.tensor(self.skip_gain, dtype=th.float32), persistent=False)

    def _residual(self, obs: th.Tensor, d: th.Tensor) -> th.Tensor:
        law = th.clamp(obs[..., U_INV], -1.0, 1.0)
        return self._gain * (d - law)

    def forward(self, obs, deterministic: bool = False) -> th.Tensor:
        return self._residual(obs, super().forward(obs, deterministic))

    def action_log_prob(self, obs):
        d, log_prob = super().action_log_prob(obs)
        return self._residual(obs, d), log_prob - sum(math.log(g) for g in self.skip_gain)


class LawSkipSACPolicy(SACPolicy):
    """``SACPolicy`` with a ``LawSkipActor``; ``policy_kwargs={"skip_gain": (g_a, g_r, g_e)}``."""

    def __init__(self, *args, skip_gain=(0.5, 0.5, 0.5), **kwargs):
        self.skip_gain = _checked(skip_gain)
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor=None) -> LawSkipActor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return LawSkipActor(**actor_kwargs, skip_gain=self.skip_gain).to(self.device)

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "skip_gain": self.skip_gain}


class LawSkipEnsembleActor(nn.Module):
    """The mean of ``members`` ``LawSkipActor`` s' deterministic actions (the law skip is affine, so this is
    the mean of their surface commands, less the law's)."""

    def __init__(self, members: int, **actor_kwargs):
        super().__init__()
        if isinstance(members, bool) or not isinstance(members, int) or members < 1:
            raise ValueError(f"members must be a positive whole number, got {members!r}")
        self.members = nn.ModuleList(LawSkipActor(**actor_kwargs) for _ in range(members))

    def forward(self, obs, deterministic: bool = True) -> th.Tensor:
        return th.stack([m(obs, deterministic=True) for m in self.members]).mean(dim=0)

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)

    def action_log_prob(self, obs):
        raise NotImplementedError("a LawSkipEnsembleActor flies; it has no log-probability to train with")


class LawSkipEnsembleSACPolicy(LawSkipSACPolicy):
    """``LawSkipSACPolicy`` whose actor is a ``LawSkipEnsembleActor``; ``policy_kwargs={"skip_gain": ...,
    "members": n}``."""

    def __init__(self, *args, members: int = 2, **kwargs):
        self.n_members = members
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor=None) -> LawSkipEnsembleActor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return LawSkipEnsembleActor(self.n_members, **actor_kwargs, skip_gain=self.skip_gain).to(self.device)

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "members": self.n_members}
