"""Signals that cannot cut a save short, and an evaluation history that a resumed run continues.

* ``deferred_signals()``: SIGINT and SIGTERM are noted, not acted on, while a save runs;
* ``ResumableEvalCallback``: SB3's ``EvalCallback`` scoring the project's measures (RMS tracking error,
  departures, the nominal scenario's error), ``evaluations.npz`` written atomically, and on ``--resume``
  the saved history appended to and the best model kept unless a better one comes.
"""

from __future__ import annotations

import contextlib
import signal
import zipfile
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import EvalCallback

from .errors import CLIError
from .files import atomic_file
from .suite import fly_episode

__all__ = ["deferred_signals", "ResumableEvalCallback", "EVALUATIONS", "HISTORY_KEYS", "load_history"]

#: The evaluation history of a run (SB3's EvalCallback's file name).
EVALUATIONS = "evaluations.npz"
#: The draw of a maneuver-sequence run's nominal flight (a training seed: apart from the held-out draws).
NOMINAL_SEED = 0


@contextlib.contextmanager
def deferred_signals(received: list):
    """While the block runs, SIGINT and SIGTERM are appended to ``received`` instead of interrupting it."""
    sigs = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.getsignal(s) for s in sigs}
    for s in sigs:
        signal.signal(s, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


#: The evaluation history's arrays beside SB3's (timesteps, results, ep_lengths): per evaluation, every
#: episode's RMS tracking error (deg) and whether it departed, and the nominal paper scenario's RMS error.
HISTORY_KEYS = ("timesteps", "results", "ep_lengths", "rms_error_deg", "departed", "nominal_rms_error_deg")


def load_history(run_dir: Path) -> dict:
    """A run's ``evaluations.npz`` as lists keyed by ``HISTORY_KEYS`` (empty lists if there is none; a
    history written by SB3's own EvalCallback has only its three arrays); a one-line ``CLIError`` if the file
    is unreadable (truncated, not an npz)."""
    path = Path(run_dir) / EVALUATIONS
    history = {key: [] for key in HISTORY_KEYS}
    if path.is_file():
        try:
            with np.load(path) as data:
                for key in HISTORY_KEYS:
                    if key in data:
                        history[key] = data[key].tolist()
        except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
            raise CLIError(f"the evaluation history {path} is unreadable ({type(exc).__name__}: {exc})") from None
    return history


def _departed(termination) -> bool:
    return str(termination) not in ("", "time_limit")


class ResumableEvalCallback(EvalCallback):
    """SB3's ``EvalCallback`` on the project's measures: each evaluation logs (TensorBoard and
    ``evaluations.npz``) the mean reward, the mean episode RMS tracking error, the departures and the
    RMS error on the task's nominal paper scenario; ``best_model.zip`` is the model with the fewest
    departures and then the lowest mean RMS error. Files are written atomically; with ``resume=True``
    ``history`` (a resumed run's, ``load_history``) is continued and its best is kept unless a better one comes.
    The nominal flight is the task's paper scenario, or on a maneuver-sequence env (which has none) the
    ``nominal_env``'s own draw ``NOMINAL_SEED``."""

    def __init__(self, eval_env, run_dir: Path, history: dict | None = None, nominal_env=None, **kwargs):
        run_dir = Path(run_dir)
        self.run_dir = run_dir
        self.nominal_env = nominal_env
        super().__init__(eval_env, best_model_save_path=None, log_path=None, **kwargs)
        self.history = {key: list((history or {}).get(key, [])) for key in HISTORY_KEYS}
        saved = zip(self.history["rms_error_deg"], self.history["departed"], strict=False)
        self.best_key = min((self._key(r, d) for r, d in saved), default=None)
        self._rms: list[float] = []
        self._gone: list[bool] = []
        self._rewards: list[float] = []
        self._lengths: list[int] = []

    @staticmethod
    def _key(rms, departed) -> tuple:
        return (int(np.sum(departed)), float(np.mean(rms)))

    def _log_success_callback(self, locals_, globals_) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            info, i = locals_["info"], locals_["i"]
            episode = info.get("episode")  # VecMonitor's record, else evaluate_policy's own sums
            self._rewards.append(float(episode["r"] if episode else locals_["current_rewards"][i]))
            self._lengths.append(int(episode["l"] if episode else locals_["current_lengths"][i]))
            self._rms.append(float(info.get("rms_error_deg", np.nan)))
            self._gone.append(_departed(info.get("termination", "")))
            self.logger.record("eval/rms_error_deg", float(np.mean(self._rms)))
            self.logger.record("eval/departures", int(np.sum(self._gone)))
            if self.nominal_env is not None:
                self.logger.record("eval/nominal_rms_error_deg", self._nominal_error())

    def _nominal_error(self) -> float:
        if getattr(self, "_nominal_at", None) == self.num_timesteps:
            return self._nominal
        if self.nominal_env.unwrapped.config.sequence is not None:
            info = fly_episode(self.model, self.nominal_env, seed=NOMINAL_SEED)
        else:
            info = fly_episode(self.model, self.nominal_env, options={"scenario": "nominal"})
        self._nominal_at, self._nominal = self.num_timesteps, float(info["rms_error_deg"])
        return self._nominal

    def _on_step(self) -> bool:
        evaluated = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluated:
            self._rms, self._gone, self._rewards, self._lengths = [], [], [], []
        go_on = super()._on_step()
        if evaluated:
            self._record_evaluation()
        return go_on

    def _record_evaluation(self) -> None:
        h = self.history
        h["timesteps"].append(self.num_timesteps)
        h["results"].append(self._rewards)
        h["ep_lengths"].append(self._lengths)
        h["rms_error_deg"].append(self._rms)
        h["departed"].append(self._gone)
        h["nominal_rms_error_deg"].append(self._nominal_error() if self.nominal_env is not None else np.nan)
        with atomic_file(self.run_dir / EVALUATIONS) as tmp:
            np.savez(tmp, **{k: np.asarray(v) for k, v in h.items()})
        key = self._key(self._rms, self._gone)
        if self.best_key is None or key < self.best_key:
            self.best_key = key
            self.model.save(self.run_dir / "best_model.zip")
            if self.verbose >= 1:
                print(f"new best model: {key[0]} departures, mean RMS error {key[1]:.4g} deg")
