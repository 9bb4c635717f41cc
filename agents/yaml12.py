"""YAML 1.2 for the project's files and ``k:v`` flags: PyYAML's safe loader with the core schema's scalars."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from .errors import CLIError

__all__ = ["Yaml12Loader", "yaml_load", "parse_kv", "load_yml"]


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
