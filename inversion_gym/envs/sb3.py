"""Adapter from the native batched env to Stable-Baselines3's ``VecEnv`` interface.

SB3 does not take gymnasium ``VectorEnv``s. ``SB3VecEnv`` wraps a ``ManeuverVectorEnv`` in ``SameStep``
autoreset mode and speaks SB3's protocol: ``dones = terminated | truncated``, a list of info dicts with
``terminal_observation`` and ``TimeLimit.truncated`` for the sub-envs that ended.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .vector import ManeuverVectorEnv

__all__ = ["SB3VecEnv", "ConcatVecEnv", "make_sb3_vec_env", "make_sb3_concat_env"]

_INFO_KEYS = ("termination", "rms_error_deg", "nmae")


class SB3VecEnv(VecEnv):
    """SB3 view of a ``ManeuverVectorEnv`` (which must use ``autoreset_mode="SameStep"``).

    ``reset_seed``: if given, every ``reset()`` reseeds the sub-envs with it, so that each evaluation
    (SB3's ``EvalCallback`` resets before each) flies the same held-out draws.
    """

    def __init__(self, venv: ManeuverVectorEnv, reset_seed: int | None = None):
        if venv.metadata["autoreset_mode"] != AutoresetMode.SAME_STEP:
            raise ValueError("SB3VecEnv needs a ManeuverVectorEnv with autoreset_mode='SameStep'")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None
        self.reset_seed = reset_seed

    def reset(self) -> np.ndarray:
        """Reset every sub-env, with the seeds of ``seed()`` (else ``reset_seed``) and the options of
        ``set_options()`` (one mapping for all sub-envs: the batched env takes one), both used once."""
        seeds = self._seeds if any(s is not None for s in self._seeds) else self.reset_seed
        options = self._options[0] if self._options else {}
        if any(o != options for o in self._options):
            raise ValueError("SB3VecEnv.set_options: every sub-env must get the same options")
        obs, _ = self.venv.reset(seed=seeds, options=options or None)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            final = info["final_info"]
            infos[i] = {key: final[key][i] for key in _INFO_KEYS}
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices

    def get_attr(self, attr_name: str, indices=None) -> list:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self):
        return [None for _ in range(self.num_envs)]


def make_sb3_vec_env(
    env_id: str = "InversionGym/Maneuver-v0",
    n_envs: int = 1,
    seed: int | None = None,
    reset_seed: int | None = None,
    **env_kwargs,
) -> SB3VecEnv:
    """An ``SB3VecEnv`` over ``n_envs`` batched envs of a registered id (kwargs as for ``gym.make``);
    ``seed`` seeds the first reset, ``reset_seed`` every reset."""
    import gymnasium as gym

    if not (isinstance(env_id, str) and env_id.startswith("InversionGym/") and env_id in gym.registry):
        ours = sorted(e for e in gym.registry if e.startswith("InversionGym/"))
        raise ValueError(f"env_id {env_id!r} is not an inversion_gym env; its ids are {ours}")
    spec = gym.spec(env_id)
    kwargs = {**spec.kwargs, **env_kwargs}
    venv = ManeuverVectorEnv(num_envs=n_envs, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    env = SB3VecEnv(venv, reset_seed=reset_seed)
    if seed is not None:
        env.seed(seed)
    return env


class ConcatVecEnv(VecEnv):
    """``SB3VecEnv``s of one interface side by side as one ``VecEnv``: sub-env ``offset_k + i`` is part k's
    sub-env i. A run trained across conditions (each part its own turbulence, sensors or fault) steps them
    all at once. ``venv`` is the first part's batched env (its config is every part's interface)."""

    def __init__(self, parts: list[SB3VecEnv]):
        if not parts:
            raise ValueError("ConcatVecEnv needs at least one part")
        first = parts[0]
        for k, part in enumerate(parts[1:], 1):
            if part.observation_space != first.observation_space or part.action_space != first.action_space:
                raise ValueError(
                    f"ConcatVecEnv: part {k}'s spaces ({part.observation_space}, {part.action_space}) differ from "
                    f"part 0's ({first.observation_space}, {first.action_space})"
                )
        self.parts = list(parts)
        self.offsets = np.cumsum([0] + [p.num_envs for p in parts])
        self.venv = first.venv
        super().__init__(int(self.offsets[-1]), first.observation_space, first.action_space)
        self._actions = None

    def seed(self, seed: int | None = None):
        """Part k's sub-envs take seeds ``seed + offset_k + i`` (SB3's ``seed + index``)."""
        return [
            s for k, p in enumerate(self.parts) for s in p.seed(None if seed is None else seed + int(self.offsets[k]))
        ]

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        for k, part in enumerate(self.parts):
            part.set_options(
                options if not isinstance(options, list) else options[self.offsets[k] : self.offsets[k + 1]]
            )

    def reset(self) -> np.ndarray:
        return np.concatenate([p.reset() for p in self.parts])

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, dones, infos = [], [], [], []
        for k, part in enumerate(self.parts):
            part.step_async(self._actions[self.offsets[k] : self.offsets[k + 1]])
            o, r, d, i = part.step_wait()
            obs.append(o), rewards.append(r), dones.append(d), infos.extend(i)
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones), infos

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def _part_indices(self, indices):
        idx = range(self.num_envs) if indices is None else [indices] if isinstance(indices, int) else indices
        return [int(np.searchsorted(self.offsets, i, side="right") - 1) for i in idx]

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.parts[k].venv, attr_name) for k in self._part_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        for k in set(self._part_indices(indices)):
            self.parts[k].set_attr(attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        return [
            getattr(self.parts[k].venv, method_name)(*method_args, **method_kwargs) for k in self._part_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._part_indices(indices)]

    def get_images(self):
        return [None for _ in range(self.num_envs)]


def make_sb3_concat_env(env_id: str, parts: list[tuple[int, dict]], seed: int | None = None) -> ConcatVecEnv:
    """A ``ConcatVecEnv`` of ``make_sb3_vec_env(env_id, n, **kwargs)`` for each ``(n, kwargs)`` of ``parts``;
    ``seed`` seeds the first reset (part k's sub-env i with ``seed + offset_k + i``)."""
    env = ConcatVecEnv([make_sb3_vec_env(env_id, n_envs=n, **kwargs) for n, kwargs in parts])
    if seed is not None:
        env.seed(seed)
    return env
