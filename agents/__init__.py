"""Agents: the inversion expert and the incremental expert, residual SB3 learning, the MPC teacher, the
held-out suite and the benchmark. ``load`` needs the ``train`` extra (Stable-Baselines3 and torch); the
experts need only the core install."""

from importlib import resources
from pathlib import Path

from .expert import IncrementalExpert, InversionExpert


def pretrained(name: str) -> Path:
    """The path of the shipped agent ``name`` (a zip's stem in ``agents/pretrained``), wherever the package is
    installed."""
    folder = Path(str(resources.files("inversion_gym.agents").joinpath("pretrained")))
    path = folder / f"{name}.zip"
    if not path.is_file():
        shipped = sorted(p.stem for p in folder.glob("*.zip"))
        raise FileNotFoundError(f"no shipped agent {name!r}; the shipped agents are {shipped}")
    return path


def load(path, render_mode=None, **env_overrides):
    """(agent, env): a saved agent and a fresh env with the settings it was trained with (see
    ``agents.loading.load``; SB3 zips hold pickled data, so load only files you trust)."""
    try:  # SB3 and torch are the train extra's: imported only when an agent is loaded
        from .loading import load as _load
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(
            f"loading an agent needs Stable-Baselines3 and torch ({exc}); pip install -e '.[train]'"
        ) from None
    return _load(path, render_mode=render_mode, **env_overrides)


__all__ = ["InversionExpert", "IncrementalExpert", "load", "pretrained"]
