"""Safe parsing of ``k:v`` pairs and yml files, and loading of saved agents.

SB3 model files contain pickled data: load only files you trust. ``load_agent`` loads only the path it
is given.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from inversion_gym.envs.config import OBS_WIDTHS

__all__ = [
    "CLIError",
    "parse_kv",
    "load_yml",
    "algo_of",
    "env_id_of",
    "check_agent_zip",
    "load_agent",
    "load",
    "output_file",
    "output_dir",
    "write_text_atomic",
    "META_KEY",
    "ALGO_NAMES",
]

#: The algorithms, by their CLI names: the Stable-Baselines3 class of each (``residual.ALGOS`` imports them;
#: importing SB3 pulls in torch, so this module names them only).
ALGO_CLASSES = {"sac": "SAC", "td3": "TD3", "ppo": "PPO"}
ALGO_NAMES = tuple(ALGO_CLASSES)

#: Attribute saved with each model: {"algo", "env_id", "env_kwargs"}.
META_KEY = "inversion_gym_meta"


class CLIError(Exception):
    """A user error: the CLIs print it as one line on stderr and exit with code 2."""


def _writable_ancestor(path: Path, flag: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable folder (missing ones are made later)."""
    ancestor = next(a for a in (path.parent, *path.parent.parents) if a.exists())
    if not ancestor.is_dir():
        raise CLIError(f"{flag}: {ancestor} is a file, so {path} cannot be written")
    if not os.access(ancestor, os.W_OK):
        raise CLIError(f"{flag}: {ancestor} is not writable")


def output_file(path: str | Path, flag: str) -> Path:
    """Check, before any work, that a file can be written at ``path`` (given with the CLI flag ``flag``)."""
    path = Path(path)
    if path.is_dir():
        raise CLIError(f"{flag}: {path} is a folder; give a file path")
    _writable_ancestor(path, flag)
    return path


def output_dir(path: str | Path, flag: str) -> Path:
    """Check, before any work, that ``path`` is or can become a writable folder."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise CLIError(f"{flag}: {path} is a file; give a folder")
    if path.is_dir():
        if not os.access(path, os.W_OK):
            raise CLIError(f"{flag}: {path} is not writable")
    else:
        _writable_ancestor(path, flag)
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, then rename it over ``path``: an interrupted or
    failed write never leaves a truncated file under the real name."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the mode a plain open() would
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's core schema for plain scalars: ``3e-4`` is a float, ``010`` is
    10, ``1:30`` and ``yes`` are strings (PyYAML implements YAML 1.1: a string, 8, 90 and True)."""


_YAML11_TAGS = {f"tag:yaml.org,2002:{t}" for t in ("bool", "int", "float")}
Yaml12Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag not in _YAML11_TAGS]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}


def _core_int(v: str) -> int:
    return int(v[2:], 8) if v.startswith("0o") else int(v[2:], 16) if v.startswith("0x") else int(v, 10)


def _core_float(v: str) -> float:
    low = v.lower()
    if low.endswith(".inf"):
        return -math.inf if low.startswith("-") else math.inf
    return math.nan if low == ".nan" else float(v)


_CORE = {
    "bool": (r"true|True|TRUE|false|False|FALSE", "tTfF", lambda v: v.lower() == "true"),
    "int": (r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+", "-+0123456789", _core_int),
    "float": (
        r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)",
        "-+0123456789.",
        _core_float,
    ),
}
for _name, (_rx, _first, _make) in _CORE.items():
    _tag = f"tag:yaml.org,2002:{_name}"
    Yaml12Loader.add_implicit_resolver(_tag, re.compile(f"^(?:{_rx})$"), list(_first))
    Yaml12Loader.add_constructor(_tag, lambda loader, node, make=_make: make(loader.construct_scalar(node)))


def yaml_load(text: str):
    """``text`` read as YAML 1.2 (core schema), safely."""
    return yaml.load(text, Loader=Yaml12Loader)


def parse_kv(pairs: Iterable[str] | None, what: str) -> dict[str, Any]:
    """``["k:v", ...]`` to a dict; each value is read as YAML 1.2 (numbers, lists, mappings), never eval'd."""
    out: dict[str, Any] = {}
    for pair in pairs or []:
        key, sep, raw = pair.partition(":")
        if not sep or not key.strip() or not raw.strip():
            raise CLIError(f"{what}: malformed pair {pair!r}, expected key:value")
        try:
            out[key.strip()] = yaml_load(raw)
        except yaml.YAMLError as exc:
            first = str(exc).splitlines()[0]
            raise CLIError(f"{what}: cannot read the value of {key.strip()!r} ({raw!r}): {first}") from None
    return out


def load_yml(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise CLIError(f"yml file not found: {path}")
    try:
        data = yaml_load(path.read_text())
    except yaml.YAMLError as exc:
        raise CLIError(f"invalid yml in {path}: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise CLIError(f"invalid yml in {path}: expected a mapping of env ids, got {type(data).__name__}")
    return data


def _zip_data(path: str | Path) -> dict:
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
    data = _zip_data(path)
    meta = data.get(META_KEY)
    if isinstance(meta, dict) and meta.get("algo") in ALGO_NAMES:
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
    meta = _zip_data(path).get(META_KEY)
    return meta.get("env_id") if isinstance(meta, dict) else None


def check_agent_zip(path: str | Path) -> str:
    """The algorithm of a zip that is an inversion_gym agent: three actions, an observation as wide as an
    env's (``OBS_WIDTHS``), an inversion_gym env id if it names one; a one-line CLIError otherwise."""
    algo = algo_of(path)
    data = _zip_data(path)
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


def load_agent(path: str | Path, env=None, **kwargs):
    """(model, meta) from a saved zip; ``meta`` holds the env id and kwargs it was trained with."""
    from .residual import ALGOS

    algo = check_agent_zip(path)
    try:
        model = ALGOS[algo].load(str(path), env=env, device="cpu", **kwargs)
    except Exception as exc:  # a damaged archive member, a pickle that does not load, ...
        raise CLIError(f"cannot load model {path}: {type(exc).__name__}: {exc}") from None
    meta = getattr(model, META_KEY, None) or {"algo": algo, "env_id": None, "env_kwargs": {}}
    return model, meta


def load(path: str | Path, render_mode: str | None = None, **env_overrides):
    """(agent, env): a saved agent and a fresh env with the settings it was trained with (its zip records
    the env id and arguments; ``env_overrides`` replace some of them). Only load files you trust."""
    import gymnasium as gym

    import inversion_gym  # noqa: F401  (registers the ids)

    model, meta = load_agent(path)
    env_id = meta.get("env_id") or "InversionGym/Maneuver-v0"
    kwargs = {**(meta.get("env_kwargs") or {}), **env_overrides}
    try:
        env = gym.make(env_id, render_mode=render_mode, **kwargs)
    except ValueError as exc:
        raise CLIError(f"cannot make the env of {path}: {exc}") from None
    return model, env
