"""The commands behind ``evaluate.py``: ``paper``, ``suite``, ``seeds``, ``enjoy`` and ``jumps``.

Each takes the parsed arguments (``agents.cli``'s evaluate parser), checks every output path before any work,
writes its files before it prints anything (a closed pipe never loses a result), and returns the exit code.
Saved agents are unpickled only from the paths the user names, through ``agents.loading`` (Stable-Baselines3
and torch, the ``train`` extra: imported where an agent is loaded, so that ``paper`` and ``jumps`` run in the
core install).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from inversion_gym import ENV_IDS
from inversion_gym.aircraft import load_condition
from inversion_gym.analysis import PITCON_ELEVATORS, pitcon_model, roll_coupling
from inversion_gym.envs.config import EnvConfig
from inversion_gym.envs.sequence import SEQUENCE_ENVELOPES, SEQUENCE_ROLLS
from inversion_gym.plotting import bifurcation_figure, time_history_figure
from inversion_gym.scenarios import CASE_CONDITIONS, paper_scenarios
from inversion_gym.simulation import simulate_scenario

from .benchmark import agent_tasks, load_protocol
from .benchmark import run_benchmark as fly_protocol
from .errors import CLIError
from .expert import InversionExpert
from .files import output_dir, output_file, write_text_atomic
from .report import (
    benchmark_compute_figure,
    benchmark_profile_figure,
    jump_figure_file,
    jumps_json,
    jumps_table,
    leaderboard_overall,
    leaderboard_task,
    paper_table,
    profile_plot,
    seeds_table,
    suite_csv,
    suite_plots,
    suite_tables,
    write_json,
)
from .seeds import SUITE_MIN_SEED
from .seeds_study import aggregate, performance_profile
from .suite import (
    NON_LEARNED,
    agent_method,
    baseline_method,
    episode_rms,
    evaluate_method,
    fly_episode,
    incremental_method,
    non_learned_method,
    parse_faults,
    run_method,
    scored_task,
    summarise,
)
from .video import label_frame, suite_video
from .yaml12 import parse_kv

__all__ = [
    "run_paper",
    "run_suite",
    "run_seeds",
    "run_enjoy",
    "run_jumps",
    "run_benchmark",
    "load_agents",
    "check_draws",
]


def run_paper(args) -> int:
    """The nine scenarios of Sec. V beside what the paper reports, with PNG figures in its layout."""
    json_path = output_file(args.json, "--json") if args.json else None
    out_dir = Path(args.out) if args.no_figures else output_dir(args.out, "--out")
    start = time.perf_counter()
    results = [(sc, simulate_scenario(sc)) for sc in paper_scenarios()]
    elapsed = time.perf_counter() - start
    records = [{"task": sc.task, "case": sc.case, "figure": sc.figure, **res.summary()} for sc, res in results]
    if json_path:
        write_json(json_path, records, indent=2)
    if not args.no_figures:
        out_dir.mkdir(parents=True, exist_ok=True)
        for sc, res in results:
            plant, design = CASE_CONDITIONS[sc.case]
            title = (
                f"Fig. {sc.figure}: {sc.task}, {sc.case}\naircraft: condition {plant}\ncontroller designed on {design}"
            )
            fig = time_history_figure(res.t, res.x, res.u, res.yc, res.tracking_error, sc.task, title=title)
            fig.savefig(out_dir / f"fig{sc.figure:02d}_{sc.task}_{sc.case}.png")
    print(paper_table(records))
    print(f"\nnine scenarios simulated in {elapsed:.2f} s (DOP853, rtol 1e-11, sampled every 1 ms)")
    if json_path:
        print(f"JSON written to {json_path}")
    if not args.no_figures:
        print(f"figures written to {out_dir}/")
    return 0


def _agent_names(paths, names) -> list[str]:
    """The suite's row names: ``--name`` (one per ``--agent``), else the file stems."""
    paths = paths or []
    if names is None:
        names = [Path(p).stem for p in paths]
    elif len(names) != len(paths):
        raise CLIError(f"--name: {len(names)} name(s) for {len(paths)} agent(s); give one per --agent")
    taken = {"inversion", "incremental"}
    for name in names:
        if name in taken:
            raise CLIError(f"--name: {name!r} is used twice (or by a baseline row); give each agent its own")
        taken.add(name)
    return list(names)


def load_agents(paths, names=None) -> list:
    """(name, model, meta) per zip, each unpickled once (only the paths the user names: SB3 zips hold
    pickled data)."""
    if not paths:
        return []
    import torch

    from .loading import load_agent  # Stable-Baselines3 and torch: only where an agent is loaded

    torch.set_num_threads(1)  # small MLPs: one thread is fastest, and it leaves the other core to the env
    return [(name, *load_agent(path)) for name, path in zip(_agent_names(paths, names), paths, strict=True)]


def _agent_task(meta: dict) -> str | None:
    """The task an agent was trained on: ``sequence`` for a sequence env, else its env's ``task`` (its
    recorded kwargs first, then its registered id's)."""
    kwargs = dict(meta.get("env_kwargs") or {})
    env_id = meta.get("env_id")
    if env_id and env_id in gym.registry:
        kwargs = {**gym.spec(env_id).kwargs, **kwargs}
    if kwargs.get("sequence") is not None:
        return "sequence"
    return kwargs.get("task")


def _suite_settings(args, agents) -> dict:
    """The env arguments the suite flies every method with (each agent adds its own interface)."""
    tasks = {name: _agent_task(meta) for name, _, meta in agents}
    if len(set(tasks.values())) > 1:
        raise CLIError(f"--agent: the agents were trained on different tasks ({tasks}); fly one task per suite")
    task, envelope = args.task, None
    if task is not None and tasks and task not in tasks.values():
        raise CLIError(f"--task {task}: the agents were trained on {sorted(set(tasks.values()))[0]}")
    task = task or next(iter(tasks.values()), None)
    if args.envelope and args.agent_envelope:
        raise CLIError("--envelope and --agent-envelope choose the envelope twice; give one")
    if args.envelope:
        envelope = parse_kv(args.envelope, "--envelope")
    elif args.agent_envelope:
        if not agents:
            raise CLIError("--agent-envelope needs --agent")
        envelope = (agents[0][2].get("env_kwargs") or {}).get("envelope")
    if task == "sequence":  # InversionGym/Sequence-v0: random maneuver sequences
        settings = {**ENV_IDS["InversionGym/Sequence-v0"], "uncertainty": args.uncertainty}
        if envelope:
            raise CLIError("--task sequence: sequences draw from their own envelope; drop --envelope")
    else:
        settings = {"task": task or "phi_alpha_beta", "uncertainty": args.uncertainty}
    settings.update({"spread": args.spread, "actuators": args.actuators})
    if envelope:
        settings["envelope"] = envelope
    if args.sensor_noise != "none":
        settings["sensor_noise"] = args.sensor_noise
    if args.turbulence != "none":
        try:
            settings["turbulence"] = float(args.turbulence)
        except ValueError:
            settings["turbulence"] = args.turbulence
    try:
        EnvConfig(**settings)
    except (TypeError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    return settings


def _check_width(name: str, model, meta: dict, kwargs: dict) -> None:
    """Refuse an agent whose observation width is not that of the env the suite flies it on."""
    from .loading import make_hint

    width, have = EnvConfig(**kwargs).obs_dim, model.observation_space.shape[0]
    if have != width:
        raise CLIError(
            f"--agent {name}: it observes {have} entries, the suite's env gives {width}; it flies on {make_hint(meta)}"
        )


def _suite_methods(args, agents, settings) -> list:
    try:
        baselines = [baseline_method()] + [non_learned_method(b) for b in args.baseline or [] if b != "inversion"]
    except ValueError as exc:
        raise CLIError(f"--baseline: {exc}") from None
    methods = baselines + [agent_method(name, model, meta) for name, model, meta in agents]
    for (name, model, meta), method in zip(agents, methods[len(baselines) :], strict=True):
        _check_width(name, model, meta, {**method.env_kwargs, **settings})
    if args.incremental:
        methods.append(incremental_method(agents[0][2].get("env_kwargs") if agents else None))
    names = [m.name for m in methods]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise CLIError(f"two rows share the name {twice[0]!r} (an agent's file name, a --baseline, --incremental)")
    return methods


def _fault_key(f) -> str:
    return f"{f.type}:{f.surface}:{f.time:g}" + ("" if f.value is None else f":{f.value:g}")


def _fly_suite(methods, settings, seeds, faults, seed, nominal_draws: int = 1) -> tuple[dict, dict, dict]:
    """Every method on the held-out draws, the nominal scenario (on the first ``nominal_draws`` draws' noise)
    and each fault: (results, traces, per-episode RMS)."""
    results = {"methods": {}, "faults": {}}
    traces, per_episode = {}, {}
    for m in methods:
        summary, records = evaluate_method(m, settings, seeds, seed=seed, trace=0, nominal_draws=nominal_draws)
        results["methods"][m.name] = summary
        traces[m.name] = records[0].trace
        per_episode[m.name] = episode_rms(records, scored_task(settings)).tolist()
        for f in faults:
            fr = summarise(run_method(m, settings, seeds, options={"fault": f}), scored_task(settings), seed=seed)
            results["faults"].setdefault(_fault_key(f), {})[m.name] = fr
    base = results["methods"]["inversion"]
    for name, r in results["methods"].items():
        if name != "inversion":
            r["rms_change_vs_inversion"] = r["rms_error_deg"] / base["rms_error_deg"] - 1.0
            r["nominal_rms_change_vs_inversion"] = r["nominal_rms_error_deg"] / base["nominal_rms_error_deg"] - 1.0
    return results, traces, per_episode


def _flown_envelope(settings: dict) -> dict:
    """The envelope the draws come from: the env's (per key), or per task a sequence's phases'."""
    if settings.get("sequence") is not None:
        out = {task: {k: list(v) for k, v in env.items()} for task, env in SEQUENCE_ENVELOPES.items()}
        out["phi_alpha_beta"]["rolls"] = list(SEQUENCE_ROLLS)
        return out
    return {k: list(v) for k, v in EnvConfig(**settings).envelope.items()}


MAX_DRAWS = 100_000  # held-out draws a run: its per-draw results stay within memory (about 1 KB a draw)


def check_draws(args) -> None:
    """The held-out draws asked for: at least one, from a seed apart from training's."""
    if not 1 <= args.episodes <= MAX_DRAWS:
        raise CLIError(f"--episodes must be 1 to {MAX_DRAWS}, got {args.episodes}")
    if args.seed < SUITE_MIN_SEED:
        raise CLIError(f"--seed must be >= {SUITE_MIN_SEED} so that the draws stay apart from training's")


def run_suite(args) -> int:
    """The held-out robustness suite of the baselines and the agents on the same draws."""
    check_draws(args)
    if not 1 <= args.nominal_draws <= args.episodes:
        raise CLIError(f"--nominal-draws must be 1 to --episodes ({args.episodes}), got {args.nominal_draws}")
    json_path = output_file(args.json, "--json") if args.json else None
    csv_path = output_file(args.csv, "--csv") if args.csv else None
    plots = None if args.no_plots else output_dir(args.plots, "--plots")
    video = output_dir(args.video, "--video") if args.video else None
    if video is not None:
        if not 1 <= args.video_episodes <= args.episodes:
            raise CLIError(f"--video-episodes must be 1 to --episodes ({args.episodes}), got {args.video_episodes}")
        if not (math.isfinite(args.video_fps) and 1.0 <= args.video_fps <= 200.0):
            raise CLIError(f"--video-fps must be 1 to 200, got {args.video_fps}")
    try:
        faults = parse_faults(args.faults)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    repeated = sorted({_fault_key(f) for f in faults if sum(_fault_key(g) == _fault_key(f) for g in faults) > 1})
    if repeated:
        raise CLIError(f"--faults: {repeated} given more than once")
    agents = load_agents(args.agent, args.name)
    settings = _suite_settings(args, agents)
    methods = _suite_methods(args, agents, settings)
    seeds = [args.seed + i for i in range(args.episodes)]
    results, traces, per_episode = _fly_suite(methods, settings, seeds, faults, args.seed, args.nominal_draws)
    results = {
        "settings": {
            **settings,
            "flown_envelope": _flown_envelope(settings),
            "episodes": args.episodes,
            "seed": args.seed,
            "nominal_draws": args.nominal_draws,
            "faults": [dataclasses.asdict(f) for f in faults],
        },
        **results,
    }
    task = scored_task(settings)
    written = []
    if json_path:
        write_json(json_path, results, indent=2)
        written.append(f"JSON written to {json_path}")
    if csv_path:
        write_text_atomic(csv_path, suite_csv(results))
        written.append(f"CSV written to {csv_path}")
    if plots is not None:
        suite_plots(plots, per_episode, traces, task)
        written.append(f"plots written to {plots}/")
    if video is not None:
        start = time.perf_counter()
        for v in suite_video(methods, settings, seeds[: args.video_episodes], video, args.video_fps):
            written.append(f"video: {v['path']} ({v['frames']} frames)")
        written.append(f"videos written in {time.perf_counter() - start:.1f} s")
    print(suite_tables(results, task))
    for line in written:
        print(line)
    return 0


def _seed_groups(groups) -> list[tuple[str, list]]:
    """(name, [(name, model, meta) per seed]) per ``--group``; the seeds of a recipe share its env."""
    out, names = [], set()
    for group in groups:
        name, paths = group[0], group[1:]
        if len(paths) < 2:
            raise CLIError(f"--group {name}: give two or more seeds' zips (got {len(paths)})")
        if name in names or name in ("inversion", "incremental"):
            raise CLIError(f"--group {name}: the name is used twice (or by the baseline row)")
        names.add(name)
        agents = load_agents(paths, [f"{name}#{i}" for i in range(len(paths))])
        kinds = {json.dumps(meta.get("env_kwargs") or {}, sort_keys=True) for _, _, meta in agents}
        ids = {meta.get("env_id") for _, _, meta in agents}
        if len(kinds) > 1 or len(ids) > 1:
            raise CLIError(f"--group {name}: its zips were trained with different env settings; one recipe per group")
        out.append((name, agents))
    return out


def run_seeds(args) -> int:
    """Several training seeds of each recipe on the same held-out draws, aggregated with rliable."""
    check_draws(args)
    json_path = output_file(args.json, "--json") if args.json else None
    plot_path = output_file(args.plot, "--plot") if args.plot else None
    groups = _seed_groups(args.group)
    settings = _suite_settings(args, [a for _, agents in groups for a in agents])
    draws = [args.seed + i for i in range(args.episodes)]
    task = scored_task(settings)
    scores, departures = {}, {}
    law = run_method(baseline_method(), settings, draws)
    scores["inversion"] = episode_rms(law, task)[None, :]
    departures["inversion"] = [sum(r.termination != "time_limit" for r in law)]
    for name, agents in groups:
        rows, deps = [], []
        for run_name, model, meta in agents:
            records = run_method(agent_method(run_name, model, meta), settings, draws)
            rows.append(episode_rms(records, task))
            deps.append(sum(r.termination != "time_limit" for r in records))
        scores[name], departures[name] = np.array(rows), deps
    stats = aggregate(scores, seed=args.seed)
    thresholds = np.geomspace(
        max(min(float(v.min()) for v in scores.values()), 1e-4), max(float(v.max()) for v in scores.values()), 60
    )
    profiles = performance_profile(scores, thresholds)
    results = {
        "settings": {**settings, "episodes": args.episodes, "seed": args.seed},
        "recipes": {
            name: {
                **stats[name],
                "runs": int(scores[name].shape[0]),
                "departures_per_run": [int(d) for d in departures[name]],
                "mean_episode_rms_per_run": scores[name].mean(axis=1).tolist(),
                "episode_rms": scores[name].tolist(),
            }
            for name in scores
        },
        "profile": {"thresholds_deg": thresholds.tolist(), **{k: v.tolist() for k, v in profiles.items()}},
    }
    if json_path:
        write_json(json_path, results, indent=2)
    if plot_path:
        profile_plot(plot_path, results)
    print(seeds_table(results))
    if json_path:
        print(f"JSON written to {json_path}")
    if plot_path:
        print(f"performance profile written to {plot_path}")
    return 0


def run_jumps(args) -> int:
    """Roll coupling: the pseudo-steady rolls continued in aileron, their limit points, the figures."""
    json_path = output_file(args.json, "--json") if args.json else None
    out_dir = None if args.no_figures else output_dir(args.out, "--out")
    elevators = PITCON_ELEVATORS if args.elevator is None else args.elevator
    for e in elevators:
        if not (abs(e) <= 1.0):
            raise CLIError(f"--elevator must be within [-1, 1] rad, got {e}")
    params = load_condition("I") if args.gravity else pitcon_model()
    model = "condition I with gravity at its trim" if args.gravity else "PITCON's: condition I with g/V = 0, alpha0 = 0"
    start = time.perf_counter()
    branches = roll_coupling(elevators, params)
    seconds = time.perf_counter() - start
    data = jumps_json(branches, model, seconds)
    if json_path:
        write_json(json_path, data, indent=1)
    written = []
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        bifurcation_figure(branches, title=f"pseudo-steady rolls, {model}").savefig(out_dir / "bifurcation.png")
        written.append("bifurcation.png")
        if not args.gravity:
            jump_figure_file(out_dir)
            written.append("jump.png")
    print(f"limit points of the aileron ({model}; phi = theta = 0, rudder 0):\n")
    print(jumps_table(data["limit_points"]))
    print(f"\n{len(elevators)} elevator(s), both directions, continued in {seconds:.2f} s")
    if json_path:
        print(f"JSON written to {json_path}")
    if written:
        print(f"figures written to {out_dir}/: {', '.join(written)}")
    return 0


def _frame_taker(frames: list, every: int):
    """An ``on_step`` for ``fly_episode`` that renders every ``every``-th step and the last one."""
    steps = [0]

    def take(env, done):
        steps[0] += 1
        if steps[0] % every == 0 or done:
            frames.append(env.render())

    return take


def enjoy_zip(args) -> str:
    """The zip ``enjoy`` flies: ``--agent``, or rl_zoo3's ``--algo --env -f --exp-id`` run folder's final model
    (``--load-best``: its best, ``--load-checkpoint N`` / ``--load-last-checkpoint``: a checkpoint)."""
    if args.agent:
        if args.algo or args.env:
            raise CLIError("--agent names the zip; drop --algo/--env (rl_zoo3's way to name it)")
        return args.agent
    if not (args.algo and args.env):
        raise CLIError("give --agent ZIP, or --algo and --env (with -f and --exp-id) as rl_zoo3's enjoy takes them")
    from .experiment import env_folder_name, highest_run

    name = env_folder_name(args.env)
    base = Path(args.folder) / args.algo
    exp_id = args.exp_id or highest_run(base, name)
    run = base / f"{name}_{exp_id}"
    if not exp_id or not run.is_dir():
        raise CLIError(
            f"-f {args.folder}: no run folder {run} (train one with train.py --algo {args.algo} --env {args.env})"
        )
    if args.load_best:
        path = run / "best_model.zip"
    elif args.load_checkpoint is not None:
        path = run / f"rl_model_{args.load_checkpoint}_steps.zip"
    elif args.load_last_checkpoint:
        steps = [int(p.stem.split("_")[2]) for p in run.glob("rl_model_*_steps.zip")]
        if not steps:
            raise CLIError(f"--load-last-checkpoint: {run} holds no rl_model_*_steps.zip")
        path = run / f"rl_model_{max(steps)}_steps.zip"
    else:
        path = run / f"{name}.zip"
    if not path.is_file():
        raise CLIError(f"{path} does not exist")
    return str(path)


def run_enjoy(args) -> int:
    """rl_zoo3's enjoy: the agent beside its base law (the agent's env flown with a zero residual: the paper's law
    or the saturation-aware law the agent sits on) on the same draws; GIFs in real time, labelled."""
    from PIL import Image

    from .loading import load  # Stable-Baselines3 and torch: only where an agent is loaded

    check_draws(args)
    args.agent = enjoy_zip(args)
    if not (math.isfinite(args.frame_interval) and 0.0 < args.frame_interval <= 60.0):
        raise CLIError(f"--frame-interval must be a number of seconds in (0, 60], got {args.frame_interval}")
    video = output_dir(args.video, "--video") if args.video else None
    agent, env = load(args.agent, render_mode="rgb_array" if video else None)
    cfg = env.unwrapped.config
    law = InversionExpert(cfg.action_mode)
    base_name = cfg.saturation.name if cfg.saturation.active else "the paper's law"
    every = max(1, int(round(args.frame_interval / (cfg.control_dt * cfg.action_repeat))))
    flown = "sequence" if cfg.sequence is not None else cfg.task
    print(f"{Path(args.agent).name} on its own env ({flown}, uncertainty {cfg.uncertainty}), seeds from {args.seed}")
    print(f"base law: {base_name}")
    print("| episode | seed | base law RMS deg | agent RMS deg | base law end | agent end |")
    print("|---|---|---|---|---|---|")
    for i in range(args.episodes):
        seed = args.seed + i
        frames = []
        base = fly_episode(law, env, seed)
        info = fly_episode(agent, env, seed, on_step=_frame_taker(frames, every) if video else None)
        path = None
        if video:
            video.mkdir(parents=True, exist_ok=True)
            text = f"{Path(args.agent).stem} (agent), draw {seed}: RMS {info['rms_error_deg']:.3g} deg"
            images = [Image.fromarray(label_frame(f, text)) for f in frames]
            path = video / f"{Path(args.agent).stem}_seed{seed}.gif"
            # real time: one frame per frame interval of flight
            duration_ms = round(1000 * every * cfg.control_dt * cfg.action_repeat)
            images[0].save(path, save_all=True, append_images=images[1:], duration=duration_ms, loop=0)
        print(
            f"| {i} | {seed} | {base['rms_error_deg']:.4g} | {info['rms_error_deg']:.4g} | "
            f"{base['termination']} | {info['termination']} |"
        )
        if path is not None:
            print(f"  video: {path} ({len(images)} frames)")
    env.close()
    return 0


def _read_board(path: str, flag: str = "--ceiling-from") -> dict:
    """An earlier ``evaluate.py benchmark --json`` record, or a one-line error naming the flag and the file."""
    try:
        board = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise CLIError(f"{flag} {path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CLIError(f"{flag} {path}: not a benchmark record ({exc})") from None
    if not isinstance(board, dict) or "cells" not in board:
        raise CLIError(f"{flag} {path}: not a benchmark record (no cells)")
    return board


def run_benchmark(args) -> int:
    """The benchmark's protocol: every method on every cell of its tasks, written before it is printed."""
    protocol = load_protocol(args.protocol)
    tasks = args.tasks or list(protocol.tasks)
    unknown = [t for t in tasks if t not in protocol.tasks]
    if unknown:
        raise CLIError(f"--tasks: unknown task(s) {unknown}; the protocol's tasks are {list(protocol.tasks)}")
    conditions = None if args.conditions is None else protocol.condition_names(args.conditions, "--conditions")
    for name in args.baseline or []:
        if name not in NON_LEARNED:
            raise CLIError(f"--baseline: unknown non-learned method {name!r}; valid choices are {list(NON_LEARNED)}")
    episodes = (
        args.episodes if args.episodes is not None else (int(protocol.draws["quick_episodes"]) if args.quick else None)
    )
    if episodes is not None and not 1 <= episodes <= 10_000:
        raise CLIError(f"--episodes must be 1 to 10000, got {episodes}")
    if args.seed is not None and args.seed < SUITE_MIN_SEED:
        raise CLIError(f"--seed must be >= {SUITE_MIN_SEED} so that the draws stay apart from training's")
    if not 1 <= args.workers <= 64:
        raise CLIError(f"--workers must be 1 to 64, got {args.workers}")
    json_path = output_file(args.json, "--json") if args.json else None
    md_path = output_file(args.md, "--md") if args.md else None
    plot_path = output_file(args.plot, "--plot") if args.plot else None
    cache = None if args.no_cache else output_dir(args.cache, "--cache")
    ceiling_from = None
    if args.ceiling_from is not None:
        if args.no_ceiling:
            raise CLIError("--ceiling-from and --no-ceiling exclude each other")
        ceiling_from = _read_board(args.ceiling_from)
    agents_from = None if args.agents_from is None else _read_board(args.agents_from, "--agents-from")
    agents = []
    for path, (name, model, meta) in zip(args.agent or [], load_agents(args.agent, args.name), strict=True):
        own = agent_tasks(protocol, meta)
        if not any(t in tasks for t in own):
            raise CLIError(f"--agent {name}: it flies {list(own)}, none of the tasks flown ({tasks})")
        command = f"python evaluate.py benchmark --agent {path}"
        agents.append((name, agent_method(name, model, meta), own, command))
    bar = None
    if not args.no_progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=0, unit="row", desc="benchmark", file=sys.stderr)

    def progress(done, total, what):
        if bar is not None:
            bar.total = total
            bar.set_postfix_str(what[-60:])
            bar.update(done - bar.n)

    results = fly_protocol(
        protocol,
        agents,
        baselines=args.baseline,
        tasks=tasks,
        episodes=episodes,
        seed=args.seed,
        ceiling=False if args.no_ceiling else ("cached" if args.ceiling_cached or args.quick else True),
        cache=cache,
        workers=args.workers,
        progress=progress,
        reps=200 if args.quick else 2000,
        conditions=conditions,
        ceiling_from=ceiling_from,
        ceiling_source=args.ceiling_from,
        agents_from=agents_from,
        agents_source=args.agents_from,
    )
    if ceiling_from is not None:
        results["ceiling_from"] = str(args.ceiling_from)
    if agents_from is not None:
        results["agents_from"] = str(args.agents_from)
    if bar is not None:
        bar.close()
    tables = [leaderboard_overall(results)] + [f"**{t}**\n\n" + leaderboard_task(results, t) for t in tasks]
    written = []
    if json_path:
        write_json(json_path, results, indent=1)
        written.append(f"JSON written to {json_path}")
    if md_path:
        write_text_atomic(md_path, "\n\n".join(tables) + "\n")
        written.append(f"tables written to {md_path}")
    if plot_path:
        benchmark_profile_figure(results, plot_path)
        compute = plot_path.with_name(plot_path.stem + "_compute" + plot_path.suffix)
        benchmark_compute_figure(results, compute)
        written.append(f"figures written to {plot_path} and {compute}")
    print(tables[0])
    for line in written:
        print(line)
    return 0
