"""train.py -optimize: Optuna studies on the embedded default, a journal file and a real PostgreSQL server
shared by two worker processes; passwords never shown; bad input one line."""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import optuna
import pytest
import yaml
from inversion_gym.agents import cli
from inversion_gym.agents.errors import CLIError

ROOT = Path(__file__).resolve().parents[1]

TINY = [
    "-optimize",
    "--algo",
    "sac",
    "--env",
    "InversionGym/PhiAlphaBeta-v0",
    "-n",
    "120",
    "--n-envs",
    "2",
    "--env-kwargs",
    "duration:0.2",
    "--hyperparams",
    "learning_starts:100",
    "--eval-episodes",
    "2",
    "--n-eval-envs",
    "2",
    "--n-startup-trials",
    "1",
    "--n-evaluations",
    "2",
    "--no-optim-plots",
    "--pruner",
    "none",
    "-v",
    "0",
]
PASSWORD = "s3cret-pw-7"


#: The workers' heartbeat (s; the grace four of them): short, so that a killed worker's trial is failed soon.
HEARTBEAT_S = 1


def _run(*args, **kw):
    env = {**os.environ, "INVERSION_GYM_HEARTBEAT_S": str(HEARTBEAT_S)}
    return subprocess.Popen(
        [sys.executable, str(ROOT / "train.py"), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        **kw,
    )


@pytest.fixture(scope="module")
def postgres():
    """A PostgreSQL server of this machine's binaries in a temporary folder (unix socket only), as the
    postgres user when the tests run as root (initdb refuses root)."""
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))
    initdb = shutil.which("initdb") or (str(found[-1]) if found else "")
    pg_ctl = shutil.which("pg_ctl") or str(Path(initdb).with_name("pg_ctl"))
    assert os.path.exists(initdb) and os.path.exists(pg_ctl), "PostgreSQL's server binaries are needed (.ci/run)"
    folder = Path(tempfile.mkdtemp(prefix="pg"))
    as_user = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []
    if as_user:
        shutil.chown(folder, "postgres")
    data, port = folder / "data", 54000 + os.getpid() % 1000
    subprocess.run(
        [*as_user, initdb, "-D", str(data), "-U", "postgres", "-A", "trust"], check=True, capture_output=True
    )
    opts = f"-p {port} -k {folder} -c listen_addresses=''"
    subprocess.run(
        [*as_user, pg_ctl, "-D", str(data), "-o", opts, "-w", "-l", str(folder / "log"), "start"], check=True
    )
    yield f"postgresql://postgres:{PASSWORD}@/postgres?host={folder}&port={port}"
    subprocess.run([*as_user, pg_ctl, "-D", str(data), "-m", "immediate", "stop"], capture_output=True)
    shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.slow
def test_a_study_on_the_embedded_default_reports_a_usable_best(tmp_path, capsys):
    assert cli.train_main([*TINY, "--n-trials", "2", "--log-folder", str(tmp_path)]) == 0
    folder = tmp_path / "sac" / "InversionGym-PhiAlphaBeta-v0_optimize"
    study = optuna.load_study(study_name="sac-InversionGym-PhiAlphaBeta-v0", storage=f"sqlite:///{folder / 'study.db'}")
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 2 and all(t.value is not None and t.params for t in done)
    best = yaml.safe_load((folder / "best_hyperparams.yml").read_text())["InversionGym/PhiAlphaBeta-v0"]
    assert best["learning_rate"] == study.best_trial.params["learning_rate"]
    code = cli.train_main(
        ["--algo", "sac", "--env", "InversionGym/PhiAlphaBeta-v0", "-n", "50", "--eval-freq", "-1", "--no-progress"]
        + ["--conf-file", str(folder / "best_hyperparams.yml"), "--log-folder", str(tmp_path / "runs")]
    )
    assert code == 0  # the best trial's yml is a --conf-file


@pytest.mark.slow
def test_a_journal_file_storage(tmp_path):
    journal = tmp_path / "study.log"
    assert cli.train_main([*TINY, "--n-trials", "1", "--log-folder", str(tmp_path), "--storage", str(journal)]) == 0
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(journal)))
    study = optuna.load_study(study_name="sac-InversionGym-PhiAlphaBeta-v0", storage=storage)
    assert [t.state for t in study.trials] == [optuna.trial.TrialState.COMPLETE]


@pytest.mark.slow
def test_two_workers_share_a_postgresql_study_and_the_password_is_never_shown(tmp_path, postgres):
    folders = [tmp_path / f"w{i}" for i in range(2)]
    workers = [
        _run(
            *TINY, "--n-trials", "2", "--storage", postgres, "--study-name", "shared", "--optimization-log-path", str(f)
        )
        for f in folders
    ]
    outs = [w.communicate(timeout=600) for w in workers]
    assert [w.returncode for w in workers] == [0, 0], [o[1][-2000:] for o in outs]
    study = optuna.load_study(study_name="shared", storage=postgres)
    numbers = [t.number for t in study.trials]
    assert len(numbers) == 4 and len(set(numbers)) == 4
    states = [t.state.name for t in study.trials]
    assert states == ["COMPLETE"] * 4 and all(t.params and t.value is not None for t in study.trials), [states] + [
        (t.number, t.state.name, t.value, t.params) for t in study.trials
    ]
    shown = "".join(o + e for o, e in outs)
    assert PASSWORD not in shown and "***" in shown
    for path in tmp_path.rglob("*"):
        if path.is_file():
            assert PASSWORD.encode() not in path.read_bytes(), path
    # each worker's report is the study as it stood when that worker finished: the one that finished last saw
    # every trial, the other no trial the study does not hold
    reported = [{t["number"] for t in json.loads((f / "trials.json").read_text())} for f in folders]
    assert set(numbers) in reported and all(r <= set(numbers) for r in reported), reported


@pytest.mark.parametrize(
    "extra, culprit",
    [
        (["--sampler", "grid"], "unknown --sampler 'grid'"),
        (["--pruner", "hyperband"], "unknown --pruner 'hyperband'"),
        (["--storage", f"postgresql://u:{PASSWORD}@/db?host=/nonexistent&port=1"], "cannot connect"),
        (["--storage", "notadialect://x"], "--storage"),
        (["--n-trials", "0"], "--n-trials"),
    ],
)
def test_bad_optimize_input_is_one_line(tmp_path, capsys, extra, culprit):
    assert cli.train_main([*TINY, "--log-folder", str(tmp_path), *extra]) == 2
    err = capsys.readouterr().err
    assert culprit in err and len(err.strip().splitlines()) == 1 and PASSWORD not in err, err


def test_a_study_name_taken_with_another_direction(tmp_path, capsys):
    folder = tmp_path / "opt"
    folder.mkdir()
    optuna.create_study(study_name="taken", storage=f"sqlite:///{folder / 'study.db'}", direction="maximize")
    argv = [*TINY, "--optimization-log-path", str(folder), "--study-name", "taken"]
    assert cli.train_main(argv) == 2
    err = capsys.readouterr().err
    assert "--study-name taken" in err and len(err.strip().splitlines()) == 1


def _wait_for_running_trial(study_name, storage, worker, timeout=600.0):
    """Wait until a trial runs with all its hyperparameters sampled (its ``hyperparams`` attribute is set
    after the last suggestion). A worker that exits first fails the wait with its stderr; the timeout is
    generous because a fresh install compiles the kernels in the worker on a shared, possibly slow machine."""
    import time

    deadline = time.time() + timeout
    while time.time() < deadline:
        if worker.poll() is not None:
            raise AssertionError(
                f"the worker exited ({worker.returncode}) before a trial ran: {worker.stderr.read()[-2000:]}"
            )
        try:
            trials = optuna.load_study(study_name=study_name, storage=storage).trials
        except Exception:  # the study (or the embedded default's folder) is not created yet
            trials = []
        if any(t.state == optuna.trial.TrialState.RUNNING and "hyperparams" in t.user_attrs for t in trials):
            return
        time.sleep(0.5)
    raise AssertionError("no trial started")


@pytest.mark.slow
@pytest.mark.parametrize("where", ["postgresql", "embedded"])
def test_a_killed_workers_trial_is_failed_by_heartbeat_and_retried_by_another(tmp_path, where, request):
    import signal
    import time

    folder = tmp_path / "opt"
    storage = request.getfixturevalue("postgres") if where == "postgresql" else f"sqlite:///{folder / 'study.db'}"
    flags = ["--study-name", "killed", "--optimization-log-path", str(folder)]
    flags += ["--storage", storage] if where == "postgresql" else []
    doomed = _run(*[a if a != "120" else "1000000" for a in TINY], "--n-trials", "1", *flags)  # a long trial
    _wait_for_running_trial("killed", storage, doomed)
    doomed.send_signal(signal.SIGKILL)
    doomed.communicate(timeout=60)
    time.sleep(4 * HEARTBEAT_S + 2)  # its heartbeats have stopped for longer than the grace period
    survivor = _run(*TINY, "--n-trials", "1", *flags)
    out, err = survivor.communicate(timeout=600)
    assert survivor.returncode == 0, err[-2000:]
    trials = optuna.load_study(study_name="killed", storage=storage).trials
    assert [t.state.name for t in trials] == ["FAIL", "COMPLETE"]
    retried = trials[1]
    assert optuna.storages.RetryHeartbeatStaleTrialCallback.retried_trial_number(retried) == trials[0].number
    assert retried.params == trials[0].params and retried.value is not None


def test_the_heartbeat_is_five_seconds_unless_the_environment_sets_it(monkeypatch):
    from inversion_gym.agents import optimize

    monkeypatch.delenv(optimize.HEARTBEAT_ENV, raising=False)
    assert optimize.heartbeat() == (5, 20)
    monkeypatch.setenv(optimize.HEARTBEAT_ENV, "2")
    assert optimize.heartbeat() == (2, 8)
    for bad in ("0", "x", "1.5", "99999"):
        monkeypatch.setenv(optimize.HEARTBEAT_ENV, bad)
        with pytest.raises(CLIError, match=optimize.HEARTBEAT_ENV):
            optimize.heartbeat()


@pytest.mark.parametrize(
    "message, retried",
    [
        ('(psycopg.errors.DuplicateTable) relation "studies" already exists', True),  # another worker, same moment
        ("(psycopg.errors.InsufficientPrivilege) permission denied for schema public", False),
    ],
)
def test_a_storage_made_by_two_workers_at_once_is_retried_and_only_that(tmp_path, monkeypatch, message, retried):
    """Two workers starting on a new PostgreSQL database race to create its tables; the loser's
    "already exists" is retried (the winner's tables are then there), any other error is one line at once."""
    import sqlalchemy.exc
    from inversion_gym.agents import optimize

    calls = []

    def storage(url, **kwargs):
        calls.append(url)
        if len(calls) == 1:
            raise sqlalchemy.exc.ProgrammingError("CREATE TABLE studies", {}, Exception(message))
        return "made"

    monkeypatch.setattr(optuna.storages, "RDBStorage", storage)
    monkeypatch.setattr(optimize.time, "sleep", lambda s: None)
    url = "postgresql://u:pw@/db?host=/tmp/x"
    if retried:
        assert optimize.make_storage(url, tmp_path) == "made" and len(calls) == 2
    else:
        with pytest.raises(CLIError) as err:
            optimize.make_storage(url, tmp_path)
        assert len(calls) == 1 and "ProgrammingError" in str(err.value) and "pw" not in str(err.value)
