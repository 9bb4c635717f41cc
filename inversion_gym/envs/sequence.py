"""Maneuver sequences: the command selector of the paper's Fig. 1 in the env.

A sequence is a list of phases; from its ``start`` each phase flies one outer loop (a task) toward its
terminal values by Eq. (40) (the roll-rate profile for p*). At a switch the new loop's reference starts at
rest from the outputs of that moment (for the p task from the present roll-rate command p_c), and its
integrators are chosen so that the rate command y_c does not jump (the bumpless transfer of
``InversionController.switch``: y_c is affine in them). A phase's terminal bank is an attitude: of the
angles equal to it modulo 360 deg, the one nearest the bank at the switch, plus ``rolls`` full turns; alpha,
theta, beta and p* are absolute. The first phase starts at t = 0 from trim, as a single-task episode does.
A switch into a loop that is singular at the present state (the (phi, theta, beta) law near 90 deg of bank,
the set M2) ends the episode as a departure of that name.

The switch runs between agent steps on the kernel's rows (``switch_row``), then ``kernel.resample_rows``
evaluates the new loop at the same sample, so that the observation and the next control step see it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np

from ..inversion import GAINS, OUTPUT_INDEX, TASKS, task_index
from ..law import bumpless_integrators
from ..reference import ROLL_RATE, RV, Reference
from ..saturation import SAT
from ..validation import choice, integer, number, numbers
from .kernel import TIERED
from .layout import NTASK, C, G, S

__all__ = ["Phase", "SequenceSpec", "draw_phases", "phase_reference", "switch_row", "sequence_features"]

#: Grid tolerance of a phase's start against the agent steps, s.
_ON_GRID = 1e-9


#: The random sequences' envelope per task (deg, deg/s for p*, 1/s; ``rolls``: whole turns added to a
#: roll's bank). Roll phases end within 60 deg of level, so that a pull-up after them starts clear of M2.
SEQUENCE_ENVELOPES: dict[str, dict[str, tuple[float, float]]] = {
    "phi_alpha_beta": {"phi": (-60.0, 60.0), "alpha": (0.0, 10.0), "beta": (-3.0, 3.0), "lambda_c": (1.0, 1.5)},
    "phi_theta_beta": {"phi": (-60.0, 60.0), "theta": (-20.0, 40.0), "beta": (-3.0, 3.0), "lambda_c": (1.5, 3.0)},
    "p_alpha_beta": {"p": (-150.0, 150.0), "alpha": (0.0, 15.0), "beta": (-3.0, 3.0), "lambda_c": (1.5, 3.0)},
}
#: Whole turns a random roll phase adds (inclusive, drawn uniformly).
SEQUENCE_ROLLS = (-1, 1)


@dataclasses.dataclass(frozen=True)
class Phase:
    """One phase: ``task`` (a TASKS name), ``terminal`` (deg; deg/s for p*; the bank as an attitude, see
    the module docstring), ``lambda_c`` (1/s), ``start`` (s) and ``rolls`` (whole turns added to the bank;
    the bank-tracking tasks only)."""

    task: str
    terminal: tuple[float, float, float]
    lambda_c: float
    start: float = 0.0
    rolls: int = 0

    def __post_init__(self) -> None:
        choice("phase task", self.task, TASKS)
        object.__setattr__(
            self, "terminal", numbers("phase terminal", self.terminal, 3, "three outputs", low=-1080.0, high=1080.0)
        )
        object.__setattr__(self, "lambda_c", number("phase lambda_c", self.lambda_c, low=0.0, low_open=True, high=100))
        object.__setattr__(self, "start", number("phase start", self.start, low=0.0, high=1e5))
        object.__setattr__(self, "rolls", integer("phase rolls", self.rolls, low=-3, high=3))
        if self.rolls and self.task == "p_alpha_beta":
            raise ValueError("phase rolls: the p_alpha_beta task tracks no bank, so it takes rolls = 0")

    @classmethod
    def parse(cls, value) -> Phase:
        if isinstance(value, Phase):
            return value
        if isinstance(value, Mapping):
            keys = ["task", "terminal", "lambda_c", "start", "rolls"]
            unknown = sorted(set(value) - set(keys))
            if unknown:
                raise ValueError(f"unknown phase key(s) {unknown}; valid keys are {keys}")
            missing = [k for k in keys[:3] if k not in value]
            if missing:
                raise ValueError(f"phase {dict(value)!r} lacks {missing}")
            return cls(**value)
        raise ValueError(
            f"a phase must be a Phase or a mapping (task, terminal, lambda_c, start, rolls), got {value!r}"
        )


@dataclasses.dataclass(frozen=True)
class SequenceSpec:
    """What sequences an env flies: the fixed ``phases``, or (``phases`` None) ``n_phases`` phases drawn per
    episode: phase k flies ``tasks[k % len(tasks)]`` (by default a roll, a pull-up, a roll-rate hold) with its
    terminal values, lambda_c and (roll phases) whole turns drawn uniformly from ``SEQUENCE_ENVELOPES`` and
    ``SEQUENCE_ROLLS``, started at k * duration / n_phases (rounded down to the agent's step)."""

    phases: tuple[Phase, ...] | None = None
    n_phases: int = 3
    tasks: tuple[str, ...] = TASKS

    def __post_init__(self) -> None:
        if self.phases is not None:
            if isinstance(self.phases, (str, bytes, Mapping)) or not isinstance(self.phases, Sequence):
                raise ValueError(f"sequence phases must be a list of phases, got {self.phases!r}")
            phases = tuple(Phase.parse(p) for p in self.phases)
            if not phases:
                raise ValueError("sequence phases must hold at least one phase")
            object.__setattr__(self, "phases", phases)
        object.__setattr__(self, "n_phases", integer("sequence n_phases", self.n_phases, low=1, high=100))
        try:
            tasks = () if isinstance(self.tasks, (str, bytes)) else tuple(self.tasks)
        except TypeError:
            tasks = ()
        if not tasks:
            raise ValueError(f"sequence tasks must be a non-empty list of tasks, got {self.tasks!r}")
        object.__setattr__(self, "tasks", tuple(choice("sequence task", t, TASKS) for t in tasks))

    @classmethod
    def parse(cls, value) -> SequenceSpec | None:
        """None; ``"random"`` (three phases drawn per episode); an integer (that many); a list of phases
        (fixed); a mapping of the fields; or a SequenceSpec."""
        if value is None or isinstance(value, SequenceSpec):
            return value
        if isinstance(value, str):
            if value != "random":
                raise ValueError(f"sequence must be None, 'random', a phase count, phases or a mapping, got {value!r}")
            return cls()
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            return cls(n_phases=int(value))
        if isinstance(value, Mapping):
            unknown = sorted(set(value) - {"phases", "n_phases", "tasks"})
            if unknown:
                raise ValueError(f"unknown sequence key(s) {unknown}; valid keys are ['phases', 'n_phases', 'tasks']")
            return cls(**value)
        return cls(phases=value)

    def checked(self, phases: tuple[Phase, ...], duration: float, step: float) -> tuple[Phase, ...]:
        """The phases if they start at 0, in increasing order, within the episode and on the agent's steps."""
        if phases[0].start != 0.0:
            raise ValueError(f"a sequence's first phase must start at 0, got {phases[0].start}")
        for k, (a, b) in enumerate(zip(phases[:-1], phases[1:], strict=True)):
            if not b.start > a.start:
                raise ValueError(f"sequence phase {k + 1} starts at {b.start}, not after phase {k} ({a.start})")
        for k, p in enumerate(phases):
            steps = p.start / step
            if abs(steps - round(steps)) > _ON_GRID / step or p.start >= duration:
                raise ValueError(
                    f"sequence phase {k} starts at {p.start} s: a start must be a multiple of the agent's step "
                    f"({step:g} s) before the episode's end ({duration:g} s)"
                )
        return phases


def draw_phases(spec: SequenceSpec, rng: np.random.Generator, duration: float, step: float) -> tuple[Phase, ...]:
    """A random sequence of ``spec.n_phases`` phases (see ``SequenceSpec``)."""
    phases = []
    for k in range(spec.n_phases):
        task = spec.tasks[k % len(spec.tasks)]
        env = SEQUENCE_ENVELOPES[task]
        keys = [key for key in env if key != "lambda_c"]
        terminal = tuple(float(rng.uniform(*env[key])) for key in keys)
        lambda_c = float(rng.uniform(*env["lambda_c"]))
        rolls = int(rng.integers(SEQUENCE_ROLLS[0], SEQUENCE_ROLLS[1] + 1)) if task == "phi_alpha_beta" else 0
        start = math.floor(k * duration / spec.n_phases / step + 1e-9) * step
        phases.append(Phase(task, terminal, lambda_c, start, rolls))
    return tuple(phases)


def nearest_bank(bank_deg: float, present: float) -> float:
    """Of the angles equal to ``bank_deg`` modulo 360 deg, the one nearest ``present`` (rad); in rad."""
    target = math.radians(bank_deg)
    return target + 2.0 * math.pi * round((present - target) / (2.0 * math.pi))


def phase_reference(phase: Phase, outputs, rate_command_p: float, t0: float) -> Reference:
    """The phase's reference from rest at the present ``outputs`` (the new task's, rad; the p task's first
    from ``rate_command_p``), started at ``t0``."""
    initial = np.asarray(outputs, dtype=float).copy()
    terminal = [math.radians(v) for v in phase.terminal]
    if phase.task == "p_alpha_beta":
        initial[0] = rate_command_p
        return Reference(tuple(initial), tuple(terminal), phase.lambda_c, t0=t0, roll_rate=ROLL_RATE)
    terminal[0] = nearest_bank(phase.terminal[0], initial[0]) + 2.0 * math.pi * phase.rolls
    return Reference(tuple(initial), tuple(terminal), phase.lambda_c, t0=t0)


def first_reference(phase: Phase, alpha0: float) -> Reference:
    """The first phase's reference: from rest at trim at t = 0 (as a single-task episode's)."""
    outputs = np.zeros(3)
    if phase.task != "phi_theta_beta":
        outputs[1] = alpha0
    return phase_reference(phase, outputs, 0.0, 0.0)


def switch_row(s: np.ndarray, c: np.ndarray, g: np.ndarray, phase: Phase, half: float) -> None:
    """Switch one env's row to ``phase`` at its present sample, bumpless (see the module docstring).
    ``half`` is half an RK4 substep (s): the reference's phase advance per half substep is stored in c."""
    task = task_index(phase.task)
    sensed = g[G.sensor_noise] > 0.0
    x = s[S["measured"]] if sensed else s[S["x"]]  # the selector and the law see the sensors
    x = np.ascontiguousarray(x, dtype=np.float64)
    yc_old = s[S["yc"]].copy()
    governed = g[G["saturation"]][SAT.governor] > 0.0
    t0 = float(s[S.tau]) if governed else float(s[S.t])  # the law's reference runs on tau under the governor
    ref = phase_reference(phase, x[OUTPUT_INDEX[task]], float(yc_old[0]), t0)
    packed = ref.packed
    c[C["reference"]] = packed
    TIERED["reference_phase"](packed, half, c[C["half_step"]])
    s[S["phase"]] = (1.0, 1.0, 0.0, 1.0)  # tau = 0 of the new filters: the commanded maneuver starts now
    commanded = np.empty(RV.size)
    TIERED["reference_from_phase"](packed, 1.0, 1.0, 0.0, 1.0, commanded)
    s[S["ref"]] = commanded
    s[S.task] = task
    xi = bumpless_row_integrators(s, c, g, task, x, yc_old)
    s[S["xi"]] = np.zeros(4) if xi is None else xi


def bumpless_row_integrators(s, c, g, task: int, x, yc_old) -> np.ndarray | None:
    """The integrators xi of loop ``task`` for which the law at the row's present sample (``law_at_sample``,
    with the row's reference, governor and options; the law's reference written into the row) gives the
    rate command ``yc_old`` (``law.bumpless_integrators``); None where there is no bumpless choice (the
    new loop is singular there, or its y_c does not depend on them)."""
    gains = np.ascontiguousarray(g[G["gains"]].reshape(NTASK, GAINS.size)[task])
    design, refp = np.ascontiguousarray(c[C["design"]]), np.ascontiguousarray(c[C["reference"]])
    sat = np.ascontiguousarray(g[G["saturation"]])
    commanded, surfaces = s[S["ref"]].copy(), s[S["applied"]].copy()
    law_ref, u, yc, ycd, xid, fd = (np.empty(n) for n in (RV.size, 3, 3, 3, 4, 7))
    now, tau, kappa, elevator_out = float(s[S.t]), float(s[S.tau]), float(s[S.kappa]), bool(s[S.elevator_out] > 0.0)
    sphi, cphi, sth, cth = TIERED["trig"](x)

    def rate_command(xi) -> np.ndarray | None:
        status = TIERED["law_at_sample"](
            task,
            x,
            xi,
            commanded,
            refp,
            now,
            tau,
            kappa,
            True,
            design,
            gains,
            sat,
            elevator_out,
            surfaces,
            sphi,
            cphi,
            sth,
            cth,
            law_ref,
            u,
            yc,
            ycd,
            xid,
            fd,
        )[0]
        return yc.copy() if status == 0 else None

    try:
        xi = bumpless_integrators(task, rate_command, yc_old)
    except np.linalg.LinAlgError:  # y_c does not depend on the integrators here: no bumpless choice
        xi = None
    s[S["law_ref"]] = law_ref
    return xi


def next_switch(phases: tuple[Phase, ...], k: int, duration: float) -> float:
    """When phase ``k`` hands over: the next phase's start, or the episode's end after the last phase."""
    return phases[k + 1].start if k + 1 < len(phases) else duration


def sequence_features(tasks: np.ndarray, t: np.ndarray, next_at: np.ndarray, duration: float) -> np.ndarray:
    """The observation's sequence entries of N envs, (N, 4): the active task one-hot (TASKS order), then the
    time to the next switch over the duration (to the episode's end after the last switch)."""
    out = np.zeros((len(tasks), NTASK + 1))
    out[np.arange(len(tasks)), tasks] = 1.0
    out[:, NTASK] = (next_at - t) / duration
    return out
