"""The command lines of ``train.py`` and ``evaluate.py`` (also installed as the console scripts
``inversion-gym-train`` and ``inversion-gym-evaluate``): their parsers and ``main`` functions. The work is
``agents.experiment``'s and ``agents.evaluation``'s.

A user error is one line on stderr and exit code 2; an interrupt before training saves nothing and exits
with 130 (training itself saves and returns 128 + the signal); a closed stdout (``| head``) is not an error
of the run: its files are written before anything is printed.
"""

from __future__ import annotations

import argparse
import os
import sys

from inversion_gym.saturation import SATURATION_OPTIONS

from .benchmark import CACHE, LATEST_PROTOCOL
from .errors import CLIError
from .seeds import SUITE_MIN_SEED, TEST_SEED, TRAIN_SEED_LIMIT
from .suite import NON_LEARNED
from .zips import GATED_ALGO

__all__ = [
    "TRAIN_USAGE",
    "EVALUATE_USAGE",
    "build_train_parser",
    "build_evaluate_parser",
    "train_main",
    "evaluate_main",
]

TRAIN_USAGE = """Train a residual (or direct) SB3 agent on an inversion_gym env, with rl_zoo3's conventions.

    python train.py --algo sac --env InversionGym/PhiAlphaBeta-v0 -n 100000 --seed 0 \\
        --env-kwargs uncertainty:uniform actuators:realistic --eval-freq 10000 -tb logs/tb

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` (the env id's entry, else ``default``),
overridden by ``--hyperparams k:v``. A run is saved under ``{log-folder}/{algo}/{env}_{N}/`` (the env id
with "/" written "-"): the final model ``{env}.zip``, ``best_model.zip`` (on held-out evaluation draws),
checkpoints ``rl_model_{steps}_steps.zip`` (and, with ``--save-replay-buffer``, the SAC/TD3 replay
buffers, about 100 MB each), ``pretrained.zip`` (the actor behaviour-cloned from an expert before RL,
with the ``pretrain`` hyperparameter), ``config.yml``, ``args.yml``, ``evaluations.npz``, and with the
recipe's ``select`` the checkpoint chosen on the benchmark's validation draws, ``selected_model.zip``,
with its record ``selection.json`` (``agents.validation``); a recipe's ``conditions`` trains on the
benchmark's conditions side by side. TensorBoard logs go to ``-tb``. Ctrl-C or SIGTERM saves the model
and a checkpoint (exit code 130 or 143). ``--resume PATH`` (rl_zoo3's ``-i``/``--trained-agent``)
continues a run from one of its zips, with its timestep count, into a new run folder: the run's recorded
settings (config.yml, args.yml) are kept, a flag that would change them is refused, the evaluation
history and best model are carried over, and a replay buffer is loaded only from ``--replay-buffer PKL``.
An unexpected error during training saves the model as ``error_{steps}_steps.zip`` before it is raised.
"""

EVALUATE_USAGE = """Evaluate the inversion baseline and trained agents.

python evaluate.py paper [--json PATH] [--out DIR] [--no-figures]
    The nine scenarios of Sec. V beside the paper's reported figures; PNG figures in the layout of
    the paper's Figs. 2-10.

python evaluate.py suite [--agent PATH ...] --episodes N --seed S [--uncertainty ...] [--actuators ...]
    A held-out robustness suite of the baseline and each agent (see README).

python evaluate.py enjoy --agent ZIP [--episodes N] [--seed S] [--video DIR]
python evaluate.py enjoy --algo sac --env ID [-f logs] [--exp-id N] [--load-best | --load-checkpoint STEPS]
    Fly a saved agent and its base law on the same held-out draws of the env the agent was trained on
    (rl_zoo3's enjoy, and its flags); with --video, an animated GIF of each episode, in real time.

python evaluate.py seeds --group NAME ZIP ZIP ... [--group ...] --episodes N --seed S [--json PATH]
    Several training seeds of each recipe on the same held-out draws, aggregated with rliable: IQM, mean
    and median episode RMS with stratified bootstrap intervals over the seeds, and a performance profile.

python evaluate.py jumps [--elevator E ...] [--gravity] [--json PATH] [--out DIR] [--no-figures]
    Roll coupling: the pseudo-steady rolls continued in aileron, their limit points, the bifurcation
    diagram, and an open-loop jump beside the paper's law flying the same roll (docs/jumps.md).

python evaluate.py benchmark [--agent ZIP ...] [--baseline NAME ...] [--tasks TASK ...] [--episodes N]
        [--seed S] [--quick] [--json PATH] [--md PATH] [--plot PATH]
    The benchmark's protocol (docs/leaderboard.md): every method on every cell of its tasks, the
    non-learned rows and the accuracy ceiling always beside the agents, scored against the paper's law.
"""


def build_train_parser() -> argparse.ArgumentParser:
    """``train.py``'s flags (rl_zoo3's)."""
    p = argparse.ArgumentParser(
        prog="train.py", description=TRAIN_USAGE, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--algo",
        default="sac",
        help="sac, td3 or ppo (default sac); gated: a saved agent with a DAgger specialist for stuck surfaces "
        "(agents.gated; its recipe names the agent)",
    )
    p.add_argument("--env", default="InversionGym/Maneuver-v0", help="registered env id")
    p.add_argument("--env-kwargs", nargs="+", metavar="K:V", help="env arguments, values read as YAML")
    p.add_argument("--seed", type=int, default=None, help=f"training seed, 0 <= seed < {TRAIN_SEED_LIMIT} (default: 0)")
    p.add_argument(
        "-n",
        "--n-timesteps",
        "--timesteps",
        dest="n_timesteps",
        type=int,
        default=-1,
        help="total env steps (default: the hyperparameters' n_timesteps)",
    )
    p.add_argument("--n-envs", type=int, default=-1, help="parallel envs (default: hyperparameters' n_envs)")
    p.add_argument("--eval-freq", type=int, default=10_000, help="evaluate every N env steps (-1: never)")
    p.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation (default: 10)")
    p.add_argument("--n-eval-envs", type=int, default=None, help="evaluation envs (default: 5)")
    p.add_argument("--save-freq", type=int, default=-1, help="checkpoint every N env steps (-1: never)")
    p.add_argument(
        "--save-replay-buffer",
        action="store_true",
        help="also save SAC's/TD3's replay buffer with every checkpoint and at the end, so that --resume "
        "--replay-buffer continues with it (about 100 MB per file at buffer_size 300000, 39-entry observation)",
    )
    p.add_argument("-tb", "--tensorboard-log", default="", help="TensorBoard log folder")
    p.add_argument("-params", "--hyperparams", nargs="+", metavar="K:V", help="override hyperparameters (YAML values)")
    p.add_argument(
        "-conf", "--conf-file", default=None, help="hyperparameter yml (default agents/hyperparams/{algo}.yml)"
    )
    p.add_argument("-f", "--log-folder", default="logs")
    p.add_argument(
        "-i",
        "--trained-agent",
        "--resume",
        dest="resume",
        default=None,
        metavar="PATH",
        help="continue a run from one of its saved zips, into a new run folder, with the settings the run recorded",
    )
    p.add_argument(
        "--replay-buffer",
        default=None,
        metavar="PKL",
        help="with --resume: the replay buffer to continue with (only a file named here is loaded)",
    )
    p.add_argument("-P", "--progress", dest="progress", action="store_true", default=None, help="show a progress bar")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    p.add_argument("--device", default="cpu")
    opt = p.add_argument_group("hyperparameter search (rl_zoo3's flags; Optuna)")
    opt.add_argument("-optimize", "--optimize-hyperparameters", action="store_true", help="run an Optuna study")
    opt.add_argument("--n-trials", type=int, default=10, help="trials for this worker (default: 10)")
    opt.add_argument("--max-total-trials", type=int, default=None, help="stop the study at this many trials in all")
    opt.add_argument("--n-jobs", type=int, default=1, help="parallel trials in this worker (default: 1)")
    opt.add_argument("--sampler", default="tpe", help="tpe, random or auto (default: tpe)")
    opt.add_argument("--pruner", default="median", help="median, halving or none (default: median)")
    opt.add_argument("--n-startup-trials", type=int, default=5, help="random trials before TPE (default: 5)")
    opt.add_argument("--n-evaluations", type=int, default=4, help="evaluations per trial (default: 4)")
    opt.add_argument(
        "--storage",
        default=None,
        help="database URL (postgresql://user:password@host/db) that workers share, or a *.log journal file "
        "(default: an sqlite file in the optimization folder)",
    )
    opt.add_argument("--study-name", default=None, help="default: {algo}-{env}")
    opt.add_argument("--optimization-log-path", default=None, help="default: {log-folder}/{algo}/{env}_optimize")
    opt.add_argument("--no-optim-plots", action="store_true", help="skip Optuna's plots")
    p.add_argument("-v", "--verbose", type=int, default=1)
    return p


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


def build_evaluate_parser() -> argparse.ArgumentParser:
    """``evaluate.py``'s subcommands and flags."""
    parser = argparse.ArgumentParser(
        prog="evaluate.py", description=EVALUATE_USAGE, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    paper = sub.add_parser("paper", help="the nine scenarios of Sec. V beside the paper's figures")
    paper.add_argument("--json", metavar="PATH", help="write one record per scenario to PATH")
    paper.add_argument("--out", default="figures", help="folder for the PNG figures (default: figures)")
    paper.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    paper.set_defaults(command_name="run_paper")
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
        help="also fly these non-learned methods beside the paper's law (inversion): a law with a zero residual, "
        f"the options {', '.join(SATURATION_OPTIONS)} or options joined by '+' in that order "
        "(anti_windup+allocation, ...); incremental[+LAW], the incremental expert; compensated+NAME, NAME through "
        "the actuators' lag compensation (the benchmark's rows: evaluate.py benchmark --help)",
    )
    suite.add_argument(
        "--incremental",
        action="store_true",
        help="also fly agents.IncrementalExpert (INDI-style mismatch canceller; the first agent's "
        "residual settings if given)",
    )
    suite.add_argument(
        "--nominal-draws",
        type=int,
        default=1,
        help="fly the nominal scenario on the first N draws' turbulence and noise, its error pooled (default: 1; "
        "the benchmark's protocol v5 flies 10)",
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
    suite.set_defaults(command_name="run_suite")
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
    seeds.set_defaults(command_name="run_seeds")
    enjoy = sub.add_parser("enjoy", help="fly a saved agent beside its base law (rl_zoo3's enjoy)")
    enjoy.add_argument("--agent", metavar="ZIP", help="SB3 model zip (load only files you trust)")
    zoo = enjoy.add_argument_group("rl_zoo3's way to name the zip (instead of --agent)")
    zoo.add_argument("--algo", help="the run's algorithm")
    zoo.add_argument("--env", help="the run's env id")
    zoo.add_argument("-f", "--folder", default="logs", help="the log folder (default: logs)")
    zoo.add_argument("--exp-id", type=int, default=0, help="the run's number N of {env}_{N} (default 0: the latest)")
    zoo.add_argument("--load-best", action="store_true", help="its best_model.zip")
    zoo.add_argument("--load-checkpoint", type=int, metavar="STEPS", help="its rl_model_{STEPS}_steps.zip")
    zoo.add_argument("--load-last-checkpoint", action="store_true", help="its last rl_model_*_steps.zip")
    enjoy.add_argument("--episodes", type=int, default=3, help="held-out draws (default: 3)")
    enjoy.add_argument("--seed", type=int, default=TEST_SEED, help=f"first held-out seed (default: {TEST_SEED})")
    enjoy.add_argument("--video", metavar="DIR", help="write an animated GIF of each episode into DIR")
    enjoy.add_argument(
        "--frame-interval",
        type=float,
        default=0.1,
        help="seconds of flight between video frames, played in real time (default: 0.1)",
    )
    enjoy.set_defaults(command_name="run_enjoy")
    bench = sub.add_parser("benchmark", help="the benchmark's protocol: every method on every cell, one score")
    bench.add_argument("--agent", nargs="+", metavar="ZIP", help="SB3 model zip(s); loads only these paths")
    bench.add_argument("--name", nargs="+", metavar="NAME", help="row names, one per --agent (default: file stems)")
    bench.add_argument(
        "--baseline",
        nargs="+",
        metavar="NAME",
        help=f"more non-learned rows: a law or incremental[+LAW], behind compensated+ and then filtered+ if wanted "
        f"({len(NON_LEARNED)} names, such as {NON_LEARNED[-1]}; an unknown name lists them)",
    )
    bench.add_argument("--tasks", nargs="+", metavar="TASK", help="the protocol's tasks to fly (default: all)")
    bench.add_argument(
        "--conditions", nargs="+", metavar="NAME", help="only these conditions (development; default: all)"
    )
    bench.add_argument(
        "--protocol", default=LATEST_PROTOCOL, help=f"the protocol's version (default: {LATEST_PROTOCOL})"
    )
    bench.add_argument("--episodes", type=int, default=None, help="draws a cell (default: the protocol's, 100)")
    bench.add_argument("--seed", type=int, default=None, help="the first draw's seed (default: the protocol's)")
    bench.add_argument("--quick", action="store_true", help="10 draws a cell and a lighter bootstrap (development)")
    bench.add_argument("--no-ceiling", action="store_true", help="leave out the offset-free MPC's rows")
    bench.add_argument(
        "--ceiling-cached",
        action="store_true",
        help="the offset-free MPC's rows only on the cells its cache holds (--quick does this too)",
    )
    bench.add_argument(
        "--ceiling-from",
        metavar="JSON",
        help="take the offset-free MPC's rows from an earlier --json record of the same draws (about 5 core-hours "
        "to fly), the cells it lacks from the cache",
    )
    bench.add_argument(
        "--agents-from",
        metavar="JSON",
        help="keep the agents of an earlier --json record of the same draws and code (those not given with "
        "--agent), with their rows: a board takes one more agent without flying the others again",
    )
    bench.add_argument("--workers", type=int, default=2, help="processes for the non-learned rows and the MPC")
    bench.add_argument(
        "--cache", default=str(CACHE), help=f"folder of the cached non-learned and ceiling rows (default: {CACHE})"
    )
    bench.add_argument("--no-cache", action="store_true", help="fly every row afresh and cache nothing")
    bench.add_argument("--json", metavar="PATH", help="write the results record (the scorecards) to PATH")
    bench.add_argument("--md", metavar="PATH", help="write the leaderboard's tables to PATH")
    bench.add_argument("--plot", metavar="PNG", help="write the performance profiles to PNG (and *_compute.png)")
    bench.add_argument("--no-progress", action="store_true", help="no progress bar")
    bench.set_defaults(command_name="run_benchmark")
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
    jumps.set_defaults(command_name="run_jumps")
    return parser


def _quiet_stdout() -> None:
    """After a closed pipe: send what is left for stdout to the null device, so that Python's final flush
    does not fail again."""
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, sys.stdout.fileno())


def train_main(argv=None) -> int:
    """``train.py``: train (or, with ``-optimize``, search hyperparameters) and return the exit code."""
    args = build_train_parser().parse_args(argv)
    try:
        if args.algo == GATED_ALGO:  # a composite: DAgger and selection, no RL (agents.gated)
            if args.optimize_hyperparameters:
                raise CLIError("--algo gated has no hyperparameter search; its recipe's keys are agents.gated's")
            from .gated import train

            return train(args)
        from .experiment import ExperimentManager  # Stable-Baselines3 and torch: the train extra

        manager = ExperimentManager(args)
        return manager.hyperparameters_optimization() if args.optimize_hyperparameters else manager.train()
    except CLIError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        _quiet_stdout()
        return 0
    except KeyboardInterrupt:  # before training started (training itself saves and returns)
        print("train.py: interrupted before training started; nothing was saved", file=sys.stderr)
        return 130


def evaluate_main(argv=None) -> int:
    """``evaluate.py``: run one subcommand and return the exit code."""
    from . import evaluation

    args = build_evaluate_parser().parse_args(argv)
    try:
        return getattr(evaluation, args.command_name)(args)
    except CLIError as exc:
        print(f"evaluate.py: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        _quiet_stdout()
        return 0
    except KeyboardInterrupt:
        print("evaluate.py: interrupted; the results not yet written are lost", file=sys.stderr)
        return 130
