"""Optuna's pieces for ``train.py -optimize``: the storage (an embedded default, Optuna's journal file, or any
database URL shared by workers on many machines, with heartbeats so that a killed worker's trial is
failed and retried), the sampler and pruner by rl_zoo3's names, the pruning evaluation callback, and the
report (the best trial as a yml ``--conf-file`` takes, the trials as JSON, Optuna's plots as PNG).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import yaml

from .checkpoints import ResumableEvalCallback
from .errors import CLIError
from .files import write_text_atomic

__all__ = ["SAMPLER_NAMES", "PRUNER_NAMES", "masked", "make_storage", "make_study", "TrialEvalCallback", "report"]

SAMPLER_NAMES = ("tpe", "random", "auto")
PRUNER_NAMES = ("median", "halving", "none")
#: Seconds between a worker's heartbeats, and after which a silent worker's trial is failed (and retried): 5 and
#: 20 s, or the interval ``INVERSION_GYM_HEARTBEAT_S`` sets (the grace then four intervals), the same for every
#: worker of a study.
HEARTBEAT_ENV = "INVERSION_GYM_HEARTBEAT_S"
MAX_RETRY = 3


def heartbeat() -> tuple[int, int]:
    """(interval, grace period) in whole seconds, from ``HEARTBEAT_ENV`` if it is set."""
    raw = os.environ.get(HEARTBEAT_ENV)
    if raw is None:
        return 5, 20
    try:
        interval = int(raw)
    except ValueError:
        interval = 0
    if not 1 <= interval <= 3600:
        raise CLIError(f"{HEARTBEAT_ENV} must be a whole number of seconds from 1 to 3600, got {raw!r}")
    return interval, 4 * interval


def masked(url: str) -> str:
    """A storage URL with any password replaced by ***, for printing and logs."""
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # not a database URL (a journal file path)
        return url


def make_storage(storage: str | None, folder: Path):
    """``None``: an sqlite file in ``folder`` (no server); ``*.log``: Optuna's journal file storage; anything
    else: a database URL (``postgresql://...``), with heartbeats and retries of failed trials."""
    import optuna
    from optuna.storages import RDBStorage
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    # Optuna >= 4.9 names the retry of a trial whose worker stopped beating a heartbeat-stale callback
    if hasattr(optuna.storages, "RetryHeartbeatStaleTrialCallback"):
        retry = {
            "heartbeat_stale_trial_callback": optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=MAX_RETRY)
        }
    else:
        retry = {"failed_trial_callback": optuna.storages.RetryFailedTrialCallback(max_retry=MAX_RETRY)}

    if storage is not None and Path(storage).is_dir():
        raise CLIError(f"--storage {storage}: a directory; give a journal file (*.log) or a database URL")
    if storage is not None and storage.endswith(".log"):
        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        _check_journal(Path(storage))
        return JournalStorage(JournalFileBackend(storage))
    if storage is None:
        folder.mkdir(parents=True, exist_ok=True)
        storage = f"sqlite:///{folder / 'study.db'}"
    for attempt in range(5):
        try:
            interval, grace = heartbeat()
            return RDBStorage(storage, heartbeat_interval=interval, grace_period=grace, **retry)
        except Exception as exc:  # an unreachable server, a refused login, a malformed URL, an unknown dialect
            cause = exc.__cause__ if isinstance(exc, optuna.exceptions.StorageInternalError) and exc.__cause__ else exc
            if _creating_at_once(cause) and attempt < 4:
                time.sleep(1.0)  # another worker was creating the tables of a new database at the same moment
                continue
            text = _hide(str(cause).splitlines()[0] if str(cause) else type(cause).__name__, storage)
            what = "cannot connect" if "OperationalError" in type(cause).__name__ else type(cause).__name__
            raise CLIError(f"--storage {masked(storage)}: {what}: {text}") from None


def _creating_at_once(cause: BaseException) -> bool:
    """Whether a storage error is another worker creating the same new database's tables at the same moment:
    a unique key it inserted first (IntegrityError) or a table it created first (PostgreSQL's DuplicateTable,
    a ProgrammingError "relation ... already exists")."""
    name = type(cause).__name__
    return "IntegrityError" in name or ("ProgrammingError" in name and "already exists" in str(cause))


def _check_journal(path: Path) -> None:
    """Refuse a ``--storage`` file that is not Optuna's journal: each of its complete lines is a JSON object
    (a last line without its newline is a write in progress, which Optuna skips too)."""
    if not path.is_file():
        return
    with path.open("rb") as f:
        for number, line in enumerate(f, 1):
            if not line.endswith(b"\n"):
                break
            try:
                ok = isinstance(json.loads(line), dict)
            except ValueError:
                ok = False
            if not ok:
                raise CLIError(f"--storage {path}: not an Optuna journal file (line {number} is not a JSON object)")


def _hide(text: str, url: str) -> str:
    """``text`` with the URL's password (if any) replaced by ***."""
    try:
        from sqlalchemy.engine import make_url

        password = make_url(url).password
    except Exception:
        password = None
    return text.replace(str(password), "***") if password else text


def check_choices(sampler: str, pruner: str) -> None:
    """Refuse an unknown ``--sampler`` or ``--pruner`` (before any storage is made)."""
    if sampler not in SAMPLER_NAMES:
        raise CLIError(f"unknown --sampler {sampler!r}; valid choices are {list(SAMPLER_NAMES)}")
    if pruner not in PRUNER_NAMES:
        raise CLIError(f"unknown --pruner {pruner!r}; valid choices are {list(PRUNER_NAMES)}")


def make_study(storage, study_name: str, sampler: str, pruner: str, n_startup: int, n_evaluations: int, seed: int):
    import optuna

    check_choices(sampler, pruner)
    samplers = {
        "tpe": lambda: optuna.samplers.TPESampler(n_startup_trials=n_startup, seed=seed),
        "random": lambda: optuna.samplers.RandomSampler(seed=seed),
        "auto": lambda: optuna.samplers.TPESampler(n_startup_trials=n_startup, seed=seed, multivariate=True),
    }
    pruners = {
        "median": lambda: optuna.pruners.MedianPruner(n_startup_trials=n_startup, n_warmup_steps=n_evaluations // 3),
        "halving": lambda: optuna.pruners.SuccessiveHalvingPruner(min_resource=1, reduction_factor=4),
        "none": lambda: optuna.pruners.NopPruner(),
    }
    try:
        study = optuna.create_study(
            storage=storage,
            study_name=study_name,
            sampler=samplers[sampler](),
            pruner=pruners[pruner](),
            direction="minimize",
            load_if_exists=True,
        )
    except ValueError as exc:
        raise CLIError(f"--study-name {study_name}: {str(exc).splitlines()[0]}") from None
    if len(study.directions) != 1 or study.direction != optuna.study.StudyDirection.MINIMIZE:
        names = [d.name.lower() for d in study.directions]
        raise CLIError(f"--study-name {study_name}: that study exists and {names} its objective; this one minimizes")
    return study


class TrialEvalCallback(ResumableEvalCallback):
    """The evaluation callback of a trial: after each evaluation the objective (fewest departures, then the
    lowest mean RMS tracking error, as one number: departures + mean RMS deg / 100) is reported to Optuna,
    and a trial the pruner stops ends training early."""

    def __init__(self, eval_env, run_dir: Path, trial, **kwargs):
        super().__init__(eval_env, run_dir, **kwargs)
        self.trial = trial
        self.pruned = False
        self.objective = np.inf

    def _record_evaluation(self) -> None:
        super()._record_evaluation()
        departures, rms = self._key(self._rms, self._gone)
        self.objective = departures + rms / 100.0
        self.trial.report(self.objective, step=len(self.history["timesteps"]))
        if self.trial.should_prune():
            self.pruned = True

    def _on_step(self) -> bool:
        return super()._on_step() and not self.pruned


def report(study, folder: Path, env_id: str, base: dict, plots: bool) -> Path:
    """The best trial's hyperparameters as a ``--conf-file`` yml, the trials as JSON, and Optuna's plots."""
    import optuna

    folder.mkdir(parents=True, exist_ok=True)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    trials = [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params} for t in study.trials]
    write_text_atomic(folder / "trials.json", json.dumps(trials, indent=1, allow_nan=False, default=str))
    if not done:
        raise CLIError("no trial completed; nothing to report")
    best = study.best_trial
    hyper = best.user_attrs.get("hyperparams", base)
    path = folder / "best_hyperparams.yml"
    header = (
        f"# study {study.study_name}: trial {best.number}, objective {best.value:.6g} (departures + RMS deg / 100)\n"
    )
    write_text_atomic(path, header + yaml.safe_dump({env_id: hyper}, sort_keys=True))
    if plots and len(done) > 1:
        import matplotlib

        matplotlib.use("Agg")
        from optuna.visualization import matplotlib as ovm

        for name, plot in (
            ("optimization_history", ovm.plot_optimization_history),
            ("param_importances", ovm.plot_param_importances),
        ):
            try:
                plot(study).figure.savefig(folder / f"{name}.png")
            except (ValueError, RuntimeError):  # too few trials for importances, ...
                pass
    return path
