#!/usr/bin/env python
"""Distil the offset-free MPC of bench/oracle_mpc.py (planned on the law's design model) into a residual
SAC actor on the combined law, by DAgger (Ross, Gordon and Bagnell, AISTATS 2011).

The teacher is ``MPCController(model="design", offset_free=True)``: it knows what the law knows (the
design model, the actuators' limits and lag) plus the commanded maneuver ahead, and estimates the model's
miss from the last step. The student is an SB3 SAC actor that sees only the env's observation (with the
model mismatch). Iteration 0 records the teacher's own flights; every later iteration flies the student
on new training draws, labels each state it visits with the teacher's action and refits the actor on all
the data so far (behaviour cloning, ``agents.bc.behaviour_clone``). After each iteration the student flies
the validation draws (seed 950,000 on) alone; the zip of each iteration is kept, with the env settings the
suite rebuilds.

    python bench/distill_mpc.py [--iterations 5] [--episodes 64] [--workers 2] [--out logs/distill]
                                [--observe-command] [--teacher-share P] [--law-skip] [--resume DIR]
                                [--train-envelope KEY:[LO,HI] ...]

``--train-envelope`` draws the new training maneuvers from a part of the envelope (for example
``lambda_c:[2,3]``, the fast maneuvers where the surfaces saturate longest); the student's zip, its
validation and the suite keep the env's default envelope.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np
from inversion_gym.agents.seeds import VALIDATION_SEED
from oracle_mpc import KWARGS, MPCController
from saturation_headroom import _episode_rms

from inversion_gym.envs.config import EnvConfig

ENV_ID = "InversionGym/PhiAlphaBeta-v0"
LIMITS_DEG = EnvConfig().position_limits_deg  # the actuators' position limits
#: The student's env: the combined law, the mismatch observed, a residual that reaches every surface
#: position from any clipped law command (twice the position limits).
ENV_KWARGS = {
    **KWARGS,
    "action_repeat": 4,
    "clip_command": True,
    "clip_inversion": True,
    "observe_mismatch": True,
    "residual_scale_deg": [2 * v for v in LIMITS_DEG],
}
#: ``--observe-command``: the student also sees the commanded maneuver, its distance to go and lambda_c,
#: which the teacher plans on (its preview).
COMMAND_KWARGS = {**ENV_KWARGS, "observe_command": True}
TRAIN_SEED = 0  # training draws: TRAIN_SEED + iteration * 10_000 + episode
#: ``--refit``: (epochs, Adam step) of the fresh student's fit on the resumed data, the step falling.
REFIT_SCHEDULE = ((30, 1e-3), (20, 3e-4), (20, 1e-4))
INITIAL_LOG_STD = -3.0

_STUDENT: dict = {}


def _env(env_kwargs):
    import gymnasium as gym

    import inversion_gym  # noqa: F401

    return gym.make(ENV_ID, **env_kwargs).unwrapped


def _student(path):
    if path not in _STUDENT:
        import torch

        torch.set_num_threads(1)
        from inversion_gym.agents.io import load_agent

        _STUDENT.clear()
        _STUDENT[path] = load_agent(path)[0]
    return _STUDENT[path]


def episode(job):
    """(observations, teacher actions, episode RMS deg, termination) of one flight: the teacher flies if
    ``student`` is None, else the student, and the teacher labels every state. With ``teacher_share`` > 0
    the teacher flies each agent step with that probability (DAgger's mixture policy)."""
    seed, student, env_kwargs, teacher_share, envelope = job
    coin = np.random.default_rng(seed)
    env = _env(env_kwargs if envelope is None else {**env_kwargs, "envelope": envelope})
    cfg = env.config
    limits, rates = np.radians(cfg.position_limits_deg), np.radians(cfg.rate_limits_deg_s)
    scale = np.radians(cfg.residual_scale_deg)
    teacher = MPCController(limits, rates, math.radians(5.0), 0.5, model="design", offset_free=True)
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
            return np.array(xs), np.array(ys), _episode_rms(info), str(info["termination"])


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
        rms.append(_episode_rms(info))
        departures += info["termination"] != "time_limit"
    return {
        "mean_episode_rms_deg": float(np.mean(rms)),
        "median_episode_rms_deg": float(np.median(rms)),
        "departures": int(departures),
        "per_episode": rms,
    }


def new_student(seed: int, net_arch, env_kwargs=ENV_KWARGS, law_skip: bool = False):
    """A SAC model for the student (``law_skip``: ``agents.skip.LawSkipSACPolicy``, whose actor outputs the
    surface commands and subtracts the law's, with the gain limits / residual scale)."""
    import gymnasium as gym
    import torch
    from inversion_gym.agents.io import META_KEY
    from inversion_gym.agents.residual import zero_init_actor
    from stable_baselines3 import SAC

    import inversion_gym  # noqa: F401

    torch.set_num_threads(1)
    policy, policy_kwargs = "MlpPolicy", {"net_arch": list(net_arch)}
    if law_skip:
        from inversion_gym.agents.skip import LawSkipSACPolicy

        scale = env_kwargs["residual_scale_deg"]
        policy, policy_kwargs["skip_gain"] = (
            LawSkipSACPolicy,
            tuple(lim / k for lim, k in zip(LIMITS_DEG, scale, strict=True)),
        )
    model = SAC(
        policy,
        gym.make(ENV_ID, **env_kwargs),
        seed=seed,
        device="cpu",
        policy_kwargs=policy_kwargs,
        buffer_size=1,
    )
    setattr(model, META_KEY, {"algo": "sac", "env_id": ENV_ID, "env_kwargs": env_kwargs})
    # behaviour cloning fits the mean; the log std starts small, as train.py's residual runs do, so that SAC
    # can fine-tune the student (train.py's pretrain with the student's zip as the expert)
    zero_init_actor(model, INITIAL_LOG_STD)
    return model


def _write_history(out: Path, env_kwargs, args, history) -> None:
    (out / "history.json").write_text(
        json.dumps({"env_kwargs": env_kwargs, "args": vars(args), "iterations": history}, indent=1)
    )


def refit(model, xs, ys, args, out: Path, iteration: int, env_kwargs) -> dict:
    """``--refit``: fit the fresh ``model`` on the resumed data (REFIT_SCHEDULE), save it as
    ``student_<iteration>_refit.zip`` and validate it; returns its history row."""
    from inversion_gym.agents.bc import behaviour_clone

    if not xs:
        raise SystemExit("--refit needs the resumed run's data.npz")
    start = time.perf_counter()
    x, y = np.concatenate(xs), np.concatenate(ys)
    for epochs, lr in REFIT_SCHEDULE:
        losses = behaviour_clone(model, x, y, epochs=epochs, learning_rate=lr, seed=args.seed + epochs)
    path = out / f"student_{iteration}_refit.zip"
    model.save(path)
    val = validate(str(path), args.validation_episodes, env_kwargs)
    row = {
        "iteration": iteration,
        "flown_by": "refit",
        "samples": len(x),
        "final_bc_mse": losses[-1],
        "total_s": time.perf_counter() - start,
        "validation": {k: v for k, v in val.items() if k != "per_episode"},
    }
    print(row, flush=True)
    return {**row, "validation_per_episode": val["per_episode"]}


def main() -> None:
    from inversion_gym.agents.bc import behaviour_clone
    from inversion_gym.agents.io import CLIError, parse_kv

    parser = argparse.ArgumentParser()
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=64, help="training draws per iteration")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--epochs", type=int, default=40)
    parser.add_argument("--learning-rate", type=float, default=1e-3, help="behaviour cloning's Adam step")
    parser.add_argument(
        "--law-skip",
        action="store_true",
        help="the student's actor outputs the surface commands, the law's subtracted (agents.skip)",
    )
    parser.add_argument("--net-arch", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--validation-episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="logs/distill")
    parser.add_argument(
        "--observe-command", action="store_true", help="the student observes the commanded maneuver too"
    )
    parser.add_argument(
        "--teacher-share",
        type=float,
        default=0.0,
        help="the probability that the teacher flies an agent step of the student's flights (DAgger's mixture)",
    )
    parser.add_argument(
        "--refit",
        action="store_true",
        help="with --resume: fit a fresh student on the resumed data first (REFIT_SCHEDULE), for example to change "
        "its architecture (--law-skip), instead of continuing the resumed one",
    )
    parser.add_argument(
        "--train-envelope",
        nargs="+",
        default=None,
        metavar="KEY:[LO,HI]",
        help="draw the new training maneuvers from this part of the envelope (validation keeps the default)",
    )
    parser.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue an earlier run's output folder: its last student flies, its data is kept",
    )
    args = parser.parse_args()
    if args.refit and args.resume is None:
        parser.error("--refit needs --resume")
    envelope = None
    if args.train_envelope:
        try:  # a bad range fails here, before any flight
            envelope = parse_kv(args.train_envelope, "--train-envelope")
            EnvConfig(task="phi_alpha_beta", envelope=envelope)
        except CLIError as exc:
            parser.error(str(exc))
        except ValueError as exc:
            parser.error(f"--train-envelope: {exc}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = COMMAND_KWARGS if args.observe_command else ENV_KWARGS
    model = new_student(args.seed, args.net_arch, env_kwargs, args.law_skip)
    xs, ys, history, student, first = [], [], [], None, 0
    if args.resume is not None:
        from stable_baselines3 import SAC

        earlier = json.loads((Path(args.resume) / "history.json").read_text())["iterations"]
        first = earlier[-1]["iteration"] + 1  # a resumed run's history starts where it resumed
        student = str(Path(args.resume) / f"student_{first - 1}.zip")
        if not args.refit:
            model.policy.load_state_dict(SAC.load(student, device="cpu").policy.state_dict())
        data = Path(args.resume) / "data.npz"
        if data.exists():
            with np.load(data) as d:
                xs, ys = [d["observations"]], [d["labels"]]
        history = earlier if Path(args.resume) == out else []
        if args.refit:
            history.append(refit(model, xs, ys, args, out, first - 1, env_kwargs))
            student = str(out / f"student_{first - 1}_refit.zip")
            _write_history(out, env_kwargs, args, history)
    with Pool(args.workers) as pool:
        for it in range(first, first + args.iterations):
            start = time.perf_counter()
            seeds = range(TRAIN_SEED + it * 10_000, TRAIN_SEED + it * 10_000 + args.episodes)
            student_flew = student
            flights = pool.map(episode, [(s, student, env_kwargs, args.teacher_share, envelope) for s in seeds])
            xs += [f[0] for f in flights]
            ys += [f[1] for f in flights]
            flown = [f[2] for f in flights]
            collect = time.perf_counter() - start
            losses = behaviour_clone(
                model,
                np.concatenate(xs),
                np.concatenate(ys),
                epochs=args.epochs,
                learning_rate=args.learning_rate,
                seed=args.seed + it,
            )
            student = str(out / f"student_{it}.zip")
            model.save(student)
            np.savez_compressed(out / "data.npz", observations=np.concatenate(xs), labels=np.concatenate(ys))
            val = validate(student, args.validation_episodes, env_kwargs)
            row = {
                "iteration": it,
                "flown_by": "teacher" if student_flew is None else ("mixture" if args.teacher_share else "student"),
                "train_envelope": args.train_envelope,
                "samples": int(sum(len(x) for x in xs)),
                "flown_mean_episode_rms_deg": float(np.mean(flown)),
                "flown_departures": int(sum(f[3] != "time_limit" for f in flights)),
                "final_bc_mse": losses[-1],
                "collect_s": collect,
                "total_s": time.perf_counter() - start,
                "validation": {k: v for k, v in val.items() if k != "per_episode"},
            }
            history.append({**row, "validation_per_episode": val["per_episode"]})
            print(row, flush=True)
            _write_history(out, env_kwargs, args, history)


if __name__ == "__main__":
    main()
