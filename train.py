#!/usr/bin/env python
"""Train a residual (or direct) SB3 agent on an inversion_gym env, with rl_zoo3's conventions.

    python train.py --algo sac --env InversionGym/PhiAlphaBeta-v0 -n 100000 --seed 0 \\
        --env-kwargs uncertainty:uniform actuators:realistic --eval-freq 10000 -tb logs/tb

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` (the env id's entry, else ``default``),
overridden by ``--hyperparams k:v``. A run is saved under ``{log-folder}/{algo}/{env}_{N}/`` (the env id
with "/" written "-"): the final model ``{env}.zip``, ``best_model.zip`` (on held-out evaluation draws),
checkpoints ``rl_model_{steps}_steps.zip`` (and replay buffers for SAC/TD3), ``pretrained.zip`` (the
actor behaviour-cloned from an expert before RL, with the ``pretrain`` hyperparameter), ``config.yml``,
``args.yml``, ``evaluations.npz``; TensorBoard logs go to ``-tb``. Ctrl-C saves the model and a
checkpoint; ``--resume PATH`` continues from a saved zip with its timestep count (and replay buffer).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import yaml

from agents.io import META_KEY, CLIError, algo_of, load_yml, parse_kv

ROOT = Path(__file__).resolve().parent
HYPERPARAMS = ROOT / "agents" / "hyperparams"
#: Evaluation draws (EvalCallback) come from seed + EVAL_SEED_OFFSET; evaluate.py's suite uses seeds
#: from 1,000,000 up. Training seeds must stay below both.
EVAL_SEED_OFFSET = 500_000
MAX_TRAIN_SEED = 400_000
_SPECIAL = ("n_timesteps", "n_envs", "env_kwargs", "policy", "policy_kwargs", "residual", "warmup_steps",
            "initial_log_std", "pretrain")
_PRETRAIN_KEYS = ("expert", "samples", "epochs", "learning_rate", "anchor_steps", "anchor_learning_rate")
_ACTIVATIONS = {"relu": "ReLU", "tanh": "Tanh", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU"}


def env_folder_name(env_id: str) -> str:
    return env_id.replace("/", "-")


def next_run_dir(log_folder: Path, algo: str, env_id: str) -> Path:
    """Create and return ``{log_folder}/{algo}/{env}_{N}`` with N one above the highest present. The
    directory is made atomically, so runs started together never share one."""
    base = log_folder / algo
    base.mkdir(parents=True, exist_ok=True)
    name = env_folder_name(env_id)
    runs = [int(m.group(1)) for p in base.glob(f"{name}_*") if (m := re.fullmatch(rf"{re.escape(name)}_(\d+)", p.name))]
    n = max(runs, default=0) + 1
    while True:
        try:
            (base / f"{name}_{n}").mkdir()
            return base / f"{name}_{n}"
        except FileExistsError:
            n += 1


def resolve_hyperparams(args) -> dict:
    conf = Path(args.conf_file) if args.conf_file else HYPERPARAMS / f"{args.algo}.yml"
    table = load_yml(conf)
    if args.env in table:
        hyper = dict(table[args.env] or {})
    elif "default" in table:
        hyper = dict(table["default"] or {})
    else:
        raise CLIError(f"{conf}: no entry for {args.env!r} and no 'default' entry")
    hyper.update(parse_kv(args.hyperparams, "--hyperparams"))
    return hyper


def policy_kwargs_from(raw) -> dict:
    import torch

    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise CLIError(f"policy_kwargs must be a mapping, got {raw!r}")
    out = dict(raw)
    act = out.get("activation_fn")
    if act is not None:
        if act not in _ACTIVATIONS:
            raise CLIError(f"unknown activation_fn {act!r}; valid choices are {sorted(_ACTIVATIONS)}")
        out["activation_fn"] = getattr(torch.nn, _ACTIVATIONS[act])
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="sac", help="sac, td3 or ppo (default sac)")
    p.add_argument("--env", default="InversionGym/Maneuver-v0", help="registered env id")
    p.add_argument("--env-kwargs", nargs="+", metavar="K:V", help="env arguments, values read as YAML")
    p.add_argument("--seed", type=int, default=0, help=f"training seed, 0 <= seed < {MAX_TRAIN_SEED}")
    p.add_argument("-n", "--timesteps", dest="n_timesteps", type=int, default=-1,
                   help="total env steps (default: the hyperparameters' n_timesteps)")
    p.add_argument("--n-envs", type=int, default=-1, help="parallel envs (default: hyperparameters' n_envs)")
    p.add_argument("--eval-freq", type=int, default=10_000, help="evaluate every N env steps (-1: never)")
    p.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation")
    p.add_argument("--n-eval-envs", type=int, default=5)
    p.add_argument("--save-freq", type=int, default=-1, help="checkpoint every N env steps (-1: never)")
    p.add_argument("-tb", "--tensorboard-log", default="", help="TensorBoard log folder")
    p.add_argument("--hyperparams", nargs="+", metavar="K:V", help="override hyperparameters (YAML values)")
    p.add_argument("--conf-file", default=None, help="hyperparameter yml (default agents/hyperparams/{algo}.yml)")
    p.add_argument("--log-folder", default="logs")
    p.add_argument("--resume", default=None, metavar="PATH", help="continue from a saved model zip")
    p.add_argument("--progress", dest="progress", action="store_true", default=None, help="show a progress bar")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    p.add_argument("--device", default="cpu")
    p.add_argument("-v", "--verbose", type=int, default=1)
    return p


def _replay_buffer_for(path: Path) -> Path | None:
    m = re.fullmatch(r"rl_model_(\d+)_steps\.zip", path.name)
    candidates = [path.with_name(f"rl_model_replay_buffer_{m.group(1)}_steps.pkl")] if m else []
    candidates.append(path.with_name("replay_buffer.pkl"))
    return next((c for c in candidates if c.is_file()), None)


def pretrain_expert(spec, env, algo: str):
    """The expert of the ``pretrain`` hyperparameter (``{expert: NAME, samples: N, epochs: E,
    learning_rate: LR, anchor_steps: K, anchor_learning_rate: LR}``), checked before anything is trained;
    None without one."""
    if not spec:
        return None
    from agents.expert import make_expert

    if not isinstance(spec, dict) or "expert" not in spec or set(spec) - set(_PRETRAIN_KEYS):
        raise CLIError(f"pretrain must be a mapping with 'expert' and optionally {list(_PRETRAIN_KEYS[1:])}, got {spec!r}")
    if int(spec.get("anchor_steps", 0) or 0) > 0 and algo not in ("sac", "td3"):
        raise CLIError(f"pretrain.anchor_steps needs an off-policy algorithm (sac, td3), not {algo}")
    try:
        return make_expert(spec["expert"], env.venv.venv.config)
    except ValueError as exc:
        raise CLIError(f"pretrain: {exc}") from None


def pretrain(model, env, expert, spec, seed: int, verbose: int) -> None:
    """Behaviour-clone the actor from ``expert`` on the training env before RL (see ``agents.bc``)."""
    from agents.bc import behaviour_clone, collect_expert_data

    obs, act = collect_expert_data(env, expert, int(spec.get("samples", 100_000)))
    losses = behaviour_clone(model, obs, act, epochs=int(spec.get("epochs", 20)),
                             learning_rate=float(spec.get("learning_rate", 1e-3)), seed=seed)  # fmt: skip
    if verbose:
        print(f"pretrained on {len(obs)} samples of the {spec['expert']} expert: MSE {losses[0]:.3g} -> {losses[-1]:.3g}"
              f" (expert action mean square {float((act ** 2).mean()):.3g})", flush=True)


def train(args) -> int:
    import gymnasium as gym
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecMonitor

    import inversion_gym  # noqa: F401  (registers the ids)
    from agents.residual import ALGOS, ActorWarmup, zero_init_actor
    from inversion_gym.envs.sb3 import make_sb3_vec_env

    torch.set_num_threads(1)  # small MLPs: one thread is fastest, and the env kernel keeps its own
    if args.algo not in ALGOS:
        raise CLIError(f"unknown algorithm {args.algo!r}; valid choices are {sorted(ALGOS)}")
    if args.env not in gym.registry:
        ours = [e for e in gym.registry if e.startswith("InversionGym/")]
        raise CLIError(f"unknown env {args.env!r}; inversion_gym ids are {ours}")
    if not 0 <= args.seed < MAX_TRAIN_SEED:
        raise CLIError(f"--seed must lie in [0, {MAX_TRAIN_SEED}) to stay apart from evaluation seeds")

    resume = Path(args.resume) if args.resume else None
    if resume is not None:
        if algo_of(resume) != args.algo:
            raise CLIError(f"--resume {resume} was trained with {algo_of(resume)}, not {args.algo}")
        run_dir = resume.parent
        saved = load_yml(run_dir / "config.yml") if (run_dir / "config.yml").is_file() else {}
        hyper = saved or resolve_hyperparams(args)
    else:
        run_dir = None  # made once the env is known to build
        hyper = resolve_hyperparams(args)

    hyper = dict(hyper)
    n_timesteps = int(args.n_timesteps if args.n_timesteps > 0 else hyper.get("n_timesteps", 100_000))
    n_envs = int(args.n_envs if args.n_envs > 0 else hyper.get("n_envs", 1))
    env_kwargs = dict(hyper.get("env_kwargs") or {})
    env_kwargs.update(parse_kv(args.env_kwargs, "--env-kwargs"))
    hyper.update({"n_timesteps": n_timesteps, "n_envs": n_envs, "env_kwargs": env_kwargs})
    algo_kwargs = {k: v for k, v in hyper.items() if k not in _SPECIAL}
    try:
        env = VecMonitor(make_sb3_vec_env(args.env, n_envs=n_envs, seed=args.seed, **env_kwargs))
        eval_env = VecMonitor(make_sb3_vec_env(args.env, n_envs=args.n_eval_envs,
                                               reset_seed=args.seed + EVAL_SEED_OFFSET, **env_kwargs))  # fmt: skip
    except (ValueError, TypeError) as exc:
        raise CLIError(f"env: {exc}") from None
    action_mode = env.venv.venv.config.action_mode
    spec = hyper.get("pretrain") or {}
    expert = pretrain_expert(spec, env, args.algo)

    run_dir = run_dir or next_run_dir(Path(args.log_folder), args.algo, args.env)
    tb = args.tensorboard_log or None
    if resume is not None:
        from agents.io import load_agent

        model, _ = load_agent(resume, env=env, tensorboard_log=tb)
        buffer = _replay_buffer_for(resume)
        if buffer is not None and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(str(buffer))
            if args.verbose:
                rb = model.replay_buffer
                print(f"replay buffer restored from {buffer} ({rb.size() * rb.n_envs} transitions)")
    else:
        try:
            model = ALGOS[args.algo](
                hyper.get("policy", "MlpPolicy"), env, seed=args.seed, tensorboard_log=tb, verbose=args.verbose,
                device=args.device, policy_kwargs=policy_kwargs_from(hyper.get("policy_kwargs")), **algo_kwargs,
            )  # fmt: skip
        except TypeError as exc:
            if not any(run_dir.iterdir()):
                run_dir.rmdir()
            raise CLIError(f"unknown or invalid hyperparameter for {args.algo}: {exc}") from None
        if action_mode == "residual" and hyper.get("residual", True):
            zero_init_actor(model, hyper.get("initial_log_std"))
        setattr(model, META_KEY, {"algo": args.algo, "env_id": args.env, "env_kwargs": env_kwargs})
        if expert is not None:
            pretrain(model, env, expert, spec, args.seed, args.verbose)
            model.save(run_dir / "pretrained.zip")
        (run_dir / "config.yml").write_text(yaml.safe_dump(hyper, sort_keys=True))
    (run_dir / "args.yml").write_text(yaml.safe_dump({k: v for k, v in vars(args).items() if k != "func"}))

    off_policy = hasattr(model, "replay_buffer")
    callbacks = []
    if args.save_freq > 0:
        callbacks.append(CheckpointCallback(max(args.save_freq // n_envs, 1), str(run_dir), name_prefix="rl_model",
                                            save_replay_buffer=off_policy, verbose=args.verbose))  # fmt: skip
    if args.eval_freq > 0:
        callbacks.append(EvalCallback(eval_env, n_eval_episodes=args.eval_episodes, eval_freq=max(args.eval_freq // n_envs, 1),
                                      best_model_save_path=str(run_dir), log_path=str(run_dir), deterministic=True,
                                      verbose=args.verbose))  # fmt: skip
    warmup = int(hyper.get("warmup_steps", 0) or 0)
    if warmup > 0:
        callbacks.append(ActorWarmup(warmup, verbose=args.verbose))
    if expert is not None and int(spec.get("anchor_steps", 0) or 0) > 0:
        from agents.bc import ExpertAnchor

        callbacks.append(ExpertAnchor(expert, steps=int(spec["anchor_steps"]), start=warmup,
                                      learning_rate=float(spec.get("anchor_learning_rate", 1e-4))))  # fmt: skip
    progress = sys.stdout.isatty() if args.progress is None else args.progress
    remaining = n_timesteps - model.num_timesteps
    name = env_folder_name(args.env)
    interrupted = False
    if args.verbose:
        print(f"training {args.algo} on {args.env} for {remaining} steps -> {run_dir}", flush=True)
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), progress_bar=progress,
                        reset_num_timesteps=resume is None, tb_log_name=run_dir.name)  # fmt: skip
    except KeyboardInterrupt:
        interrupted = True
    model.save(run_dir / f"{name}.zip")
    if off_policy:
        model.save_replay_buffer(run_dir / "replay_buffer.pkl")
    if interrupted:
        ckpt = run_dir / f"rl_model_{model.num_timesteps}_steps.zip"
        model.save(ckpt)
        if off_policy:
            model.save_replay_buffer(run_dir / f"rl_model_replay_buffer_{model.num_timesteps}_steps.pkl")
        print(f"interrupted at {model.num_timesteps} steps; saved {run_dir / (name + '.zip')} and {ckpt}", flush=True)
    elif args.verbose:
        print(f"saved {run_dir / (name + '.zip')} after {model.num_timesteps} steps", flush=True)
    env.close()
    eval_env.close()
    return 130 if interrupted else 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return train(args)
    except CLIError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
