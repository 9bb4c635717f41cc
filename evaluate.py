#!/usr/bin/env python
"""Evaluate the inversion baseline and trained agents.

python evaluate.py paper [--json PATH] [--out DIR] [--no-figures]
    The nine scenarios of Sec. V beside the paper's reported figures; PNG figures in the layout of
    the paper's Figs. 2-10.

python evaluate.py suite [--agent PATH ...] --episodes N --seed S [--uncertainty ...] [--actuators ...]
    A held-out robustness suite of the baseline and each agent (see README).

python evaluate.py enjoy --agent ZIP [--episodes N] [--seed S] [--video DIR]
    Fly a saved agent and the paper's law on the same held-out draws of the env the agent was trained
    on (rl_zoo3's enjoy); with --video, an animated GIF of each episode's time histories.

python evaluate.py seeds --group NAME ZIP ZIP ... [--group ...] --episodes N --seed S [--json PATH]
    Several training seeds of each recipe on the same held-out draws, aggregated with rliable: IQM, mean
    and median episode RMS with stratified bootstrap intervals over the seeds, and a performance profile.

python evaluate.py jumps [--elevator E ...] [--gravity] [--json PATH] [--out DIR] [--no-figures]
    Roll coupling: the pseudo-steady rolls continued in aileron, their limit points, the bifurcation
    diagram, and an open-loop jump beside the paper's law flying the same roll (docs/jumps.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

from inversion_gym.agents.io import CLIError
from inversion_gym.agents.seeds import SUITE_MIN_SEED, TEST_SEED


def _fmt(values, nd=3) -> str:
    if values is None:
        return "-"
    return "(" + ", ".join(f"{v:.{nd}g}" if isinstance(v, float) else str(v) for v in values) + ")"


def paper_table(records: list[dict]) -> str:
    """The markdown table of the nine scenarios (``evaluate.py paper --json`` records) beside what the paper
    reports."""
    from inversion_gym.scenarios import PAPER_REPORTED

    header = [
        "task",
        "case",
        "fig",
        "max abs err deg",
        "paper err deg",
        "max abs u deg (da, dr, de)",
        "paper u deg",
        "max abs y - yc deg/s (p, q, r)",
        "paper notes",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for rec in records:
        rep = PAPER_REPORTED[(rec["task"], rec["case"])]
        paper_u = rep.get("u_deg")
        cells = [
            rec["task"],
            rec["case"],
            str(rec["figure"]),
            _fmt([round(v, 4) for v in rec["max_abs_error_deg"]]),
            _fmt(rep.get("error_deg")),
            _fmt([round(v, 1) for v in rec["max_abs_u_deg"]]),
            ("" if paper_u is None else rep["u_kind"] + " ") + _fmt(paper_u),
            _fmt([round(v, 3) for v in rec["max_abs_rate_error_deg_s"]]),
            rep.get("text", ""),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run_paper(args) -> int:
    from inversion_gym.agents.io import output_dir, output_file

    from inversion_gym.scenarios import CASE_CONDITIONS, paper_scenarios
    from inversion_gym.simulation import simulate_scenario

    records = []
    json_path = output_file(args.json, "--json") if args.json else None
    out_dir = Path(args.out) if args.no_figures else output_dir(args.out, "--out")
    if not args.no_figures:
        out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    results = []
    for sc in paper_scenarios():
        res = simulate_scenario(sc)
        results.append((sc, res))
    elapsed = time.perf_counter() - start
    for sc, res in results:
        records.append({"task": sc.task, "case": sc.case, "figure": sc.figure, **res.summary()})
        if not args.no_figures:
            from inversion_gym.plotting import time_history_figure

            plant, design = CASE_CONDITIONS[sc.case]
            title = (
                f"Fig. {sc.figure}: {sc.task}, {sc.case}\naircraft: condition {plant}\ncontroller designed on {design}"
            )
            fig = time_history_figure(res.t, res.x, res.u, res.yc, res.tracking_error, sc.task, title=title)
            fig.savefig(out_dir / f"fig{sc.figure:02d}_{sc.task}_{sc.case}.png")
    print(paper_table(records))
    print(f"\nnine scenarios simulated in {elapsed:.2f} s (DOP853, rtol 1e-11, sampled every 1 ms)")
    if not args.no_figures:
        print(f"figures written to {out_dir}/")
    if json_path:
        _write_json(json_path, records, indent=2)
    return 0


def _write_json(path: Path, data, indent: int = 2) -> None:
    """Strict JSON (no NaN), written atomically."""
    from inversion_gym.agents.io import write_text_atomic

    write_text_atomic(path, json.dumps(data, indent=indent, allow_nan=False))
    print(f"JSON written to {path}")


def _ci(values) -> str:
    return f"[{values[0]:.3g}, {values[1]:.3g}]"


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


def _load_agents(paths, names=None) -> list:
    """(name, model, meta) per zip, each unpickled once (only the paths the user names: SB3 zips hold
    pickled data)."""
    from inversion_gym.agents.io import load_agent

    return [(name, *load_agent(path)) for name, path in zip(_agent_names(paths, names), paths or [], strict=True)]


def _suite_settings(args, agents) -> dict:
    """The env arguments the suite flies every method with (each agent adds its own interface)."""
    from inversion_gym.agents.io import parse_kv

    from inversion_gym import ENV_IDS
    from inversion_gym.envs.config import EnvConfig

    tasks = {
        name: (meta.get("env_kwargs") or {}).get("task") or _task_of(meta.get("env_id")) for name, _, meta in agents
    }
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
    settings.update(
        {
            "spread": args.spread,
            "actuators": args.actuators,
        }
    )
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


def _suite_methods(args, agents) -> list:
    from inversion_gym.agents.suite import agent_method, baseline_method, incremental_method

    try:
        baselines = [baseline_method()] + [baseline_method(b) for b in args.baseline or [] if b != "inversion"]
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    methods = baselines + [agent_method(name, model, meta) for name, model, meta in agents]
    if args.incremental:
        methods.append(incremental_method(agents[0][2].get("env_kwargs") if agents else None))
    names = [m.name for m in methods]
    if len(set(names)) != len(names):
        raise CLIError(f"two agents share a file name {names}; rename one")
    return methods


def _fault_key(f) -> str:
    return f"{f.type}:{f.surface}:{f.time:g}" + ("" if f.value is None else f":{f.value:g}")


def _fly_suite(methods, settings, seeds, faults, seed) -> tuple[dict, dict, dict]:
    """Every method on the held-out draws, the nominal scenario and each fault: (results, traces, per-episode
    RMS)."""
    from inversion_gym.agents.suite import episode_rms, evaluate_method, run_method, scored_task, summarise

    results = {"methods": {}, "faults": {}}
    traces, per_episode = {}, {}
    for m in methods:
        summary, records = evaluate_method(m, settings, seeds, seed=seed, trace=0)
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


def _write_suite_csv(path: Path, results: dict) -> None:
    import csv
    import io

    from inversion_gym.agents.io import write_text_atomic

    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow(
        [
            "fault",
            "method",
            "episodes",
            "rms_error_deg",
            "rms_ci_low",
            "rms_ci_high",
            "nominal_rms_error_deg",
            "nmae",
            "control_effort_deg",
            "max_abs_da_deg",
            "max_abs_dr_deg",
            "max_abs_de_deg",
            "departures",
        ]
    )
    rows = [("", n, r) for n, r in results["methods"].items()]
    rows += [(k, n, r) for k, per in results["faults"].items() for n, r in per.items()]
    for fault, name, r in rows:
        w.writerow(
            [
                fault,
                name,
                r["episodes"],
                r["rms_error_deg"],
                *r["rms_error_deg_ci95"],
                r.get("nominal_rms_error_deg", ""),
                r["nmae"],
                r["control_effort_deg"],
                *r["max_abs_u_deg"],
                r["departures"],
            ]
        )
    write_text_atomic(path, fh.getvalue())


def run_suite(args) -> int:

    from inversion_gym.agents.io import output_dir, output_file
    from inversion_gym.agents.suite import parse_faults

    _check_draws(args)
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
    agents = _load_agents(args.agent, args.name)
    settings = _suite_settings(args, agents)
    methods = _suite_methods(args, agents)
    seeds = [args.seed + i for i in range(args.episodes)]
    results, traces, per_episode = _fly_suite(methods, settings, seeds, faults, args.seed)
    results = {
        "settings": {
            **settings,
            "flown_envelope": _flown_envelope(settings),
            "episodes": args.episodes,
            "seed": args.seed,
            "faults": [dataclasses.asdict(f) for f in faults],
        },
        **results,
    }
    from inversion_gym.agents.suite import scored_task

    _print_tables(results, scored_task(settings))
    if json_path:
        _write_json(json_path, results, indent=2)
    if csv_path:
        _write_suite_csv(csv_path, results)
        print(f"CSV written to {csv_path}")
    if plots is not None:
        _suite_plots(plots, per_episode, traces, scored_task(settings))
        print(f"plots written to {plots}/")
    if video is not None:
        from inversion_gym.agents.video import suite_video

        start = time.perf_counter()
        written = suite_video(methods, settings, seeds[: args.video_episodes], video, args.video_fps)
        for v in written:
            print(f"video: {v['path']} ({v['frames']} frames)")
        print(f"videos written in {time.perf_counter() - start:.1f} s")
    return 0


def _flown_envelope(settings: dict) -> dict:
    """The envelope the draws come from: the env's (per key), or per task a sequence's phases'."""
    from inversion_gym.envs.config import EnvConfig
    from inversion_gym.envs.sequence import SEQUENCE_ENVELOPES, SEQUENCE_ROLLS

    if settings.get("sequence") is not None:
        out = {task: {k: list(v) for k, v in env.items()} for task, env in SEQUENCE_ENVELOPES.items()}
        out["phi_alpha_beta"]["rolls"] = list(SEQUENCE_ROLLS)
        return out
    return {k: list(v) for k, v in EnvConfig(**settings).envelope.items()}


def _check_draws(args) -> None:
    """The held-out draws asked for: at least one, from a seed apart from training's."""
    if args.episodes < 1:
        raise CLIError(f"--episodes must be >= 1, got {args.episodes}")
    if args.seed < SUITE_MIN_SEED:
        raise CLIError(f"--seed must be >= {SUITE_MIN_SEED} so that the draws stay apart from training's")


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
        agents = _load_agents(paths, [f"{name}#{i}" for i in range(len(paths))])
        kinds = {json.dumps(meta.get("env_kwargs") or {}, sort_keys=True) for _, _, meta in agents}
        ids = {meta.get("env_id") for _, _, meta in agents}
        if len(kinds) > 1 or len(ids) > 1:
            raise CLIError(f"--group {name}: its zips were trained with different env settings; one recipe per group")
        out.append((name, agents))
    return out


def run_seeds(args) -> int:
    import numpy as np
    from inversion_gym.agents.io import output_file
    from inversion_gym.agents.seeds_study import aggregate, performance_profile
    from inversion_gym.agents.suite import agent_method, baseline_method, episode_rms, run_method, scored_task

    _check_draws(args)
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
    print(seeds_table(results))
    if json_path:
        _write_json(json_path, results, indent=2)
    if plot_path:
        _profile_plot(plot_path, results)
        print(f"performance profile written to {plot_path}")
    return 0


def seeds_table(results: dict) -> str:
    """The markdown table of ``evaluate.py seeds``' results."""
    lines = [
        "| recipe | runs | IQM episode RMS deg [95 % CI] | mean [95 % CI] | median [95 % CI] | departures per run |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in results["recipes"].items():
        deps = r["departures_per_run"]
        dep = str(deps[0]) if len(deps) == 1 else f"{sum(deps) / len(deps):.3g} ({min(deps)} to {max(deps)})"
        lines.append(
            f"| {name} | {r['runs']} | {r['iqm']:.4g} {_ci(r['iqm_ci95'])} | {r['mean']:.4g} {_ci(r['mean_ci95'])} | "
            f"{r['median']:.4g} {_ci(r['median_ci95'])} | {dep} |"
        )
    return "\n".join(lines)


def _profile_plot(path: Path, results: dict) -> None:
    from matplotlib.figure import Figure

    prof = results["profile"]
    fig = Figure(figsize=(6.5, 4), dpi=100)
    ax = fig.subplots()
    for name in results["recipes"]:
        ax.plot(prof["thresholds_deg"], prof[name], label=name)
    ax.set_xscale("log")
    ax.set_xlabel("episode RMS tracking error tau (deg)")
    ax.set_ylabel("fraction of (run, draw) with RMS <= tau")
    ax.set_title("performance profile (rliable)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def _task_of(env_id):
    import gymnasium as gym

    import inversion_gym  # noqa: F401

    if env_id and env_id in gym.registry:
        return gym.spec(env_id).kwargs.get("task")
    return None


def _print_tables(results: dict, task: str) -> None:
    s = results["settings"]

    def ranges(env: dict) -> str:
        return ", ".join(f"{k} {lo:g} to {hi:g}" for k, (lo, hi) in env.items())

    if task == "sequence":
        envelope = "; ".join(f"{t}: {ranges(env)}" for t, env in s["flown_envelope"].items())
    else:
        envelope = ranges(s["flown_envelope"])
    print(
        f"held-out suite: task {task}, uncertainty {s['uncertainty']} (spread {s['spread']}), actuators "
        f"{s['actuators']}, turbulence {s.get('turbulence', 'none')}, sensor noise {s.get('sensor_noise', 'none')}, "
        f"envelope {envelope} (deg, deg/s, 1/s; "
        f"overrides {s.get('envelope') or 'none'}), "
        f"{s['episodes']} episodes from seed {s['seed']}\n"
    )
    head = [
        "method",
        "RMS err deg [95% CI]",
        "per output",
        "mean episode RMS [95% CI]",
        "nominal RMS",
        "nMAE",
        "max |u| deg",
        "effort deg",
        "departures [95% CI]",
    ]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for name, r in results["methods"].items():
        print(
            f"| {name} | {r['rms_error_deg']:.4g} {_ci(r['rms_error_deg_ci95'])} | "
            f"{_fmt([round(v, 4) for v in r['rms_error_deg_per_output']])} | "
            f"{r['mean_episode_rms_error_deg']:.4g} {_ci(r['mean_episode_rms_error_deg_ci95'])} | "
            f"{r['nominal_rms_error_deg']:.4g} | "
            f"{r['nmae']:.3g} | {_fmt([round(v, 1) for v in r['max_abs_u_deg']])} | {r['control_effort_deg']:.3g} | "
            f"{r['departures']} {_ci(r['departures_ci95'])} |"
        )
    if results["faults"]:
        print("\n| fault | method | RMS err deg [95% CI] | mean episode RMS [95% CI] | departures | terminations |")
        print("|---|---|---|---|---|---|")
        for key, per in results["faults"].items():
            for name, r in per.items():
                ends = ", ".join(f"{k} {v}" for k, v in r["terminations"].items() if k != "time_limit")
                print(
                    f"| {key} | {name} | {r['rms_error_deg']:.4g} {_ci(r['rms_error_deg_ci95'])} | "
                    f"{r['mean_episode_rms_error_deg']:.4g} {_ci(r['mean_episode_rms_error_deg_ci95'])} | "
                    f"{r['departures']} | {ends or '-'} |"
                )
    print()


def _suite_plots(out: Path, per_episode: dict, traces: dict, task: str) -> None:
    import numpy as np
    from matplotlib.figure import Figure

    from inversion_gym.inversion import tracked_slots
    from inversion_gym.plotting import time_history_figure

    out.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(8, 4.5), dpi=90)
    ax = fig.subplots()
    data = [np.maximum(np.array(v), 1e-4) for v in per_episode.values()]
    ax.boxplot(data, orientation="horizontal", showfliers=True)
    ax.set_yticks(range(1, len(data) + 1), list(per_episode))
    ax.set_xscale("log")
    ax.set_xlabel("per-episode RMS tracking error (deg, log scale)")
    ax.set_title(f"held-out suite, {task}: error distribution")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "suite_error_distribution.png")
    names = list(traces)
    first = traces[names[0]]
    if task == "sequence":
        from inversion_gym.inversion import TASKS
        from inversion_gym.plotting import sequence_figure

        styles = ("solid", "dashed", "dash-dot", "dotted")
        title = "held-out sequence 0: " + ", ".join(f"{styles[min(k, 3)]} {n}" for k, n in enumerate(names))
        sequence_figure([(n, traces[n]) for n in names], TASKS, title=title).savefig(out / "suite_maneuver.png")
        return
    overlays = [
        (n, traces[n]["t"], traces[n]["x"], traces[n]["u"], traces[n]["err"][:, tracked_slots(task)]) for n in names[1:]
    ]
    err = first["err"][:, tracked_slots(task)]
    styles = ("dashed", "dash-dot", "dotted")
    title = f"held-out episode 0, {task}\nsolid: {names[0]}" + "".join(
        f"\n{styles[k % 3]}: {n}" for k, n in enumerate(names[1:])
    )
    fig = time_history_figure(first["t"], first["x"], first["u"], first["yc"], err, task, title=title, overlay=overlays)
    fig.savefig(out / "suite_maneuver.png")


#: The two directions each branch is followed in from the trim (``analysis.roll_coupling``'s order).
JUMP_DIRECTIONS = ("da decreasing", "da increasing")


def _jumps_json(branches: dict, model: str, seconds: float) -> dict:
    from inversion_gym.analysis import PSEUDO_STEADY_NAMES

    return {
        "model": model,
        "units": "rad and rad/s; state is (p, q, r, alpha, beta)",
        "seconds": seconds,
        "limit_points": [
            {**lp.as_dict(), "branch": direction}
            for pieces in branches.values()
            for direction, b in zip(JUMP_DIRECTIONS, pieces, strict=True)
            for lp in b.limit_points
        ],
        "branches": [
            {
                "elevator": elevator,
                "branch": direction,
                "aileron": b.aileron.tolist(),
                **{name: b.w[:, i].tolist() for i, name in enumerate(PSEUDO_STEADY_NAMES)},
                "unstable_eigenvalues": b.unstable.tolist(),
            }
            for elevator, pieces in branches.items()
            for direction, b in zip(JUMP_DIRECTIONS, pieces, strict=True)
        ],
    }


def jumps_table(limit_points: list[dict]) -> str:
    """The limit-point table (printed by ``evaluate.py jumps``, written into docs/jumps.md)."""
    lines = [
        "| elevator rad | branch from the trim | aileron rad | p rad/s | q rad/s | r rad/s | alpha rad | beta rad "
        "| unstable eigenvalues before, after | max abs F |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for lp in limit_points:
        state = " | ".join(f"{v:+.6f}" for v in lp["state"])
        lines.append(
            f"| {lp['elevator']:+.3f} | {lp['branch']} | {lp['aileron']:+.6f} | {state} "
            f"| {lp['unstable_before']}, {lp['unstable_after']} | {lp['residual']:.1e} |"
        )
    return "\n".join(lines)


def _jump_figure(out_dir: Path) -> None:
    from inversion_gym.analysis import (
        JUMP_AILERON,
        JUMP_ELEVATOR,
        PseudoSteady,
        aileron_ramp,
        continue_branch,
        law_roll,
        pitcon_model,
        trim,
    )
    from inversion_gym.plotting import jump_figure

    params = pitcon_model()
    system = PseudoSteady(params, JUMP_ELEVATOR)
    start = trim(system)
    limit = continue_branch(system, start, direction=-1).limit_points[0]
    ramp = aileron_ramp(system, start)
    roll = law_roll(params, start, roll_rate_to=ramp.landing[0])
    title = (
        f"elevator {JUMP_ELEVATOR} rad: the aileron ramps to {JUMP_AILERON} rad, past the limit point at "
        f"{limit.aileron:.6f} rad (PITCON's model)"
    )
    jump_figure(ramp, roll, limit.aileron, limit.state[0], title=title).savefig(out_dir / "jump.png")


def run_jumps(args) -> int:
    from inversion_gym.agents.io import output_dir, output_file

    from inversion_gym.aircraft import load_condition
    from inversion_gym.analysis import PITCON_ELEVATORS, pitcon_model, roll_coupling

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
    data = _jumps_json(branches, model, seconds)
    print(f"limit points of the aileron ({model}; phi = theta = 0, rudder 0):\n")
    print(jumps_table(data["limit_points"]))
    print(f"\n{len(elevators)} elevator(s), both directions, continued in {seconds:.2f} s")
    if json_path:
        _write_json(json_path, data, indent=1)
    if out_dir is not None:
        from inversion_gym.plotting import bifurcation_figure

        out_dir.mkdir(parents=True, exist_ok=True)
        bifurcation_figure(branches, title=f"pseudo-steady rolls, {model}").savefig(out_dir / "bifurcation.png")
        written = ["bifurcation.png"]
        if not args.gravity:
            _jump_figure(out_dir)
            written.append("jump.png")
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


def run_enjoy(args) -> int:
    """rl_zoo3's enjoy: the agent beside the paper's law on the same draws of the agent's own env."""
    from inversion_gym.agents import InversionExpert
    from inversion_gym.agents.io import load, output_dir
    from inversion_gym.agents.suite import fly_episode

    _check_draws(args)
    video = output_dir(args.video, "--video") if args.video else None
    agent, env = load(args.agent, render_mode="rgb_array" if video else None)
    cfg = env.unwrapped.config
    law = InversionExpert(cfg.action_mode)
    every = max(1, int(round(args.frame_interval / (cfg.control_dt * cfg.action_repeat))))
    print(f"{Path(args.agent).name} on its own env ({cfg.task}, uncertainty {cfg.uncertainty}), seeds from {args.seed}")
    print("| episode | seed | law RMS deg | agent RMS deg | law end | agent end |")
    print("|---|---|---|---|---|---|")
    for i in range(args.episodes):
        seed = args.seed + i
        frames = []
        base = fly_episode(law, env, seed)
        info = fly_episode(agent, env, seed, on_step=_frame_taker(frames, every) if video else None)
        print(
            f"| {i} | {seed} | {base['rms_error_deg']:.4g} | {info['rms_error_deg']:.4g} | "
            f"{base['termination']} | {info['termination']} |"
        )
        if video:
            from PIL import Image

            video.mkdir(parents=True, exist_ok=True)
            images = [Image.fromarray(f) for f in frames]
            path = video / f"{Path(args.agent).stem}_seed{seed}.gif"
            images[0].save(path, save_all=True, append_images=images[1:], duration=250, loop=0)
            print(f"  video: {path} ({len(images)} frames)")
    env.close()
    return 0


def _add_flight_arguments(p) -> None:
    """The env settings every method of a suite (or a seeds study) flies with."""
    p.add_argument("--episodes", type=int, default=50, help="held-out draws per method (default: 50)")
    p.add_argument(
        "--seed", type=int, default=TEST_SEED, help=f"first held-out seed (>= {SUITE_MIN_SEED}; default: {TEST_SEED})"
    )
    p.add_argument(
        "--task",
        default=None,
        help="phi_alpha_beta, phi_theta_beta, p_alpha_beta or sequence (random maneuver sequences, "
        "InversionGym/Sequence-v0); default: the first agent's task, else phi_alpha_beta",
    )
    p.add_argument("--uncertainty", default="uniform", help="none, paper or uniform (default: uniform)")
    p.add_argument("--spread", type=float, default=0.3, help="uniform uncertainty's spread (default: 0.3)")
    p.add_argument("--actuators", default="realistic", help="ideal or realistic (default: realistic)")
    p.add_argument(
        "--turbulence",
        default="none",
        help="Dryden turbulence for every method: none, light, moderate, severe or a sigma in ft/s (default: none)",
    )
    p.add_argument(
        "--sensor-noise",
        default="none",
        help="sensor noise and biases for every method: none or typical (default: none)",
    )
    p.add_argument(
        "--envelope",
        nargs="+",
        metavar="KEY:[LOW,HIGH]",
        help="maneuver envelope overrides, e.g. lambda_c:[1,2] (default: the env's envelope, for every method)",
    )
    p.add_argument(
        "--agent-envelope",
        action="store_true",
        help="fly the first agent's training envelope instead of the env's (every method flies it)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    paper = sub.add_parser("paper", help="the nine scenarios of Sec. V beside the paper's figures")
    paper.add_argument("--json", metavar="PATH", help="write one record per scenario to PATH")
    paper.add_argument("--out", default="figures", help="folder for the PNG figures (default: figures)")
    paper.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    paper.set_defaults(func=run_paper)
    suite = sub.add_parser("suite", help="held-out robustness suite of the baseline and agents")
    suite.add_argument("--agent", nargs="+", metavar="PATH", help="SB3 model zip(s); loads only these paths")
    suite.add_argument("--name", nargs="+", metavar="NAME", help="row names, one per --agent (default: file stems)")
    _add_flight_arguments(suite)
    suite.add_argument(
        "--faults",
        nargs="+",
        metavar="TYPE:SURFACE[:TIME[:VALUE]]",
        help="also fly every draw with each fault (stuck, loss_of_effectiveness, floating)",
    )
    suite.add_argument(
        "--baseline",
        nargs="+",
        metavar="NAME",
        help="also fly these laws with a zero residual beside the paper's (inversion): anti_windup, governor, "
        "allocation, or options joined by '+' (anti_windup+governor, anti_windup+allocation, ...)",
    )
    suite.add_argument(
        "--incremental",
        action="store_true",
        help="also fly agents.IncrementalExpert (INDI-style mismatch canceller; the first agent's "
        "residual settings if given)",
    )
    suite.add_argument("--json", metavar="PATH")
    suite.add_argument("--csv", metavar="PATH")
    suite.add_argument("--plots", default="figures", help="folder for the plots (default: figures)")
    suite.add_argument("--no-plots", action="store_true")
    suite.add_argument(
        "--video", metavar="DIR", help="write MP4s of the first held-out draws into DIR, every method side by side"
    )
    suite.add_argument("--video-episodes", type=int, default=2, help="draws with a video (default: 2)")
    suite.add_argument("--video-fps", type=float, default=25.0, help="video frames per second of flight (default: 25)")
    suite.set_defaults(func=run_suite)
    seeds = sub.add_parser("seeds", help="several seeds of each recipe on the same draws, aggregated with rliable")
    seeds.add_argument(
        "--group",
        nargs="+",
        action="append",
        required=True,
        metavar="NAME ZIP",
        help="a recipe's name and its seeds' model zips (two or more); repeat for each recipe",
    )
    _add_flight_arguments(seeds)
    seeds.add_argument("--json", metavar="PATH")
    seeds.add_argument("--plot", metavar="PNG", help="write the performance profile to PNG")
    seeds.set_defaults(func=run_seeds)
    enjoy = sub.add_parser("enjoy", help="fly a saved agent beside the paper's law (rl_zoo3's enjoy)")
    enjoy.add_argument("--agent", required=True, metavar="ZIP", help="SB3 model zip (load only files you trust)")
    enjoy.add_argument("--episodes", type=int, default=3, help="held-out draws (default: 3)")
    enjoy.add_argument("--seed", type=int, default=TEST_SEED, help=f"first held-out seed (default: {TEST_SEED})")
    enjoy.add_argument("--video", metavar="DIR", help="write an animated GIF of each episode into DIR")
    enjoy.add_argument(
        "--frame-interval", type=float, default=0.5, help="seconds of flight between video frames (default: 0.5)"
    )
    enjoy.set_defaults(func=run_enjoy)
    jumps = sub.add_parser("jumps", help="roll coupling: pseudo-steady rolls, limit points, an open-loop jump")
    jumps.add_argument(
        "--elevator",
        type=float,
        nargs="+",
        metavar="E",
        help="elevator settings in rad (default: PITCON's -0.05 -0.008 0 0.05 0.1)",
    )
    jumps.add_argument(
        "--gravity",
        action="store_true",
        help="the full condition I (g/V, alpha0 = 1.5 deg) at its trim; default PITCON's reduction (g/V = 0, "
        "alpha0 = 0). The jump figure is drawn for PITCON's model only",
    )
    jumps.add_argument("--json", metavar="PATH", help="write the limit points and branches to PATH")
    jumps.add_argument("--out", default="figures", help="folder for bifurcation.png and jump.png (default: figures)")
    jumps.add_argument("--no-figures", action="store_true")
    jumps.set_defaults(func=run_jumps)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CLIError as exc:
        print(f"evaluate.py: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("evaluate.py: interrupted; the results not yet written are lost", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
