"""The held-out robustness suite: the inversion baseline and agents on the same draws.

Each method flies ``episodes`` held-out episodes (sub-env i reset with seed ``seed + i``: perturbed
aircraft and maneuver; the draws depend only on the seed and the suite's settings, not on the method)
plus the task's nominal paper scenario, and optionally each fault. Metrics per method, each with a 95 %
bootstrap interval over episodes:

* ``rms_error_deg``: RMS tracking error pooled over every control sample of every episode and over the
  tracked angles (phi/alpha|theta/beta, or alpha/beta for the p task); per output too;
* ``nmae``: mean over episodes of the episode's normalised mean absolute error;
* ``max_abs_u_deg``: mean over episodes of the episode's max |surface|; ``control_effort_deg``: mean
  over episodes of the RMS surface deflection (mean of the three surfaces);
* ``departures``: episodes ended by a termination other than the time limit.

A departed episode's samples stop at its departure, so the pooled RMS also falls when departures come
earlier; ``mean_episode_rms_error_deg`` (per-episode RMS averaged), ``rms_error_deg_completed_episodes``
and ``mean_episode_samples`` are reported beside it to show that.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from gymnasium.vector import AutoresetMode

from inversion_gym import ATTITUDE_FILTER_S, LAG_COMPENSATION
from inversion_gym.envs import EnvConfig, ManeuverVectorEnv
from inversion_gym.envs.config import Fault
from inversion_gym.inversion import tracked_slots
from inversion_gym.saturation import SATURATION_MODES

from .expert import IncrementalExpert, InversionExpert

__all__ = [
    "BASELINES",
    "Method",
    "EpisodeRecord",
    "baseline_method",
    "incremental_method",
    "held_method",
    "zero_action",
    "HELD",
    "NON_LEARNED",
    "non_learned_method",
    "base_method_name",
    "agent_method",
    "run_method",
    "episode_rms",
    "scored_task",
    "summarise",
    "evaluate_method",
]

#: The env arguments an agent brings with it (its interface); the suite sets the rest.
_AGENT_FIELDS = EnvConfig.agent_fields()
#: An agent's base settings the incremental expert does not take from it (``incremental_method``).
_BASE_FIELDS = ("incremental_deg", "incremental_hold", "lag_compensation", "attitude_filter_s")


@dataclasses.dataclass
class Method:
    name: str
    predict: Callable  # obs (N, 36) -> actions (N, 3)
    env_kwargs: dict


@dataclasses.dataclass
class EpisodeRecord:
    rms_per_output: np.ndarray  # (3,) deg (deg/s for p - p_c)
    samples: int
    nmae: float
    max_abs_u: np.ndarray  # (3,) deg
    rms_u: np.ndarray  # (3,) deg
    termination: str
    trace: dict | None = None
    rms_tracked: float = 0.0  # deg: the episode's RMS over its tracked-angle errors (info rms_error_deg)
    tracked_errors: int = 0  # how many tracked-angle errors it pools


#: The baselines the suite can fly: the paper's law and its saturation-aware variants (zero residual).
BASELINES = ("inversion", *SATURATION_MODES[1:])


def baseline_method(name: str = "inversion") -> Method:
    """The paper's law (``"inversion"``) or a saturation-aware law (``inversion_gym.saturation``), flown with
    a zero residual."""
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; valid choices are {list(BASELINES)}")
    expert = InversionExpert("residual")
    return Method(name, lambda obs: expert.predict(obs)[0], {} if name == "inversion" else {"saturation": name})


def incremental_method(env_kwargs: dict | None = None, law: str | None = None) -> Method:
    """The ``IncrementalExpert`` (INDI-style mismatch canceller), by default with a 20 deg residual at
    200 Hz on the paper's law; ``env_kwargs`` (e.g. an agent's) override, observe_mismatch forced on, but for
    an incremental agent's own correction and lag compensation (``_BASE_FIELDS``: the expert adds its own
    correction, and its compensated and filtered twins are ``compensated+incremental`` and
    ``filtered+incremental``). With ``law`` (a saturation mode) it
    flies on that law and is named ``incremental+LAW``."""
    kwargs = {"residual_scale_deg": (20.0, 20.0, 20.0), "clip_command": True}
    kwargs.update({k: v for k, v in (env_kwargs or {}).items() if k in _AGENT_FIELDS and k not in _BASE_FIELDS})
    kwargs.update(observe_mismatch=True, action_mode="residual")
    name = "incremental"
    if law is not None:
        if law not in BASELINES[1:]:
            raise ValueError(f"unknown law {law!r} for the incremental expert; valid choices are {list(BASELINES[1:])}")
        kwargs["saturation"], name = law, f"incremental+{law}"
    expert = IncrementalExpert(kwargs["residual_scale_deg"])
    return Method(name, lambda obs: expert.predict(obs)[0], kwargs)


#: The prefix of the incremental correction held while the anti-windup holds the integrators, as the
#: incremental agents fly it: the env's own correction (``incremental_deg`` at ``HELD_INCREMENTAL_DEG`` with
#: ``incremental_hold``) under a zero action, an incremental agent's base with its residual at zero.
HELD = "held+"
HELD_INCREMENTAL_DEG = (20.0, 20.0, 20.0)
#: The laws the correction can be held on: those with the anti-windup (the hold is the anti-windup's).
_HELD_LAWS = tuple(law for law in BASELINES if "anti_windup" in law)


def zero_action(obs):
    """A zero action per observation row: the residual at zero, the base law alone."""
    return np.zeros((len(obs), 3), np.float32)


def held_method(law: str) -> Method:
    """The incremental correction held while the anti-windup holds (``HELD``) on ``law``, named
    ``held+incremental+LAW``: the env's correction under a zero action, an incremental agent's base."""
    if law not in _HELD_LAWS:
        valid = list(_HELD_LAWS)
        raise ValueError(f"unknown law {law!r} for the held incremental correction; valid choices are {valid}")
    kwargs = {
        "action_mode": "residual",
        "clip_command": True,
        "incremental_deg": HELD_INCREMENTAL_DEG,
        "incremental_hold": True,
        "saturation": law,
    }
    return Method(f"{HELD}incremental+{law}", zero_action, kwargs)


#: The non-learned methods by name: the paper's law, each saturation-aware law, the incremental expert on
#: the paper's law and on each saturation-aware law, the held correction on each law with the anti-windup.
_UNCOMPENSATED = (
    *BASELINES,
    "incremental",
    *(f"incremental+{law}" for law in BASELINES[1:]),
    *(f"{HELD}incremental+{law}" for law in _HELD_LAWS),
)
#: The prefix of a non-learned method flown through the actuators' lag compensation at ``LAG_COMPENSATION``.
COMPENSATED = "compensated+"
_UNFILTERED = (*_UNCOMPENSATED, *(COMPENSATED + name for name in _UNCOMPENSATED))
#: The prefix of a non-learned method that flies the complementary attitude filter's (phi, theta) at
#: ``ATTITUDE_FILTER_S`` (the env's ``attitude_filter_s``) in place of the attitude gyros'.
FILTERED = "filtered+"
NON_LEARNED = (*_UNFILTERED, *(FILTERED + name for name in _UNFILTERED))


def non_learned_method(name: str) -> Method:
    """A non-learned method by its name (``NON_LEARNED``); ``compensated+NAME`` is NAME through the
    actuators' lag compensation (the env's ``lag_compensation`` at ``LAG_COMPENSATION``), ``filtered+NAME``
    NAME on the complementary attitude filter's estimate (``attitude_filter_s`` at ``ATTITUDE_FILTER_S``);
    ``held+incremental+LAW`` is ``held_method``."""
    #: prefix: (the names it may stand before, the env setting it adds)
    prefixes = {
        FILTERED: (_UNFILTERED, {"attitude_filter_s": ATTITUDE_FILTER_S}),
        COMPENSATED: (_UNCOMPENSATED, {"lag_compensation": LAG_COMPENSATION}),
    }
    for prefix, (inner_names, setting) in prefixes.items():
        if name.startswith(prefix):
            inner = name.removeprefix(prefix)
            if inner not in inner_names:
                raise ValueError(f"unknown non-learned method {name!r}; valid choices are {list(NON_LEARNED)}")
            method = non_learned_method(inner)
            return Method(name, method.predict, {**method.env_kwargs, **setting})
    if name.startswith(HELD + "incremental+"):
        return held_method(name.removeprefix(HELD + "incremental+"))
    if name == "incremental":
        return incremental_method()
    if name.startswith("incremental+"):
        return incremental_method(law=name.removeprefix("incremental+"))
    if name in BASELINES:
        return baseline_method(name)
    raise ValueError(f"unknown non-learned method {name!r}; valid choices are {list(NON_LEARNED)}")


def base_method_name(env_kwargs: dict) -> str | None:
    """The non-learned method an agent's env settings fly with a zero action (``NON_LEARNED``): the
    saturation-aware law named by ``saturation``, with ``incremental_deg`` its incremental variant, with
    ``incremental_hold`` too ``held+incremental+LAW``; with the compensation at ``LAG_COMPENSATION``,
    ``compensated+``, with the filter at ``ATTITUDE_FILTER_S``, ``filtered+``. None if the settings name no
    such method: the direct action mode, a mapping of saturation options, a held correction of another
    bound, another compensation or time constant."""
    law = env_kwargs.get("saturation") or "inversion"
    if not isinstance(law, str) or env_kwargs.get("action_mode") == "direct":
        return None
    if env_kwargs.get("incremental_hold"):
        if tuple(env_kwargs.get("incremental_deg") or ()) != HELD_INCREMENTAL_DEG:
            return None
        law = f"{HELD}incremental+{law}"
    elif env_kwargs.get("incremental_deg") is not None:
        law = "incremental" if law in ("inversion", "none") else f"incremental+{law}"
    lag = env_kwargs.get("lag_compensation")
    if lag is not None:
        if lag != LAG_COMPENSATION:
            return None
        law = COMPENSATED + law
    tau = env_kwargs.get("attitude_filter_s")
    if tau is not None:
        if tau != ATTITUDE_FILTER_S:
            return None
        law = FILTERED + law
    return law if law in NON_LEARNED else None


def agent_method(name: str, model, meta: dict) -> Method:
    kwargs = {k: v for k, v in (meta.get("env_kwargs") or {}).items() if k in _AGENT_FIELDS}
    return Method(name, lambda obs: model.predict(obs, deterministic=True)[0], kwargs)


SUITE_CHUNK = 1024  # draws flown at once: the suite's memory stays that of one chunk, whatever the draws


def run_method(
    method: Method, suite_kwargs: dict, seeds: list[int], options: dict | None = None, trace: int | None = None
) -> list[EpisodeRecord]:
    """Fly one episode per seed, ``SUITE_CHUNK`` at a time in a batched env; ``trace`` = index of an episode
    whose time history is kept (for the overlay plot). What is kept per draw is its ``EpisodeRecord``."""
    kwargs = {**method.env_kwargs, **suite_kwargs}
    records: list[EpisodeRecord] = []
    for start in range(0, len(seeds), SUITE_CHUNK):
        chunk = seeds[start : start + SUITE_CHUNK]
        kept = trace - start if trace is not None and 0 <= trace - start < len(chunk) else None
        records += _run_chunk(method, kwargs, chunk, options, kept)
    return records


def _run_chunk(method: Method, kwargs: dict, seeds: list[int], options, trace: int | None) -> list[EpisodeRecord]:
    n = len(seeds)
    venv = ManeuverVectorEnv(n, autoreset_mode=AutoresetMode.DISABLED, **kwargs)
    obs, info = venv.reset(seed=seeds, options=options)
    done = np.zeros(n, bool)
    final: list = [None] * n
    hist = {"t": [], "x": [], "u": [], "yc": [], "err": [], "ref": [], "task": []} if trace is not None else None
    while not done.all():
        actions = np.asarray(method.predict(obs), dtype=np.float32).reshape(n, 3)
        obs, _, term, trunc, info = venv.step(actions)
        if hist is not None and not done[trace]:  # copies of one row each (a row view would keep all N alive)
            hist["t"].append(float(info["t"][trace]))
            hist["x"].append(venv.states[trace].copy())
            hist["u"].append(info["u_applied"][trace].copy())
            hist["yc"].append(venv.rate_commands[trace].copy())
            hist["err"].append(np.radians(info["tracking_error_deg"][trace]))
            hist["ref"].append(venv.commanded[trace].copy())
            hist["task"].append(int(venv.active_tasks[trace]))
        ended = (term | trunc) & ~done
        for i in np.flatnonzero(ended):
            final[i] = EpisodeRecord(
                info["rms_error_deg_per_output"][i].copy(),
                int(info["samples"][i]),
                float(info["nmae"][i]),
                info["max_abs_u_deg"][i].copy(),
                info["rms_u_deg"][i].copy(),
                str(info["termination"][i]),
                rms_tracked=float(info["rms_error_deg"][i]),
                tracked_errors=int(info["tracked_errors"][i]),
            )
        done |= term | trunc
    venv.close()
    if hist is not None:
        final[trace].trace = {k: np.array(v) for k, v in hist.items()}
    return final


def _bootstrap(stat: Callable[[np.ndarray], float], n: int, rng: np.random.Generator, reps: int = 1000):
    idx = rng.integers(0, n, size=(reps, n))
    values = np.array([stat(row) for row in idx])
    return [float(np.percentile(values, 2.5)), float(np.percentile(values, 97.5))]


def scored_task(settings: dict) -> str:
    """The task a suite scores: the env's, or ``"sequence"`` for maneuver sequences (whose phases track
    different outputs: every tracked-angle error is pooled)."""
    return "sequence" if settings.get("sequence") is not None else settings.get("task", "phi_alpha_beta")


def episode_rms(records: list[EpisodeRecord], task: str) -> np.ndarray:
    """Each episode's RMS tracking error (deg) over the tracked angles."""
    if task == "sequence":
        return np.array([r.rms_tracked for r in records])
    tracked = tracked_slots(task)
    return np.array([math.sqrt(np.mean(r.rms_per_output[tracked] ** 2)) for r in records])


def summarise(records: list[EpisodeRecord], task: str, seed: int = 0) -> dict:
    """Metrics over episodes with 95 % bootstrap intervals (see the module docstring). For ``"sequence"``
    the pooled RMS is over every tracked-angle error of every phase, and the per-output entries are slot by
    slot across phases (slot 0 mixes the bank and the roll-rate errors there)."""
    sequence = task == "sequence"
    tracked = slice(0, 3) if sequence else tracked_slots(task)
    sq = np.array([r.rms_per_output**2 * r.samples for r in records])  # (E, 3) sums of squares
    ns = np.array([r.samples for r in records], dtype=float)
    sq_tracked = np.array([r.rms_tracked**2 * r.tracked_errors for r in records])
    n_tracked = np.array([r.tracked_errors for r in records], dtype=float)
    nmae = np.array([r.nmae for r in records])
    umax = np.array([r.max_abs_u for r in records])
    urms = np.array([r.rms_u.mean() for r in records])
    dep = np.array([r.termination != "time_limit" for r in records])
    rng = np.random.default_rng(seed)
    n = len(records)
    ep_rms = episode_rms(records, task)

    def pooled(rows, cols=tracked):
        if sequence and cols is tracked:
            return float(math.sqrt(sq_tracked[rows].sum() / max(n_tracked[rows].sum(), 1.0)))
        return float(math.sqrt(sq[rows][:, cols].sum() / (ns[rows].sum() * sq[:, cols].shape[1])))

    all_rows = np.arange(n)
    out = {
        "episodes": n,
        "rms_error_deg": pooled(all_rows),
        "rms_error_deg_ci95": _bootstrap(pooled, n, rng),
        "rms_error_deg_per_output": [pooled(all_rows, slice(j, j + 1)) for j in range(3)],
        "median_episode_rms_error_deg": float(np.median(ep_rms)),
        "mean_episode_rms_error_deg": float(ep_rms.mean()),
        "mean_episode_rms_error_deg_ci95": _bootstrap(lambda r: ep_rms[r].mean(), n, rng),
        # None (JSON null) when every episode departed: there is no completed episode to pool
        "rms_error_deg_completed_episodes": pooled(np.flatnonzero(~dep)) if (~dep).any() else None,
        "mean_episode_samples": float(ns.mean()),
        "nmae": float(nmae.mean()),
        "nmae_ci95": _bootstrap(lambda r: nmae[r].mean(), n, rng),
        "max_abs_u_deg": umax.mean(axis=0).tolist(),
        "max_abs_u_deg_ci95": [_bootstrap(lambda r, j=j: umax[r, j].mean(), n, rng) for j in range(3)],
        "control_effort_deg": float(urms.mean()),
        "control_effort_deg_ci95": _bootstrap(lambda r: urms[r].mean(), n, rng),
        "departures": int(dep.sum()),
        "departures_ci95": _bootstrap(lambda r: float(dep[r].sum()), n, rng),
        "terminations": {
            k: int(v) for k, v in zip(*np.unique([r.termination for r in records], return_counts=True), strict=False)
        },
    }
    return out


def evaluate_method(
    method: Method,
    suite_kwargs: dict,
    seeds: list[int],
    seed: int = 0,
    trace: int | None = None,
    options: dict | None = None,
    nominal_draws: int = 1,
):
    """The suite's summary of one method on the held-out draws ``seeds`` plus the task's nominal paper
    scenario (``nominal_rms_error_deg``, ``nominal_departures``); returns (summary, records). ``options``
    (a fault, say) are every draw's and the nominal flight's reset options. The nominal scenario flies on the
    nominal aircraft once per seed of the first ``nominal_draws`` draws (each its own turbulence and sensor
    noise; at most all of them), and its error is the RMS pooled over those flights."""
    if nominal_draws < 1:
        raise ValueError(f"nominal_draws must be at least 1, not {nominal_draws}")
    task = scored_task(suite_kwargs)
    records = run_method(method, suite_kwargs, seeds, options=options, trace=trace)
    summary = summarise(records, task, seed=seed)
    nominal_kwargs = {**suite_kwargs, "uncertainty": "none"}
    # a sequence's nominal flight: the nominal aircraft on the draw's sequence (no paper scenario)
    nominal_options = dict(options or {}) if task == "sequence" else {**(options or {}), "scenario": "nominal"}
    flights = run_method(method, nominal_kwargs, seeds[:nominal_draws], options=nominal_options or None)
    nominal = summarise(flights, task)
    summary["nominal_rms_error_deg"] = nominal["rms_error_deg"]
    summary["nominal_departures"] = nominal["departures"]
    summary["nominal_episodes"] = len(flights)
    return summary, records


def fly_episode(policy, env, seed: int | None = None, options: dict | None = None, on_step=None) -> dict:
    """Fly one episode of a single env with an SB3-style policy (deterministic); returns the last info.
    ``on_step(env)`` runs after every step (a renderer, for example)."""
    obs, info = env.reset(seed=seed, options=options)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs, deterministic=True)[0])
        done = terminated or truncated
        if on_step is not None:
            on_step(env, done)
    return info


def parse_faults(specs: list[str] | None) -> list[Fault]:
    return [Fault.parse(s) for s in specs or []]
