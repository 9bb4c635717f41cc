"""What a saved agent's zip says of itself, read without unpickling anything: its algorithm, its env, its
interface. SB3 zips hold pickled data; nothing here loads it (``agents.loading`` does, for named paths only).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

from inversion_gym.envs.config import OBS_WIDTHS

from .errors import CLIError

__all__ = [
    "ALGO_CLASSES",
    "ALGO_NAMES",
    "GATED_ALGO",
    "LOADS_AS",
    "META_KEY",
    "zip_data",
    "algo_of",
    "env_id_of",
    "check_agent_zip",
]

#: The algorithms, by their CLI names: the Stable-Baselines3 class of each (``residual.ALGOS`` imports them;
#: importing SB3 pulls in torch, so this module names them only).
ALGO_CLASSES = {"sac": "SAC", "td3": "TD3", "ppo": "PPO"}
ALGO_NAMES = tuple(ALGO_CLASSES)
#: The gated composite (``agents.gated``: a SAC model whose policy holds two actors), made by
#: ``train.py --algo gated``; its zips load as SAC.
GATED_ALGO = "gated"
#: The algorithm each saved zip's record may name, and the one it loads as.
LOADS_AS = {**{name: name for name in ALGO_NAMES}, GATED_ALGO: "sac"}

#: Attribute saved with each model: {"algo", "env_id", "env_kwargs"}.
META_KEY = "inversion_gym_meta"


def zip_data(path: str | Path) -> dict:
    """The ``data`` record of a saved SB3 zip (JSON: read without unpickling anything)."""
    path = Path(path)
    if not path.is_file():
        raise CLIError(f"model file not found: {path}")
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
        raise CLIError(f"corrupt model file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise CLIError(f"corrupt model file {path}: its data record is a {type(data).__name__}, not a mapping")
    return data


def _space_shape(data: dict, key: str) -> list | None:
    try:
        shape = data[key]["_shape"]
        return (
            list(shape)
            if isinstance(shape, list)
            else json.loads(str(shape).replace("(", "[").replace(",)", "]").replace(")", "]"))
        )
    except (KeyError, TypeError, json.JSONDecodeError):
        return None


def algo_of(path: str | Path) -> str:
    """The algorithm a saved SB3 zip was trained with, read from its ``data`` record (no unpickling)."""
    data = zip_data(path)
    meta = data.get(META_KEY)
    if isinstance(meta, dict) and meta.get("algo") in LOADS_AS:
        return meta["algo"]
    policy = data.get("policy_class")
    module = str(policy.get("__module__", "")) if isinstance(policy, dict) else ""
    if ".td3." in module and data.get("policy_delay") == 1 and data.get("target_noise_clip") == 0.0:
        raise CLIError(f"{path} is a DDPG model; supported algorithms are {list(ALGO_NAMES)}")
    for name in ALGO_NAMES:
        if f".{name}." in module:
            return name
    if module.endswith("common.policies") and "clip_range" in data:  # PPO uses the shared ActorCriticPolicy
        return "ppo"
    raise CLIError(f"cannot tell the algorithm of {path} (policy module {module!r})")


def env_id_of(path: str | Path) -> str | None:
    """The env id a zip saved by train.py was trained on (None for a zip without that record)."""
    meta = zip_data(path).get(META_KEY)
    return meta.get("env_id") if isinstance(meta, dict) else None


def check_agent_zip(path: str | Path) -> str:
    """The algorithm of a zip that is an inversion_gym agent: three actions, an observation as wide as an
    env's (``OBS_WIDTHS``), an inversion_gym env id if it names one; a one-line CLIError otherwise."""
    algo = algo_of(path)
    data = zip_data(path)
    action, obs = _space_shape(data, "action_space"), _space_shape(data, "observation_space")
    if action != [3]:
        raise CLIError(f"{path} is not an inversion_gym agent: its action space has shape {action} (expected [3])")
    if obs is None or len(obs) != 1 or obs[0] not in OBS_WIDTHS:
        raise CLIError(
            f"{path} is not an inversion_gym agent: its observation has shape {obs} (expected one of "
            f"{[[w] for w in OBS_WIDTHS]})"
        )
    env_id = env_id_of(path)
    if env_id is not None and not str(env_id).startswith("InversionGym/"):
        raise CLIError(f"{path} was trained on {env_id!r}, not an inversion_gym env")
    return algo
