"""Residual policy learning (Silver et al. 2018) through SB3's own extension points.

* ``zero_init_actor(model)``: the actor's last layer starts at zero, so the untrained agent's
  deterministic action is exactly 0 and the env flies the inversion baseline;
* ``ActorWarmup(steps)``: a callback that holds the actor still while the critic warms up;
* the total command is clipped to the surface limits by the env (``clip_command=True`` or the
  realistic actuators).
"""

from __future__ import annotations

import copy

import stable_baselines3
import torch
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from .files import AtomicSaves
from .zips import ALGO_CLASSES

__all__ = ["ALGOS", "actor_modules", "zero_init_actor", "ActorWarmup"]

#: SB3's algorithms, with saves that are never left half-written (``checkpoints.AtomicSaves``); their
#: zips are SB3's own and load with SB3's classes as well.
ALGOS: dict[str, type[BaseAlgorithm]] = {
    name: type(cls, (AtomicSaves, getattr(stable_baselines3, cls)), {"__module__": __name__})
    for name, cls in ALGO_CLASSES.items()
}


def _last_linear(module: torch.nn.Module) -> torch.nn.Linear:
    layers = [m for m in module.modules() if isinstance(m, torch.nn.Linear)]
    if not layers:
        raise ValueError(f"no Linear layer in {type(module).__name__}")
    return layers[-1]


def actor_modules(model: BaseAlgorithm) -> list[torch.nn.Module]:
    """The modules that make the policy's action (not the critic)."""
    if isinstance(model, (SAC, TD3)):
        return [model.actor]
    if isinstance(model, PPO):
        pol = model.policy
        return [pol.mlp_extractor.policy_net, pol.action_net]
    raise ValueError(f"unsupported algorithm {type(model).__name__}; supported: {sorted(ALGOS)}")


def _action_layer(model: BaseAlgorithm) -> torch.nn.Linear:
    if isinstance(model, SAC):
        return model.actor.mu
    if isinstance(model, TD3):
        return _last_linear(model.actor.mu)
    if isinstance(model, PPO):
        return model.policy.action_net
    raise ValueError(f"unsupported algorithm {type(model).__name__}; supported: {sorted(ALGOS)}")


def zero_init_actor(model: BaseAlgorithm, initial_log_std: float | None = None) -> BaseAlgorithm:
    """Zero the weights and bias of the layer that produces the action mean (in place).

    ``initial_log_std`` (SAC): also start the state-dependent log std at this constant, so that early
    exploration stays close to the baseline (PPO takes ``log_std_init`` in policy_kwargs).
    """
    layer = _action_layer(model)
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()
        if initial_log_std is not None and isinstance(model, SAC):
            model.actor.log_std.weight.zero_()
            model.actor.log_std.bias.fill_(float(initial_log_std))
    if isinstance(model, TD3):
        model.actor_target.load_state_dict(model.actor.state_dict())
    return model


class ActorWarmup(BaseCallback):
    """Hold the actor still for the first ``steps`` environment steps (critic warm-up).

    SB3 trains between rollouts; this callback restores the actor's weights at the start of every
    rollout until the warm-up is over, and then clears the actor optimiser's moments so that the
    actor starts learning from a fresh optimiser state against the warmed-up critic.
    """

    def __init__(self, steps: int, verbose: int = 0):
        super().__init__(verbose)
        self.steps = int(steps)
        self._saved: list[dict] | None = None
        self.done = False

    def _on_training_start(self) -> None:
        if self.model.num_timesteps >= self.steps:
            self.done = True
            return
        self._saved = [copy.deepcopy(m.state_dict()) for m in actor_modules(self.model)]

    def _restore(self) -> None:
        for module, state in zip(actor_modules(self.model), self._saved, strict=False):
            module.load_state_dict(state)
        if isinstance(self.model, TD3):
            self.model.actor_target.load_state_dict(self.model.actor.state_dict())

    def _hold(self) -> None:
        if self.done or self._saved is None:
            return
        self._restore()
        if self.model.num_timesteps >= self.steps:
            self.done = True
            opt = getattr(self.model.actor, "optimizer", None) if hasattr(self.model, "actor") else None
            if opt is not None:
                opt.state.clear()
            if self.verbose:
                print(f"actor warm-up over at {self.model.num_timesteps} steps")

    def _on_rollout_start(self) -> None:
        self._hold()

    def _on_training_end(self) -> None:
        self._hold()

    def _on_step(self) -> bool:
        return True
