"""The benchmark: one versioned protocol, every method measured the same way, one score (``evaluate.py benchmark``).

The protocol (``protocols/v1.yml``, read by ``load_protocol``) fixes the tasks, the conditions, the draws,
the non-learned rows, the accuracy ceiling and the scoring. A *cell* is a task under a condition: 100 draws
(sub-env i reset with seed ``test_seed + i``; the draws depend on the seed and the cell's settings alone, not on
the method), every method flown on the same draws and scored against the commanded maneuver by the suite
(``suite.evaluate_method``), so that every number of a cell is what ``evaluate.py suite`` gives for the same
method, condition and draws. The nominal paper scenario is flown under the cell's condition too, on the first
``draws.nominal_draws`` draws' turbulence and noise (``evaluate.py suite --nominal-draws``).

The normalised score of a draw (``score``) is a method's episode RMS over a reference method's on the same
draw (the paper's law in the protocol; the best non-learned method in ``vs_best_non_learned``): lower is
better and 1 is the reference. A departure scores ``cap`` (10: a departed flight counts as a flight ten times
worse than the reference, no worse, so that one draw cannot dominate a mean); a completed flight scores its
ratio, at most ``cap``, and at most 1 where the reference departed (it did what the reference could not). So
a departed draw never scores better than a completed one, whatever the errors: a departure ends the flight
early, and its truncated error would otherwise look small.

The aggregates (per task and overall) are the IQM and the mean of the normalised scores with rliable's
stratified bootstrap 95 % intervals (the draws of every cell are its strata), the departure rate, and the
performance profile (the fraction of draws scoring at most tau). Each row also records its compute per
control step (the median over its cells of the wall time per control step flown, measured in the same run).

The non-learned rows are cached by cell, draws and code revision (never stale: a change of the code they fly
is another revision); the ceiling (the offset-free MPC, about 25 ms an agent step) by cell, draws and the MPC's
settings alone: it is computed once per protocol.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import time
import warnings
from collections.abc import Callable
from importlib import resources
from multiprocessing import Pool
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

from inversion_gym.envs import ManeuverEnv
from inversion_gym.envs.config import EnvConfig, Fault
from inversion_gym.inversion import tracked_slots

from .errors import CLIError
from .files import write_text_atomic
from .mpc import ENV_KWARGS as MPC_KWARGS
from .mpc import MPCSettings, fly
from .suite import (
    COMPENSATED,
    FILTERED,
    NON_LEARNED,
    Method,
    base_method_name,
    episode_rms,
    evaluate_method,
    non_learned_method,
    scored_task,
)

__all__ = [
    "Protocol",
    "Cell",
    "load_protocol",
    "condition_parts",
    "score",
    "run_cell",
    "run_ceiling_cell",
    "aggregate",
    "run_benchmark",
    "code_revision",
    "agent_tasks",
    "seeded_numpy",
    "PROTOCOL_VERSIONS",
    "LATEST_PROTOCOL",
    "filter_gain",
    "nominal_flights",
    "ceiling_rows_from",
    "agent_rows_from",
    "ceiling_per_cell",
]

PROTOCOL_VERSIONS = ("v1", "v2", "v3", "v4", "v5")
#: The protocol a run flies unless told otherwise: the newest.
LATEST_PROTOCOL = PROTOCOL_VERSIONS[-1]
#: Where the cached rows live (beside the user's runs; ``--cache`` names another folder).
CACHE = Path("logs") / "benchmark_cache"


@dataclasses.dataclass(frozen=True)
class Cell:
    """One task under one condition: the suite's env settings and the draws' reset options (a fault)."""

    task: str
    condition: str
    settings: dict
    fault: str | None = None

    @property
    def options(self) -> dict | None:
        return None if self.fault is None else {"fault": Fault.parse(self.fault)}

    @property
    def key(self) -> str:
        return f"{self.task}/{self.condition}"


@dataclasses.dataclass(frozen=True)
class Protocol:
    """A protocol version's content (see ``protocols/v1.yml``) and its digest."""

    version: str
    common: dict
    tasks: dict
    conditions: dict
    draws: dict
    non_learned: tuple[str, ...]
    ceiling: dict
    scoring: dict
    digest: str

    def cells(self, tasks=None, conditions=None) -> list[Cell]:
        """Every (task, condition) cell, in the protocol's order, of ``tasks`` and ``conditions`` (all by
        default)."""
        chosen = list(self.tasks) if tasks is None else list(tasks)
        out = []
        for task in chosen:
            for condition, spec in self.conditions.items():
                if conditions is not None and condition not in conditions:
                    continue
                settings = {**self.common, **self.tasks[task], **(spec.get("env") or {})}
                out.append(Cell(task, condition, settings, spec.get("fault")))
        return out

    def condition_names(self, names, what: str = "conditions") -> list[str]:
        """``names``, some of the protocol's condition names or ``all`` (alone, or as the one item of a list)
        for every one, as a list in their order; anything else is refused in one line that names ``what``
        and the culprit."""
        valid = list(self.conditions)
        if names == "all" or (isinstance(names, (list, tuple)) and list(names) == ["all"]):
            return valid
        if not isinstance(names, (list, tuple)) or not names or not all(isinstance(n, str) for n in names):
            raise CLIError(f"{what} must be 'all' or a list of the protocol's {valid}, got {names!r}")
        wrong = [n for n in names if n not in valid]
        if wrong:
            raise CLIError(f"{what}: unknown condition(s) {wrong}; the protocol's are {valid}")
        return list(names)

    def scored_task(self, task: str) -> str:
        """The env task a benchmark task scores (``suite.scored_task``)."""
        return scored_task(self.tasks[task])


def load_protocol(version: str = LATEST_PROTOCOL) -> Protocol:
    """The protocol ``version``, read from the package and checked (every cell's settings make an env)."""
    if version not in PROTOCOL_VERSIONS:
        raise CLIError(f"unknown protocol {version!r}; valid versions are {list(PROTOCOL_VERSIONS)}")
    text = resources.files("inversion_gym.agents").joinpath(f"protocols/{version}.yml").read_text()
    data = yaml.safe_load(text)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    protocol = Protocol(
        version=data["version"],
        common=data["common"],
        tasks=data["tasks"],
        conditions=data["conditions"],
        draws=data["draws"],
        non_learned=tuple(data["non_learned"]),
        ceiling=data["ceiling"],
        scoring=data["scoring"],
        digest=digest,
    )
    for name in protocol.non_learned:
        if name not in NON_LEARNED:
            raise ValueError(f"protocol {version}: unknown non-learned method {name!r}")
    nominal = protocol.draws.get("nominal_draws", 1)
    if not isinstance(nominal, int) or isinstance(nominal, bool) or nominal < 1:
        raise ValueError(
            f"protocol {version}: draws.nominal_draws must be a whole number of at least 1, not {nominal!r}"
        )
    for cell in protocol.cells():
        EnvConfig(**cell.settings)
        cell.options  # noqa: B018  (the fault parses)
    return protocol


def condition_parts(hyper) -> list[tuple[int, dict]] | None:
    """With ``conditions``: each benchmark condition's share of the training envs and its env settings (the
    run's, with the condition's turbulence, sensors and fault, then its ``condition_env_kwargs``), else None."""
    names = hyper.get("conditions")
    if not names:
        return None
    protocol = load_protocol()
    share = hyper["n_envs"] // len(names)
    parts = []
    for name in names:
        spec = protocol.conditions[name]
        kwargs = {**hyper["env_kwargs"], **(spec.get("env") or {})}
        if spec.get("fault"):
            kwargs["fault"] = spec["fault"]
        kwargs.update((hyper.get("condition_env_kwargs") or {}).get(name) or {})
        parts.append((share, kwargs))
    return parts


def nominal_flights(protocol: Protocol, episodes: int) -> int:
    """How many nominal flights a row of ``episodes`` draws makes: the protocol's ``draws.nominal_draws`` (one
    before v5), at most the draws."""
    return min(int(protocol.draws.get("nominal_draws", 1)), int(episodes))


def code_revision() -> str:
    """A digest of the code a row's numbers depend on: the inversion_gym core (the model, the laws, the envs),
    the experts, the suite, the MPC, the protocols and this module's row-making functions. A cached row is
    reused only with the code that made it."""
    import inspect

    import inversion_gym

    digest = hashlib.sha256()
    core = Path(inversion_gym.__file__).resolve().parent
    here = Path(__file__).resolve().parent
    files = [p for p in sorted(core.rglob("*")) if p.suffix in (".py", ".json") and "__pycache__" not in p.parts]
    files += [here / name for name in ("expert.py", "suite.py", "mpc.py")]
    files += sorted((here / "protocols").glob("*.yml"))
    for path in files:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    for function in (run_cell, compute_per_control_step, _law_method, _ceiling_draw, run_ceiling_cell):
        digest.update(inspect.getsource(function).encode())
    return digest.hexdigest()[:16]


# ---- scoring ----------------------------------------------------------------------------------------------
def score(rms, departed, reference_rms, reference_departed, cap: float = 10.0, floor: float = 1e-6) -> np.ndarray:
    """The normalised score of each draw (see the module docstring): ``cap`` for a departure; else the episode
    RMS over the reference's, at most ``cap``, and at most 1 where the reference departed."""
    rms, ref = np.asarray(rms, dtype=float), np.asarray(reference_rms, dtype=float)
    departed, ref_departed = np.asarray(departed, dtype=bool), np.asarray(reference_departed, dtype=bool)
    ratio = np.minimum(rms / np.maximum(ref, floor), cap)
    ratio = np.where(ref_departed, np.minimum(ratio, 1.0), ratio)
    return np.where(departed, cap, ratio)


# ---- flying a cell ----------------------------------------------------------------------------------------
def _draw_records(records, task: str) -> tuple[list[float], list[bool]]:
    rms = episode_rms(records, task).tolist()
    departed = [r.termination != "time_limit" for r in records]
    return rms, departed


def run_cell(method: Method, cell: Cell, seeds: list[int], scored: str, nominal_draws: int = 1) -> dict:
    """One method on one cell's draws: the suite's summary (``evaluate_method``: departures, pooled RMS, mean
    and median episode RMS, nominal scenario under the condition, flown on the first ``nominal_draws`` draws'
    turbulence and noise) with each draw's episode RMS and departure, and the compute per control step
    (``compute_per_control_step``)."""
    start = time.perf_counter()
    summary, records = evaluate_method(method, cell.settings, seeds, options=cell.options, nominal_draws=nominal_draws)
    rms, departed = _draw_records(records, scored)
    return {
        **summary,
        "episode_rms_deg": rms,
        "departed": departed,
        "seconds": time.perf_counter() - start,
        "compute_per_control_step_s": compute_per_control_step(method, cell, seeds[0]),
    }


def compute_per_control_step(method: Method, cell: Cell, seed: int, steps: int = 100) -> float:
    """The wall time of one aircraft's control step under ``method``: the median over ``steps`` agent steps of
    one draw in a single env (the policy on one observation, then the env's step, the law and the plant
    included), over the control steps an agent step holds. The env's own share is the paper's law's row."""
    env = ManeuverEnv(**{**method.env_kwargs, **cell.settings})
    obs, _ = env.reset(seed=seed, options=cell.options)
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        action = np.asarray(method.predict(obs[None, :]), dtype=np.float32).reshape(3)
        obs, _, terminated, truncated, _ = env.step(action)
        times.append(time.perf_counter() - start)
        if terminated or truncated:
            obs, _ = env.reset(seed=seed, options=cell.options)
    return float(np.median(times)) / env.config.action_repeat


def _ceiling_draw(job):
    """One draw of the ceiling: (episode RMS deg, departed, control samples, seconds, QP failures)."""
    settings, seed, options, measured = job
    env = ManeuverEnv(**{**settings, **MPC_KWARGS})
    start = time.perf_counter()
    info, failures = fly(env, seed, MPCSettings(measured=measured), options=options)
    seconds = time.perf_counter() - start
    rms = float(math.sqrt(np.mean(np.square(info["rms_error_deg_per_output"][tracked_slots(env.config.task)]))))
    return rms, info["termination"] != "time_limit", int(info["samples"]), seconds, failures


def run_ceiling_cell(cell: Cell, seeds: list[int], workers: int = 1, report=None, measured: bool = False) -> dict:
    """The offset-free MPC on one cell's draws (single envs, ``workers`` processes; from the true state unless
    ``measured``): each draw's episode RMS and departure, the departures, mean and median episode RMS, the
    pooled RMS, the nominal scenario under the condition, and the wall time per control step."""
    if cell.settings.get("sequence") is not None:
        raise CLIError("the MPC flies single-task envs; a sequence switches its outputs")
    jobs = [(cell.settings, s, cell.options, measured) for s in seeds]
    nominal_options = {**(cell.options or {}), "scenario": "nominal"}
    jobs.append(({**cell.settings, "uncertainty": "none"}, seeds[0], nominal_options, measured))
    with Pool(workers) as pool:
        results = []
        for k, r in enumerate(pool.imap(_ceiling_draw, jobs)):
            results.append(r)
            if report is not None:
                report(k + 1, len(jobs))
    draws, nominal = results[:-1], results[-1]
    rms = np.array([r[0] for r in draws])
    departed = [bool(r[1]) for r in draws]
    samples = np.array([r[2] for r in draws], dtype=float)
    pooled = float(np.sqrt(np.sum(rms**2 * samples) / np.sum(samples)))
    seconds = sum(r[3] for r in results)
    per_step = [r[3] / max(r[2], 1) for r in results]  # a draw's wall time over its control steps
    return {
        "episodes": len(seeds),
        "departures": int(sum(departed)),
        "rms_error_deg": pooled,
        "mean_episode_rms_error_deg": float(rms.mean()),
        "median_episode_rms_error_deg": float(np.median(rms)),
        "nominal_rms_error_deg": float(nominal[0]),
        "nominal_departures": int(nominal[1]),
        "qp_failures": int(sum(r[4] for r in results)),
        "episode_rms_deg": rms.tolist(),
        "departed": departed,
        "seconds": seconds,
        "compute_per_control_step_s": float(np.median(per_step)),
    }


# ---- caching ----------------------------------------------------------------------------------------------
def _cache_path(
    cache: Path, kind: str, cell: Cell, name: str, seed: int, episodes: int, revision: str, nominal_draws: int = 1
) -> Path:
    """Where a row is cached: keyed by what its numbers depend on, the cell's settings and fault, the draws
    (and the nominal flights' for a non-learned row), the method and ``revision`` (the code's for a
    non-learned row, the MPC's settings for the ceiling)."""
    key = {"cell": cell.settings, "fault": cell.fault, "draws": [seed, episodes], "method": name, "rev": revision}
    if kind == "non_learned":
        key["nominal_draws"] = nominal_draws
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]
    return cache / kind / name.replace("+", "_") / f"{cell.task}-{cell.condition}-{digest}.json"


def _cached(path: Path | None, make: Callable[[], dict]) -> dict:
    if path is None:
        return make()
    if path.is_file():
        return json.loads(path.read_text())
    row = make()
    write_text_atomic(path, json.dumps(row, allow_nan=False))
    return row


def ceiling_revision(protocol: Protocol) -> str:
    """What the ceiling's cached rows depend on besides their cells and draws (computed once per protocol)."""
    settings = MPCSettings(measured=bool(protocol.ceiling.get("measured", True)))
    return json.dumps({"mpc": dataclasses.asdict(settings), "env": MPC_KWARGS}, sort_keys=True)


# ---- aggregates -------------------------------------------------------------------------------------------
@contextlib.contextmanager
def seeded_numpy(seed: int):
    """numpy's global generator seeded for the block, its state restored after: rliable's stratified bootstrap
    draws its resamples from the global generator (``np.random.choice``), whatever ``random_state`` it is
    given, so that its intervals are reproducible only so (each method's from the same seed)."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def aggregate(
    scores: dict[str, dict[str, np.ndarray]],
    departures: dict[str, dict[str, int]],
    seed: int = 0,
    thresholds=None,
    reps: int = 2000,
) -> dict:
    """Per method: the IQM and mean of its normalised scores with rliable's stratified bootstrap 95 %
    intervals, its departure rate, and its performance profile (the fraction of draws scoring at most each
    threshold). ``scores[method][cell]`` are a cell's per-draw scores; rliable sees a (draws, cells) matrix
    (its runs are the draws, its tasks the cells), so that its bootstrap resamples the draws within each cell."""
    from rliable import library, metrics  # the train extra's

    thresholds = np.geomspace(0.05, 10.0, 50) if thresholds is None else np.asarray(thresholds, dtype=float)
    out = {}

    def stats(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    for name, cells in scores.items():
        if not cells:
            continue
        matrix = np.stack([np.asarray(v, dtype=float) for v in cells.values()], axis=1)  # (draws, cells)
        with warnings.catch_warnings(), seeded_numpy(seed):  # see seeded_numpy
            warnings.simplefilter("ignore", FutureWarning)  # arch deprecates the RandomState rliable passes it
            points, intervals = library.get_interval_estimates(
                {name: matrix}, stats, reps=reps, random_state=np.random.RandomState(seed)
            )
        out[name] = {
            "iqm": float(points[name][0]),
            "iqm_ci95": [float(intervals[name][0, 0]), float(intervals[name][1, 0])],
            "mean": float(points[name][1]),
            "mean_ci95": [float(intervals[name][0, 1]), float(intervals[name][1, 1])],
            "departure_rate": float(sum(departures[name].values()) / matrix.size),
            "draws": int(matrix.size),
            "cells": int(matrix.shape[1]),
            "profile": [float((matrix <= t).mean()) for t in thresholds],
        }
    return {"thresholds": thresholds.tolist(), "methods": out}


# ---- the whole protocol ---------------------------------------------------------------------------------
@dataclasses.dataclass
class Entry:
    """A row to fly: a method (or the ceiling, ``method`` None) on the cells of ``tasks``."""

    name: str
    method: Method | None
    tasks: tuple[str, ...]
    kind: str  # "non_learned", "agent" or "ceiling"
    command: str = "python evaluate.py benchmark"  # what flies this row
    base: str | None = None  # an agent's base: the row its env settings fly with a zero action, if flown


def _law_method(name: str) -> Method:
    """A non-learned method as the benchmark flies it: a law's zero residual held over four control steps (the
    agents' 50 Hz), which is the law at every control step, bit for bit, in a quarter of the Python steps;
    the incremental expert at its own rate, through the lag compensation and on the filter too; the held
    correction is the env's, under a zero action held like the law's."""
    method = non_learned_method(name)
    if name.removeprefix(FILTERED).removeprefix(COMPENSATED).startswith("incremental"):
        return method
    return Method(method.name, method.predict, {**method.env_kwargs, "action_repeat": 4})


def _non_learned_job(job) -> tuple[str, str, dict]:
    """A worker's non-learned row: (method name, cell key, row)."""
    import numba

    numba.set_num_threads(1)  # the workers share the cores among themselves
    return _flown_here(job)


def _flown_here(job) -> tuple[str, str, dict]:
    """A non-learned row flown in this process (``workers`` 1: no pool, the process's own threads)."""
    name, cell, seeds, scored, nominal_draws = job
    return name, cell.key, run_cell(_law_method(name), cell, seeds, scored, nominal_draws)


def run_benchmark(
    protocol: Protocol,
    agents: list[tuple[str, Method, tuple[str, ...], str]],
    baselines: list[str] | None = None,
    tasks: list[str] | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    ceiling: bool | str = True,
    cache: Path | None = CACHE,
    workers: int = 2,
    progress=None,
    reps: int = 2000,
    conditions: list[str] | None = None,
    ceiling_from: dict | None = None,
    ceiling_source: str = "the record",
    agents_from: dict | None = None,
    agents_source: str = "the record",
) -> dict:
    """Fly the protocol: every cell of ``tasks`` (all by default) with the non-learned rows (the protocol's,
    and ``baselines``; in ``workers`` processes, or in this one with ``workers`` 1), the ceiling where the
    protocol has it (``ceiling``; its draws in ``workers`` processes; with ``ceiling="cached"`` only the cells
    its cache holds, the record listing them), and each agent ``(name, method, its tasks, the command that
    flies it)`` on its tasks' cells (in this process). ``progress(done, total, what)`` hears each row;
    ``reps`` is the bootstrap's replications; ``conditions`` narrows the cells (development; the record says
    which were flown); ``ceiling_from``, an earlier results record (named ``ceiling_source`` in errors), gives
    the ceiling's rows by cell instead of flying them (``ceiling_rows_from``; a cell it lacks comes from the
    cache where it holds one, else is left out); ``agents_from``, an earlier record of the same draws and
    code (``agents_source``), gives its agents not among ``agents`` with their rows (``agent_rows_from``), so
    that a board takes one more agent without flying the others again. Agents are listed by name. Returns
    the results record (``evaluate.py benchmark --json``)."""
    tasks = list(protocol.tasks) if tasks is None else list(tasks)
    episodes = int(protocol.draws["episodes"]) if episodes is None else int(episodes)
    seed = int(protocol.draws["test_seed"]) if seed is None else int(seed)
    seeds = [seed + i for i in range(episodes)]
    nominal_draws = nominal_flights(protocol, episodes)
    ceiling_rows = (
        None if ceiling_from is None else ceiling_rows_from(ceiling_from, protocol, seed, episodes, ceiling_source)
    )
    rev = code_revision()
    names = list(protocol.non_learned) + [b for b in baselines or [] if b not in protocol.non_learned]
    entries = [Entry(n, None, tuple(tasks), "non_learned") for n in protocol.non_learned]
    extra = [n for n in names if n not in protocol.non_learned]
    for n in extra:
        entries.append(Entry(n, None, tuple(tasks), "non_learned", f"python evaluate.py benchmark --baseline {n}"))
    taken = {}
    if agents_from is not None:
        flown = {name for name, *_ in agents}
        taken = agent_rows_from(agents_from, protocol, seed, episodes, rev, flown, agents_source)
    agent_entries = []
    for name, method, agent_tasks, command in agents:
        base = base_method_name(method.env_kwargs)
        base = base if base in names else None
        agent_entries.append(Entry(name, method, tuple(t for t in tasks if t in agent_tasks), "agent", command, base))
    for name, (info, _) in taken.items():
        base = info.get("base") if info.get("base") in names else None
        own = tuple(t for t in tasks if t in info["tasks"])
        agent_entries.append(Entry(name, None, own, "agent", info["command"], base))
    entries += sorted(agent_entries, key=lambda e: e.name)
    if ceiling:
        ceiling_tasks = tuple(t for t in tasks if t in protocol.ceiling["tasks"])
        entries.append(Entry(protocol.ceiling["name"], None, ceiling_tasks, "ceiling"))
    cells = protocol.cells(tasks, conditions)
    rows: dict[str, dict[str, dict]] = {c.key: {} for c in cells}
    total = sum(1 for e in entries for c in cells if c.task in e.tasks)
    done = [0]

    def record(name, key, row, kind):
        rows[key][name] = {**row, "kind": kind}
        done[0] += 1
        if progress is not None:
            progress(done[0], total, f"{key} {name}")

    def path(kind, cell, name):
        if cache is None:
            return None
        revision = rev if kind == "non_learned" else ceiling_revision(protocol)
        return _cache_path(cache, kind, cell, name, seed, episodes, revision, nominal_draws)

    jobs = []
    for e in entries:
        for cell in (c for c in cells if c.task in e.tasks and e.kind == "non_learned"):
            p = path("non_learned", cell, e.name)
            if p is not None and p.is_file():
                record(e.name, cell.key, json.loads(p.read_text()), e.kind)
            else:
                jobs.append((e.name, cell, seeds, protocol.scored_task(cell.task), nominal_draws))
    if jobs:
        by_key = {c.key: c for c in cells}
        with Pool(min(workers, len(jobs))) if workers > 1 else contextlib.nullcontext() as pool:
            flown = pool.imap_unordered(_non_learned_job, jobs) if pool is not None else map(_flown_here, jobs)
            for name, key, row in flown:
                p = path("non_learned", by_key[key], name)
                if p is not None:
                    write_text_atomic(p, json.dumps(row, allow_nan=False))
                record(name, key, row, "non_learned")
    for e in entries:
        for cell in (c for c in cells if c.task in e.tasks):
            if e.kind == "agent" and e.method is None:
                if cell.key in taken[e.name][1]:
                    record(e.name, cell.key, taken[e.name][1][cell.key], e.kind)
                else:
                    done[0] += 1  # not in the record given: left out
            elif e.kind == "agent":
                row = run_cell(e.method, cell, seeds, protocol.scored_task(cell.task), nominal_draws)
                record(e.name, cell.key, row, e.kind)
            elif e.kind == "ceiling" and ceiling_rows is not None:
                where = path("ceiling", cell, e.name)
                if cell.key in ceiling_rows:
                    record(e.name, cell.key, ceiling_rows[cell.key], e.kind)
                elif where is not None and where.is_file():
                    record(e.name, cell.key, json.loads(where.read_text()), e.kind)
                else:
                    done[0] += 1  # neither in the record given nor cached: left out
            elif e.kind == "ceiling":
                measured = bool(protocol.ceiling.get("measured", True))

                def make(cell=cell, measured=measured):
                    return run_ceiling_cell(cell, seeds, workers, measured=measured)

                where = path("ceiling", cell, e.name)
                if ceiling == "cached" and not (where is not None and where.is_file()):
                    done[0] += 1  # not measured here: left out, and the record says which cells it has
                    continue
                row = _cached(where, make)
                record(e.name, cell.key, row, e.kind)
    results = _results(protocol, entries, cells, rows, episodes, seed, rev, reps)
    return {**results, "nominal_draws": nominal_draws, "ceiling_revision": ceiling_revision(protocol)}


#: What a board adds to a row it records (scores against other rows), dropped when a row is taken back.
_DERIVED = ("kind", "normalised_score", "normalised_scores", "vs_best_non_learned", "vs_best_non_learned_scores")


def ceiling_rows_from(board: dict, protocol: Protocol, seed: int, episodes: int, source: str = "the board") -> dict:
    """The ceiling's rows of an earlier results record ``board`` (``run_benchmark``'s), by cell key, for a run of
    ``protocol`` on the draws from ``seed``, ``episodes`` a cell: the MPC's 1,800 draws take about 5
    core-hours, and its rows depend on the cell, the draws and its settings alone. Refuses a record of other
    draws, another ceiling, another MPC revision, or a cell whose settings or fault differ from the protocol's."""
    name = protocol.ceiling["name"]
    _check_draws(board, seed, episodes, source, "--ceiling-from")
    if board.get("ceiling_revision", ceiling_revision(protocol)) != ceiling_revision(protocol):
        raise CLIError(f"--ceiling-from {source}: its ceiling was flown with other MPC settings")
    out = _rows_of(_record_cells(board, protocol, source, "--ceiling-from"), name)
    if not out:
        raise CLIError(f"--ceiling-from {source}: it holds no {name} row")
    return out


def _check_draws(board: dict, seed: int, episodes: int, source: str, flag: str) -> None:
    """A one-line error unless the earlier record ``board`` flew ``episodes`` draws a cell from ``seed``."""
    if (board.get("seed"), board.get("episodes")) != (seed, episodes):
        raise CLIError(
            f"{flag} {source}: its draws are {board.get('episodes')} from seed {board.get('seed')}, "
            f"not {episodes} from {seed}"
        )


def _rows_of(cells: dict[str, dict], name: str) -> dict[str, dict]:
    """The rows of method ``name`` in a record's ``cells`` (``_record_cells``) by key, without what the board
    added to them (``_DERIVED``)."""
    return {
        key: {k: v for k, v in record["methods"][name].items() if k not in _DERIVED}
        for key, record in cells.items()
        if name in record.get("methods", {})
    }


def _record_cells(board: dict, protocol: Protocol, source: str, flag: str) -> dict[str, dict]:
    """An earlier record's cells by key, each checked against the protocol's (settings and fault)."""
    cells = {c.key: c for c in protocol.cells()}
    out = {}
    for record in board.get("cells", []):
        key = f"{record['task']}/{record['condition']}"
        cell = cells.get(key)
        if cell is None or record.get("settings") != cell.settings or record.get("fault") != cell.fault:
            raise CLIError(f"{flag} {source}: cell {key} differs from protocol {protocol.version}'s")
        out[key] = record
    return out


def agent_rows_from(
    board: dict, protocol: Protocol, seed: int, episodes: int, rev: str, flown: set, source: str = "the record"
) -> dict[str, tuple[dict, dict]]:
    """The agents of an earlier results record ``board`` that are not in ``flown``: by name, (its method
    record, its rows by cell key). Refuses a record of other draws, another protocol or other code (``rev``,
    ``code_revision``: the rows would not be this code's), or a cell whose settings or fault differ."""
    _check_draws(board, seed, episodes, source, "--agents-from")
    if board.get("protocol_digest") != protocol.digest:
        raise CLIError(f"--agents-from {source}: it was flown under another protocol than {protocol.version}")
    if board.get("code_revision") != rev:
        raise CLIError(f"--agents-from {source}: its rows were flown with other code ({board.get('code_revision')})")
    cells = _record_cells(board, protocol, source, "--agents-from")
    return {
        name: (info, _rows_of(cells, name))
        for name, info in board.get("methods", {}).items()
        if info.get("kind") == "agent" and name not in flown
    }


def _results(protocol, entries, cells, rows, episodes, seed, rev, reps) -> dict:
    scoring = protocol.scoring
    cap, floor, reference = float(scoring["cap"]), float(scoring["floor_deg"]), scoring["reference"]
    kinds = {e.name: e.kind for e in entries}
    out_cells = []
    scores: dict[str, dict[str, np.ndarray]] = {e.name: {} for e in entries}
    vs_best: dict[str, dict[str, np.ndarray]] = {e.name: {} for e in entries}
    bases = {e.name: e.base for e in entries if e.base is not None}
    vs_base: dict[str, dict[str, np.ndarray]] = {name: {} for name in bases}
    departures: dict[str, dict[str, int]] = {e.name: {} for e in entries}
    for cell in cells:
        # in the entries' order (the protocol's for its rows), whatever order the workers returned them in: of
        # rows flying a cell alike (a filtered row in still air) the first is the best
        methods = {e.name: rows[cell.key][e.name] for e in entries if e.name in rows[cell.key]}
        ref = methods[reference]
        best = _best_row(methods)
        best_row = methods[best]
        record = {
            "task": cell.task,
            "condition": cell.condition,
            "settings": cell.settings,
            "fault": cell.fault,
            "best_non_learned": best,
            "methods": {},
        }
        for name, m in methods.items():
            s = score(m["episode_rms_deg"], m["departed"], ref["episode_rms_deg"], ref["departed"], cap, floor)
            b = score(
                m["episode_rms_deg"], m["departed"], best_row["episode_rms_deg"], best_row["departed"], cap, floor
            )
            scores[name][cell.key], vs_best[name][cell.key] = s, b
            if name in bases:
                own = methods[bases[name]]
                vs_base[name][cell.key] = score(
                    m["episode_rms_deg"], m["departed"], own["episode_rms_deg"], own["departed"], cap, floor
                )
            departures[name][cell.key] = int(m["departures"])
            record["methods"][name] = {
                **{k: v for k, v in m.items() if k not in ("kind",)},
                "kind": m["kind"],
                "normalised_score": float(s.mean()),
                "normalised_scores": s.tolist(),
                "vs_best_non_learned": float(m["mean_episode_rms_error_deg"] / best_row["mean_episode_rms_error_deg"]),
                "vs_best_non_learned_scores": b.tolist(),
            }
        out_cells.append(record)
    aggregates = {"overall": aggregate(scores, departures, seed, reps=reps), "tasks": {}, "bootstrap_reps": reps}
    for task in dict.fromkeys(c.task for c in cells):
        keys = [c.key for c in cells if c.task == task]
        per = {n: {k: v for k, v in cs.items() if k in keys} for n, cs in scores.items()}
        dep = {n: {k: v for k, v in d.items() if k in keys} for n, d in departures.items()}
        aggregates["tasks"][task] = aggregate(per, dep, seed, reps=reps)
        per_best = {n: {k: v for k, v in cs.items() if k in keys} for n, cs in vs_best.items()}
        aggregates["tasks"][task]["vs_best_non_learned"] = aggregate(per_best, dep, seed, reps=reps)["methods"]
        per_base = {n: {k: v for k, v in cs.items() if k in keys} for n, cs in vs_base.items()}
        aggregates["tasks"][task]["vs_base"] = aggregate(per_base, dep, seed, reps=reps)["methods"]
    compute = {}
    for e in entries:
        values = [rows[c.key][e.name]["compute_per_control_step_s"] for c in cells if e.name in rows[c.key]]
        compute[e.name] = float(np.median(values)) if values else None
    return {
        "protocol": protocol.version,
        "protocol_digest": protocol.digest,
        "code_revision": rev,
        "episodes": episodes,
        "seed": seed,
        "protocol_draws": episodes == int(protocol.draws["episodes"]) and seed == int(protocol.draws["test_seed"]),
        "conditions": list(dict.fromkeys(c.condition for c in cells)),
        "scoring": dict(protocol.scoring),
        "methods": {
            e.name: {
                "kind": kinds[e.name],
                "tasks": list(e.tasks),
                "cells": [c.key for c in cells if e.name in rows[c.key]],
                "compute_per_control_step_s": compute[e.name],
                "command": e.command,
                **({"base": e.base} if e.base is not None else {}),
            }
            for e in entries
        },
        "cells": out_cells,
        "aggregates": aggregates,
    }


def agent_tasks(protocol: Protocol, meta: dict) -> tuple[str, ...]:
    """The protocol's tasks an agent is scored on: its own task's (both (phi, alpha, beta) envelopes for a
    (phi, alpha, beta) agent), or the sequences for an agent trained on maneuver sequences (its observation
    holds the sequence's entries, which a single task's env does not write)."""
    kwargs = meta.get("env_kwargs") or {}
    env_id = meta.get("env_id")
    spec = gym.spec(env_id).kwargs if env_id in gym.registry else {}
    if kwargs.get("sequence", spec.get("sequence")) is not None:
        return tuple(t for t, settings in protocol.tasks.items() if settings.get("sequence") is not None)
    task = kwargs.get("task") or spec.get("task") or "phi_alpha_beta"
    return tuple(t for t, settings in protocol.tasks.items() if settings.get("task") == task)


def filter_gain(results: dict, task: str) -> dict:
    """What the attitude filter's rows change in one task of a board: per cell its best row beside the best
    row without the filter (by departures, then mean episode RMS, as the board picks), and the IQM [95 % CI]
    of the per-draw scores of the first against the second (``benchmark.score``)."""
    scores, departures, lines = {}, {}, []
    for c in (c for c in results["cells"] if c["task"] == task):
        plain = {n: m for n, m in c["methods"].items() if m["kind"] == "non_learned" and not n.startswith(FILTERED)}
        ref = min(plain, key=lambda n: (plain[n]["departures"], plain[n]["mean_episode_rms_error_deg"]))
        best, r = c["methods"][c["best_non_learned"]], plain[ref]
        scores[c["condition"]] = score(best["episode_rms_deg"], best["departed"], r["episode_rms_deg"], r["departed"])
        departures[c["condition"]] = best["departures"]
        lines.append(
            {
                "condition": c["condition"],
                "best": c["best_non_learned"],
                "unfiltered": ref,
                "median_score": float(np.median(scores[c["condition"]])),
                "departures": (best["departures"], r["departures"]),
                "mean": (best["mean_episode_rms_error_deg"], r["mean_episode_rms_error_deg"]),
            }
        )
    agg = aggregate({"x": scores}, {"x": departures}, seed=0)["methods"]["x"]
    return {"cells": lines, "iqm": agg["iqm"], "iqm_ci95": agg["iqm_ci95"]}


def best_agent(results: dict, task: str) -> str | None:
    """The task's best agent on a board: the lowest IQM against each cell's best non-learned row (None
    where no agent flies the task)."""
    agg = results["aggregates"]["tasks"][task]["vs_best_non_learned"]
    agents = [n for n in agg if results["methods"][n]["kind"] == "agent"]
    return min(agents, key=lambda n: agg[n]["iqm"]) if agents else None


def ceiling_per_cell(results: dict, task: str) -> list[dict]:
    """Cell by cell of ``task``, where the ceiling flew: the cell's best non-learned row, the ceiling and the
    task's best agent (by its IQM against each cell's best), each cell's IQM [95 % CI] of the ceiling's and of
    that agent's per-draw scores against the best row (the board's ``vs_best_non_learned_scores``, through
    ``aggregate``), with the means and departures; a ceiling above 0.8 there says the cell is out of the MPC's
    reach as well."""
    ceilings = [n for n, m in results["methods"].items() if m["kind"] == "ceiling"]
    agent = best_agent(results, task)
    lines = []
    for c in (c for c in results["cells"] if c["task"] == task):
        ceiling = next((n for n in ceilings if n in c["methods"]), None)
        if ceiling is None:
            continue
        line = {"condition": c["condition"], "best": c["best_non_learned"], "ceiling": ceiling, "agent": agent}
        for key, name in (("best", c["best_non_learned"]), ("ceiling", ceiling), ("agent", agent)):
            m = c["methods"].get(name)
            if m is None:
                continue
            line[f"{key}_mean"], line[f"{key}_departures"] = m["mean_episode_rms_error_deg"], m["departures"]
            if key != "best":
                x = {c["condition"]: m["vs_best_non_learned_scores"]}
                a = aggregate({key: x}, {key: {c["condition"]: m["departures"]}}, seed=0)
                line[f"{key}_iqm"] = a["methods"][key]["iqm"]
                line[f"{key}_iqm_ci95"] = a["methods"][key]["iqm_ci95"]
        lines.append(line)
    return lines


def selector_bound(results: dict, task: str, with_ceiling: bool = False) -> dict | None:
    """A bound on switching among the laws: a supervisor that knew, draw by draw, which of the board's
    non-learned rows (``with_ceiling``: and the ceiling) flies that draw best. Each draw scores the lowest of
    those rows' per-draw scores against the cell's best row (the board's ``vs_best_non_learned_scores``,
    scored with the protocol's cap and floor), and departs only where every row departs.
    Returns its IQM [95 % CI] over the task's cells (``aggregate``), its median, and per cell its departures
    beside the best row's; an IQM above 0.8 says no switch among these rows, however chosen, meets the
    agents' goal on these draws. None ``with_ceiling`` where the ceiling did not fly every cell of ``task``."""
    kinds = ("non_learned", "ceiling") if with_ceiling else ("non_learned",)
    task_cells = [c for c in results["cells"] if c["task"] == task]
    if with_ceiling and not all(any(m["kind"] == "ceiling" for m in c["methods"].values()) for c in task_cells):
        return None
    scores, departures, cells = {}, {}, []
    for c in task_cells:
        best = c["methods"][c["best_non_learned"]]
        rows = [m for m in c["methods"].values() if m["kind"] in kinds]
        scores[c["condition"]] = np.min([m["vs_best_non_learned_scores"] for m in rows], axis=0)
        departures[c["condition"]] = int(np.all([m["departed"] for m in rows], axis=0).sum())
        cells.append({"condition": c["condition"], "departures": (departures[c["condition"]], best["departures"])})
    agg = aggregate({"x": scores}, {"x": departures}, seed=0)["methods"]["x"]
    pooled = np.concatenate(list(scores.values()))
    return {"cells": cells, "iqm": agg["iqm"], "iqm_ci95": agg["iqm_ci95"], "median": float(np.median(pooled))}


def _best_row(methods: dict) -> str:
    """A cell's best non-learned row as the board picks it among its ``methods``: fewest departures, then the
    lowest mean episode RMS, the first in their order on a tie."""
    rows = {n: m for n, m in methods.items() if m["kind"] == "non_learned"}
    return min(rows, key=lambda n: (rows[n]["departures"], rows[n]["mean_episode_rms_error_deg"]))


def condition_switch_bound(chosen_on: dict, scored_on: dict, task: str) -> dict:
    """What the goal's comparator owes to being chosen on the draws it is scored on: a supervisor that knew
    each draw's condition and flew that cell's best non-learned row as picked on another set of draws
    (``chosen_on``'s), scored on ``scored_on``'s draws against the best row picked there, as an agent is
    (``vs_best_non_learned_scores``; the goal's checks of departures and mean per cell). Returns its IQM
    [95 % CI] over the task's cells (``aggregate``) and per cell the row flown, whether it is the scored
    set's best, its departures and mean beside that best row's; cells departing more or with a higher
    mean than the best row show what the goal's per-cell checks ask beyond the draws' noise."""
    if chosen_on.get("protocol_digest") != scored_on.get("protocol_digest"):
        raise CLIError(
            f"condition switch: the two boards fly other protocols "
            f"({chosen_on.get('protocol_digest')} and {scored_on.get('protocol_digest')})"
        )
    if chosen_on.get("seed") == scored_on.get("seed"):
        raise CLIError(f"condition switch: both boards fly the draws from seed {scored_on.get('seed')}")
    chosen = {c["condition"]: c for c in chosen_on["cells"] if c["task"] == task}
    scores, departures, cells = {}, {}, []
    for c in (c for c in scored_on["cells"] if c["task"] == task):
        if c["condition"] not in chosen:
            raise CLIError(f"condition switch: the choosing board has no cell {task}/{c['condition']}")
        name = _best_row(chosen[c["condition"]]["methods"])
        row, best = c["methods"][name], c["methods"][c["best_non_learned"]]
        scores[c["condition"]] = np.asarray(row["vs_best_non_learned_scores"], dtype=float)
        departures[c["condition"]] = int(row["departures"])
        cells.append(
            {
                "condition": c["condition"],
                "row": name,
                "is_best": name == c["best_non_learned"],
                "departures": (int(row["departures"]), int(best["departures"])),
                "mean": (row["mean_episode_rms_error_deg"], best["mean_episode_rms_error_deg"]),
            }
        )
    agg = aggregate({"x": scores}, {"x": departures}, seed=0)["methods"]["x"]
    return {
        "cells": cells,
        "iqm": agg["iqm"],
        "iqm_ci95": agg["iqm_ci95"],
        "departing_more": [c["condition"] for c in cells if c["departures"][0] > c["departures"][1]],
        "higher_mean": [c["condition"] for c in cells if c["mean"][0] > c["mean"][1]],
    }
