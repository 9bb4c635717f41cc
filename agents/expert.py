"""The inversion controller as an SB3-style policy (the expert and the baseline)."""

from __future__ import annotations

import numpy as np

from inversion_gym.envs import kernel as K

__all__ = ["InversionExpert"]

_UINV = slice(26, 29)  # observation entries: inversion command / position limits (see ManeuverEnv's card)


class InversionExpert:
    """``predict(obs, state=None, episode_start=None, deterministic=True) -> (actions, state)``.

    In residual mode the expert adds nothing: zero residuals, so the env flies the inversion law. In
    direct mode it returns the surfaces the inversion commands, read from the observation (entries
    26-28 hold them divided by the position limits), clipped to [-1, 1]. Works on one observation (36,)
    or a batch (N, 36), so it serves SB3's ``evaluate_policy`` and behaviour cloning alike.
    """

    def __init__(self, action_mode: str = "residual"):
        if action_mode not in ("residual", "direct"):
            raise ValueError(f"unknown action_mode {action_mode!r}; valid choices are ['residual', 'direct']")
        self.action_mode = action_mode

    @classmethod
    def for_env(cls, env) -> InversionExpert:
        """The expert matching an env, vector env or SB3 adapter of this package."""
        inner = getattr(env, "venv", env)
        inner = getattr(inner, "unwrapped", inner)
        inner = getattr(inner, "venv", inner)
        return cls(inner.config.action_mode)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        if obs.shape[-1] != K.OBS_DIM:
            raise ValueError(f"observation must end in {K.OBS_DIM} entries, got shape {obs.shape}")
        if self.action_mode == "residual":
            return np.zeros(obs.shape[:-1] + (3,), np.float32), state
        return np.clip(obs[..., _UINV], -1.0, 1.0).astype(np.float32), state
