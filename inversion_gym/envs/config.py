"""Configuration of the maneuver environments and the drawing of episodes.

``EnvConfig`` validates every env argument once, with one-line errors naming the culprit and the valid
choices. ``draw_episode`` turns a config, a random generator and ``reset`` options into the aircraft
flown, the controller's design model and the reference.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from ..aircraft import CONDITIONS, UNCERTAIN_DERIVATIVES, AircraftParams, load_condition
from ..dynamics import SURFACES
from ..inversion import TASKS
from ..reference import ROLL_RATE, Reference
from ..saturation import Saturation
from ..scenarios import CASE_CONDITIONS, CASES, paper_reference
from ..sensors import SensorNoise
from ..turbulence import Turbulence
from ..validation import choice, flag, integer, number, numbers
from .layout import NTASK, OBS_COMMAND_SIZE, OBS_DIM, OBS_MISMATCH_SIZE
from .sequence import Phase, SequenceSpec, draw_phases, first_reference

#: The sequence entries of the observation: the active task one-hot, the time to the next switch.
SEQUENCE_OBS = NTASK + 1
#: Every width an env's observation can have: 36, plus 3 with the mismatch, 13 with the command, and the
#: sequence's entries.
OBS_WIDTHS = tuple(
    sorted(
        OBS_DIM + OBS_MISMATCH_SIZE * m + OBS_COMMAND_SIZE * c + SEQUENCE_OBS * q
        for m in (0, 1)
        for c in (0, 1)
        for q in (0, 1)
    )
)

__all__ = [
    "ACTION_MODES",
    "ACTUATORS",
    "FAULT_TYPES",
    "RESET_OPTIONS",
    "UNCERTAINTIES",
    "DEFAULT_ENVELOPES",
    "EnvConfig",
    "Fault",
    "Episode",
    "draw_episode",
    "OBS_WIDTHS",
]

UNCERTAINTIES = ("none", "paper", "uniform")
ACTION_MODES = ("residual", "direct")
ACTUATORS = ("ideal", "realistic")
FAULT_TYPES = ("stuck", "loss_of_effectiveness", "floating")
RESET_OPTIONS = ("scenario", "plant_params", "design_params", "reference", "fault", "sequence")

#: Random-maneuver envelope per task: terminal values (deg, or deg/s for p*) and lambda_c (1/s) ranges.
DEFAULT_ENVELOPES: dict[str, dict[str, tuple[float, float]]] = {
    "phi_alpha_beta": {"phi": (-360.0, 360.0), "alpha": (0.0, 10.0), "beta": (-3.0, 3.0), "lambda_c": (1.0, 3.0)},
    "phi_theta_beta": {"phi": (-60.0, 60.0), "theta": (-20.0, 40.0), "beta": (-3.0, 3.0), "lambda_c": (1.5, 3.0)},
    "p_alpha_beta": {"p": (-150.0, 150.0), "alpha": (0.0, 15.0), "beta": (-3.0, 3.0), "lambda_c": (1.5, 3.0)},
}


#: The range an envelope entry may take (deg, deg/s for p, 1/s for lambda_c): what a maneuver could mean
#: (three full rolls, pitch short of the Euler singularity at 90 deg); beyond, output stays finite.
ENVELOPE_BOUNDS = {
    "phi": (-1080.0, 1080.0),
    "theta": (-85.0, 85.0),
    "alpha": (-90.0, 90.0),
    "beta": (-90.0, 90.0),
    "p": (-1000.0, 1000.0),
    "lambda_c": (0.0, 100.0),
}
#: Physical ranges of the numeric arguments (closed unless the low end is marked open): every accepted
#: configuration gives finite output.
BOUNDS = {
    "residual_scale_deg": {"low": 0.0, "high": 90.0},
    "incremental_deg": {"low": 0.0, "low_open": True, "high": 90.0},
    "position_limits_deg": {"low": 0.0, "low_open": True, "high": 90.0},
    "rate_limits_deg_s": {"low": 0.0, "low_open": True, "high": 2000.0},
    "actuator_tau": {"low": 0.0, "low_open": True, "high": 10.0},
    "control_dt": {"low": 1e-5, "high": 1.0},
    "duration": {"low": 0.0, "low_open": True, "high": 1e5},
    "reward_error_scale_deg": {"low": 1e-6, "high": 1e6},
    "reward_rate_scale_deg_s": {"low": 1e-6, "high": 1e6},
    "residual_penalty": {"low": 0.0, "high": 1e6},
    "departure_penalty": {"low": 0.0, "high": 1e6},
    "alpha_limit_deg": {"low": 0.0, "low_open": True, "high": 90.0},
    "beta_limit_deg": {"low": 0.0, "low_open": True, "high": 90.0},
}
INTEGER_BOUNDS = {"delay_steps": (0, 100), "substeps": (1, 1000), "action_repeat": (1, 10_000)}
#: A fault's time (s) and values: a stuck surface's deflection (rad), a floating surface's trail ratio.
FAULT_BOUNDS = {"time": 1e6, "stuck": math.pi / 2, "floating": 10.0}


def _triplet(name: str, value, what: str = "aileron, rudder, elevator"):
    return numbers(name, value, 3, what, **BOUNDS[name])


def _agent(default):
    """A field that is part of the agent's interface (what its policy sees and commands): an agent's
    zip carries it, and the suite flies an agent with its own."""
    return dataclasses.field(default=default, metadata={"agent": True})


@dataclasses.dataclass(frozen=True)
class Fault:
    """A control-surface fault injected at time ``time`` (s).

    * ``"stuck"``: the surface stays at ``value`` (rad) or, if ``value`` is None, where it was when the
      fault struck;
    * ``"loss_of_effectiveness"``: the surface's column of B is scaled by ``value`` in [0, 1];
    * ``"floating"``: the surface carries no hinge moment and trails with the local flow: its command is
      ignored and its deflection follows ``value`` x (local flow angle) through the actuator lag, with
      the flow angle dalpha for the elevator, beta for the rudder and 0 for the ailerons (the two sides
      trail oppositely); ``value`` defaults to -1.
    """

    type: str
    surface: str
    time: float = 0.0
    value: float | None = None

    def __post_init__(self) -> None:
        choice("fault type", self.type, FAULT_TYPES)
        choice("fault surface", self.surface, SURFACES)
        object.__setattr__(self, "time", number("fault time", self.time, low=0.0, high=FAULT_BOUNDS["time"]))
        if self.type == "loss_of_effectiveness":
            if self.value is None:
                raise ValueError("loss_of_effectiveness needs a value in [0, 1], got None")
            object.__setattr__(self, "value", number("loss_of_effectiveness value", self.value, low=0.0, high=1.0))
        elif self.value is not None:
            bound = FAULT_BOUNDS[self.type]
            object.__setattr__(self, "value", number(f"{self.type} value", self.value, low=-bound, high=bound))

    @classmethod
    def parse(cls, spec) -> Fault:
        """From a Fault, a mapping, or a string ``type:surface[:time[:value]]``."""
        if isinstance(spec, Fault):
            return spec
        if isinstance(spec, Mapping):
            unknown = sorted(set(spec) - {"type", "surface", "time", "value"})
            if unknown:
                raise ValueError(f"unknown fault key(s) {unknown}; valid keys are ['type', 'surface', 'time', 'value']")
            missing = [k for k in ("type", "surface") if k not in spec]
            if missing:
                raise ValueError(f"fault mapping {dict(spec)!r} lacks {missing}")
            return cls(**spec)
        if isinstance(spec, str):
            parts = spec.split(":")
            if not 2 <= len(parts) <= 4:
                raise ValueError(f"fault {spec!r} must read type:surface[:time[:value]]")
            try:
                nums = [float(p) for p in parts[2:]]
            except ValueError:
                raise ValueError(f"fault {spec!r}: time and value must be numbers") from None
            return cls(parts[0], parts[1], *nums)
        raise ValueError(f"fault must be a Fault, a mapping or a 'type:surface[:time[:value]]' string, got {spec!r}")


def episode_samples(duration: float, control_dt: float) -> int:
    """The control samples of a whole episode: the first count whose time reaches ``duration`` (to 1e-9 of a
    sample). The env counts samples and compares counts, so that an episode of a million samples ends on its
    last one (a sum of dt would drift past it)."""
    return int(math.ceil(duration / control_dt - 1e-9))


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """All arguments of the maneuver envs (see ``ManeuverEnv``'s card for their meaning)."""

    task: str = "phi_alpha_beta"
    uncertainty: str = "none"
    spread: float = 0.3
    nominal_fraction: float = 0.0
    uncertain_derivatives: tuple[str, ...] = UNCERTAIN_DERIVATIVES
    design_condition: str = "I"
    action_mode: str = _agent("residual")
    residual_scale_deg: tuple[float, float, float] = _agent((4.0, 4.0, 4.0))
    residual_gate_deg_s2: tuple[float, float] | None = _agent(None)
    incremental_deg: tuple[float, float, float] | None = _agent(None)
    incremental_hold: bool = _agent(False)
    lag_compensation: float | None = _agent(None)
    attitude_filter_s: float | None = _agent(None)
    actuators: str = "ideal"
    clip_command: bool = _agent(False)
    clip_inversion: bool = _agent(False)
    observe_mismatch: bool = _agent(False)
    observe_command: bool = _agent(False)
    position_limits_deg: tuple[float, float, float] = _agent((21.5, 30.0, 25.0))
    rate_limits_deg_s: tuple[float, float, float] = _agent((80.0, 120.0, 60.0))
    actuator_tau: float = _agent(1.0 / 20.2)
    delay_steps: int = _agent(0)
    control_dt: float = _agent(0.005)
    substeps: int = _agent(1)
    action_repeat: int = _agent(1)
    duration: float = 8.0
    reward_error_scale_deg: float | tuple[float, float, float] = 1.0
    reward_rate_scale_deg_s: float = 5.0
    residual_penalty: float = 0.1
    departure_penalty: float = 100.0
    alpha_limit_deg: float = 35.0
    beta_limit_deg: float = 15.0
    theta_limit_deg: float = 80.0
    singular_tol: float = 1e-2
    envelope: Mapping | None = None
    fault: Fault | None = None
    saturation: Saturation | str | Mapping | None = _agent(None)
    turbulence: Turbulence | str | float | Mapping | None = None
    sensor_noise: SensorNoise | str | Mapping | None = None
    sequence: SequenceSpec | str | int | Mapping | list | None = None

    def __post_init__(self) -> None:
        choice("task", self.task, TASKS)
        choice("uncertainty", self.uncertainty, UNCERTAINTIES)
        choice("action_mode", self.action_mode, ACTION_MODES)
        choice("actuators", self.actuators, ACTUATORS)
        choice("design_condition", self.design_condition, CONDITIONS)
        object.__setattr__(self, "spread", number("spread", self.spread, low=0.0, high=1.0, high_open=True))
        object.__setattr__(
            self, "nominal_fraction", number("nominal_fraction", self.nominal_fraction, low=0.0, high=1.0)
        )
        names = self._checked_names(self.uncertain_derivatives)
        unknown = sorted(set(names) - set(UNCERTAIN_DERIVATIVES))
        if unknown:
            raise ValueError(f"uncertain_derivatives: unknown {unknown}; valid are {list(UNCERTAIN_DERIVATIVES)}")
        object.__setattr__(self, "uncertain_derivatives", names)
        for name in ("residual_scale_deg", "position_limits_deg", "rate_limits_deg_s"):
            object.__setattr__(self, name, _triplet(name, getattr(self, name)))
        object.__setattr__(self, "residual_gate_deg_s2", self._checked_gate(self.residual_gate_deg_s2))
        if self.incremental_deg is not None:
            if self.action_mode != "residual":
                raise ValueError("incremental_deg applies to action_mode='residual' only")
            object.__setattr__(self, "incremental_deg", _triplet("incremental_deg", self.incremental_deg))
        object.__setattr__(self, "incremental_hold", flag("incremental_hold", self.incremental_hold))
        if self.incremental_hold and self.incremental_deg is None:
            raise ValueError("incremental_hold applies with incremental_deg only")
        if self.lag_compensation is not None:
            if self.action_mode != "residual":
                raise ValueError("lag_compensation applies to action_mode='residual' only")
            object.__setattr__(
                self,
                "lag_compensation",
                number("lag_compensation", self.lag_compensation, low=0.0, low_open=True, high=1.0),
            )
        if self.attitude_filter_s is not None:
            object.__setattr__(
                self,
                "attitude_filter_s",
                number("attitude_filter_s", self.attitude_filter_s, low=0.0, low_open=True, high=100.0),
            )
        object.__setattr__(
            self,
            "reward_error_scale_deg",
            _triplet("reward_error_scale_deg", self.reward_error_scale_deg, what="one per tracked output"),
        )
        for name in (
            "actuator_tau",
            "control_dt",
            "duration",
            "reward_rate_scale_deg_s",
            "alpha_limit_deg",
            "beta_limit_deg",
            "residual_penalty",
            "departure_penalty",
        ):
            object.__setattr__(self, name, number(name, getattr(self, name), **BOUNDS[name]))
        open_unit = {"low": 0.0, "low_open": True, "high_open": True}
        object.__setattr__(
            self,
            "theta_limit_deg",
            number(
                "theta_limit_deg (Euler kinematics are singular at 90)", self.theta_limit_deg, high=90.0, **open_unit
            ),
        )
        object.__setattr__(self, "singular_tol", number("singular_tol", self.singular_tol, high=1.0, **open_unit))
        for name, (low, high) in INTEGER_BOUNDS.items():
            object.__setattr__(self, name, integer(name, getattr(self, name), low=low, high=high))
        step = self.control_dt * self.action_repeat
        if step > self.duration:
            raise ValueError(
                f"control_dt * action_repeat ({step:g} s, one agent step) must not exceed duration "
                f"({self.duration:g} s)"
            )
        for name in ("clip_command", "clip_inversion", "observe_mismatch", "observe_command"):
            object.__setattr__(self, name, flag(name, getattr(self, name)))
        object.__setattr__(self, "envelope", self._checked_envelope(self.envelope))
        object.__setattr__(self, "saturation", Saturation.parse(self.saturation, self.position_limits_deg))
        object.__setattr__(self, "turbulence", Turbulence.parse(self.turbulence))
        object.__setattr__(self, "sensor_noise", SensorNoise.parse(self.sensor_noise))
        spec = SequenceSpec.parse(self.sequence)
        if spec is not None and spec.phases is not None:
            spec.checked(spec.phases, self.duration, step)
        object.__setattr__(self, "sequence", spec)
        if self.fault is not None:
            object.__setattr__(self, "fault", Fault.parse(self.fault))

    def _checked_gate(self, gate) -> tuple[float, float] | None:
        if gate is None:
            return None
        if self.action_mode != "residual":
            raise ValueError("residual_gate_deg_s2 applies to action_mode='residual' only")
        try:
            low, high = (float(v) for v in gate)
        except (TypeError, ValueError):
            raise ValueError(f"residual_gate_deg_s2 must be None or two numbers (low, high), got {gate!r}") from None
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low < high):
            raise ValueError(f"residual_gate_deg_s2 must satisfy 0 <= low < high (finite), got {gate!r}")
        return (low, high)

    @staticmethod
    def _checked_names(names) -> tuple[str, ...]:
        if isinstance(names, str) or not isinstance(names, (list, tuple)):
            raise ValueError(f"uncertain_derivatives must be a list of derivative names, got {names!r}")
        if not all(isinstance(n, str) for n in names):
            raise ValueError(f"uncertain_derivatives must hold names (strings), got {list(names)!r}")
        return tuple(names)

    def _checked_envelope(self, envelope) -> dict:
        base = dict(DEFAULT_ENVELOPES[self.task])
        if envelope is None:
            return base
        if not isinstance(envelope, Mapping):
            raise ValueError(f"envelope must be a mapping of key: (low, high), got {envelope!r}")
        unknown = sorted(set(envelope) - set(base))
        if unknown:
            raise ValueError(f"envelope: unknown key(s) {unknown} for task {self.task}; valid keys are {list(base)}")
        for key, rng in envelope.items():
            low, high = ENVELOPE_BOUNDS[key]
            bounds = {"low": low, "high": high, "low_open": key == "lambda_c"}
            if isinstance(rng, (str, bytes)) or not hasattr(rng, "__len__") or len(rng) != 2:
                raise ValueError(f"envelope[{key!r}] must be two numbers (low, high), got {rng!r}")
            lo, hi = numbers(f"envelope[{key!r}]", rng, 2, "low, high", **bounds)
            if lo > hi:
                raise ValueError(f"envelope[{key!r}] must have low <= high, got {rng!r}")
            base[key] = (lo, hi)
        return base

    @classmethod
    def from_kwargs(cls, **kwargs) -> EnvConfig:
        """``EnvConfig(**kwargs)``, with an unknown argument a ValueError that names it and lists the valid
        ones (a misspelt keyword would otherwise be a TypeError)."""
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise ValueError(f"unknown env argument(s) {unknown}; valid arguments are {valid}")
        return cls(**kwargs)

    @classmethod
    def agent_fields(cls) -> tuple[str, ...]:
        """The fields of the agent's interface (see ``_agent``)."""
        return tuple(f.name for f in dataclasses.fields(cls) if f.metadata.get("agent"))

    @property
    def kernel_obs_dim(self) -> int:
        """What the kernel writes: 36, 3 more with ``observe_mismatch`` (the model mismatch appended), 13 more
        with ``observe_command`` (the commanded maneuver, last)."""
        return OBS_DIM + OBS_MISMATCH_SIZE * self.observe_mismatch + OBS_COMMAND_SIZE * self.observe_command

    @property
    def obs_dim(self) -> int:
        """``kernel_obs_dim``, and with ``sequence`` 4 more (the active task one-hot, the time to the next
        switch)."""
        return self.kernel_obs_dim + (SEQUENCE_OBS if self.sequence is not None else 0)

    @property
    def steps_per_episode(self) -> int:
        """Agent steps of an episode that runs to its end: its control samples (``episode_samples``) in
        steps of ``action_repeat``."""
        return -(-episode_samples(self.duration, self.control_dt) // self.action_repeat)


@dataclasses.dataclass(frozen=True)
class Episode:
    plant: AircraftParams
    design: AircraftParams
    reference: Reference
    scenario: str | None
    fault: Fault | None
    noise_key: int | None = None
    phases: tuple[Phase, ...] | None = None


#: The largest magnitude a reset option's aircraft parameter may have (the conditions' largest is 684.4,
#: l_betaalpha); trim angles within +-90 deg.
PARAM_BOUND = 1e4


def _bounded_params(name: str, params: AircraftParams) -> AircraftParams:
    for field, value in params.as_dict().items():
        high = math.pi / 2 if field in ("alpha0", "theta0") else PARAM_BOUND
        number(f"reset option {name}.{field}", value, low=-high, high=high)
    return params


def _bounded_reference(ref: Reference) -> Reference:
    """A reset option's reference within what an envelope could draw (see ENVELOPE_BOUNDS)."""
    largest = math.radians(max(abs(v) for v in (*ENVELOPE_BOUNDS["phi"], *ENVELOPE_BOUNDS["p"])))
    for field in ("initial", "terminal"):
        numbers(f"reset option reference.{field}", getattr(ref, field), 3, "three outputs", low=-largest, high=largest)
    number("reset option reference.lambda_c", ref.lambda_c, low=0.0, low_open=True, high=ENVELOPE_BOUNDS["lambda_c"][1])
    number("reset option reference.roll_rate", ref.roll_rate, low=0.0, high=ENVELOPE_BOUNDS["lambda_c"][1])
    number("reset option reference.t0", ref.t0, low=-BOUNDS["duration"]["high"], high=BOUNDS["duration"]["high"])
    return ref


def _params_option(name: str, value) -> AircraftParams:
    return _bounded_params(name, _params_value(name, value))


def _params_value(name: str, value) -> AircraftParams:
    if isinstance(value, AircraftParams):
        return value
    if isinstance(value, str):
        return load_condition(value)
    if isinstance(value, Mapping):
        return AircraftParams.from_mapping(value)
    raise ValueError(f"reset option {name} must be an AircraftParams, a condition name or a mapping, got {value!r}")


def random_reference(cfg: EnvConfig, rng: np.random.Generator, alpha0: float) -> Reference:
    """A maneuver from the envelope: filters from rest at trim to uniformly drawn terminal values."""
    env = cfg.envelope
    d = math.radians
    lam = rng.uniform(*env["lambda_c"])
    if cfg.task == "phi_alpha_beta":
        terminal = (d(rng.uniform(*env["phi"])), d(rng.uniform(*env["alpha"])), d(rng.uniform(*env["beta"])))
        return Reference((0.0, alpha0, 0.0), terminal, lam)
    if cfg.task == "phi_theta_beta":
        terminal = (d(rng.uniform(*env["phi"])), d(rng.uniform(*env["theta"])), d(rng.uniform(*env["beta"])))
        return Reference((0.0, 0.0, 0.0), terminal, lam)
    terminal = (d(rng.uniform(*env["p"])), d(rng.uniform(*env["alpha"])), d(rng.uniform(*env["beta"])))
    return Reference((0.0, alpha0, 0.0), terminal, lam, roll_rate=ROLL_RATE)


def draw_episode(cfg: EnvConfig, rng: np.random.Generator, options: Mapping | None) -> Episode:
    """The aircraft, design model and reference of one episode.

    Without options: the design model is ``design_condition``'s; the aircraft is the same condition
    (``"none"``), the other condition (``"paper"``) or the same one with the uncertain derivatives scaled
    by U[1-spread, 1+spread] (``"uniform"``); the reference is a random maneuver. Options:
    ``scenario`` (a Sec. V case: its aircraft, design and the paper's reference), ``plant_params``,
    ``design_params`` (AircraftParams, condition name or mapping), ``reference`` (a Reference) and
    ``fault`` (a Fault, mapping or string; overrides the config's).
    """
    options = dict(options or {})
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; valid options are {list(RESET_OPTIONS)}")
    scenario = options.get("scenario")
    if scenario is not None:
        choice("scenario", scenario, CASES)
        plant_name, design_name = CASE_CONDITIONS[scenario]
        plant = load_condition(plant_name)
        design = load_condition(design_name).design_model()
        reference = paper_reference(cfg.task)
    else:
        base = load_condition(cfg.design_condition)
        design = base.design_model()
        if cfg.uncertainty == "none":
            plant = base
        elif cfg.uncertainty == "paper":
            plant = load_condition("II" if cfg.design_condition == "I" else "I")
        else:  # one uniform draw decides a nominal episode, then the factors are drawn as always
            nominal = cfg.nominal_fraction > 0 and rng.uniform() < cfg.nominal_fraction
            plant = base.perturbed(rng, cfg.spread, cfg.uncertain_derivatives)
            plant = base if nominal else plant
        reference = None
    if "plant_params" in options:
        plant = _params_option("plant_params", options["plant_params"])
    if "design_params" in options:
        design = _params_option("design_params", options["design_params"])
    if "reference" in options:
        reference = options["reference"]
        if not isinstance(reference, Reference):
            raise ValueError(f"reset option reference must be a Reference, got {type(reference).__name__}")
        _bounded_reference(reference)
        if (cfg.task == "p_alpha_beta") != (reference.roll_rate > 0):
            raise ValueError(
                f"reset option reference: task {cfg.task} "
                f"{'needs' if cfg.task == 'p_alpha_beta' else 'takes no'} roll_rate"
            )
    phases = _episode_phases(cfg, rng, options, reference is not None or scenario is not None)
    if phases is not None:
        reference = first_reference(phases[0], plant.alpha0)
    if reference is None:
        reference = random_reference(cfg, rng, plant.alpha0)
    fault = Fault.parse(options["fault"]) if options.get("fault") is not None else cfg.fault
    noisy = cfg.turbulence is not None or cfg.sensor_noise is not None
    key = int(rng.integers(0, 2**63)) if noisy else None  # drawn last: the rest is as without disturbances
    return Episode(plant, design, reference, scenario, fault, key, phases)


def _episode_phases(cfg: EnvConfig, rng: np.random.Generator, options: Mapping, has_reference: bool):
    """The episode's phases: the ``sequence`` reset option's, the config's fixed ones, or drawn; None for a
    single-task env."""
    given = options.get("sequence")
    if given is not None and cfg.sequence is None:
        raise ValueError("reset option sequence needs an env made with sequence (e.g. InversionGym/Sequence-v0)")
    if cfg.sequence is None:
        return None
    if has_reference:
        raise ValueError("a sequence env takes no reset option reference or scenario; give a sequence instead")
    step = cfg.control_dt * cfg.action_repeat
    if given is not None:
        spec = SequenceSpec.parse(given)
        if spec.phases is None:
            raise ValueError("reset option sequence must be a list of phases")
        return spec.checked(spec.phases, cfg.duration, step)
    if cfg.sequence.phases is not None:
        return cfg.sequence.phases
    return draw_phases(cfg.sequence, rng, cfg.duration, step)
