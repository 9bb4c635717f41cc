"""The inversion controller as an SB3-style policy (the expert and the baseline)."""

from __future__ import annotations

import numpy as np

from inversion_gym.aircraft import load_condition
from inversion_gym.dynamics import X
from inversion_gym.envs.config import OBS_WIDTHS, SEQUENCE_OBS
from inversion_gym.envs.layout import OBS, OBS_COMMAND_SIZE, OBS_DIM_MISMATCH, OBS_SCALE
from inversion_gym.incremental import incremental_corrections

__all__ = ["InversionExpert", "IncrementalExpert", "EXPERTS"]

_UINV = OBS["u_inv"]  # the inversion command / position limits (see ManeuverEnv's card)
_ALPHA = OBS.state + X.alpha
_MISMATCH = OBS["mismatch"]
_SCALE = OBS_SCALE[0]  # alpha and the mismatch have the same scale in every task


#: The observation widths of the envs with the mismatch (its entries 36-38).
_MISMATCH_WIDTHS = tuple(
    OBS_DIM_MISMATCH + command + sequence for command in (0, OBS_COMMAND_SIZE) for sequence in (0, SEQUENCE_OBS)
)


class InversionExpert:
    """``predict(obs, state=None, episode_start=None, deterministic=True) -> (actions, state)``.

    In residual mode the expert adds nothing: zero residuals, so the env flies the inversion law. In
    direct mode it returns the surfaces the inversion commands, read from the observation (entries
    26-28 hold them divided by the position limits), clipped to [-1, 1]. Works on one observation (36,
    39, or 4 more in a sequence) or a batch of them, so it serves SB3's ``evaluate_policy`` and behaviour
    cloning alike.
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
        if obs.shape[-1] not in OBS_WIDTHS:
            raise ValueError(f"observation must end in one of {OBS_WIDTHS} entries, got shape {obs.shape}")
        if self.action_mode == "residual":
            return np.zeros(obs.shape[:-1] + (3,), np.float32), state
        return np.clip(obs[..., _UINV], -1.0, 1.0).astype(np.float32), state


class IncrementalExpert:
    """A model-mismatch canceller in the style of incremental nonlinear dynamic inversion (INDI;
    Sieberling, Chu and Mulder 2010): the residual ``-B_d(alpha)^-1 (omega_dot_measured -
    omega_dot_model)``, with B_d the (p, q, r) rows of Eq. (1)'s input matrix of the design model.

    The inversion law of Eqs. (6) / (31) assumes the design model's angular accelerations; the env's
    ``observe_mismatch`` entries 36-38 give how far the aircraft's differ (rad/s^2, at the measured state
    and surface positions). Adding ``du = -B_d^-1 * mismatch`` to the command cancels that difference
    to first order (it converges over the steps while ``|B_d^-1 (B - B_d)| < 1``). On the nominal aircraft
    the mismatch is zero and so is the action. Used as a teacher for behaviour cloning a residual agent
    (``agents.bc``), and as a reference point in the suite; it is not the paper's controller.

    ``residual_scale_deg``: the env's, to turn the correction into an action in [-1, 1] (clipped).
    """

    def __init__(self, residual_scale_deg, design_condition: str = "I"):
        self.scale = np.radians(np.asarray(residual_scale_deg, dtype=float).reshape(3))
        self._p = load_condition(design_condition).design_model().array

    def correction(self, obs: np.ndarray) -> np.ndarray:
        """The surface correction (rad), shape (N, 3), from observations (N, 39), each entry within the
        residual scale (``inversion_gym.incremental``, the env's ``incremental_deg`` law)."""
        alpha = obs[:, _ALPHA].astype(float) * _SCALE[_ALPHA]  # B(x) depends on alpha alone
        mismatch = obs[:, _MISMATCH].astype(float) * _SCALE[_MISMATCH]
        return incremental_corrections(alpha, mismatch, self._p, self.scale)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        if obs.shape[-1] not in _MISMATCH_WIDTHS:
            raise ValueError(
                f"IncrementalExpert needs the env's observe_mismatch=True (observations of {_MISMATCH_WIDTHS} "
                f"entries), got shape {obs.shape}"
            )
        flat = obs.reshape(-1, obs.shape[-1])
        act = np.clip(self.correction(flat) / self.scale, -1.0, 1.0).astype(np.float32)
        return act.reshape(obs.shape[:-1] + (3,)), state


#: The experts by name (``agents.loading.make_expert`` also takes a saved agent's zip).
EXPERTS = ("inversion", "incremental")
