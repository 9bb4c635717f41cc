#!/usr/bin/env python
"""Evaluate the inversion baseline and trained agents.

    python evaluate.py paper [--json PATH] [--out DIR] [--no-figures]
        The nine scenarios of Sec. V beside the paper's reported figures; PNG figures in the layout of
        the paper's Figs. 2-10.

    python evaluate.py suite [--agent PATH ...] --episodes N --seed S [--uncertainty ...] [--actuators ...]
        A held-out robustness suite of the baseline and each agent (see README).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


class CLIError(Exception):
    """A user error: printed as one line on stderr, exit code 2."""


def _fmt(values, nd=3) -> str:
    if values is None:
        return "-"
    return "(" + ", ".join(f"{v:.{nd}g}" if isinstance(v, float) else str(v) for v in values) + ")"


def run_paper(args) -> int:
    from inversion_gym.simulation import CASE_CONDITIONS, PAPER_REPORTED, paper_scenarios, simulate_scenario

    records, rows = [], []
    out_dir = Path(args.out)
    if not args.no_figures:
        out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    results = []
    for sc in paper_scenarios():
        res = simulate_scenario(sc)
        results.append((sc, res))
    elapsed = time.perf_counter() - start
    for sc, res in results:
        summary = res.summary()
        records.append({"task": sc.task, "case": sc.case, "figure": sc.figure, **summary})
        rep = PAPER_REPORTED[(sc.task, sc.case)]
        paper_u = rep.get("u_deg")
        rows.append(
            [
                sc.task, sc.case, str(sc.figure),
                _fmt([round(v, 4) for v in summary["max_abs_error_deg"]]),
                _fmt(rep.get("error_deg")),
                _fmt([round(v, 1) for v in summary["max_abs_u_deg"]]),
                ("" if paper_u is None else rep["u_kind"] + " ") + _fmt(paper_u),
                _fmt([round(v, 3) for v in summary["max_abs_rate_error_deg_s"]]),
                rep.get("text", ""),
            ]
        )  # fmt: skip
        if not args.no_figures:
            from inversion_gym.plotting import time_history_figure

            plant, design = CASE_CONDITIONS[sc.case]
            title = f"Fig. {sc.figure}: {sc.task}, {sc.case}\naircraft: condition {plant}\ncontroller designed on {design}"
            fig = time_history_figure(res.t, res.x, res.u, res.yc, res.tracking_error, sc.task, title=title)
            fig.savefig(out_dir / f"fig{sc.figure:02d}_{sc.task}_{sc.case}.png")
    header = ["task", "case", "fig", "max |err| deg", "paper err deg", "max |u| deg (da, dr, de)", "paper u deg",
              "max |y-yc| deg/s (p, q, r)", "paper notes"]  # fmt: skip
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print(f"\nnine scenarios simulated in {elapsed:.2f} s (DOP853, rtol 1e-11, sampled every 1 ms)")
    if not args.no_figures:
        print(f"figures written to {out_dir}/")
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=2))
        print(f"JSON written to {args.json}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    paper = sub.add_parser("paper", help="the nine scenarios of Sec. V beside the paper's figures")
    paper.add_argument("--json", metavar="PATH", help="write one record per scenario to PATH")
    paper.add_argument("--out", default="figures", help="folder for the PNG figures (default: figures)")
    paper.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    paper.set_defaults(func=run_paper)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CLIError as exc:
        print(f"evaluate.py: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
