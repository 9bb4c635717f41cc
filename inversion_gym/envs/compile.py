"""The background compile of a fresh install: ``python -m inversion_gym.envs.compile`` compiles the single
env's kernels (``kernel.TIERED``) into numba's cache, the signatures the env calls them with. A
``ManeuverEnv`` whose kernels are not cached starts it and flies interpreted until it ends (``jit.Tiered``).
Processes that start it together compile once: each waits for the lock the first one holds, then finds
the kernels cached."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

from ..jit import BACKGROUND_ENV, cache_path, is_cold
from . import kernel
from .batch import EpisodeBatch
from .config import EnvConfig, draw_episode
from .layout import OUT, W
from .sequence import switch_row

__all__ = ["compile_single_env", "main"]


def compile_single_env() -> None:
    """Call every kernel of ``kernel.TIERED`` once, compiled, with the argument types the env passes."""
    for sequence in (None, "random"):
        cfg = EnvConfig.from_kwargs(**({} if sequence is None else {"sequence": sequence}))
        batch = EpisodeBatch(cfg, 1)
        ep = draw_episode(cfg, np.random.default_rng(0), None)
        batch.load(0, ep)
        obs = np.zeros((1, cfg.kernel_obs_dim), np.float32)
        out, rows, status = np.zeros((1, OUT.size)), np.zeros(1, np.int64), np.zeros(1, np.int64)
        kernel.reset_rows(batch.S, batch.C, batch.G, obs, out, rows, status)
        for dtype in (np.float32, np.float64):  # gymnasium's samples and SB3's actions; lists become float64
            kernel.step_single(batch.S[0], batch.C[0], batch.G, np.zeros(3, dtype), obs[0], out[0], np.empty(W.size))
        if sequence is not None:  # a switch: the kernels it calls from Python, then the resample
            half = 0.5 * cfg.control_dt / cfg.substeps
            switch_row(batch.S[0], batch.C[0], batch.G, ep.phases[1], half)
            kernel.resample_rows(batch.S, batch.C, batch.G, obs, out, rows, status)
    missing = [name for name, tiered in kernel.TIERED.items() if not tiered.dispatcher.overloads]
    if missing:
        raise RuntimeError(f"the background compile left {missing} uncompiled")


def _lock_path() -> Path:
    cache = cache_path(kernel.step_single, None)
    folder = Path(cache) if cache and os.access(cache, os.W_OK) else Path(tempfile.gettempdir())
    return folder / "inversion_gym-compile.lock"


@contextlib.contextmanager
def _one_at_a_time():
    try:
        import fcntl
    except ImportError:  # no flock here: each process compiles for itself
        yield
        return
    with open(_lock_path(), "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def main() -> int:
    os.environ[BACKGROUND_ENV] = "0"  # compiled here, never interpreted (and no process of its own)
    with _one_at_a_time():
        if is_cold(kernel.step_single):
            compile_single_env()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
