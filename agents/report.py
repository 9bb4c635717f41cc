"""The reports of ``evaluate.py`` and of the docs (``tools/sync_docs.py`` renders the docs' tables with these):
markdown tables, the suite's CSV, strict JSON and the figures.
"""

from __future__ import annotations

import csv
import inspect
import io
import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from inversion_gym.analysis import (
    JUMP_AILERON,
    JUMP_ELEVATOR,
    PSEUDO_STEADY_NAMES,
    PseudoSteady,
    aileron_ramp,
    continue_branch,
    law_roll,
    pitcon_model,
    trim,
)
from inversion_gym.envs import ManeuverEnv
from inversion_gym.inversion import TASKS, tracked_slots
from inversion_gym.plotting import jump_figure, sequence_figure, time_history_figure
from inversion_gym.saturation import LAW_NAMES
from inversion_gym.scenarios import PAPER_REPORTED

from .files import write_text_atomic
from .seeds import VALIDATION_SEED
from .suite import COMPENSATED, FILTERED

__all__ = [
    "fmt",
    "filter_table",
    "ceiling_cells_table",
    "ci",
    "write_json",
    "paper_table",
    "suite_tables",
    "suite_csv",
    "suite_plots",
    "seeds_table",
    "profile_plot",
    "jumps_json",
    "jumps_table",
    "jump_figure_file",
    "JUMP_DIRECTIONS",
    "label",
    "env_card",
    "suite_table",
    "fault_table",
    "jumps_timing",
    "quickstart",
    "mpc_table",
    "mpc_narrowed_table",
    "sampled_table",
    "speed_table",
    "turbulence_table",
    "TURBULENCE_LEVELS",
    "seeds_docs_table",
    "optuna_study",
    "video_timing",
    "turbulence_speed",
    "leaderboard_overall",
    "leaderboard_headline",
    "leaderboard_goal",
    "GOAL_IQM",
    "NOMINAL_TOLERANCE",
    "nominal_above_base",
    "worse_than_best",
    "leaderboard_commands",
    "leaderboard_task",
    "protocol_table",
    "benchmark_profile_figure",
    "benchmark_compute_figure",
    "bounds_oracle",
    "bounds_budget",
    "bounds_ceiling",
    "bounds_sensors",
    "bounds_attitude",
]


def fmt(values, nd=3) -> str:
    if values is None:
        return "-"
    return "(" + ", ".join(f"{v:.{nd}g}" if isinstance(v, float) else str(v) for v in values) + ")"


def ci(values) -> str:
    return f"[{values[0]:.3g}, {values[1]:.3g}]"


def write_json(path: Path, data, indent: int = 2) -> None:
    """Strict JSON (no NaN), written atomically."""
    write_text_atomic(path, json.dumps(data, indent=indent, allow_nan=False))


def paper_table(records: list[dict]) -> str:
    """The markdown table of the nine scenarios (``evaluate.py paper --json`` records) beside what the paper
    reports."""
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
            fmt([round(v, 4) for v in rec["max_abs_error_deg"]]),
            fmt(rep.get("error_deg")),
            fmt([round(v, 1) for v in rec["max_abs_u_deg"]]),
            ("" if paper_u is None else rep["u_kind"] + " ") + fmt(paper_u),
            fmt([round(v, 3) for v in rec["max_abs_rate_error_deg_s"]]),
            rep.get("text", ""),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def suite_tables(results: dict, task: str) -> str:
    """The markdown tables that ``evaluate.py suite`` prints: the settings, every method, every fault."""
    lines = []
    s = results["settings"]

    def ranges(env: dict) -> str:
        return ", ".join(f"{k} {lo:g} to {hi:g}" for k, (lo, hi) in env.items())

    if task == "sequence":
        envelope = "; ".join(f"{t}: {ranges(env)}" for t, env in s["flown_envelope"].items())
    else:
        envelope = ranges(s["flown_envelope"])
    lines.append(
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
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for name, r in results["methods"].items():
        lines.append(
            f"| {name} | {r['rms_error_deg']:.4g} {ci(r['rms_error_deg_ci95'])} | "
            f"{fmt([round(v, 4) for v in r['rms_error_deg_per_output']])} | "
            f"{r['mean_episode_rms_error_deg']:.4g} {ci(r['mean_episode_rms_error_deg_ci95'])} | "
            f"{r['nominal_rms_error_deg']:.4g} | "
            f"{r['nmae']:.3g} | {fmt([round(v, 1) for v in r['max_abs_u_deg']])} | {r['control_effort_deg']:.3g} | "
            f"{r['departures']} {ci(r['departures_ci95'])} |"
        )
    if results["faults"]:
        lines.append("")
        lines.append(
            "| fault | method | RMS err deg [95% CI] | mean episode RMS [95% CI] | departures | terminations |"
        )
        lines.append("|---|---|---|---|---|---|")
        for key, per in results["faults"].items():
            for name, r in per.items():
                ends = ", ".join(f"{k} {v}" for k, v in r["terminations"].items() if k != "time_limit")
                lines.append(
                    f"| {key} | {name} | {r['rms_error_deg']:.4g} {ci(r['rms_error_deg_ci95'])} | "
                    f"{r['mean_episode_rms_error_deg']:.4g} {ci(r['mean_episode_rms_error_deg_ci95'])} | "
                    f"{r['departures']} | {ends or '-'} |"
                )
    return "\n".join(lines) + "\n"


def suite_csv(results: dict) -> str:
    """``evaluate.py suite --csv``'s table: a row per method (and per fault and method)."""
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
    return fh.getvalue()


def suite_plots(out: Path, per_episode: dict, traces: dict, task: str) -> None:
    """``evaluate.py suite``'s plots into ``out``: the episodes' error distribution and draw 0's time history."""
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
            f"| {name} | {r['runs']} | {r['iqm']:.4g} {ci(r['iqm_ci95'])} | {r['mean']:.4g} {ci(r['mean_ci95'])} | "
            f"{r['median']:.4g} {ci(r['median_ci95'])} | {dep} |"
        )
    return "\n".join(lines)


def profile_plot(path: Path, results: dict) -> None:
    """``evaluate.py seeds --plot``: the performance profile of every recipe."""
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


#: The two directions each branch is followed in from the trim (``analysis.roll_coupling``'s order).
JUMP_DIRECTIONS = ("da decreasing", "da increasing")


def jumps_json(branches: dict, model: str, seconds: float) -> dict:
    """``evaluate.py jumps --json``'s record: the limit points and the branches."""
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


def jump_figure_file(out_dir: Path) -> None:
    """``evaluate.py jumps``' jump.png: the open-loop jump past the limit point beside the law's roll."""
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


# ---- the docs' tables (tools/sync_docs.py renders them from the results files) ----------------------------
#: The shipped agents' labels (the laws' are ``saturation.LAW_NAMES``).
AGENT_LABELS = {
    "gated_sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta": "the attitude-filtered (phi, alpha, "
    "beta) agent until a surface is seen stuck, then a DAgger student of the offset-free MPC (shipped)",
    "sac_compensated_incremental_reconfigure_phi_alpha_beta": "SAC residual on the lag-compensated held "
    "incremental correction and reconfiguration law, phi_alpha_beta (retired)",
    "sac_compensated_incremental_reconfigure_p_alpha_beta": "SAC residual on the lag-compensated held "
    "incremental correction and reconfiguration law, p_alpha_beta (shipped)",
    "sac_compensated_incremental_allocation_phi_theta_beta": "SAC residual on the lag-compensated held "
    "incremental correction and anti-windup + allocation law, phi_theta_beta (retired)",
    "sac_compensated_allocation_sequence": "SAC residual on the lag-compensated anti-windup + allocation law, "
    "sequences (retired)",
    "sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta": "SAC residual on the attitude-filtered, "
    "lag-compensated held incremental correction and reconfiguration law, phi_alpha_beta (shipped)",
    "sac_filtered_compensated_incremental_allocation_phi_theta_beta": "SAC residual on the attitude-filtered, "
    "lag-compensated held incremental correction and anti-windup + allocation law, phi_theta_beta (shipped)",
    "sac_filtered_compensated_incremental_allocation_sequence": "SAC residual on the attitude-filtered, "
    "lag-compensated held incremental correction and anti-windup + allocation law, sequences (shipped)",
    "sac_incremental_reconfigure_phi_alpha_beta": "SAC residual on the held incremental correction and the "
    "reconfiguration law, phi_alpha_beta (retired)",
    "sac_incremental_reconfigure_p_alpha_beta": "SAC residual on the held incremental correction and the "
    "reconfiguration law, p_alpha_beta (retired)",
    "sac_incremental_allocation_phi_theta_beta": "SAC residual on the held incremental correction and the "
    "anti-windup + allocation law, phi_theta_beta (retired)",
    "sac_direct_phi_alpha_beta": "SAC direct, pure RL (shipped)",
    "sac_direct_phi_alpha_beta_fullroll": "SAC direct, pure RL, full rolls (shipped)",
    "sac_residual_phi_alpha_beta": "SAC residual, narrowed profile (retired)",
    "sac_residual_phi_alpha_beta_fullroll": "SAC residual, full rolls (retired)",
    "sac_residual_phi_alpha_beta_full_envelope": "SAC residual, full envelope (retired, on the hedged law)",
    "sac_residual_phi_theta_beta": "SAC residual, phi_theta_beta (retired, on the anti-windup + allocation law)",
    "sac_residual_p_alpha_beta": "SAC residual, p_alpha_beta (retired, on the allocation law)",
    "sac-residual-recipe": "SAC residual recipe (the narrowed-profile agent's), every seed",
}
TURBULENCE_LEVELS = ("none", "light", "moderate", "severe")


def label(method: str) -> str:
    """A method's row label: the paper's law, a law by its name (``saturation.LAW_NAMES``), the incremental
    expert, a shipped agent, else the name itself."""
    if method == "inversion":
        return "inversion (the paper's law, baseline)"
    if method in LAW_NAMES:
        return f"{LAW_NAMES[method]} ({method})"
    if method == "incremental":
        return "incremental expert"
    return AGENT_LABELS.get(method, method)


def env_card() -> str:
    """The env card: ``ManeuverEnv``'s docstring, its headings one level down."""
    return inspect.cleandoc(ManeuverEnv.__doc__).replace("## ", "### ")


def suite_table(results: dict, source: str) -> str:
    """A suite's methods (``evaluate.py suite --json``'s record) against the paper's law, with the settings."""
    base = results["methods"]["inversion"]
    lines = [
        "| method | RMS error deg, pooled [95 % CI] | vs baseline | mean episode RMS deg [95 % CI] | median episode "
        "RMS deg | nominal paper scenario RMS deg | departures / " + str(base["episodes"]) + " |",
        "|---|---|---|---|---|---|---|",
    ]
    for method, r in results["methods"].items():
        change = r["rms_error_deg"] / base["rms_error_deg"] - 1.0
        vs = "" if method == "inversion" else (f"{100 * change:+.1f} %" if change < 1 else f"x {1 + change:.3g}")
        lines.append(
            f"| {label(method)} | {r['rms_error_deg']:.4g} {ci(r['rms_error_deg_ci95'])} | {vs} | "
            f"{r['mean_episode_rms_error_deg']:.4g} {ci(r['mean_episode_rms_error_deg_ci95'])} | "
            f"{r['median_episode_rms_error_deg']:.4g} | {r['nominal_rms_error_deg']:.4g} | {r['departures']} |"
        )
    lines.append("")
    lines.append(_settings_line(results["settings"], source))
    return "\n".join(lines)


def fault_table(by_actuators: dict) -> str:
    """Every method under each fault, per actuator model (``{"realistic": results, "ideal": results}``)."""
    lines = [
        "| fault (actuators) | method | RMS error deg [95 % CI] | mean episode RMS deg | departures | how they ended |",
        "|---|---|---|---|---|---|",
    ]
    for actuators, results in by_actuators.items():
        rows = [("none", name, r) for name, r in results["methods"].items()]
        rows += [(key, name, r) for key, per in results["faults"].items() for name, r in per.items()]
        for key, name, r in rows:
            ends = ", ".join(f"{k} {v}" for k, v in r["terminations"].items() if k != "time_limit") or "-"
            lines.append(
                f"| {key} ({actuators}) | {name} | {r['rms_error_deg']:.3g} {ci(r['rms_error_deg_ci95'])} | "
                f"{r['mean_episode_rms_error_deg']:.3g} | {r['departures']} / {r['episodes']} | {ends} |"
            )
    return "\n".join(lines)


def jumps_timing(r: dict) -> str:
    """``bench/jumps_timing.py``'s timings."""
    return (
        f"The continuation of all five elevators, both directions: {r['continuation_in_process_s_median']:.2f} s "
        f"(median of 5, in process). `evaluate.py jumps` end to end with both figures and the JSON: "
        f"{r['evaluate_jumps_warm_cache_s_median']:.2f} s with numba's cache warm (median of 3), "
        f"{r['evaluate_jumps_cold_cache_s']:.2f} s from an empty cache (compilation included); goal under "
        f"{r['target_s']:.0f} s (`python bench/jumps_timing.py`, `bench/results/jumps_timing.json`)."
    )


def quickstart(suite: dict, run: dict) -> str:
    """The quick start's training run (its wall time) and its suite."""
    m = suite["methods"]
    law = m["inversion"]
    lines = [
        f"Measured: {run['wall_seconds'] / 60:.1f} min ({run['machine']}). On 100 held-out draws of its profile "
        f"(`docs/results/quickstart.json`), pooled RMS error:",
        "",
        "| method | RMS error deg [95 % CI] | vs the law | departures |",
        "|---|---|---|---|",
    ]
    for name, r in m.items():
        vs = "" if name == "inversion" else f"{100 * (r['rms_error_deg'] / law['rms_error_deg'] - 1):+.0f} %"
        rms = f"{r['rms_error_deg']:.4f} {ci(r['rms_error_deg_ci95'])}"
        lines.append(f"| {label(name)} | {rms} | {vs} | {r['departures']} |")
    return "\n".join(lines)


def mpc_table(results: list[dict]) -> str:
    """The MPC (``agents.mpc``) against the hedged law, per model and set of draws (its records)."""
    lines = [
        "| draws | controller | mean episode RMS deg | median episode RMS deg | departures | episodes above the "
        "law's |",
        "|---|---|---|---|---|---|",
    ]
    seen = set()
    order = {("design", False): 0, ("design", True): 1, ("true", False): 2}
    results = [r for r in results if "envelope" not in r["env_kwargs"]]
    for r in sorted(results, key=lambda r: (-r["first_seed"], order[r["model"], r.get("offset_free", False)])):
        which = "validation" if r["first_seed"] == VALIDATION_SEED else "test"
        draws = f"{r['episodes']} {which} draws from seed {r['first_seed']:,}"
        who = "MPC on the true aircraft (oracle)" if r["model"] == "true" else "MPC on the law's design model"
        if r.get("offset_free"):
            who = "offset-free MPC on the law's design model (the last step's miss added to the plan)"
        above = sum(e["mpc"] > e["law"] for e in r["per_episode"])
        if draws not in seen:  # the law's row once per set of draws
            seen.add(draws)
            lines.append(
                f"| {draws} | the hedged law (anti-windup + governor) | {r['law_mean_episode_rms_deg']:.3f} | "
                f"{r['law_median_episode_rms_deg']:.4f} | {r['law_departures']} | |"
            )
        lines.append(
            f"| {draws} | {who}, sideslip within +-{r['beta_limit_deg']:g} deg, horizon {r['horizon_s']:g} s | "
            f"{r['mpc_mean_episode_rms_deg']:.3f} ({r['mpc_vs_law']:.2f}x) | {r['mpc_median_episode_rms_deg']:.4f} | "
            f"{r['mpc_departures']} | {above} |"
        )
    lines.append("")
    lines.append(
        "`docs/results/mpc_<model>[_offset_free]_<seed>.json` (measured with the MPC now in "
        "`inversion_gym.agents.mpc`; the ledger names the command); the law's rows are the same draws flown by the "
        "law alone."
    )
    return "\n".join(lines)


def mpc_narrowed_table(r: dict, suite: dict) -> str:
    """The offset-free MPC on the narrowed profile (its record ``r``), beside the law and the agents (``suite``:
    the same draws' suite record)."""
    suite = suite["methods"]
    lines = [
        "| controller | RMS error deg, pooled | mean episode RMS deg | median episode RMS deg | departures |",
        "|---|---|---|---|---|",
        f"| the hedged law (anti-windup + governor) | {r['law_pooled_rms_deg']:.4f} | "
        f"{r['law_mean_episode_rms_deg']:.4f} | {r['law_median_episode_rms_deg']:.4f} | {r['law_departures']} |",
    ]
    agents = (
        ("sac_residual_phi_alpha_beta", "`sac_residual_phi_alpha_beta.zip`, the narrowed-profile agent"),
        ("sac_residual_phi_alpha_beta_full_envelope", "the full-envelope agent"),
    )
    for name, label in agents:
        m = suite[name]
        lines.append(
            f"| {label} | {m['rms_error_deg']:.4f} | {m['mean_episode_rms_error_deg']:.4f} | "
            f"{m['median_episode_rms_error_deg']:.4f} | {m['departures']} |"
        )
    lines.append(
        f"| offset-free MPC on the law's design model | {r['mpc_pooled_rms_deg']:.4f} | "
        f"{r['mpc_mean_episode_rms_deg']:.4f} | {r['mpc_median_episode_rms_deg']:.4f} | {r['mpc_departures']} |"
    )
    lines.append("")
    lines.append(
        f"{r['episodes']} test draws from seed {r['first_seed']:,} of the narrowed profile "
        f"{r['env_kwargs']['envelope']}: "
        "`docs/results/mpc_design_offset_free_narrowed_1000000.json`; the agents' rows from "
        "`docs/results/suite_full_envelope_narrowed.json`, the same draws."
    )
    return "\n".join(lines)


def sampled_table(rows: dict) -> str:
    """``bench/sampled_data.py``: the sampled-data law's largest errors per rate."""
    cols = ["continuous", "1000 Hz", "400 Hz", "200 Hz", "100 Hz", "50 Hz"]
    lines = ["| task | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for task, row in rows.items():
        cells = [str(tuple(row["continuous"]))] + [str(tuple(row[c]["max_abs_error"])) for c in cols[1:]]
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def speed_table(r: dict) -> str:
    """``bench/throughput.py``'s step times and throughputs."""
    s, b = r["single_env"], r["batched_vs_plant_only"]
    lines = [
        "| measure | median | goal |",
        "|---|---|---|",
        f"| one env step (gym.make, residual, zero action, the law included) | "
        f"{s['inversion_gym_step_us_median']:.2f} us | |",
        f"| Pendulum-v1 step (gym.make) | {s['pendulum_v1_step_us_median']:.2f} us | |",
        f"| ratio | {s['ratio_median']:.3f} | <= {s['target_ratio']} |",
        f"| batched env, N = 4096, all threads | {b['batched_env_steps_per_s_median']:,.0f} env-steps/s | |",
        f"| plant only, plain numba kernel: Eq. (1), one RK4 step, one thread, N = 4096 | "
        f"{b['plain_plant_only_steps_per_s_median']:,.0f} steps/s | |",
        f"| ratio | {b['ratio_to_plain_median']:.3f} | >= {b['target_ratio']} |",
        f"| plant only, the env's own RK4 kernel (no reference counting), one thread | "
        f"{b['plant_only_steps_per_s_median']:,.0f} steps/s | |",
        f"| ratio | {b['ratio_median']:.3f} | |",
    ]
    for n, v in r["batched_env_steps_per_s"].items():
        if n != "4096":
            lines.append(f"| batched env, N = {n} | {v['median']:,.0f} env-steps/s | |")
    m = r["machine"]
    lines.append("")
    lines.append(
        f"Machine: {m['cpu_count']} cores, {m['numba_threads']} numba threads; Python {m['python']}, numpy "
        f"{m['numpy']}, numba {m['numba']}, gymnasium {m['gymnasium']} (`bench/results/throughput.json`)."
    )
    return "\n".join(lines)


def turbulence_table(runs_by_noise: dict, source: str) -> str:
    """Every method under each turbulence level (``TURBULENCE_LEVELS``), with perfect sensors and with typical
    sensor noise: ``{noise: {level: suite record}}``."""
    lines = []
    for noise, runs in runs_by_noise.items():
        first = runs["none"]
        n = first["methods"]["inversion"]["episodes"]
        title = "perfect sensors" if noise == "none" else "typical sensor noise and biases"
        lines += [
            f"**{title.capitalize()}.** Pooled RMS error deg, then mean episode RMS deg and departures / {n}:",
            "",
            "| method | " + " | ".join(f"turbulence {lvl}" for lvl in TURBULENCE_LEVELS) + " |",
            "|---|" + "---|" * len(TURBULENCE_LEVELS),
        ]
        for method in first["methods"]:
            cells = []
            for lvl in TURBULENCE_LEVELS:
                r = runs[lvl]["methods"][method]
                cells.append(f"{r['rms_error_deg']:.3g} ({r['mean_episode_rms_error_deg']:.3g}, {r['departures']})")
            lines.append(f"| {label(method)} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append(_settings_line(first["settings"], source))
    return "\n".join(lines)


def seeds_docs_table(r: dict, source: str) -> str:
    """A recipe's training seeds beside the paper's law (``evaluate.py seeds --json``'s record), for the docs."""
    lines = [
        "| method | runs | IQM episode RMS deg [95 % CI] | mean [95 % CI] | median [95 % CI] | departures per run |",
        "|---|---|---|---|---|---|",
    ]
    for name, v in r["recipes"].items():
        deps = v["departures_per_run"]
        lines.append(
            f"| {label(name)} | {v['runs']} | {v['iqm']:.4g} {ci(v['iqm_ci95'])} | {v['mean']:.4g} "
            f"{ci(v['mean_ci95'])} | {v['median']:.4g} {ci(v['median_ci95'])} | {min(deps)} to {max(deps)} |"
        )
    per_run = ", ".join(f"{m:.4g}" for m in r["recipes"][list(r["recipes"])[-1]]["mean_episode_rms_per_run"])
    lines += [
        "",
        f"Mean episode RMS of each run: {per_run} deg. " + _settings_line(r["settings"], source),
    ]
    return "\n".join(lines)


def optuna_study(r: dict) -> str:
    """The small Optuna study's trials and its best trial against the hand-tuned recipe."""
    lines = [
        "| trial | objective (departures + mean RMS deg / 100) | learning rate | net | residual deg | reward deg |"
    ]
    lines.append("|---|---|---|---|---|---|")
    for t in r["trials"]:
        p = t["params"]
        net = f"{p['net_depth']} x {p['net_width']}"
        lines.append(
            f"| {t['number']} | {t['value']:.3g} | {p['learning_rate']:.2g} | {net} | {p['residual_scale_deg']:g} | "
            f"{p['reward_error_scale_deg']:g} |"
        )
    rows = r["comparison_on_validation"]["rows"]
    lines += ["", "| on 100 validation draws | RMS error deg, pooled [95 % CI] | mean episode RMS deg | departures |"]
    lines.append("|---|---|---|---|")
    for name, v in rows.items():
        lines.append(
            f"| {name} | {v['rms_error_deg']:.4g} {ci(v['rms_error_deg_ci95'])} | "
            f"{v['mean_episode_rms_error_deg']:.4g} | {v['departures']} |"
        )
    lines += ["", f"Wall time of the study: {r['wall_time_s'] / 60:.1f} min (`docs/results/optuna_study.json`)."]
    return "\n".join(lines)


def video_timing(r: dict) -> str:
    """Recording one 8 s episode with gymnasium's RecordVideo (``bench/video_timing.py``)."""
    lines = ["| agent rate | frames | seconds to record (median) | MP4 bytes |", "|---|---|---|---|"]
    for row in r["record"].values():
        lines.append(f"| {row['fps']:g} Hz | {row['frames']} | {row['median_s']:.1f} | {row['mp4_bytes']} |")
    f = r["render_s_per_frame"]
    lines += [
        "",
        f"One `render()`: {1000 * f['blitted']:.1f} ms blitted, {1000 * f['fresh_figure']:.0f} ms for a frame drawn "
        f"afresh (x {f['ratio_fresh_over_blitted']:.1f}); goal: under {r['goal_s']:g} s per episode "
        "(`bench/results/video_timing.json`).",
    ]
    return "\n".join(lines)


def turbulence_speed(r: dict) -> str:
    """``bench/throughput.py``: the step's cost in turbulence with sensor noise."""
    r = r["turbulence"]
    still_us = r["single_env_step_us_median"] / r["single_env_ratio_to_still_air_median"]
    return "\n".join(
        [
            "| measure | still air, perfect sensors | moderate turbulence, typical sensors | ratio |",
            "|---|---|---|---|",
            f"| one env step (gym.make), median | {still_us:.2f} us | "
            f"{r['single_env_step_us_median']:.2f} us | {r['single_env_ratio_to_still_air_median']:.3f} |",
            f"| batched env, N = 1024, env-steps/s, median | {r['batched_1024_still_air_steps_per_s_median']:,.0f} | "
            f"{r['batched_1024_steps_per_s_median']:,.0f} | {r['batched_1024_ratio_to_still_air_median']:.3f} |",
            "",
            "(`bench/results/throughput.json`, interleaved in one run.)",
        ]
    )


def _settings_line(s: dict, path: str) -> str:
    task = "sequence" if s.get("sequence") is not None else s["task"]
    return (
        f"Settings: task {task}, uncertainty {s['uncertainty']} (spread {s['spread']}), actuators "
        f"{s['actuators']}, envelope overrides {s.get('envelope') or 'none'}, {s['episodes']} draws from seed "
        f"{s['seed']} (`{path}`)."
    )


# ---- the benchmark's leaderboard (evaluate.py benchmark, docs/leaderboard.md) -------------------------------
def _seconds(value) -> str:
    if value is None:
        return "-"
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if value >= scale:
            return f"{value / scale:.3g} {unit}"
    return f"{value / 1e-9:.3g} ns"


def _method_label(name: str, kind: str) -> str:
    tag = {"agent": "agent", "ceiling": "ceiling", "non_learned": "non-learned"}[kind]
    return f"`{name}` ({tag})"


#: The non-learned rows a leaderboard table lists beside the agents, the ceiling, the paper's law and (per task)
#: each cell's best: the best by IQM score; the record holds every row.
SHOWN_NON_LEARNED = 8


def _shown(results: dict, ranked: list[str], cells: list[dict]) -> tuple[list[str], int]:
    """Of ``ranked`` (best first): every agent and ceiling row, the paper's law, each of ``cells``' best
    non-learned row and the ``SHOWN_NON_LEARNED`` best other non-learned rows, in rank order; and how many
    rows are left out."""
    kinds = {n: results["methods"][n]["kind"] for n in ranked}
    keep = {c["best_non_learned"] for c in cells} | {results["scoring"]["reference"]}
    keep |= {n for n in ranked if kinds[n] != "non_learned"}
    keep |= set([n for n in ranked if kinds[n] == "non_learned"][:SHOWN_NON_LEARNED])
    shown = [n for n in ranked if n in keep]
    return shown, len(ranked) - len(shown)


def _left_out(n: int) -> str:
    return f" {n} more non-learned rows, worse by IQM score, are in the record." if n else ""


def leaderboard_overall(results: dict) -> str:
    """Every agent and ceiling row and the best non-learned rows (``_shown``) over every cell each flies: the
    IQM and mean of its normalised scores (against the paper's law on the same draw) with their intervals,
    its departure rate and its compute per control step, best IQM first."""
    agg = results["aggregates"]["overall"]["methods"]
    methods = results["methods"]
    lines = [
        "| method | cells | IQM score [95 % CI] | mean score [95 % CI] | departures | compute per control step |",
        "|---|---|---|---|---|---|",
    ]
    shown, left = _shown(results, sorted(agg, key=lambda n: agg[n]["iqm"]), [])
    for name in shown:
        a, m = agg[name], methods[name]
        lines.append(
            f"| {_method_label(name, m['kind'])} | {a['cells']} | {a['iqm']:.3g} {ci(a['iqm_ci95'])} | "
            f"{a['mean']:.3g} {ci(a['mean_ci95'])} | {100 * a['departure_rate']:.1f} % | "
            f"{_seconds(m['compute_per_control_step_s'])} |"
        )
    lines.append("")
    lines.append(_benchmark_note(results) + _left_out(left))
    return "\n".join(lines)


def _benchmark_note(results: dict) -> str:
    draws = "the protocol's test draws" if results["protocol_draws"] else "draws other than the protocol's"
    if len(results.get("conditions", [])) < 9:
        draws += f"; conditions {', '.join(results['conditions'])} only"
    return (
        f"Protocol {results['protocol']} (digest {results['protocol_digest']}), {results['episodes']} draws a cell "
        f"from seed {results['seed']:,} ({draws}), code revision {results['code_revision']}; a score is a draw's "
        f"episode RMS over the paper's law's on the same draw (1 = the law, lower is better, a departure "
        f"{results['scoring']['cap']:g}); intervals: rliable's stratified bootstrap over the draws of each cell, "
        f"{results['aggregates']['bootstrap_reps']} replications."
    )


def leaderboard_task(results: dict, task: str) -> str:
    """One task: per method, the IQM of its scores against the paper's law and against the best non-learned
    method of each cell (with intervals), its departures, and per condition its mean episode RMS (deg) and
    departures; the best non-learned method of each condition is marked *."""
    agg = results["aggregates"]["tasks"][task]
    cells = [c for c in results["cells"] if c["task"] == task]
    conditions = [c["condition"] for c in cells]
    names, left = _shown(results, sorted(agg["methods"], key=lambda n: agg["methods"][n]["iqm"]), cells)
    head = ["method", "IQM score [95 % CI]", "IQM vs best non-learned [95 % CI]", "departures"] + conditions
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in names:
        a, b = agg["methods"][name], agg["vs_best_non_learned"][name]
        departed = sum(c["methods"][name]["departures"] for c in cells if name in c["methods"])
        flown = sum(c["methods"][name]["episodes"] for c in cells if name in c["methods"])
        row = [
            _method_label(name, results["methods"][name]["kind"]),
            f"{a['iqm']:.3g} {ci(a['iqm_ci95'])}",
            f"{b['iqm']:.3g} {ci(b['iqm_ci95'])}",
            f"{departed} / {flown}",
        ]
        for c in cells:
            m = c["methods"].get(name)
            star = "*" if c["best_non_learned"] == name else ""
            row.append("-" if m is None else f"{m['mean_episode_rms_error_deg']:.3g}{star} ({m['departures']})")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append(
        "Per condition: mean episode RMS deg (departures of the cell's draws); * the best non-learned method "
        "there (fewest departures, then the lowest mean)." + _left_out(left)
    )
    return "\n".join(lines)


#: The agents' goal on each task (docs/learning.md): an IQM against each cell's best non-learned controller of
#: at most this, with the 95 % interval's upper end below 1.
GOAL_IQM = 0.8

#: The goal's nominal check: the nominal scenario's error under each condition at most this times its base's.
NOMINAL_TOLERANCE = 1.05


def nominal_above_base(cells: list[dict], name: str, base: str) -> list[str]:
    """The conditions of ``cells`` where ``name``'s nominal scenario (the design aircraft under the cell's
    condition) has an error above ``NOMINAL_TOLERANCE`` times that of its base row ``base``."""
    above = []
    for c in cells:
        mine, its = c["methods"].get(name), c["methods"].get(base)
        if mine is not None and its is not None:
            if mine["nominal_rms_error_deg"] > NOMINAL_TOLERANCE * its["nominal_rms_error_deg"]:
                above.append(c["condition"])
    return above


def leaderboard_goal(results: dict, notes: bool = True) -> str:
    """Per task and agent, the goal's checks on these draws: its IQM against each cell's best non-learned
    controller [95 % CI] (at most ``GOAL_IQM`` and the upper end below 1), the cells where it departs more often
    than that controller and where its mean episode RMS is higher (none of either), the cells where its nominal
    scenario's error is above ``NOMINAL_TOLERANCE`` times its base row's (none; unknown without a base row),
    whether all hold, the share of the distance from the best non-learned controller (1) to the ceiling's IQM it
    closes where the ceiling flies every cell of the task, and its IQM against its own base row; below it
    the goal's statement unless not ``notes``."""
    lines = [
        "| task | agent | IQM vs best non-learned [95 % CI] | cells departing more | cells with a higher mean RMS "
        f"| cells with the nominal above {NOMINAL_TOLERANCE} x its base's | goal met | distance to the ceiling closed "
        "| IQM vs its base [95 % CI] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for task, agg in results["aggregates"]["tasks"].items():
        cells = [c for c in results["cells"] if c["task"] == task]
        names = [n for n in agg["methods"] if results["methods"][n]["kind"] == "agent"]
        ceilings = [n for n in agg["methods"] if results["methods"][n]["kind"] == "ceiling"]
        ceiling = next((n for n in ceilings if agg["methods"][n]["cells"] == len(cells)), None)
        for name in sorted(names, key=lambda n: agg["vs_best_non_learned"][n]["iqm"]):
            b = agg["vs_best_non_learned"][name]
            more = [c["condition"] for c in cells if worse_than_best(c, name, "departures")]
            higher = [c["condition"] for c in cells if worse_than_best(c, name, "mean_episode_rms_error_deg")]
            base_row = results["methods"][name].get("base")
            known = base_row is not None and any(base_row in c["methods"] for c in cells)
            nominal = nominal_above_base(cells, name, base_row) if known else None
            nominal_text = "-" if nominal is None else f"{len(nominal)} of {len(cells)}{_listed(nominal)}"
            met = b["iqm"] <= GOAL_IQM and b["iqm_ci95"][1] < 1.0 and not more and not higher and nominal == []
            closed = "-"
            if ceiling is not None:
                top = agg["vs_best_non_learned"][ceiling]["iqm"]
                share = (1.0 - b["iqm"]) / (1.0 - top) if top < 1.0 else None
                closed = "-" if share is None else ("none" if share <= 0 else f"{share:.0%}")
            own = agg.get("vs_base", {}).get(name)
            base = "-" if own is None else f"{own['iqm']:.3g} {ci(own['iqm_ci95'])}"
            lines.append(
                f"| {task} | `{name}` | {b['iqm']:.3g} {ci(b['iqm_ci95'])} | {len(more)} of {len(cells)}"
                f"{_listed(more)} | {len(higher)} of {len(cells)}{_listed(higher)} | {nominal_text} | "
                f"{'yes' if met else 'no'} | "
                f"{closed} | {base} |"
            )
    if not notes:
        return "\n".join(lines)
    lines.append("")
    lines.append(
        f"Goal: an IQM of at most {GOAL_IQM} against each cell's best non-learned controller with the interval's "
        "upper end below 1, in no cell more departures or a higher mean episode RMS than that controller, and "
        f"in no cell a nominal scenario's error above {NOMINAL_TOLERANCE} times its base's (pooled over "
        f"{results.get('nominal_draws', 1)} flights a row; - without a base row: the goal is not shown). "
        "Distance closed: (1 - the agent's IQM) / (1 - the ceiling's), on the tasks where the ceiling flies "
        "every cell (none: the agent is no better than the best non-learned; -: no ceiling, or one no better "
        "than the best non-learned). Its base: the row its env "
        "settings fly with a zero action (what learning adds over it; - where the board has no such row)."
    )
    return "\n".join(lines)


def compensation_pairs(results: dict, task: str, prefix: str = COMPENSATED) -> list[dict]:
    """Each non-learned row of ``task`` flown beside its twin through the lag compensation (``prefix`` +
    its name), pooled over the task's cells: the departures of each, the median and the geometric mean of
    the per-draw ratio of episode RMS (the compensated over the twin, on the draws neither departed), and
    how many cells the compensated row flies with a lower mean episode RMS."""
    cells = [c for c in results["cells"] if c["task"] == task]
    pairs = []
    for name in results["methods"]:
        twin = prefix + name
        if name.startswith(prefix) or twin not in results["methods"]:
            continue
        flown = [c for c in cells if name in c["methods"] and twin in c["methods"]]
        if not flown:
            continue
        ratios, lower = [], 0
        for c in flown:
            a, b = c["methods"][name], c["methods"][twin]
            kept = ~(np.asarray(a["departed"], bool) | np.asarray(b["departed"], bool))
            ratios.append(np.asarray(b["episode_rms_deg"], float)[kept] / np.asarray(a["episode_rms_deg"], float)[kept])
            lower += b["mean_episode_rms_error_deg"] < a["mean_episode_rms_error_deg"]
        ratio = np.concatenate(ratios)
        pairs.append(
            {
                "law": name,
                "departures": sum(c["methods"][name]["departures"] for c in flown),
                "compensated_departures": sum(c["methods"][twin]["departures"] for c in flown),
                "draws": sum(c["methods"][name]["episodes"] for c in flown),
                "median_ratio": float(np.median(ratio)),
                "geometric_mean_ratio": float(np.exp(np.mean(np.log(ratio)))),
                "cells_lower": lower,
                "cells": len(flown),
            }
        )
    return pairs


def compensation_table(first: dict, second: dict) -> str:
    """``compensation_pairs`` of every task on the benchmark's test draws and on a second set."""
    lines = [
        "| task | law | departures (compensated), test | per-draw RMS ratio: median, geometric mean | "
        "cells with a lower mean RMS | departures (compensated), second set | median, geometric mean |",
        "|---|---|---|---|---|---|---|",
    ]
    for task in first["aggregates"]["tasks"]:
        again = {p["law"]: p for p in compensation_pairs(second, task)}
        for p in compensation_pairs(first, task):
            q = again.get(p["law"])
            departures, ratios = _pair_columns(p)
            later = "- | -" if q is None else " | ".join(_pair_columns(q))
            lines.append(
                f"| {task} | {p['law']} | {departures} | {ratios} | {p['cells_lower']} of {p['cells']} | {later} |"
            )
    lines.append("")
    lines.append(
        f"Draws from {first['seed']:,} (the test draws) and {second['seed']:,}, {first['episodes']} a cell; a ratio "
        "below 1: the compensated law flies that draw with a lower episode RMS (the draws either departed left "
        "out). Source: `docs/results/benchmark.json`, `docs/results/benchmark_2.json`."
    )
    return "\n".join(lines)


def _pair_columns(p: dict) -> tuple[str, str]:
    """A ``compensation_pairs`` entry's departures and per-draw ratio columns."""
    return (
        f"{p['departures']} ({p['compensated_departures']}) of {p['draws']}",
        f"{p['median_ratio']:.3f}, {p['geometric_mean_ratio']:.3f}",
    )


def worse_than_best(cell: dict, name: str, key: str) -> bool:
    """Whether method ``name`` flew a benchmark cell worse by ``key`` (departures, mean episode RMS) than the
    cell's best non-learned method (False where it did not fly the cell)."""
    m = cell["methods"].get(name)
    return m is not None and m[key] > cell["methods"][cell["best_non_learned"]][key]


def _listed(conditions: list[str]) -> str:
    return f" ({', '.join(conditions)})" if conditions else ""


def leaderboard_headline(results: dict) -> str:
    """The leaderboard's top rows, one block per task: the best agent, the best non-learned method (by IQM
    score), the paper's law and the ceiling where it flies, each with its IQM score, its IQM against the best
    non-learned method of each cell, its departures and its compute per control step."""
    lines = [
        "| task | method | IQM score [95 % CI] | IQM vs best non-learned [95 % CI] | departures | compute per step |",
        "|---|---|---|---|---|---|",
    ]
    for task, agg in results["aggregates"]["tasks"].items():
        cells = [c for c in results["cells"] if c["task"] == task]
        by_kind: dict[str, list[str]] = {}
        for name in sorted(agg["methods"], key=lambda n: agg["methods"][n]["iqm"]):
            by_kind.setdefault(results["methods"][name]["kind"], []).append(name)
        reference = results["scoring"]["reference"]
        shown = [*by_kind.get("agent", [])[:1], *by_kind.get("non_learned", [])[:1], reference]
        shown += by_kind.get("ceiling", [])
        for name in dict.fromkeys(shown):
            a, b, m = agg["methods"][name], agg["vs_best_non_learned"][name], results["methods"][name]
            departed = sum(c["methods"][name]["departures"] for c in cells if name in c["methods"])
            flown = sum(c["methods"][name]["episodes"] for c in cells if name in c["methods"])
            part = "" if a["cells"] == len(cells) else f" on {a['cells']} of {len(cells)} cells"
            lines.append(
                f"| {task} | {_method_label(name, m['kind'])}{part} | {a['iqm']:.3g} {ci(a['iqm_ci95'])} | "
                f"{b['iqm']:.3g} {ci(b['iqm_ci95'])} | {departed} / {flown} | "
                f"{_seconds(m['compute_per_control_step_s'])} |"
            )
    return "\n".join(lines)


def cold_start(r: dict) -> str:
    """bench/cold_start.py's medians: the first make/reset/step (a fresh install flying interpreted while
    its kernels compile in the background, warm, and compiled in the process) and the main job."""
    c, w, i, goals = r["first_step_cold"], r["first_step_warm"], r["first_step_cold_inline"], r["goals"]
    return (
        f"First `gym.make`, `reset` and `step` from a fresh interpreter with an empty numba cache: "
        f"{c['first_step_s']:.2f} s (import {c['import_s']:.2f} s, make {c['make_s']:.2f} s, reset "
        f"{c['reset_s']:.3f} s, step {c['step_s']:.3f} s); goal {goals['first_step_cold_s']:g} s. Its next steps "
        f"took {c['next_steps_ms']:.1f} ms each, interpreted, and the compiled kernels took over "
        f"{c['compiled_after_s']:.1f} s after the interpreter started (its first compiled step "
        f"{c['first_compiled_step_s']:.2f} s, loading them). Warm: {w['first_step_s']:.2f} s, then "
        f"{w['next_steps_ms']:.3f} ms a step. Compiled in the process instead "
        f"(`INVERSION_GYM_BACKGROUND_COMPILE=0`): {i['first_step_s']:.1f} s (reset {i['reset_s']:.1f} s, step "
        f"{i['step_s']:.1f} s), x {r['inline_over_cold_first_step']:.1f} the fresh install's. The main job "
        f"(`evaluate.py paper`): {r['main_job_cold_s']:.1f} s cold, {r['main_job_warm_s']:.1f} s warm; goal "
        f"{goals['main_job_cold_s']:g} s. Medians of {r['repeats']} runs on {r['cpus']} cores, load average "
        f"{r['load_average_at_end'][0]:.1f} at the end (`bench/results/cold_start.json`)."
    )


def leaderboard_replication(first: dict, second: dict) -> str:
    """Per task, the best agent and the best non-learned method (by IQM score) on two sets of draws, each
    with its IQM against the best non-learned method of each cell, and the cells where an agent beats that
    method (no more departures and a lower mean episode RMS) on both sets."""
    lines = [
        f"| task | method | IQM vs best non-learned, seed {first['seed']:,} | the same, seed {second['seed']:,} |",
        "|---|---|---|---|",
    ]
    for task, agg in first["aggregates"]["tasks"].items():
        other = second["aggregates"]["tasks"][task]
        for kind in ("agent", "non_learned"):
            names = [n for n in agg["methods"] if first["methods"][n]["kind"] == kind]
            if names:
                best = min(names, key=lambda n: agg["methods"][n]["iqm"])
                a, b = agg["vs_best_non_learned"][best], other["vs_best_non_learned"][best]
                label = _method_label(best, kind)
                lines.append(
                    f"| {task} | {label} | {a['iqm']:.3g} {ci(a['iqm_ci95'])} | {b['iqm']:.3g} {ci(b['iqm_ci95'])} |"
                )
    both = sorted(set(_agent_wins(first)) & set(_agent_wins(second)))
    lines.append("")
    wins = "; ".join(f"{t} {c}: `{n}`" for t, c, n in both) or "none"
    lines.append(f"Cells where an agent beats the cell's best non-learned method on both sets: {wins}.")
    return "\n".join(lines)


def _agent_wins(results: dict) -> list[tuple[str, str, str]]:
    out = []
    for cell in results["cells"]:
        best = cell["methods"][cell["best_non_learned"]]
        for name, m in cell["methods"].items():
            fewer = m["departures"] <= best["departures"]
            if m["kind"] == "agent" and fewer and m["mean_episode_rms_error_deg"] < best["mean_episode_rms_error_deg"]:
                out.append((cell["task"], cell["condition"], name))
    return out


def leaderboard_commands(results: dict) -> str:
    """The command that flies each row, and the tasks it is scored on; the rows that share one command and
    the same tasks (the protocol's non-learned rows) on one line."""
    groups: dict[tuple, list[str]] = {}
    for name, m in results["methods"].items():
        groups.setdefault((m["kind"], tuple(m["tasks"]), m["command"]), []).append(name)
    lines = ["| method | tasks | command |", "|---|---|---|"]
    for (kind, tasks, command), names in groups.items():
        label = _method_label(names[0], kind) if len(names) == 1 else f"the {len(names)} {kind.replace('_', '-')} rows"
        lines.append(f"| {label} | {', '.join(tasks)} | `{command}` |")
    return "\n".join(lines)


def _nominal_flights_text(flights: int) -> str:
    if flights == 1:
        return "The nominal scenario: one flight a row under the cell's condition (the first draw's noise)."
    return (
        f"The nominal scenario: {flights} flights a row under the cell's condition (the first {flights} draws' "
        "turbulence and noise), its error pooled over them."
    )


def protocol_table(protocol_yaml: dict) -> str:
    """The protocol's definition as the docs show it."""
    lines = [
        f"Version {protocol_yaml['version']}. Every cell: {protocol_yaml['common']}. "
        f"Draws: {protocol_yaml['draws']['episodes']} a cell from seed {protocol_yaml['draws']['test_seed']:,} "
        f"(validation from {protocol_yaml['draws']['validation_seed']:,}). "
        f"{_nominal_flights_text(protocol_yaml['draws'].get('nominal_draws', 1))}",
        "",
        "| task | settings |",
        "|---|---|",
    ]
    lines += [f"| {name} | `{settings}` |" for name, settings in protocol_yaml["tasks"].items()]
    lines += ["", "| condition | settings | fault |", "|---|---|---|"]
    for name, spec in protocol_yaml["conditions"].items():
        lines.append(f"| {name} | `{spec.get('env') or {}}` | {spec.get('fault') or '-'} |")
    s = protocol_yaml["scoring"]
    rows = list(protocol_yaml["non_learned"])
    plain = [n for n in rows if not n.startswith(FILTERED)]
    twinned = all(FILTERED + n in rows for n in plain) and len(rows) == 2 * len(plain)
    listed = ", ".join(f"`{n}`" for n in (plain if twinned else rows))
    if twinned:
        listed += f", and the `{FILTERED}` twin of each"
    lines += [
        "",
        f"Non-learned rows: {listed}. Ceiling: "
        f"`{protocol_yaml['ceiling']['name']}` on {', '.join(protocol_yaml['ceiling']['tasks'])}. Scoring: "
        f"against `{s['reference']}`, a departure {s['cap']:g}, a completed draw its ratio at most {s['cap']:g} "
        "(at most 1 where the reference departed).",
    ]
    return "\n".join(lines)


def benchmark_profile_figure(results: dict, path: Path) -> None:
    """The performance profiles of the leaderboard's rows (``_shown``) over all their cells: the fraction of
    draws scoring at most tau."""
    agg = results["aggregates"]["overall"]
    fig = Figure(figsize=(7, 4.5), dpi=100)
    ax = fig.subplots()
    shown, _ = _shown(results, sorted(agg["methods"], key=lambda n: agg["methods"][n]["iqm"]), [])
    for name in shown:
        style = {"agent": "-", "ceiling": ":", "non_learned": "--"}[results["methods"][name]["kind"]]
        ax.plot(agg["thresholds"], agg["methods"][name]["profile"], style, label=name)
    ax.set_xscale("log")
    ax.set_xlabel("normalised score tau (episode RMS over the paper's law's; a departure 10)")
    ax.set_ylabel("fraction of draws scoring <= tau")
    ax.set_title(f"benchmark {results['protocol']}: performance profiles")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def benchmark_compute_figure(results: dict, path: Path) -> None:
    """Accuracy against compute: the overall IQM score of each of the leaderboard's rows (``_shown``) against its
    compute per control step."""
    agg = results["aggregates"]["overall"]["methods"]
    fig = Figure(figsize=(7, 4.5), dpi=100)
    ax = fig.subplots()
    for name in _shown(results, sorted(agg, key=lambda n: agg[n]["iqm"]), [])[0]:
        a, m = agg[name], results["methods"][name]
        if m["compute_per_control_step_s"] is None:
            continue
        marker = {"agent": "o", "ceiling": "s", "non_learned": "^"}[m["kind"]]
        ax.errorbar(
            m["compute_per_control_step_s"],
            a["iqm"],
            yerr=[[a["iqm"] - a["iqm_ci95"][0]], [a["iqm_ci95"][1] - a["iqm"]]],
            fmt=marker,
            capsize=3,
        )
        ax.annotate(
            name, (m["compute_per_control_step_s"], a["iqm"]), fontsize=7, xytext=(4, 3), textcoords="offset points"
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("compute per control step (s, one aircraft, env included)")
    ax.set_ylabel("IQM normalised score (lower is better)")
    ax.set_title(f"benchmark {results['protocol']}: accuracy against compute")
    ax.grid(True, alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path)


def learning_bases(r: dict) -> str:
    """The bases an agent may fly on, with a zero action, on the benchmark's validation draws against each
    cell's best non-learned controller (``docs/results/learning_bases.json``)."""
    tasks = r["tasks"]
    lines = [
        "| base (zero action) | "
        + " | ".join(f"{t}: IQM vs best non-learned [95 % CI]" for t in tasks)
        + " | departures | more than the cell's best non-learned |",
        "|---|" + "---|" * len(tasks) + "---|---|",
    ]
    for row in r["bases"].values():
        cells = " | ".join(f"{row['tasks'][t]['iqm']:.3g} {ci(row['tasks'][t]['iqm_ci95'])}" for t in tasks)
        lines.append(f"| {row['label']} | {cells} | {row['departures']} | {row['excess_departures']} |")
    lines += [
        "",
        f"{r['episodes']} validation draws a cell from seed {r['seed']:,} ({r['cells']} cells); source: "
        "`docs/results/learning_bases.json`.",
    ]
    return "\n".join(lines)


def learning_objective(r: dict, source: str = "docs/results/learning_objective.json") -> str:
    """Each run's own objective at its start and at its end: the mean undiscounted episode return over its
    training conditions' validation draws (and the clean cell's alone), how many conditions it rose in, the
    mean episode RMS, and on how many draws the return and the RMS moved the same way (the return up where
    the RMS went down, or the reverse)."""
    lines = [
        "| run | return: start, end (change) | clean cell's return | conditions the return rose in | "
        "mean episode RMS deg: start, end | draws the return and the RMS agree on |",
        "|---|---|---|---|---|---|",
    ]
    for name, run in r["runs"].items():
        conds = run["conditions"]
        change = 100.0 * (run["return_end"] - run["return_start"]) / abs(run["return_start"])
        clean = conds["clean"]
        rose = sum(c["return_end"] > c["return_start"] for c in conds.values())
        rms = [sum(c[k] for c in conds.values()) / len(conds) for k in ("rms_start", "rms_end")]
        lines.append(
            f"| `{name}` | {run['return_start']:.1f}, {run['return_end']:.1f} ({change:+.2f} %) | "
            f"{clean['return_start']:.1f}, {clean['return_end']:.1f} | {rose} of {len(conds)} | "
            f"{rms[0]:.3g}, {rms[1]:.3g} | {run['agree']} of {run['compared']} |"
        )
    first = next(iter(r["runs"].values()))
    lines.append("")
    lines.append(
        f"Start: the zero residual; end: the model after {first['steps_end']:,} steps; {first['draws']} validation "
        f"draws a condition from seed {r['validation_seed']:,}, deterministic. Source: `{source}`."
    )
    return "\n".join(lines)


PLANTED_ALGORITHMS = {
    "sac_recipe": "SAC, the recipes' settings (lr 3e-5, entropy 0.001, log std -3)",
    "sac_defaults": "SAC, SB3's defaults (lr 3e-4, automatic entropy, its own initial actor)",
    "td3": "TD3, SB3's defaults (lr 1e-3, its own initial actor), normal noise 0.1",
}


def specialists(r: dict, source: str = "docs/results/specialists.json") -> str:
    """The stuck-aileron specialists: on the record's validation draws of the (phi, alpha, beta) stuck-aileron
    cells (within authority and the full envelope), each cell's best non-learned row, the shipped agent's base
    and the agent, the ceiling, and every checkpoint of the residual RL runs and of the DAgger iterations
    trained on the within-authority cell alone (mean episode RMS deg, departures, the IQM of the per-draw
    scores against the cell's best row); then the DAgger iterations picked on those draws, flown on the
    benchmark's test draws and a second set, against the boards' best rows."""
    v = r["validation"]
    keys = list(v["cells"])

    def flown(row) -> str:
        iqm = row.get("iqm_vs_best")
        return f"{row['mean']:.3g} ({row['departures']}){'' if iqm is None else f', {iqm:.3g}'}"

    lines = [
        "| method | training | steps | " + " | ".join(f"{k}: mean (departures), IQM vs best" for k in keys) + " |",
        "|---|---|---|" + "---|" * len(keys),
    ]
    for label in v["rows"]:
        cells = [v["cells"][k]["rows"][label] for k in keys]
        names = {c.get("name") for c in cells}
        name = f" `{names.pop()}`" if len(names) == 1 and None not in names else ""
        shown = [flown(c) + (f" `{c['name']}`" if c.get("name") and not name else "") for c in cells]
        lines.append(f"| {label}{name} | - | - | " + " | ".join(shown) + " |")
    for run in v["runs"]:
        for step in run["steps"]:
            cells = [v["cells"][k]["runs"][run["id"]][str(step)] for k in keys]
            lines.append(f"| {run['learner']} | {run['training']} | {step:,} | " + " | ".join(map(flown, cells)) + " |")
    lines += [
        "",
        f"{v['episodes']} draws from seed {v['seed']:,} (the benchmark's validation draws); training on the "
        "within-authority cell alone. Source: `" + source + "`.",
        "",
        "| draws from | cell | best non-learned: mean (departures) | ceiling: mean (departures) | "
        + " | ".join(f"{s['label']}: mean (departures), IQM vs best [95 % CI]" for s in r["test"]["students"])
        + " |",
        "|---|---|---|---|" + "---|" * len(r["test"]["students"]),
    ]
    for t in r["test"]["sets"]:
        for key, c in t["cells"].items():
            mpc = "-" if c.get("mpc") is None else f"{c['mpc']['mean']:.3g} ({c['mpc']['departures']})"
            students = [
                f"{x['mean']:.3g} ({x['departures']}), {x['iqm']:.3g} {ci(x['iqm_ci95'])}" for x in c["students"]
            ]
            lines.append(
                f"| {t['seed']:,} | {key} | `{c['best']['name']}`: {c['best']['mean']:.3g} "
                f"({c['best']['departures']}) | {mpc} | " + " | ".join(students) + " |"
            )
    lines += [
        "",
        f"{r['test']['episodes']} draws a cell; the best rows and the ceiling are the boards' "
        "(`docs/results/benchmark.json`, `docs/results/benchmark_2.json`).",
    ]
    return "\n".join(lines)


def gated(r: dict, source: str = "docs/results/gated.json") -> str:
    """The gated composite on the (phi, alpha, beta) tasks: its specialist's DAgger iterations on the
    validation draws of the stuck-surface cells of both envelopes (mean episode RMS deg, departures, and the
    IQM of the per-draw scores against each cell's best row over those cells); then the pick on the
    benchmark's test draws and a second set, cell by cell against the best non-learned row and the shipped
    agent, with each task's IQM [95 % CI] against the cells' best, the cells where it departs more and those
    where its mean is higher; then the nominal scenario under the stuck surfaces; and, where the record has a
    second training seed, its pick's IQMs beside the first's and both seeds' draws pooled (rliable's IQM of a
    cell's 200 scores)."""
    v = r["validation"]
    tasks = list(v["tasks"])
    stuck = list(next(iter(v["tasks"].values()))["best"])
    labels = r["specialist"]["labels"]
    head = [f"{t}: {c}" for t in tasks for c in stuck]
    lines = [
        "| iteration | labels | "
        + " | ".join(f"{h}: mean (departures)" for h in head)
        + " | "
        + " | ".join(f"{t}: IQM vs best" for t in tasks)
        + " |",
        "|---|---|" + "---|" * (len(head) + len(tasks)),
    ]
    best = [v["tasks"][t]["best"][c] for t in tasks for c in stuck]
    lines.append(
        "| the cells' best rows | - | "
        + " | ".join(f"{b['mean']:.3g} ({b['departures']}) `{b['name']}`" for b in best)
        + " |"
        + " - |" * len(tasks)
    )
    for k in v["tasks"][tasks[0]]["iterations"]:
        rows = [v["tasks"][t]["iterations"][k] for t in tasks]
        flown = [f"{row['cells'][c]['mean']:.3g} ({row['cells'][c]['departures']})" for row in rows for c in stuck]
        pick = " (the pick)" if int(k) == r["specialist"]["pick"] else ""
        lines.append(
            f"| {k}{pick} | {labels[int(k)]:,} | "
            + " | ".join(flown)
            + " | "
            + " | ".join(f"{row['iqm']:.3g}" for row in rows)
            + " |"
        )
    lines += [
        "",
        f"{v['episodes']} draws a cell from seed {v['seed']:,} (the benchmark's validation draws); labels: the "
        "labelled agent steps so far. Source: `" + source + "`.",
        "",
        "| draws from | task | cell | best non-learned: mean (departures) | shipped agent | gated composite: "
        "mean (departures), IQM vs best | flights gated |",
        "|---|---|---|---|---|---|---|",
    ]
    for seed, sets in r["test"].items():
        for task, t in sets.items():
            for key, c in t["cells"].items():
                lines.append(
                    f"| {int(seed):,} | {task} | {key} | `{c['best']}`: {c['best_mean']:.3g} ({c['best_departures']}) "
                    f"| {c['agent_mean']:.3g} ({c['agent_departures']}) | {c['gated_mean']:.3g} "
                    f"({c['gated_departures']}), {c['gated_iqm']:.3g} | {c['latched']} |"
                )
    lines += [
        "",
        "| draws from | task | shipped agent: IQM vs best [95 % CI] | gated composite | cells where the "
        "composite departs more | cells with a higher mean |",
        "|---|---|---|---|---|---|",
    ]
    for seed, sets in r["test"].items():
        for task, t in sets.items():
            lines.append(
                f"| {int(seed):,} | {task} | {t['agent_iqm']:.3g} {ci(t['agent_iqm_ci95'])} | {t['iqm']:.3g} "
                f"{ci(t['iqm_ci95'])} | {', '.join(t['departing_more']) or 'none'} | "
                f"{', '.join(t['higher_mean']) or 'none'} |"
            )
    lines += [
        "",
        "| draws from | condition | nominal scenario: the agent's base | shipped agent | gated composite |",
        "|---|---|---|---|---|",
    ]
    for key, n in r["nominal"].items():
        seed, condition = key.split("/")
        lines.append(f"| {int(seed):,} | {condition} | {n['base']:.3g} | {n['agent']:.3g} | {n['gated']:.3g} |")
    if "seeds" in r:
        lines += [
            "",
            "| draws from | task | seed 0: IQM vs best | seed 1 (iteration "
            f"{r['seeds']['pick_seed_1']}): IQM [95 % CI] | both seeds: IQM [95 % CI] | seed 1: stuck_aileron, "
            "stuck_rudder mean (departures) | seed 1: cells departing more |",
            "|---|---|---|---|---|---|---|",
        ]
        for seed, sets in r["seeds"]["test"].items():
            for task, t in sets.items():
                stuck = ", ".join(f"{c['mean']:.3g} ({c['departures']})" for c in t["cells_seed_1"].values())
                lines.append(
                    f"| {int(seed):,} | {task} | {r['test'][seed][task]['iqm']:.3g} | {t['iqm_seed_1']:.3g} "
                    f"{ci(t['iqm_ci95_seed_1'])} | {t['iqm_pooled']:.3g} {ci(t['iqm_ci95_pooled'])} | {stuck} | "
                    f"{', '.join(t['departing_more_seed_1']) or 'none'} |"
                )
    lines += [
        "",
        "100 draws a cell; the best rows and the shipped agent are the boards' (`docs/results/benchmark.json`, "
        "`docs/results/benchmark_2.json`); flights gated: those where the detector switched to the specialist; "
        "the nominal scenario: RMS deg pooled over the boards' nominal flights (the nominal aircraft on the "
        "first draws' turbulence and noise) under the condition."
        + (
            " Seed 1: the student's initial weights, on the same training draws, picked by the same rule (the "
            "lowest mean over the envelopes of the validation IQM over the stuck cells)."
            if "seeds" in r
            else ""
        ),
    ]
    return "\n".join(lines)


def planted_bias(r: dict, source: str = "docs/results/planted_bias.json") -> str:
    """The planted-bias probe: each run's best and final checkpoint (mean episode RMS of the deterministic
    policy on the record's evaluation draws) and its critic's best multiple of the cancelling residual, beside
    the zero residual and the cancelling constant; then the true one-step advantage of the cancelling
    residual's multiples."""
    ev = r["evaluation"]
    lines = [
        "| algorithm | tracking errors observed at | gamma | agent step ms | critic warm-up | gradient steps per "
        "env step | bias | seed | steps | zero residual | cancelling residual | best checkpoint (steps) | final | "
        "critic's best lambda |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in r["runs"]:
        lam = run["critic_argmax_lambda"]
        lines.append(
            f"| {PLANTED_ALGORITHMS[run['algorithm']]} | "
            f"{'the reward scale' if run['errors_at_reward_scale'] else 'the env scale'} | {run['gamma']:g} | "
            f"{5 * run['action_repeat']} | {run['warmup_steps']:,} | {run['gradient_steps'] / r['n_envs']:g} | "
            f"{run['bias']:g} | {run['seed']} | {run['steps']:,} | {run['zero_mean_rms_deg']:.3g} | "
            f"{run['cancel_mean_rms_deg']:.3g} | {run['best_mean_rms_deg']:.3g} ({run['best_steps']:,}) | "
            f"{run['final_mean_rms_deg']:.3g} | {'-' if lam is None else f'{lam:g}'} |"
        )
    adv = r["one_step_advantage"]
    lines += [
        "",
        f"Mean episode RMS (deg) of the deterministic policy on {ev['count']} draws from seed "
        f"{ev['first_seed']:,}; the bias is the action {{b, 0, -b}} added to every action; lambda: the critic's "
        "best multiple of the cancelling residual (-lambda times the bias) at the states of a cancelling flight, "
        "1 the optimum. The true one-step advantage Q(s, -lambda bias) - Q(s, -bias) over "
        f"{adv['states']} states of a cancelling flight (gamma 0.98):",
        "",
        "| lambda | " + " | ".join(f"{x:g}" for x in adv["lambdas"]) + " |",
        "|---|" + "---|" * len(adv["lambdas"]),
        "| least | " + " | ".join(f"{x:.3g}" for x in adv["min"]) + " |",
        "| most | " + " | ".join(f"{x:.3g}" for x in adv["max"]) + " |",
        "",
        f"Source: `{source}`.",
    ]
    return "\n".join(lines)


def learning_runs(r: dict, source: str = "docs/results/learning_runs.json") -> str:
    """Each training run's candidates on the validation draws, as the in-run selection scored them (``source``:
    the runs' ``selection.json`` records); a candidate that scored as the one before it (the actor held during
    the critic's warm-up) is left out unless selected."""
    lines = [
        "| run | steps | IQM vs best non-learned per task [95 % CI] | departures | more than the cell's best | "
        "nominal within 5 % of the start's | selected |",
        "|---|---|---|---|---|---|---|",
    ]
    left_out = 0
    for run in r["runs"]:
        before = None
        for c in run["candidates"]:
            per = "; ".join(f"{t} {v['iqm']:.3g} {ci(v['iqm_ci95'])}" for t, v in c["tasks"].items())
            deps = sum(cell["departures"] for cell in c["cells"].values())
            chosen = "yes" if c["steps"] == run["selected_steps"] else ""
            same, before = (per, deps) == before, (per, deps)
            if same and not chosen:
                left_out += 1
                continue
            ok = c.get("nominal_within_5_percent_of_start")
            nominal = "-" if ok is None else "yes" if ok else "no"
            excess = c["excess_departures"]
            lines.append(f"| `{run['name']}` | {c['steps']:,} | {per} | {deps} | {excess} | {nominal} | {chosen} |")
    lines += [
        "",
        f"{r['episodes']} validation draws a cell from seed {r['seed']:,}; {left_out} candidates that scored as the "
        f"one before them (the actor held) left out; source: `{source}`.",
    ]
    return "\n".join(lines)


def learning_test(r: dict) -> str:
    """Agents on the test draws and a second set against each cell's best non-learned controller
    (``docs/results/learning_test.json``)."""
    lines = [
        "| draws from | task | agent | IQM vs best non-learned [95 % CI] | departures (cells' best) | beyond the "
        "cells' best | cells with a higher mean RMS |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in r["sets"]:
        for task, t in s["tasks"].items():
            for name, a in t["agents"].items():
                lines.append(
                    f"| {s['seed']:,} | {task} | `{name}` | {a['iqm']:.3g} {ci(a['iqm_ci95'])} | {a['departures']} / "
                    f"{t['draws']} ({t['best_non_learned_departures']}) | {a['departures_beyond_best']} | "
                    f"{a['cells_higher_mean_rms']} of {a['cells']} |"
                )
    lines += ["", "Source: `docs/results/learning_test.json` (`python tools/learning_test.py`)."]
    return "\n".join(lines)


def bounds_oracle(r: dict) -> str:
    """Each task's best non-learned rows flown with the draw's own aircraft as their design model, scored per
    draw against the cell's best non-learned row of the real laws (``docs/results/bounds.json``)."""
    sets = list(r["oracle"])
    lines = [
        "| task | " + " | ".join(f"IQM vs best non-learned, seed {int(s):,} [95 % CI]" for s in sets) + " |",
        "|---|" + "---|" * len(sets),
    ]
    for task in r["oracle"][sets[0]]["tasks"]:
        per = " | ".join(
            f"{r['oracle'][s]['tasks'][task]['iqm']:.3g} {ci(r['oracle'][s]['tasks'][task]['iqm_ci95'])}" for s in sets
        )
        lines.append(f"| {task} | {per} |")
    lines += ["", f"{r['episodes']} draws a cell; source: `docs/results/bounds.json` (`oracle`)."]
    return "\n".join(lines)


def _bounds_task_table(r: dict, key: str, heads, cells, note: str) -> str:
    """A table of ``bounds.json``'s ``key``: a row per draw set and task, its method, then ``cells(seed, task,
    row)`` under ``heads``; ``note`` (its source named) below."""
    lines = ["| draws from | task | method | " + " | ".join(heads) + " |", "|---|---|---|" + "---|" * len(heads)]
    for s, tasks in r[key].items():
        for task, row in tasks.items():
            lines.append(f"| {int(s):,} | {task} | `{row['method']}` | {cells(s, task, row)} |")
    return "\n".join([*lines, "", f"{note}; source: `docs/results/bounds.json` (`{key}`)."])


def bounds_budget(r: dict) -> str:
    """The real condition's error, taken apart: each task's best non-learned row of its real cell in still air
    with perfect sensors, in the real cell's turbulence alone, with its sensors alone, and with both."""
    parts = ("clean", "turbulence", "sensors", "both")
    heads = ("still air, perfect sensors", "moderate turbulence alone", "typical sensors alone", "both (the real cell)")

    def cells(s, task, row):
        return " | ".join(f"{row[p]['median_episode_rms_deg']:.3g} ({row[p]['departures']})" for p in parts)

    note = f"Median episode RMS deg (departures) of {r['episodes']} draws"
    return _bounds_task_table(r, "error_budget", heads, cells, note)


def bounds_ceiling(r: dict) -> str:
    """The benchmark's ceiling (the offset-free MPC on the design model, from the true state) on cells of the
    tasks it does not fly in the protocol, against each cell's best non-learned row."""
    lines = [
        "| draws from | cell | best non-learned: mean episode RMS deg (departures) | MPC: mean episode RMS deg "
        "(departures) | MPC's IQM vs best non-learned [95 % CI] |",
        "|---|---|---|---|---|",
    ]
    for s, cells in r["ceiling"].items():
        for key, c in cells.items():
            lines.append(
                f"| {int(s):,} | {key} | `{c['best_non_learned']}`: {c['best_mean_episode_rms_deg']:.3g} "
                f"({c['best_departures']}) | {c['mpc_mean_episode_rms_deg']:.3g} ({c['mpc_departures']}) | "
                f"{c['iqm_vs_best']:.3g} {ci(c['iqm_vs_best_ci95'])} |"
            )
    lines += ["", f"{r['episodes']} draws a cell; source: `docs/results/bounds.json` (`ceiling`)."]
    return "\n".join(lines)


def bounds_sensors(r: dict) -> str:
    """The real cell's sensor error, taken apart: each task's best row of its real cell in the cell's
    turbulence with one sensor group's typical noise alone (no bias), beside the turbulence alone and the
    whole typical set (``bounds_budget``)."""
    groups = ("rate_gyro", "air_data", "attitude")
    heads = (
        "turbulence alone",
        "rate gyros alone (0.14 deg/s)",
        "alpha and beta alone (0.1 deg)",
        "phi and theta alone (0.573 deg)",
        "the real cell",
    )

    def cells(s, task, row):
        budget = r["error_budget"][s][task]
        alone = [row[g]["median_episode_rms_deg"] for g in groups]
        values = [budget["turbulence"]["median_episode_rms_deg"], *alone, budget["both"]["median_episode_rms_deg"]]
        return " | ".join(f"{v:.3g}" for v in values)

    return _bounds_task_table(r, "sensor_groups", heads, cells, f"Median episode RMS deg of {r['episodes']} draws")


def bounds_attitude(r: dict) -> str:
    """The real cell with the attitude angles' noise scaled (the rate gyros' and air data's typical, no
    biases): each task's best row of its real cell scored per draw against the board's best row."""
    first = next(iter(next(iter(r["attitude_noise"].values())).values()))
    factors = [k for k in first if k != "method"]
    heads = [f"phi, theta noise {first[f]['attitude_noise_deg']:.3g} deg" for f in factors]

    def cells(s, task, row):
        return " | ".join(f"{row[f]['iqm_vs_best']:.3g} {ci(row[f]['iqm_vs_best_ci95'])}" for f in factors)

    note = f"The real cell's IQM vs its best non-learned row [95 % CI], {r['episodes']} draws"
    return _bounds_task_table(r, "attitude_noise", heads, cells, note)


def filter_table(first: dict, second: dict, filter_gain) -> str:
    """``filter_gain`` (``benchmark.filter_gain``) of every task on the benchmark's test draws and on a second
    set."""
    lines = [
        "| draws from | task | cells a filtered row is best | departures: best (best unfiltered) | "
        "real cell: median score | IQM vs best unfiltered [95 % CI] |",
        "|---|---|---|---|---|---|",
    ]
    for results in (first, second):
        for task in results["aggregates"]["tasks"]:
            g = filter_gain(results, task)
            filtered = sum(c["best"].startswith(FILTERED) and c["mean"][0] != c["mean"][1] for c in g["cells"])
            ours, theirs = (sum(c["departures"][i] for c in g["cells"]) for i in (0, 1))
            real = next((f"{c['median_score']:.3g}" for c in g["cells"] if c["condition"] == "real"), "-")
            cols = [f"{results['seed']:,}", task, f"{filtered} of {len(g['cells'])}", f"{ours} ({theirs})", real]
            lines.append("| " + " | ".join([*cols, f"{g['iqm']:.3g} {ci(g['iqm_ci95'])}"]) + " |")
    lines.append("")
    lines.append(
        f"Draws from {first['seed']:,} (the test draws) and {second['seed']:,}, {first['episodes']} a cell; each "
        "cell's best non-learned row scored draw by draw against its best row without the filter; a filtered row "
        "counts as best where it flies otherwise than its twin. Source: "
        "`docs/results/benchmark.json`, `docs/results/benchmark_2.json`."
    )
    return "\n".join(lines)


def selector_table(first: dict, second: dict, selector_bound) -> str:
    """``selector_bound`` (``benchmark.selector_bound``) of every task on the benchmark's test draws and on a
    second set."""
    lines = [
        "| draws from | task | IQM vs best non-learned [95 % CI] | median | departures: switch (cells' best) | "
        "with the ceiling: IQM [95 % CI], departures |",
        "|---|---|---|---|---|---|",
    ]
    for results in (first, second):
        for task in results["aggregates"]["tasks"]:
            b = selector_bound(results, task)
            ours, theirs = (sum(c["departures"][i] for c in b["cells"]) for i in (0, 1))
            top = selector_bound(results, task, with_ceiling=True)
            also = (
                "-"
                if top is None
                else f"{top['iqm']:.3g} {ci(top['iqm_ci95'])}, {sum(c['departures'][0] for c in top['cells'])}"
            )
            lines.append(
                f"| {results['seed']:,} | {task} | {b['iqm']:.3g} {ci(b['iqm_ci95'])} | {b['median']:.3g} | "
                f"{ours} ({theirs}) | {also} |"
            )
    lines.append("")
    lines.append(
        f"{first['episodes']} draws a cell; each draw scored by the lowest of every non-learned row's scores against "
        "the cell's best row, departing only where every row departs (with the ceiling: its row too, where it "
        "flies every cell). Source: `docs/results/benchmark.json`, `docs/results/benchmark_2.json`."
    )
    return "\n".join(lines)


def condition_switch_table(first: dict, second: dict, condition_switch_bound, best_agent) -> str:
    """``condition_switch_bound`` (``benchmark.condition_switch_bound``) of every task, chosen on each board and
    scored on the other, beside the task's best agent on the scored board (``benchmark.best_agent``): the
    cells where each departs more often than the cell's best row, and where its mean is higher."""
    lines = [
        "| rows chosen on | scored on | task | IQM vs best non-learned [95 % CI] | cells flying another row | "
        "cells departing more | cells with a higher mean (largest ratio) | best agent: departing more, "
        "higher mean |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for chosen, scored in ((second, first), (first, second)):
        for task in scored["aggregates"]["tasks"]:
            b = condition_switch_bound(chosen, scored, task)
            other = sum(not c["is_best"] for c in b["cells"])
            ratio = max((c["mean"][0] / c["mean"][1] for c in b["cells"] if c["mean"][1] > 0), default=1.0)
            more = ", ".join(
                f"{c['condition']} {c['departures'][0]} ({c['departures'][1]})"
                for c in b["cells"]
                if c["condition"] in b["departing_more"]
            )
            agent = best_agent(scored, task)
            cells = [c for c in scored["cells"] if c["task"] == task]
            mine = (
                "-"
                if agent is None
                else f"{sum(worse_than_best(c, agent, 'departures') for c in cells)}, "
                f"{sum(worse_than_best(c, agent, 'mean_episode_rms_error_deg') for c in cells)}"
            )
            lines.append(
                f"| {chosen['seed']:,} | {scored['seed']:,} | {task} | {b['iqm']:.4g} "
                f"[{b['iqm_ci95'][0]:.4g}, {b['iqm_ci95'][1]:.4g}] | "
                f"{other} of {len(b['cells'])} | {len(b['departing_more'])}{f': {more}' if more else ''} | "
                f"{len(b['higher_mean'])} ({ratio:.3g}) | {mine} |"
            )
    lines.append("")
    lines.append(
        f"{first['episodes']} draws a cell; each cell flown by the best non-learned row of the same cell on the "
        "other board (fewest departures, then the lowest mean episode RMS) and scored against the scored "
        "board's best row; departures: the row's (the best row's). Source: `docs/results/benchmark.json`, "
        "`docs/results/benchmark_2.json`."
    )
    return "\n".join(lines)


def ceiling_cells_table(results: dict, ceiling_per_cell) -> str:
    """``ceiling_per_cell`` (``benchmark.ceiling_per_cell``) of every task where the ceiling flew a cell."""
    lines = [
        "| task | cell | best non-learned: mean episode RMS deg (departures) | ceiling: mean (departures) | "
        "ceiling's IQM vs best [95 % CI] | best agent's IQM vs best [95 % CI] |",
        "|---|---|---|---|---|---|",
    ]
    for task in results["aggregates"]["tasks"]:
        for c in ceiling_per_cell(results, task):
            agent = f"{c['agent_iqm']:.3g} {ci(c['agent_iqm_ci95'])}" if "agent_iqm" in c else "-"
            lines.append(
                f"| {task} | {c['condition']} | `{c['best']}`: {c['best_mean']:.3g} ({c['best_departures']}) | "
                f"{c['ceiling_mean']:.3g} ({c['ceiling_departures']}) | "
                f"{c['ceiling_iqm']:.3g} {ci(c['ceiling_iqm_ci95'])} | {agent} |"
            )
    lines.append("")
    lines.append(
        f"Draws from {results['seed']:,} (the test draws), {results['episodes']} a cell; each draw scored against "
        "the cell's best non-learned row (`benchmark.score`). The agent is the task's best by its IQM against "
        "each cell's best. Source: `docs/results/benchmark.json`."
    )
    return "\n".join(lines)
