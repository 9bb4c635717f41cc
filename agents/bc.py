"""Behaviour cloning from the inversion expert (pretraining an SB3 policy by regression)."""

from __future__ import annotations

import numpy as np
import torch

from .residual import actor_modules

__all__ = ["collect_expert_data", "behaviour_clone"]


def collect_expert_data(venv, expert, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Observations and expert actions from running the expert on an SB3 VecEnv."""
    obs = venv.reset()
    xs, ys = [], []
    while sum(len(x) for x in xs) < n_samples:
        act, _ = expert.predict(obs)
        xs.append(obs.copy())
        ys.append(act.copy())
        obs, _, _, _ = venv.step(act)
    return np.concatenate(xs)[:n_samples], np.concatenate(ys)[:n_samples]


def _policy_action(model, obs: torch.Tensor) -> torch.Tensor:
    return model.policy._predict(obs, deterministic=True)


def behaviour_clone(model, observations: np.ndarray, actions: np.ndarray, epochs: int = 20,
                    batch_size: int = 256, learning_rate: float = 1e-3, seed: int = 0) -> list[float]:  # fmt: skip
    """Fit the policy's deterministic action to the expert's (MSE); returns the loss per epoch."""
    params = [p for m in actor_modules(model) for p in m.parameters()]
    opt = torch.optim.Adam(params, lr=learning_rate)
    obs_t = torch.as_tensor(observations, dtype=torch.float32, device=model.device)
    act_t = torch.as_tensor(actions, dtype=torch.float32, device=model.device)
    gen = torch.Generator().manual_seed(seed)
    model.policy.set_training_mode(True)
    losses = []
    for _ in range(epochs):
        perm = torch.randperm(len(obs_t), generator=gen)
        total = 0.0
        for start in range(0, len(perm), batch_size):
            idx = perm[start:start + batch_size]
            loss = torch.nn.functional.mse_loss(_policy_action(model, obs_t[idx]), act_t[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / len(perm))
    model.policy.set_training_mode(False)
    if hasattr(model, "actor_target"):
        model.actor_target.load_state_dict(model.actor.state_dict())
    return losses
