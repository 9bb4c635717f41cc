"""The gated composite: a residual agent until a surface is seen stuck, then a specialist for the rest of
the episode.

A stuck surface is the fault that a residual on the law, trained across the envelope, helps least with,
and the one the offset-free MPC (the ceiling) flies best. The composite keeps a saved agent (the *base
agent*) where every surface moves, and hands over to a DAgger student of the ceiling (the *specialist*,
``agents.dagger`` with ``env_from`` the base agent) once the ``SurfaceMonitor`` sees the aileron's or the
rudder's applied position frozen while the law commands it to move. Both fly one env, the specialist's:
the base agent's settings with the residual reaching every surface (``dagger.base_env_kwargs``), where the
base agent's action times its residual scale over the specialist's is its own residual.

The monitor uses the observation alone (``u_prev``, ``u_inv`` and ``time`` of ``envs.layout.OBS``): it
fires on a row when a watched surface's applied position stays bit for bit unchanged for ``agent_steps``
agent steps, away from its limit, while the law's command for it has moved by more than ``command_motion``
of the limit in all since the position froze, and then holds for the rest of that row's episode. Its memory is per
row of the observation batch and starts afresh on a row whose time entry is 0 (an episode's first
observation) or when the batch size changes. One composite flies one batch of episodes at a time.

The composite is an SB3 SAC model with ``GatedSACPolicy`` (both actors in one zip): it loads with SB3's
``SAC.load`` and flies on ``gym.make`` of the env id it records with the settings it records. It flies; it
does not train (``train.py --algo gated`` makes it: ``train``).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.sac.policies import Actor, SACPolicy
from torch import nn

from inversion_gym.envs.config import EnvConfig
from inversion_gym.envs.layout import OBS

from .benchmark import load_protocol, run_cell
from .dagger import DAggerConfig, base_env_kwargs, resolve_conditions
from .dagger import run as dagger_run
from .errors import CLIError
from .experiment import env_folder_name, next_run_dir
from .files import write_bytes_atomic, write_text_atomic
from .loading import load_agent
from .residual import ALGOS
from .seeds import TRAIN_SEED_LIMIT, VALIDATION_SEED
from .suite import agent_method
from .yaml12 import load_yml, parse_kv
from .zips import GATED_ALGO, META_KEY

__all__ = ["SurfaceMonitor", "GatedActor", "GatedSACPolicy", "compose", "select", "train", "GATED_ALGO"]

#: The surfaces by their index in (da, dr, de).
SURFACE_INDEX = {"aileron": 0, "rudder": 1, "elevator": 2}
#: The observation's entries the monitor reads.
TIME, U_PREV, U_INV = OBS["time"], OBS["u_prev"], OBS["u_inv"]


@dataclasses.dataclass(frozen=True)
class SurfaceMonitor:
    """The stuck-surface monitor's settings (see the module docstring): the watched surfaces, the agent
    steps a position must stay frozen, the law's command motion over them (a share of the limit) and the
    share of the limit beyond which a frozen surface counts as at its limit (not watched)."""

    surfaces: tuple[str, ...] = ("aileron", "rudder")
    agent_steps: int = 8
    command_motion: float = 0.1
    at_limit: float = 0.999

    def __post_init__(self):
        object.__setattr__(self, "surfaces", tuple(self.surfaces))  # a recipe's or a zip's list
        unknown = [s for s in self.surfaces if s not in SURFACE_INDEX]
        if unknown or not self.surfaces:
            raise ValueError(f"monitor surfaces must be among {list(SURFACE_INDEX)}, got {list(self.surfaces)}")
        if isinstance(self.agent_steps, bool) or not isinstance(self.agent_steps, int) or self.agent_steps < 1:
            raise ValueError(f"monitor agent_steps must be a positive whole number, got {self.agent_steps!r}")
        if not 0.0 <= self.command_motion:
            raise ValueError(f"monitor command_motion must be >= 0, got {self.command_motion!r}")
        if not 0.0 < self.at_limit <= 1.0:
            raise ValueError(f"monitor at_limit must lie in (0, 1], got {self.at_limit!r}")

    @property
    def indices(self) -> list[int]:
        return [SURFACE_INDEX[s] for s in self.surfaces]

    def as_dict(self) -> dict:
        """The settings as JSON values (the policy's constructor record, a run's config)."""
        return {**dataclasses.asdict(self), "surfaces": list(self.surfaces)}


class _MonitorState:
    """The monitor's memory for a batch of ``n`` rows."""

    def __init__(self, n: int, m: int):
        self.n = n
        self.latched = np.zeros(n, bool)
        self.frozen = np.zeros((n, m), int)  # agent steps each watched position has stayed unchanged
        self.motion = np.zeros((n, m))  # the law's command motion over those steps
        self.position = np.full((n, m), np.nan)
        self.command = np.full((n, m), np.nan)

    def restart(self, rows: np.ndarray) -> None:
        self.latched[rows] = False
        self.frozen[rows] = 0
        self.motion[rows] = 0.0
        self.position[rows] = np.nan
        self.command[rows] = np.nan


def watch(monitor: SurfaceMonitor, state: _MonitorState | None, obs: np.ndarray) -> tuple[_MonitorState, np.ndarray]:
    """One agent step of the monitor on an observation batch ``obs`` (n, width): the updated memory and which
    rows have latched (n,)."""
    n = len(obs)
    idx = monitor.indices
    if state is None or state.n != n:
        state = _MonitorState(n, len(idx))
    state.restart(obs[:, TIME].reshape(n) <= 0.0)
    position, command = obs[:, U_PREV][:, idx], obs[:, U_INV][:, idx]
    still = (position == state.position) & (np.abs(position) < monitor.at_limit)
    state.motion = np.where(still, state.motion + np.abs(command - state.command), 0.0)
    state.frozen = np.where(still, state.frozen + 1, 0)
    fired = ((state.frozen >= monitor.agent_steps) & (state.motion > monitor.command_motion)).any(axis=1)
    state.latched |= fired
    state.position, state.command = position, command
    return state, state.latched.copy()


class GatedActor(nn.Module):
    """The base agent's actor (its action times ``ratio``) until the monitor latches on a row, then the
    specialist's, both deterministic."""

    def __init__(self, base_kwargs: dict, specialist_kwargs: dict, ratio, monitor: dict):
        super().__init__()
        self.base = Actor(**base_kwargs)
        self.specialist = Actor(**specialist_kwargs)
        ratio = [float(r) for r in ratio]
        if len(ratio) != 3 or not all(0.0 < r <= 1.0 for r in ratio):
            raise ValueError(f"ratio must be three numbers in (0, 1] (one per surface), got {ratio!r}")
        self.register_buffer("_ratio", th.tensor(ratio, dtype=th.float32), persistent=False)
        self.monitor = SurfaceMonitor(**monitor)
        self._state = None

    def forward(self, obs, deterministic: bool = True) -> th.Tensor:
        self._state, latched = watch(self.monitor, self._state, obs.detach().cpu().numpy())
        action = self.base(obs, deterministic=True) * self._ratio
        if latched.any():
            rows = th.as_tensor(latched, device=obs.device)
            action = th.where(rows[:, None], self.specialist(obs, deterministic=True), action)
        return action

    def latched(self) -> np.ndarray:
        """Which rows of the last batch flown have latched."""
        return np.zeros(0, bool) if self._state is None else self._state.latched.copy()

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)

    def action_log_prob(self, obs):
        raise NotImplementedError("a GatedActor flies; it has no log-probability to train with")


class GatedSACPolicy(SACPolicy):
    """``SACPolicy`` whose actor is a ``GatedActor``; ``policy_kwargs={"net_arch": the base agent's,
    "specialist_net_arch": [...], "ratio": (r_a, r_r, r_e), "monitor": {SurfaceMonitor's fields}}``."""

    def __init__(self, *args, specialist_net_arch=(256, 256), ratio=(1.0, 1.0, 1.0), monitor=None, **kwargs):
        self.specialist_net_arch = [int(v) for v in specialist_net_arch]
        self.ratio = [float(r) for r in ratio]
        self.monitor = dict(monitor or {})
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor=None) -> GatedActor:
        base = self._update_features_extractor(self.actor_kwargs, features_extractor)
        specialist = {**self._update_features_extractor(self.actor_kwargs), "net_arch": self.specialist_net_arch}
        return GatedActor(base, specialist, self.ratio, self.monitor).to(self.device)

    def _get_constructor_parameters(self) -> dict:
        return {
            **super()._get_constructor_parameters(),
            "specialist_net_arch": self.specialist_net_arch,
            "ratio": self.ratio,
            "monitor": self.monitor,
        }


def _net_arch(model) -> list[int]:
    return list(model.policy.actor_kwargs["net_arch"])


def compose(base_path, specialist_path, monitor: SurfaceMonitor, base_name: str | None = None):
    """The composite of the saved base agent and the saved specialist (a DAgger student on its base:
    ``dagger.base_env_kwargs``): a SAC model with ``GatedSACPolicy`` holding both actors (and the base
    agent's critics), recording the specialist's env. Only load files you trust."""
    base, base_meta = load_agent(base_path)
    specialist, meta = load_agent(specialist_path)
    env_kwargs = dict(meta.get("env_kwargs") or {})
    if base.observation_space.shape != specialist.observation_space.shape:
        raise CLIError(
            f"{base_path} observes {base.observation_space.shape[0]} entries, the specialist "
            f"{specialist.observation_space.shape[0]}: the specialist is not on the base agent's env"
        )
    expected = base_env_kwargs(base_path, observe_command=bool(env_kwargs.get("observe_command")))
    if {k: v for k, v in env_kwargs.items() if k != "task"} != {k: v for k, v in expected.items() if k != "task"}:
        raise CLIError(f"the specialist {specialist_path} was not trained on the base of {base_path}")
    base_scale = base_meta["env_kwargs"].get("residual_scale_deg", EnvConfig().residual_scale_deg)
    ratio = np.asarray(base_scale, float) / np.asarray(env_kwargs["residual_scale_deg"], float)
    policy_kwargs = {
        "net_arch": {"pi": _net_arch(base), "qf": list(base.policy.critic_kwargs["net_arch"])},
        "specialist_net_arch": _net_arch(specialist),
        "ratio": ratio.tolist(),
        "monitor": monitor.as_dict(),
    }
    env = gym.make(meta.get("env_id"), **env_kwargs)
    model = ALGOS["sac"](GatedSACPolicy, env, policy_kwargs=policy_kwargs, buffer_size=1, device="cpu")
    env.close()
    model.policy.actor.base.load_state_dict(base.actor.state_dict())
    model.policy.actor.specialist.load_state_dict(specialist.actor.state_dict())
    model.policy.critic.load_state_dict(base.critic.state_dict())
    model.policy.critic_target.load_state_dict(base.critic_target.state_dict())
    name = base_name or Path(base_path).stem
    record = {"algo": GATED_ALGO, "env_id": meta.get("env_id"), "env_kwargs": env_kwargs, "base_agent": name}
    setattr(model, META_KEY, record)
    return model


def select(paths: list[Path], tasks, conditions, episodes: int, seed: int = VALIDATION_SEED) -> dict:
    """Each composite of ``paths`` on the validation draws (``episodes`` from ``seed``) of the protocol's
    cells of ``tasks`` under ``conditions``: the mean episode RMS (deg) and departures per cell and their mean
    over the cells (``mean``); ``pick`` is the index of the lowest."""
    protocol = load_protocol()
    cells = protocol.cells(list(tasks), list(conditions))
    seeds = list(range(seed, seed + episodes))
    rows = []
    for path in paths:
        model, meta = load_agent(path)
        method = agent_method(Path(path).stem, model, meta)
        per = {}
        for cell in cells:
            row = run_cell(method, cell, seeds, protocol.scored_task(cell.task), nominal_draws=1)
            per[cell.key] = {"mean": row["mean_episode_rms_error_deg"], "departures": int(row["departures"])}
        mean = float(np.mean([v["mean"] for v in per.values()]))
        rows.append({"path": Path(path).name, "cells": per, "mean": mean})
        print(f"{Path(path).name}: mean episode RMS {mean:.3f} deg on the validation draws", flush=True)
    pick = int(np.argmin([r["mean"] for r in rows]))
    return {"seed": seed, "episodes": episodes, "iterations": rows, "pick": pick}


#: A recipe's keys (``train.py --algo gated --conf-file``, keyed by env id) and their defaults.
RECIPE_DEFAULTS = {
    "base_agent": None,
    "conditions": ["stuck_aileron", "stuck_rudder"],
    "iterations": 5,
    "episodes": 40,
    "validation_episodes": 4,
    "net_arch": [256, 256],
    "epochs": 40,
    "learning_rate": 1e-3,
    "workers": 2,
    "monitor": {},
    "selection_tasks": ["phi_alpha_beta", "phi_alpha_beta_authority"],
    "selection_episodes": 20,
}


#: The recipe's keys that count something (iterations, draws, epochs, processes).
_COUNTS = ("iterations", "episodes", "validation_episodes", "epochs", "workers", "selection_episodes")


def recipe(args) -> dict:
    """The recipe of a ``train.py --algo gated`` run: the conf file's entry for ``--env``, ``--hyperparams``
    over it; a one-line error for a missing entry, an unknown key or a base agent that is not a file."""
    if args.conf_file is None:
        raise CLIError("--algo gated needs --conf-file (a gated recipe, e.g. agents/hyperparams/gated_*.yml)")
    conf = load_yml(args.conf_file)
    if args.env not in conf:
        raise CLIError(f"{args.conf_file} has no entry for {args.env}; its entries are {sorted(conf)}")
    hyper = {**RECIPE_DEFAULTS, **(conf[args.env] or {}), **parse_kv(args.hyperparams, "--hyperparams")}
    unknown = sorted(set(hyper) - set(RECIPE_DEFAULTS))
    if unknown:
        raise CLIError(
            f"{args.conf_file}: unknown gated recipe keys {unknown}; valid keys are {sorted(RECIPE_DEFAULTS)}"
        )
    base = hyper["base_agent"]
    if not base:
        raise CLIError(f"{args.conf_file}: the recipe names no base_agent (a saved agent's zip)")
    path = Path(base)
    if not path.is_file():
        from . import pretrained  # a shipped agent's name

        try:
            path = pretrained(str(base))
        except FileNotFoundError as exc:
            raise CLIError(f"base_agent {base!r}: not a file, and {exc}") from None
    hyper["base_agent"] = str(path)
    for key in _COUNTS:
        value = hyper[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise CLIError(f"{args.conf_file}: {key} must be a positive whole number, got {value!r}")
    try:
        hyper["monitor"] = SurfaceMonitor(**hyper["monitor"])
    except (TypeError, ValueError) as exc:
        raise CLIError(f"{args.conf_file}: monitor: {exc}") from None
    return hyper


def _dagger_config(hyper: dict, seed: int) -> DAggerConfig:
    """The specialist's DAgger run of a gated recipe (``hyper``) and training seed."""
    return DAggerConfig(
        iterations=int(hyper["iterations"]),
        episodes=int(hyper["episodes"]),
        workers=int(hyper["workers"]),
        epochs=int(hyper["epochs"]),
        learning_rate=float(hyper["learning_rate"]),
        net_arch=tuple(int(v) for v in hyper["net_arch"]),
        validation_episodes=int(hyper["validation_episodes"]),
        seed=seed,
        observe_command=True,
        conditions=resolve_conditions(hyper["conditions"]),
        env_from=hyper["base_agent"],
    )


def train(args) -> int:
    """``train.py --algo gated``: the specialist by DAgger on the base agent's env (``dagger.run``), the
    composite of each iteration's student (``composite_<k>.zip``), each flown on the validation draws of
    the recipe's selection cells (``select``), the lowest kept as ``selected_model.zip`` (``selection.json``)
    and the last as ``{env}.zip``, in ``{log-folder}/gated/{env}_{N}/``."""
    seed = 0 if args.seed is None else args.seed
    if not 0 <= seed < TRAIN_SEED_LIMIT:
        raise CLIError(f"--seed must lie in [0, {TRAIN_SEED_LIMIT}) to stay apart from evaluation seeds")
    hyper = recipe(args)
    try:
        config = _dagger_config(hyper, seed)
    except (TypeError, ValueError) as exc:
        raise CLIError(f"{args.conf_file}: {exc}") from None
    env_kwargs = config.env_kwargs  # a base agent that gives no specialist's env fails here, before any folder
    protocol = load_protocol()
    wrong = [t for t in hyper["selection_tasks"] if t not in protocol.tasks]
    if wrong:
        raise CLIError(f"selection_tasks: unknown task(s) {wrong}; the protocol's are {list(protocol.tasks)}")
    cells = protocol.cells(list(hyper["selection_tasks"]), list(config.conditions or ("clean",)))
    if not cells:
        raise CLIError(f"the selection tasks {hyper['selection_tasks']} hold none of the conditions")
    run_dir = next_run_dir(Path(args.log_folder), GATED_ALGO, args.env)
    start = time.perf_counter()
    recorded = {**hyper, "monitor": hyper["monitor"].as_dict()}
    write_text_atomic(
        run_dir / "config.json",
        json.dumps(
            {"algo": GATED_ALGO, "env": args.env, "seed": seed, "recipe": recorded, "env_kwargs": env_kwargs}, indent=1
        ),
    )
    print(f"gated run in {run_dir}: the specialist by DAgger on the base of {hyper['base_agent']}", flush=True)
    history = dagger_run(config, run_dir / "dagger")
    paths = []
    for row in history:
        student = run_dir / "dagger" / f"student_{row['iteration']}.zip"
        path = run_dir / f"composite_{row['iteration']}.zip"
        compose(hyper["base_agent"], student, hyper["monitor"]).save(path)
        paths.append(path)
    conditions = list(dict.fromkeys(c.condition for c in cells))
    chosen = select(paths, hyper["selection_tasks"], conditions, int(hyper["selection_episodes"]))
    chosen["run_time_min"] = (time.perf_counter() - start) / 60.0
    write_text_atomic(run_dir / "selection.json", json.dumps(chosen, indent=1))
    write_bytes_atomic(run_dir / "selected_model.zip", paths[chosen["pick"]].read_bytes())
    write_bytes_atomic(run_dir / f"{env_folder_name(args.env)}.zip", paths[-1].read_bytes())
    print(_curve(history, chosen), flush=True)
    return 0


def _curve(history: list[dict], chosen: dict) -> str:
    """The run's learning curve: per iteration, the labels, the fit's error, the specialist alone on its
    conditions and the composite on the selection cells."""
    lines = ["| iteration | labels | fit MSE | specialist alone: mean RMS deg (departures) | composite: mean RMS deg |"]
    lines.append("|---|---|---|---|---|")
    for row, sel in zip(history, chosen["iterations"], strict=True):
        v = row["validation"]
        mark = " (picked)" if sel is chosen["iterations"][chosen["pick"]] else ""
        lines.append(
            f"| {row['iteration']}{mark} | {row['samples']} | {row['final_bc_mse']:.4g} | "
            f"{v['mean_episode_rms_deg']:.3f} ({v['departures']}) | {sel['mean']:.3f} |"
        )
    return "\n".join(lines)
