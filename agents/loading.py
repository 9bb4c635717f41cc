"""Loading saved agents: the model and the env it was trained on, and a saved agent as an expert.

SB3 model files contain pickled data: load only files you trust. ``load_agent`` loads only the path it is
given.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from .errors import CLIError
from .expert import EXPERTS, IncrementalExpert, InversionExpert
from .residual import ALGOS
from .zips import LOADS_AS, META_KEY, check_agent_zip

__all__ = ["load_agent", "load", "make_hint", "AgentExpert", "is_saved_agent", "make_expert"]


def load_agent(path: str | Path, env=None, training: bool = False, **kwargs):
    """(model, meta) from a saved zip; ``meta`` holds the env id and kwargs it was trained with. Unless
    ``training``, the model is loaded to fly: an off-policy model's replay buffer gets room for one transition
    instead of its recorded size (hundreds of MB, seconds to allocate, for nothing a prediction uses)."""
    algo = check_agent_zip(path)
    if not training:
        kwargs["custom_objects"] = {"buffer_size": 1, **(kwargs.get("custom_objects") or {})}
    try:
        model = ALGOS[LOADS_AS[algo]].load(str(path), env=env, device="cpu", **kwargs)
    except Exception as exc:  # a damaged archive member, a pickle that does not load, ...
        raise CLIError(f"cannot load model {path}: {type(exc).__name__}: {exc}") from None
    meta = getattr(model, META_KEY, None) or {"algo": algo, "env_id": None, "env_kwargs": {}}
    return model, meta


def load(path: str | Path, render_mode: str | None = None, **env_overrides):
    """(agent, env): a saved agent, loaded to fly (``load_agent``), and a fresh env with the settings it was
    trained with (its zip records the env id and arguments; ``env_overrides`` replace some of them). Only load
    files you trust."""
    model, meta = load_agent(path)
    env_id = meta.get("env_id") or "InversionGym/Maneuver-v0"
    kwargs = {**(meta.get("env_kwargs") or {}), **env_overrides}
    try:
        env = gym.make(env_id, render_mode=render_mode, **kwargs)
    except ValueError as exc:
        raise CLIError(f"cannot make the env of {path}: {exc}") from None
    if env.observation_space.shape != model.observation_space.shape:
        env.close()
        raise CLIError(
            f"{path} observes {model.observation_space.shape[0]} entries, the env with {env_overrides} gives "
            f"{env.observation_space.shape[0]}; fly it on {make_hint(meta)}"
        )
    return model, env


def make_hint(meta: dict) -> str:
    """The call that makes a saved agent's env: ``gym.make`` of its recorded id (whose settings are the
    training env's for the shipped agents), with its recorded kwargs where the id lacks them."""
    env_id = meta.get("env_id") or "InversionGym/Maneuver-v0"
    spec = gym.spec(env_id).kwargs if env_id in gym.registry else {}
    missing = {k: v for k, v in (meta.get("env_kwargs") or {}).items() if spec.get(k, object()) != v}
    args = "".join(f", {k}={v!r}" for k, v in missing.items())
    return f"gym.make({env_id!r}{args})"


class AgentExpert:
    """A saved agent (an SB3 zip of this package) as an expert: its deterministic action. Used to start a
    new run from an agent trained on another profile: ``train.py`` copies its actor (an exact clone) and
    the ``ExpertAnchor`` keeps the new actor near it. SB3 zips hold pickled data: load only files you trust.
    """

    def __init__(self, path, obs_dim: int | None = None):
        self.path = str(path)
        self.model, self.meta = load_agent(path)
        shape = self.model.observation_space.shape
        if obs_dim is not None and shape != (obs_dim,):
            raise ValueError(
                f"expert {self.path} observes {shape[0]} entries, the env gives {obs_dim}; its env is "
                f"{make_hint(self.meta)}"
            )

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.model.predict(np.asarray(observation, np.float32), deterministic=True)[0], state


def is_saved_agent(name) -> bool:
    """Does the expert name ``name`` give a saved agent's zip (``AgentExpert``) rather than one of ``EXPERTS``?"""
    return str(name).endswith(".zip")


def make_expert(name: str, config):
    """The expert ``name`` for an env of ``config`` (an ``EnvConfig``): one of ``EXPERTS``, or the path of a
    saved agent's zip (``AgentExpert``)."""
    if is_saved_agent(name):
        return AgentExpert(name, config.obs_dim)
    if name == "inversion":
        return InversionExpert(config.action_mode)
    if name == "incremental":
        if config.action_mode != "residual" or not config.observe_mismatch:
            raise ValueError("the incremental expert needs action_mode='residual' and observe_mismatch=True")
        return IncrementalExpert(config.residual_scale_deg, config.design_condition)
    raise ValueError(f"unknown expert {name!r}; valid choices are {list(EXPERTS)} or an agent's .zip")
