#!/usr/bin/env python
"""Write the generated blocks of README.md and docs/*.md from their sources: the env card from
ManeuverEnv's docstring, every table of numbers from the results files (docs/results/*.json,
bench/results/*.json). ``--check`` writes nothing and exits 1 if a block is stale (the tests do the same).

    python tools/sync_docs.py [--check]
"""

from __future__ import annotations

import inspect
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
BENCH = ROOT / "bench" / "results"
FILES = [
    "README.md",
    "docs/env.md",
    "docs/results.md",
    "docs/robustness.md",
    "docs/paper.md",
    "docs/speed.md",
    "docs/saturation.md",
    "docs/jumps.md",
    "docs/turbulence.md",
    "docs/tasks.md",
]
BLOCK = re.compile(
    r"(<!-- generated: (?P<name>[\w-]+) \(tools/sync_docs.py\) -->\n)(?P<body>.*?)(<!-- end: (?P=name) -->)", re.S
)

#: Row labels of the suite tables (the JSON names the methods by file stem).
LABELS = {
    "inversion": "inversion (the paper's law, baseline)",
    "anti_windup": "anti-windup (saturation-aware law)",
    "governor": "reference governor (saturation-aware law)",
    "anti_windup+governor": "anti-windup + governor (saturation-aware law)",
    "allocation": "prioritized allocation (saturation-aware law)",
    "anti_windup+allocation": "anti-windup + allocation (saturation-aware law)",
    "anti_windup+governor+allocation": "anti-windup + governor + allocation (saturation-aware law)",
    "attitude": "pitch-attitude protection (saturation-aware law)",
    "anti_windup+governor+attitude": "anti-windup + governor + attitude protection (saturation-aware law)",
    "incremental": "incremental expert (teacher)",
    "sac_residual_phi_alpha_beta": "SAC residual (shipped)",
    "sac_direct_phi_alpha_beta": "SAC direct, pure RL (shipped)",
    "sac_residual_phi_alpha_beta_fullroll": "SAC residual, fullroll",
    "sac_direct_phi_alpha_beta_fullroll": "SAC direct, fullroll",
    "sac_residual_phi_alpha_beta_full_envelope": "SAC residual, full envelope (on the combined law)",
    "sac_residual_phi_theta_beta": "SAC residual, phi_theta_beta (shipped, on anti-windup + allocation)",
    "sac_residual_phi_theta_beta_clean": "SAC residual, phi_theta_beta (tried, trained in still air; not shipped)",
    "sac_residual_phi_theta_beta_combined_law": "SAC residual, phi_theta_beta (tried, on the combined law)",
    "sac_residual_p_alpha_beta": "SAC residual, p_alpha_beta (shipped, on the allocation law)",
    "sac_residual_p_alpha_beta_combined_law": "SAC residual, p_alpha_beta (tried, on the combined law; not shipped)",
    "sac_residual_p_alpha_beta_paper_law": "cloned actor, p_alpha_beta (tried, on the paper's law; not shipped)",
    "sac-residual-recipe": "SAC residual recipe (the shipped agent's), every seed",
}


def _load(path: Path) -> dict:
    return json.loads(path.read_text())


def _ci(values) -> str:
    return f"[{values[0]:.3g}, {values[1]:.3g}]"


def env_card() -> str:
    from inversion_gym.envs import ManeuverEnv

    return inspect.cleandoc(ManeuverEnv.__doc__).replace("## ", "### ")


def _settings_line(s: dict, path: str) -> str:
    task = "sequence" if s.get("sequence") is not None else s["task"]
    return (
        f"Settings: task {task}, uncertainty {s['uncertainty']} (spread {s['spread']}), actuators "
        f"{s['actuators']}, envelope overrides {s.get('envelope') or 'none'}, {s['episodes']} draws from seed "
        f"{s['seed']} (`{path}`)."
    )


def suite_table(name: str) -> str:
    results = _load(RESULTS / name)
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
            f"| {LABELS.get(method, method)} | {r['rms_error_deg']:.4g} {_ci(r['rms_error_deg_ci95'])} | {vs} | "
            f"{r['mean_episode_rms_error_deg']:.4g} {_ci(r['mean_episode_rms_error_deg_ci95'])} | "
            f"{r['median_episode_rms_error_deg']:.4g} | {r['nominal_rms_error_deg']:.4g} | {r['departures']} |"
        )
    lines.append("")
    lines.append(_settings_line(results["settings"], f"docs/results/{name}"))
    return "\n".join(lines)


def fault_table() -> str:
    lines = [
        "| fault (actuators) | method | RMS error deg [95 % CI] | mean episode RMS deg | departures | how they ended |",
        "|---|---|---|---|---|---|",
    ]
    for actuators in ("realistic", "ideal"):
        results = _load(RESULTS / f"faults_{actuators}.json")
        rows = [("none", name, r) for name, r in results["methods"].items()]
        rows += [(key, name, r) for key, per in results["faults"].items() for name, r in per.items()]
        for key, name, r in rows:
            ends = ", ".join(f"{k} {v}" for k, v in r["terminations"].items() if k != "time_limit") or "-"
            lines.append(
                f"| {key} ({actuators}) | {name} | {r['rms_error_deg']:.3g} {_ci(r['rms_error_deg_ci95'])} | "
                f"{r['mean_episode_rms_error_deg']:.3g} | {r['departures']} / {r['episodes']} | {ends} |"
            )
    return "\n".join(lines)


def paper_table() -> str:
    sys.path.insert(0, str(ROOT))
    import evaluate

    return evaluate.paper_table(_load(RESULTS / "paper.json"))


def jumps_table(name: str) -> str:
    sys.path.insert(0, str(ROOT))
    import evaluate

    data = _load(RESULTS / name)
    return evaluate.jumps_table(data["limit_points"]) + f"\n\nModel: {data['model']} (`docs/results/{name}`)."


def jumps_timing() -> str:
    r = _load(BENCH / "jumps_timing.json")
    return (
        f"The continuation of all five elevators, both directions: {r['continuation_in_process_s_median']:.2f} s "
        f"(median of 5, in process). `evaluate.py jumps` end to end with both figures and the JSON: "
        f"{r['evaluate_jumps_warm_cache_s_median']:.2f} s with numba's cache warm (median of 3), "
        f"{r['evaluate_jumps_cold_cache_s']:.2f} s from an empty cache (compilation included); goal under "
        f"{r['target_s']:.0f} s (`python bench/jumps_timing.py`, `bench/results/jumps_timing.json`)."
    )


def quickstart() -> str:
    suite, run = _load(RESULTS / "quickstart.json"), _load(RESULTS / "quickstart_training.json")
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
        rms = f"{r['rms_error_deg']:.4f} {_ci(r['rms_error_deg_ci95'])}"
        lines.append(f"| {LABELS.get(name, name)} | {rms} | {vs} | {r['departures']} |")
    return "\n".join(lines)


def headroom_table() -> str:
    r = _load(BENCH / "saturation_headroom.json")
    rows = [
        ("the combined law (anti-windup + governor)", r["law_mean_episode_rms_deg"], f"{r['law_departures']}"),
        (
            "the combined law designed on each draw's true aircraft (a perfect mismatch canceller)",
            r["oracle_mean_episode_rms_deg"],
            f"{r['oracle_departures']}",
        ),
    ]
    variants = {
        "aileron": "optimal rolls, aileron power at alpha0 (bound)",
        "aileron_at_alpha_c": "optimal rolls, aileron power at the commanded alpha (bound)",
        "aileron_rudder": "optimal rolls, as above plus the rudder's roll power, its sideslip ignored (bound)",
    }
    rows += [(label, r[f"optimal_roll_{v}_episode_rms_bound_deg"], "") for v, label in variants.items()]
    lateral = {k.split("beta")[1].split("_")[0]: r[k] for k in r if k.startswith("optimal_lateral_beta")}
    rows += [
        (f"optimal lateral control, aileron and rudder, the sideslip within +-{bound} deg (estimate)", value, "")
        for bound, value in sorted(lateral.items(), key=lambda item: -float(item[0]))
    ]
    lines = ["| controller | mean episode RMS deg | departures |", "|---|---|---|"]
    lines += [f"| {label} | {value:.3f} | {dep} |" for label, value, dep in rows]
    lines.append(
        f"| the project's goal for an agent (0.8 x the combined law) | {r['goal_mean_episode_rms_deg']:.3f} | |"
    )
    lines.append("")
    lines.append(
        f"{r['episodes']} validation draws from seed {r['first_seed']} (`python bench/saturation_headroom.py`, "
        "`bench/results/saturation_headroom.json`). The bounds are the optimal roll RMS / sqrt(3): a "
        "controller that rolls optimally and tracks alpha and beta perfectly. The lateral rows score phi and "
        "beta against the commanded ones and take alpha's error as zero."
    )
    return "\n".join(lines)


def mpc_table() -> str:
    """The MPC of bench/oracle_mpc.py against the combined law, per model and set of draws."""
    from inversion_gym.agents.seeds import VALIDATION_SEED

    lines = [
        "| draws | controller | mean episode RMS deg | median episode RMS deg | departures | episodes above the "
        "law's |",
        "|---|---|---|---|---|---|",
    ]
    seen = set()
    order = {("design", False): 0, ("design", True): 1, ("true", False): 2}
    results = [r for r in map(_load, BENCH.glob("mpc_*_*.json")) if "envelope" not in r["env_kwargs"]]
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
                f"| {draws} | the combined law (anti-windup + governor) | {r['law_mean_episode_rms_deg']:.3f} | "
                f"{r['law_median_episode_rms_deg']:.4f} | {r['law_departures']} | |"
            )
        lines.append(
            f"| {draws} | {who}, sideslip within +-{r['beta_limit_deg']:g} deg, horizon {r['horizon_s']:g} s | "
            f"{r['mpc_mean_episode_rms_deg']:.3f} ({r['mpc_vs_law']:.2f}x) | {r['mpc_median_episode_rms_deg']:.4f} | "
            f"{r['mpc_departures']} | {above} |"
        )
    lines.append("")
    lines.append(
        "`python bench/oracle_mpc.py --seed SEED [--model design [--offset-free]]` "
        "(`bench/results/mpc_<model>[_offset_free]_<seed>.json`); the "
        "law's rows are the same draws flown by the law alone."
    )
    return "\n".join(lines)


def mpc_narrowed_table() -> str:
    """The offset-free MPC on the narrowed profile, beside the law and the narrowed-profile agent."""
    r = _load(BENCH / "mpc_design_offset_free_narrowed_1000000.json")
    suite = _load(RESULTS / "suite_full_envelope_narrowed.json")["methods"]
    lines = [
        "| controller | RMS error deg, pooled | mean episode RMS deg | median episode RMS deg | departures |",
        "|---|---|---|---|---|",
        f"| the combined law (anti-windup + governor) | {r['law_pooled_rms_deg']:.4f} | "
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
        "`python bench/oracle_mpc.py --model design --offset-free --narrowed --seed 1000000` "
        "(`bench/results/mpc_design_offset_free_narrowed_1000000.json`); the agents' rows from "
        "`docs/results/suite_full_envelope_narrowed.json`, the same draws."
    )
    return "\n".join(lines)


def finetune_table() -> str:
    """bench/select_checkpoint.py's validation table of the fine-tuned DAgger student."""
    r = _load(BENCH / "distill_mpc_command_finetune_selection.json")
    lines = [
        "| checkpoint | mean episode RMS deg | departures | nominal paper scenario deg |",
        "|---|---|---|---|",
    ]
    for name, row in r["rows"].items():
        if name == r["baseline"]:
            label = f"the combined law ({name})"
        elif name == "pretrained.zip":
            label = "the student (start)"
        else:
            label = f"{int(name.split('_')[2]):,} steps"
        lines.append(f"| {label} | {row['mean_episode_rms']:.3f} | {row['departures']} | {row['nominal_rms']:.4f} |")
    lines.append("")
    lines.append(
        f"{r['episodes']} validation draws from seed {r['validation_seed']:,} "
        "(`bench/results/distill_mpc_command_finetune_selection.json`)."
    )
    return "\n".join(lines)


def distill_table(name: str = "distill_mpc.json", narrowed: str | None = None) -> str:
    """The DAgger iterations of bench/distill_mpc.py: the student alone on the validation draws; with
    ``narrowed`` (a suite json of the students on the narrowed profile's validation draws) its pooled RMS
    there too, and a column for the training maneuvers where the iterations drew them from part of the
    envelope (``--train-envelope``)."""
    from inversion_gym.agents.seeds import VALIDATION_SEED

    r = _load(BENCH / name)
    rows = r["iterations"]
    envelopes = any(row.get("train_envelope") for row in rows)
    pooled = _load(BENCH / narrowed)["methods"] if narrowed else None
    head = ["iteration", "flown by"] + ["training maneuvers"] * envelopes
    head += ["labelled samples", "mean episode RMS deg", "median episode RMS deg", "departures"]
    head += ["narrowed profile, pooled RMS deg"] * (pooled is not None)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        v = row["validation"]
        cells = [str(row["iteration"]), row["flown_by"]]
        if envelopes:
            cells.append(" ".join(f"`{e}`" for e in row.get("train_envelope") or []) or "the default envelope")
        cells += [
            f"{row['samples']:,}",
            f"{v['mean_episode_rms_deg']:.3f}",
            f"{v['median_episode_rms_deg']:.4f}",
            str(v["departures"]),
        ]
        if pooled is not None:
            student = pooled[f"student_{row['iteration']}"]
            cells.append(f"{student['rms_error_deg']:.4f}")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        f"The student alone on {r['args']['validation_episodes']} validation draws from seed {VALIDATION_SEED:,} "
        "after each "
        f"iteration ({r['args']['episodes']} training draws an iteration; `bench/results/{name}`)."
    )
    if pooled is not None:
        lines[-1] += (
            f" The narrowed profile's column: the same {r['args']['validation_episodes']} seeds with rolls to "
            f"+-180 deg at lambda_c 1 to 1.5 (`bench/results/{narrowed}`)."
        )
    return "\n".join(lines)


def ensembles_table() -> str:
    """The students' ensembles on the validation draws: the default envelope and the narrowed profile."""
    default = _load(BENCH / "distill_mpc_ensembles_validation.json")
    narrowed = _load(BENCH / "distill_mpc_ensembles_narrowed_validation.json")["methods"]
    lines = [
        "| method | mean episode RMS deg | median episode RMS deg | departures | narrowed profile, pooled RMS deg |",
        "|---|---|---|---|---|",
    ]
    for name, r in default["methods"].items():
        pooled = f"{narrowed[name]['rms_error_deg']:.4f}" if name in narrowed else ""
        lines.append(
            f"| {name} | {r['mean_episode_rms_error_deg']:.3f} | {r['median_episode_rms_error_deg']:.4f} | "
            f"{r['departures']} | {pooled} |"
        )
    agent = narrowed["sac_residual_phi_alpha_beta"]["rms_error_deg"]
    lines.append("")
    lines.append(
        f"100 validation draws from seed {default['settings']['seed']:,}; the narrowed-profile agent measures "
        f"{agent:.4f} deg pooled on the narrowed profile's."
    )
    return "\n".join(lines)


def floating_elevator_table() -> str:
    """bench/floating_elevator.py: the draws that depart under the floating elevator, their pitch stability
    with the elevator trailing, and the sampling oracle's flights on them."""
    r = _load(BENCH / "floating_elevator_ideal.json")
    lines = [
        "| draw | pitch eigenvalue 1/s | paper's law | combined law | sampling oracle's flights |",
        "|---|---|---|---|---|",
    ]

    def end(f: dict) -> str:
        return "to the end" if f["termination"] == "time_limit" else f"{f['termination']} {f['t_s']:g} s"

    for d in r["draws"]:
        if "oracle" not in d:
            continue
        flights = "; ".join(
            end(f) + (f" ({f['rms_error_deg']:.2f} deg)" if f["termination"] == "time_limit" else "")
            for f in d["oracle"]
        )
        lines.append(
            f"| {d['seed']:,} | {d['pitch_eigenvalue_per_s']:.2f} | {end(d['inversion'])} | "
            f"{end(d['anti_windup+governor'])} | {flights} |"
        )
    s, o = r["settings"], r["settings"]["oracle"]
    lo, hi = r["departed_eigenvalue_range_per_s"]
    flo, fhi = r["finished_eigenvalue_range_per_s"]
    lines += [
        "",
        f"{s['episodes']} draws from seed {s['seed']:,}, {s['actuators']} actuators, fault {s['fault']}. "
        f"Departures: paper's law {r['departures']['inversion']}, combined law "
        f"{r['departures']['anti_windup+governor']}"
        f"{', the same draws' if r['same_draws_depart'] else ''}; their pitch eigenvalues with the elevator "
        f"trailing are {lo:.2f} to {hi:.2f} /s, those of the draws flown to the end {flo:.2f} to {fhi:.2f} /s. "
        f"Largest aileron or rudder entry of the alpha and q rows of B at trim: "
        f"{r['max_abs_lateral_entries_of_pitch_rows']:g}. The oracle ({o['samples']} samples, "
        f"{o['horizon']:g} s horizon, {o['iterations']} rounds, replanning every {o['replan']:g} s, knots "
        f"{' and '.join(f'{k:g}' for k in o['knots'])} s, at most {o['attempts']} flights a draw) flew "
        f"{r['oracle_flew_to_the_end']} of the {r['oracle_flown_draws']} draws to the end, in "
        f"{r['oracle_flights']} flights and {r['oracle_wall_s'] / 60:.0f} min on two workers; the RMS in "
        "brackets is against the commanded maneuver.",
    ]
    return "\n".join(lines)


def reconfiguration_table() -> str:
    """bench/reconfiguration.py: the settings tried on the validation draws, then the chosen one on the
    validation and test draws."""
    r = _load(BENCH / "reconfiguration.json")
    s = r["settings"]
    lines = [
        "| settings tried (changes from the first) | departures, ideal | departures, realistic | sum |",
        "|---|---|---|---|",
    ]
    for row in r["sweep"]:
        name = ", ".join(f"{k} {v:g}" for k, v in row["overrides"].items()) or "the first settings"
        d = row["departures"]
        lines.append(f"| {name} | {d['ideal']} | {d['realistic']} | {row['total']} |")
    first = ", ".join(f"{k} {v:g}" for k, v in s["first"].items())
    chosen = ", ".join(f"{k} {v:g}" for k, v in s["chosen"].items())
    lines += [
        "",
        f"{s['episodes']} validation draws from seed {s['validation_seed']:,}, fault {s['fault']}, on the "
        f"combined law with attitude protection; the first settings had {first}, the fewest departures "
        f"summed over both actuator models came with {chosen}"
        f"{', the option' + chr(39) + 's defaults' if s['chosen_is_the_default'] else ''}.",
        "",
        "| draws | actuators | law | departures | how they ended | mean episode RMS deg | median | range |",
        "|---|---|---|---|---|---|---|---|",
    ]
    names = {
        "inversion": "paper's law",
        "combined": "combined law + attitude",
        "combined+reconfigure": "combined law + attitude + reconfigure",
    }
    for split, per in r["report"].items():
        seed = s["validation_seed"] if split == "validation" else s["test_seed"]
        for actuators, laws in per.items():
            for law, row in laws.items():
                ends = ", ".join(f"{k} {v}" for k, v in row["terminations"].items() if k != "time_limit") or "-"
                lo, hi = row["episode_rms_range_deg"]
                lines.append(
                    f"| {split} ({seed:,}) | {actuators} | {names[law]} | {row['departures']} / {s['episodes']} | "
                    f"{ends} | {row['mean_episode_rms_deg']:.3g} | {row['median_episode_rms_deg']:.3g} | "
                    f"{lo:.3g} to {hi:.3g} |"
                )
    betas = [
        d["max_abs_beta_deg"]
        for per in r["report"].values()
        for laws in per.values()
        for d in laws["combined+reconfigure"]["draws"]
        if d["termination"] == "time_limit"
    ]
    lines += [
        "",
        f"Largest |beta| of a reconfigured flight that reached the end: {max(betas):.2f} deg (the env's limit is "
        f"15). The RMS is against the commanded maneuver. {r['wall_s']:.0f} s on one core.",
    ]
    return "\n".join(lines)


def sampled_table() -> str:
    rows = _load(BENCH / "sampled_data.json")
    cols = ["continuous", "1000 Hz", "400 Hz", "200 Hz", "100 Hz", "50 Hz"]
    lines = ["| task | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for task, row in rows.items():
        cells = [str(tuple(row["continuous"]))] + [str(tuple(row[c]["max_abs_error"])) for c in cols[1:]]
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def speed_table() -> str:
    r = _load(BENCH / "throughput.json")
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


TURBULENCE_LEVELS = ("none", "light", "moderate", "severe")


def turbulence_table(prefix: str = "turbulence") -> str:
    """Every method under each turbulence level, with perfect sensors and with typical sensor noise
    (``docs/results/{prefix}_{level}_{noise}.json``)."""
    lines = []
    for noise in ("none", "typical"):
        runs = {lvl: _load(RESULTS / f"{prefix}_{lvl}_{noise}.json") for lvl in TURBULENCE_LEVELS}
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
            lines.append(f"| {LABELS.get(method, method)} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append(_settings_line(first["settings"], f"docs/results/{prefix}_*.json"))
    return "\n".join(lines)


def seeds_table() -> str:
    """The shipped recipe's training seeds beside the paper's law (``evaluate.py seeds``)."""
    r = _load(RESULTS / "seeds.json")
    lines = [
        "| method | runs | IQM episode RMS deg [95 % CI] | mean [95 % CI] | median [95 % CI] | departures per run |",
        "|---|---|---|---|---|---|",
    ]
    for name, v in r["recipes"].items():
        deps = v["departures_per_run"]
        lines.append(
            f"| {LABELS.get(name, name)} | {v['runs']} | {v['iqm']:.4g} {_ci(v['iqm_ci95'])} | {v['mean']:.4g} "
            f"{_ci(v['mean_ci95'])} | {v['median']:.4g} {_ci(v['median_ci95'])} | {min(deps)} to {max(deps)} |"
        )
    per_run = ", ".join(f"{m:.4g}" for m in r["recipes"][list(r["recipes"])[-1]]["mean_episode_rms_per_run"])
    lines += [
        "",
        f"Mean episode RMS of each run: {per_run} deg. " + _settings_line(r["settings"], "docs/results/seeds.json"),
    ]
    return "\n".join(lines)


def optuna_study() -> str:
    """The small Optuna study's trials and its best trial against the hand-tuned recipe."""
    r = _load(RESULTS / "optuna_study.json")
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
            f"| {name} | {v['rms_error_deg']:.4g} {_ci(v['rms_error_deg_ci95'])} | "
            f"{v['mean_episode_rms_error_deg']:.4g} | {v['departures']} |"
        )
    lines += ["", f"Wall time of the study: {r['wall_time_s'] / 60:.1f} min (`docs/results/optuna_study.json`)."]
    return "\n".join(lines)


def video_timing() -> str:
    """Recording one 8 s episode with gymnasium's RecordVideo (``bench/video_timing.py``)."""
    r = json.loads((ROOT / "bench" / "results" / "video_timing.json").read_text())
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


def turbulence_speed() -> str:
    r = _load(BENCH / "throughput.json")["turbulence"]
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


RENDER = {
    "env-card": env_card,
    "suite": lambda: suite_table("suite.json"),
    "suite-fullroll": lambda: suite_table("suite_fullroll.json"),
    "suite-fullroll-lambda1-3": lambda: suite_table("suite_fullroll_lambda1-3.json"),
    "suite-full-envelope": lambda: suite_table("suite_full_envelope.json"),
    "suite-full-envelope-narrowed": lambda: suite_table("suite_full_envelope_narrowed.json"),
    "faults": fault_table,
    "paper": paper_table,
    "sampled-data": sampled_table,
    "speed": speed_table,
    "jumps": lambda: jumps_table("jumps.json"),
    "jumps-gravity": lambda: jumps_table("jumps_gravity.json"),
    "jumps-timing": jumps_timing,
    "saturation-headroom": headroom_table,
    "saturation-mpc": mpc_table,
    "saturation-distill": distill_table,
    "saturation-mpc-narrowed": mpc_narrowed_table,
    "saturation-finetune": finetune_table,
    "saturation-distill-command": lambda: distill_table("distill_mpc_command.json"),
    "saturation-distill-mixture": lambda: distill_table("distill_mpc_mixture.json"),
    "saturation-distill-skip": lambda: distill_table("distill_mpc_skip.json"),
    "saturation-distill-fast": lambda: distill_table(
        "distill_mpc_fast.json", narrowed="distill_mpc_fast_narrowed_validation.json"
    ),
    "saturation-distill-ensembles": ensembles_table,
    "floating-elevator": floating_elevator_table,
    "reconfiguration": reconfiguration_table,
    "quickstart": quickstart,
    "turbulence": turbulence_table,
    "turbulence-phi-theta-beta": lambda: turbulence_table("turbulence_phi_theta_beta"),
    "turbulence-p-alpha-beta": lambda: turbulence_table("turbulence_p_alpha_beta"),
    "turbulence-speed": turbulence_speed,
    "seeds": seeds_table,
    "optuna-study": optuna_study,
    "suite-sequence": lambda: suite_table("suite_sequence.json"),
    "suite-phi-theta-beta": lambda: suite_table("suite_phi_theta_beta.json"),
    "tried-phi-theta-beta-combined-law": lambda: suite_table("tried_phi_theta_beta_combined_law.json"),
    "tried-phi-theta-beta-clean": lambda: suite_table("tried_phi_theta_beta_clean.json"),
    "tried-phi-theta-beta-clean-disturbed": lambda: suite_table("tried_phi_theta_beta_clean_disturbed.json"),
    "suite-p-alpha-beta": lambda: suite_table("suite_p_alpha_beta.json"),
    "tried-p-alpha-beta": lambda: suite_table("tried_p_alpha_beta.json"),
    "tried-p-alpha-beta-paper-law": lambda: suite_table("tried_p_alpha_beta_paper_law.json"),
    "video-timing": video_timing,
    "allocation-p-alpha-beta": lambda: suite_table("allocation_p_alpha_beta.json"),
    "allocation-phi-theta-beta": lambda: suite_table("allocation_phi_theta_beta.json"),
    "allocation-phi-alpha-beta": lambda: suite_table("allocation_phi_alpha_beta.json"),
}


def synced(text: str) -> str:
    """``text`` with every generated block rendered anew."""

    def block(m: re.Match) -> str:
        return m.group(1) + RENDER[m.group("name")]() + "\n" + m.group(4)

    return BLOCK.sub(block, text)


def main(argv=None) -> int:
    check = "--check" in (argv if argv is not None else sys.argv[1:])
    stale = []
    for name in FILES:
        path = ROOT / name
        text = path.read_text()
        new = synced(text)
        if new != text:
            stale.append(name)
            if not check:
                path.write_text(new)
    if check and stale:
        print(f"stale generated blocks in {stale}; run python tools/sync_docs.py", file=sys.stderr)
        return 1
    if not check:
        print(f"rewrote {stale or 'nothing'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
