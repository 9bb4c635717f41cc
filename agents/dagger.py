"""DAgger (Ross, Gordon and Bagnell, AISTATS 2011): the offset-free MPC distilled into a residual SAC actor.

The teacher is ``mpc.MPCController`` planned on the law's design model with the offset-free estimate: it
knows what the law knows (the design model, the actuators' limits and lag) plus the commanded maneuver
ahead, and it labels from the true state. The student is an SB3 SAC actor that sees only the env's
observation (with the model mismatch, and with ``observe_command`` the commanded maneuver too). Iteration 0
records the teacher's own flights; every later iteration flies the student (with ``teacher_share`` > 0 the
teacher flies each agent step with that probability: DAgger's mixture policy) on new training draws, labels
each state it visits with the teacher's action and refits the actor on all the data so far (behaviour
cloning, ``bc.behaviour_clone``). After each iteration the student flies the validation draws alone; the
zip of each iteration is kept (``student_<k>.zip``), with the env settings the suite rebuilds, beside
``history.json`` and the labels (``data.npz``).

With ``law_skip`` the student's actor outputs the surface commands and subtracts the law's
(``skip.LawSkipSACPolicy``). ``conditions`` (the benchmark protocol's condition names, or ``all``)
flies training draw k under condition k modulo their number (its turbulence, sensor noise and fault, as a
recipe's ``conditions``: ``benchmark.condition_parts``), the teacher still labelling from the true state, and
validates the student on ``validation_episodes`` draws of each. ``train_envelope`` draws the new training
maneuvers from a part of the envelope; the student's zip and its validation keep the env's default.
``env_from`` (a saved agent's zip) puts the student on that agent's env instead (``base_env_kwargs``): its
base law and everything around it, the residual reaching every surface, so that the agent and the student
share one env and one action's meaning up to the residual scale. ``resume`` continues an earlier run's
folder (its last student flies, its labels are kept); with ``refit`` a fresh student is first fitted on the
resumed labels (``REFIT_SCHEDULE``), for example to change its architecture.

    python -m inversion_gym.agents.dagger --out logs/dagger [--iterations 5] [--episodes 64] [--workers 2]
        [--observe-command] [--teacher-share P] [--law-skip] [--resume DIR [--refit]]
        [--train-envelope KEY:[LO,HI] ...] [--conditions all | NAME ...] [--env-from AGENT.zip]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from inversion_gym.envs.config import EnvConfig

from .bc import behaviour_clone
from .benchmark import condition_parts, load_protocol
from .errors import CLIError
from .files import atomic_file, write_text_atomic
from .loading import load_agent
from .mpc import MPCController, MPCSettings
from .residual import ALGOS, zero_init_actor
from .seeds import VALIDATION_SEED
from .skip import LawSkipSACPolicy
from .yaml12 import parse_kv
from .zips import META_KEY, zip_data

__all__ = [
    "ENV_ID",
    "ENV_KWARGS",
    "COMMAND_KWARGS",
    "DAggerConfig",
    "base_env_kwargs",
    "resolve_conditions",
    "validate_conditions",
    "teacher_episode",
    "validate",
    "new_student",
    "run",
    "episode_rms",
]

ENV_ID = "InversionGym/PhiAlphaBeta-v0"
#: The actuators' position limits (deg).
LIMITS_DEG = EnvConfig().position_limits_deg
#: The student's env: the hedged law (anti-windup and governor), the mismatch observed, a residual that
#: reaches every surface position from any clipped law command (twice the position limits).
ENV_KWARGS = {
    "uncertainty": "uniform",
    "spread": 0.3,
    "actuators": "realistic",
    "saturation": "anti_windup+governor",
    "action_repeat": 4,
    "clip_command": True,
    "clip_inversion": True,
    "observe_mismatch": True,
    "residual_scale_deg": [2 * v for v in LIMITS_DEG],
}
#: ``observe_command``: the student also sees the commanded maneuver, its distance to go and lambda_c, which
#: the teacher plans on (its preview).
COMMAND_KWARGS = {**ENV_KWARGS, "observe_command": True}
TRAIN_SEED = 0  # training draws: TRAIN_SEED + iteration * 10_000 + episode
#: ``refit``: (epochs, Adam step) of the fresh student's fit on the resumed data, the step falling.
REFIT_SCHEDULE = ((30, 1e-3), (20, 3e-4), (20, 1e-4))
INITIAL_LOG_STD = -3.0
#: The teacher: the offset-free MPC on the design model, labelling from the true state.
TEACHER = MPCSettings(model="design", offset_free=True, measured=False)


@dataclasses.dataclass(frozen=True)
class DAggerConfig:
    """A DAgger run's settings (see the module docstring)."""

    iterations: int = 5
    episodes: int = 64
    workers: int = 2
    epochs: int = 40
    learning_rate: float = 1e-3
    net_arch: tuple[int, ...] = (256, 256)
    validation_episodes: int = 100
    seed: int = 0
    observe_command: bool = False
    teacher_share: float = 0.0
    law_skip: bool = False
    train_envelope: dict | None = None
    refit: bool = False
    conditions: tuple[str, ...] | None = None
    env_from: str | None = None

    @property
    def env_kwargs(self) -> dict:
        if self.env_from is not None:
            return base_env_kwargs(self.env_from, self.observe_command)
        return COMMAND_KWARGS if self.observe_command else ENV_KWARGS

    def condition_kwargs(self) -> dict[str, dict]:
        """Each condition's env settings (the student's, with the condition's), in order; without
        ``conditions`` the student's own under the name ``clean``."""
        if self.conditions is None:
            return {"clean": self.env_kwargs}
        hyper = {"conditions": list(self.conditions), "n_envs": len(self.conditions), "env_kwargs": self.env_kwargs}
        return dict(zip(self.conditions, (kwargs for _, kwargs in condition_parts(hyper)), strict=True))


def base_env_kwargs(path, observe_command: bool = False) -> dict:
    """The student's env on the base of the saved agent ``path`` (``env_from``): the agent's recorded env
    settings (its law, compensation, incremental correction, filter and residual gate), with the residual
    reaching every surface from any clipped law command (``ENV_KWARGS``' scale, ``clip_inversion``), the
    teacher's weights on the tracked outputs equal (``reward_error_scale_deg`` 1, the default: the MPC weighs
    the outputs by the reward's scales) and no residual penalty; the command observed with ``observe_command``
    or where the agent observes it. The agent's action times its residual scale over this one is the agent's
    own residual in this env. Read from the zip's JSON record, nothing unpickled; an agent that is not a
    residual on a (phi, alpha, beta) law is refused in one line."""
    meta = zip_data(path).get(META_KEY)
    kwargs = dict(meta.get("env_kwargs") or {}) if isinstance(meta, dict) else {}
    if not kwargs:
        raise CLIError(f"env from {path}: the zip records no env settings (not saved by this package's train.py)")
    task = kwargs.pop("task", "phi_alpha_beta")
    flown = "sequences" if kwargs.get("sequence") is not None else task
    if flown != "phi_alpha_beta":
        raise CLIError(f"env from {path}: it flies {flown}; the ceiling teaches the (phi, alpha, beta) task")
    if kwargs.get("action_mode", "residual") != "residual":
        raise CLIError(f"env from {path}: it flies in {kwargs['action_mode']} mode; the student is a residual on a law")
    kwargs.update(
        residual_scale_deg=ENV_KWARGS["residual_scale_deg"],
        clip_inversion=True,
        reward_error_scale_deg=1.0,
        residual_penalty=0.0,
    )
    if observe_command:
        kwargs["observe_command"] = True
    return kwargs


def resolve_conditions(names) -> tuple[str, ...] | None:
    """``all`` or protocol condition names as a tuple of names (None stays None); an unknown name is refused
    (``Protocol.condition_names``)."""
    return None if names is None else tuple(load_protocol().condition_names(names, "conditions"))


def episode_rms(info) -> float:
    """An episode's RMS over the tracked outputs (deg), from its last info."""
    return float(np.sqrt(np.mean(np.square(info["rms_error_deg_per_output"]))))


def _env(env_kwargs):
    return gym.make(ENV_ID, **env_kwargs).unwrapped


_STUDENT: dict = {}


def _student(path):
    """The student saved at ``path``, loaded once per process."""
    if path not in _STUDENT:
        torch.set_num_threads(1)
        _STUDENT.clear()
        _STUDENT[path] = load_agent(path)[0]
    return _STUDENT[path]


def teacher_episode(job):
    """(observations, teacher actions, episode RMS deg, termination) of one flight of ``job`` = (seed, student
    zip or None, env kwargs, teacher share, training envelope or None): the teacher flies if the student is
    None, else the student, and the teacher labels every state. With a teacher share > 0 the teacher flies
    each agent step with that probability (DAgger's mixture policy)."""
    seed, student, env_kwargs, teacher_share, envelope = job
    coin = np.random.default_rng(seed)
    env = _env(env_kwargs if envelope is None else {**env_kwargs, "envelope": envelope})
    cfg = env.config
    limits, scale = np.radians(cfg.position_limits_deg), np.radians(cfg.residual_scale_deg)
    teacher = MPCController(TEACHER)
    obs, _ = env.reset(seed=seed)
    teacher.reset(env)
    xs, ys = [], []
    while True:
        law = teacher.law(env)
        u = teacher.command(env)
        label = np.clip((u - law) / scale, -1.0, 1.0).astype(np.float32)
        xs.append(obs)
        ys.append(label)
        if student is None or (teacher_share > 0.0 and coin.random() < teacher_share):
            action = label
        else:
            action = _student(student).predict(obs, deterministic=True)[0]
        teacher.applied(np.clip(law + action.astype(float) * scale, -limits, limits))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return np.array(xs), np.array(ys), episode_rms(info), str(info["termination"])


def validate(path, episodes: int, env_kwargs=ENV_KWARGS) -> dict:
    """The student alone on the validation draws: mean and median episode RMS (deg), departures."""
    env = _env(env_kwargs)
    model = _student(path)
    rms, departures = [], 0
    for seed in range(VALIDATION_SEED, VALIDATION_SEED + episodes):
        obs, _ = env.reset(seed=seed)
        while True:
            obs, _, terminated, truncated, info = env.step(model.predict(obs, deterministic=True)[0])
            if terminated or truncated:
                break
        rms.append(episode_rms(info))
        departures += info["termination"] != "time_limit"
    return {
        "mean_episode_rms_deg": float(np.mean(rms)),
        "median_episode_rms_deg": float(np.median(rms)),
        "departures": int(departures),
        "per_episode": rms,
    }


def _validate_job(job) -> dict:
    return validate(*job)


def validate_conditions(pool, path, config: DAggerConfig) -> dict:
    """The student alone on ``validation_episodes`` validation draws of each condition, side by side in
    ``pool``: each condition's ``validate`` record, and over them all the mean and median episode RMS and the
    departures (``pooled``)."""
    kwargs = config.condition_kwargs()
    records = pool.map(_validate_job, [(path, config.validation_episodes, kw) for kw in kwargs.values()])
    rms = [r for record in records for r in record["per_episode"]]
    pooled = {
        "mean_episode_rms_deg": float(np.mean(rms)),
        "median_episode_rms_deg": float(np.median(rms)),
        "departures": int(sum(r["departures"] for r in records)),
        "per_episode": rms,
    }
    return {"pooled": pooled, **dict(zip(kwargs, records, strict=True))}


def new_student(seed: int, net_arch, env_kwargs=ENV_KWARGS, law_skip: bool = False):
    """A SAC model for the student (``law_skip``: ``skip.LawSkipSACPolicy``, whose actor outputs the surface
    commands and subtracts the law's, with the gain limits / residual scale)."""
    torch.set_num_threads(1)
    policy, policy_kwargs = "MlpPolicy", {"net_arch": list(net_arch)}
    if law_skip:
        scale = env_kwargs["residual_scale_deg"]
        policy = LawSkipSACPolicy
        policy_kwargs["skip_gain"] = tuple(lim / k for lim, k in zip(LIMITS_DEG, scale, strict=True))
    model = ALGOS["sac"](
        policy, gym.make(ENV_ID, **env_kwargs), seed=seed, device="cpu", policy_kwargs=policy_kwargs, buffer_size=1
    )
    setattr(model, META_KEY, {"algo": "sac", "env_id": ENV_ID, "env_kwargs": env_kwargs})
    # behaviour cloning fits the mean; the log std starts small, as train.py's residual runs do, so that SAC
    # can fine-tune the student (train.py's pretrain with the student's zip as the expert)
    zero_init_actor(model, INITIAL_LOG_STD)
    return model


def _write_history(out: Path, config: DAggerConfig, history) -> None:
    record = {"env_kwargs": config.env_kwargs, "args": dataclasses.asdict(config), "iterations": history}
    write_text_atomic(out / "history.json", json.dumps(record, indent=1))


def _refit(model, xs, ys, config: DAggerConfig, out: Path, iteration: int, pool) -> dict:
    """Fit the fresh ``model`` on the resumed data (``REFIT_SCHEDULE``), save it as
    ``student_<iteration>_refit.zip`` and validate it; returns its history row."""
    if not xs:
        raise CLIError("--refit needs the resumed run's data.npz")
    start = time.perf_counter()
    x, y = np.concatenate(xs), np.concatenate(ys)
    for epochs, lr in REFIT_SCHEDULE:
        losses = behaviour_clone(model, x, y, epochs=epochs, learning_rate=lr, seed=config.seed + epochs)
    path = out / f"student_{iteration}_refit.zip"
    model.save(path)
    checks = validate_conditions(pool, str(path), config)
    row = {
        "iteration": iteration,
        "flown_by": "refit",
        "samples": len(x),
        "final_bc_mse": losses[-1],
        "total_s": time.perf_counter() - start,
    }
    return _with_validation(row, checks, config)


def _with_validation(row: dict, checks: dict, config: DAggerConfig) -> dict:
    """The history row with its validation (``validate_conditions``' record): pooled, per condition where the
    run flies conditions, and the pooled episodes' RMS; the row without the episodes is printed."""
    row = {**row, "validation": {k: v for k, v in checks["pooled"].items() if k != "per_episode"}}
    if config.conditions is not None:
        per_condition = {name: rec for name, rec in checks.items() if name != "pooled"}
        row["validation_conditions"] = {
            name: {k: v for k, v in rec.items() if k != "per_episode"} for name, rec in per_condition.items()
        }
    print(row, flush=True)
    return {**row, "validation_per_episode": checks["pooled"]["per_episode"]}


def run(config: DAggerConfig, out: str | Path, resume: str | Path | None = None) -> list[dict]:
    """A DAgger run into the folder ``out`` (see the module docstring); returns its history rows."""
    if config.refit and resume is None:
        raise CLIError("refit needs resume")
    if config.train_envelope is not None:
        try:  # a bad range fails here, before any flight
            EnvConfig(task="phi_alpha_beta", envelope=config.train_envelope)
        except ValueError as exc:
            raise CLIError(f"train envelope: {exc}") from None
    env_kwargs = config.env_kwargs  # a zip that gives no student's env fails here, before any flight
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    flown_kwargs = list(config.condition_kwargs().values())
    model = new_student(config.seed, config.net_arch, env_kwargs, config.law_skip)
    xs, ys, history, student, first = [], [], [], None, 0
    with Pool(config.workers) as pool:  # one pool for the whole run, a refit's validation included
        if resume is not None:
            resume = Path(resume)
            earlier = json.loads((resume / "history.json").read_text())["iterations"]
            first = earlier[-1]["iteration"] + 1  # a resumed run's history starts where it resumed
            student = str(resume / f"student_{first - 1}.zip")
            if not config.refit:
                model.policy.load_state_dict(ALGOS["sac"].load(student, device="cpu").policy.state_dict())
            data = resume / "data.npz"
            if data.exists():
                with np.load(data) as d:
                    xs, ys = [d["observations"]], [d["labels"]]
            history = earlier if resume == out else []
            if config.refit:
                history.append(_refit(model, xs, ys, config, out, first - 1, pool))
                student = str(out / f"student_{first - 1}_refit.zip")
                _write_history(out, config, history)
        for it in range(first, first + config.iterations):
            start = time.perf_counter()
            seeds = range(TRAIN_SEED + it * 10_000, TRAIN_SEED + it * 10_000 + config.episodes)
            student_flew = student
            jobs = [
                (s, student, flown_kwargs[k % len(flown_kwargs)], config.teacher_share, config.train_envelope)
                for k, s in enumerate(seeds)
            ]
            flights = pool.map(teacher_episode, jobs)
            xs += [f[0] for f in flights]
            ys += [f[1] for f in flights]
            flown = [f[2] for f in flights]
            collect = time.perf_counter() - start
            losses = behaviour_clone(
                model,
                np.concatenate(xs),
                np.concatenate(ys),
                epochs=config.epochs,
                learning_rate=config.learning_rate,
                seed=config.seed + it,
            )
            student = str(out / f"student_{it}.zip")
            model.save(student)
            with atomic_file(out / "data.npz") as tmp:
                np.savez_compressed(tmp, observations=np.concatenate(xs), labels=np.concatenate(ys))
            checks = validate_conditions(pool, student, config)
            flown_by = "teacher" if student_flew is None else ("mixture" if config.teacher_share else "student")
            row = {
                "iteration": it,
                "flown_by": flown_by,
                "train_envelope": config.train_envelope,
                "samples": int(sum(len(x) for x in xs)),
                "flown_mean_episode_rms_deg": float(np.mean(flown)),
                "flown_departures": int(sum(f[3] != "time_limit" for f in flights)),
                "final_bc_mse": losses[-1],
                "collect_s": collect,
                "total_s": time.perf_counter() - start,
            }
            history.append(_with_validation(row, checks, config))
            _write_history(out, config, history)
    return history


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m inversion_gym.agents.dagger",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    defaults = DAggerConfig()
    parser.add_argument("--out", required=True, help="the run's folder")
    parser.add_argument("--iterations", type=int, default=defaults.iterations)
    parser.add_argument("--episodes", type=int, default=defaults.episodes, help="training draws per iteration")
    parser.add_argument("--workers", type=int, default=defaults.workers)
    parser.add_argument("--epochs", type=int, default=defaults.epochs)
    parser.add_argument("--learning-rate", type=float, default=defaults.learning_rate)
    parser.add_argument("--net-arch", type=int, nargs="+", default=list(defaults.net_arch))
    parser.add_argument("--validation-episodes", type=int, default=defaults.validation_episodes)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--observe-command", action="store_true", help="the student observes the command too")
    parser.add_argument("--teacher-share", type=float, default=0.0, help="DAgger's mixture: the teacher's share")
    parser.add_argument("--law-skip", action="store_true", help="the actor outputs the surface commands")
    parser.add_argument("--train-envelope", nargs="+", default=None, metavar="KEY:[LO,HI]")
    parser.add_argument("--resume", default=None, metavar="DIR", help="continue an earlier run's folder")
    parser.add_argument("--refit", action="store_true", help="with --resume: fit a fresh student first")
    parser.add_argument(
        "--conditions", nargs="+", default=None, metavar="NAME", help="fly the protocol's conditions (all, or names)"
    )
    parser.add_argument("--env-from", default=None, metavar="AGENT.zip", help="the student on this agent's base")
    args = parser.parse_args(argv)
    try:
        envelope = parse_kv(args.train_envelope, "--train-envelope") if args.train_envelope else None
        config = DAggerConfig(
            iterations=args.iterations,
            episodes=args.episodes,
            workers=args.workers,
            epochs=args.epochs,
            learning_rate=args.learning_rate,
            net_arch=tuple(args.net_arch),
            validation_episodes=args.validation_episodes,
            seed=args.seed,
            observe_command=args.observe_command,
            teacher_share=args.teacher_share,
            law_skip=args.law_skip,
            train_envelope=envelope,
            refit=args.refit,
            conditions=resolve_conditions(args.conditions),
            env_from=args.env_from,
        )
        run(config, args.out, args.resume)
    except CLIError as exc:
        print(f"dagger: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
