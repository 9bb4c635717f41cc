"""Aircraft data and perturbations (Sec. II and Sec. V of the paper).

The stability-axis parameters of the roll-coupled fighter of Eq. (1), for the two flight conditions of
Sec. V, ship inside the package (``data/aircraft_parameters.json``) together with their provenance text.

Field names follow the paper's symbols exactly as the parameter file spells them (``l_beta``,
``mbar_alpha``, ``n_alphada``, ...). The only differences are the trim angles, which are held in radians
as ``alpha0`` and ``theta0`` (the file stores degrees as ``alpha0_deg``, ``theta0_deg``).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Iterable, Mapping
from importlib import resources

import numpy as np

from .packing import Layout
from .validation import number

__all__ = [
    "AP",
    "AircraftParams",
    "CONDITIONS",
    "PARAM_NAMES",
    "PARAM_SIZE",
    "UNCERTAIN_DERIVATIVES",
    "load_condition",
    "provenance",
]


@dataclasses.dataclass(frozen=True)
class AircraftParams:
    """Parameters of Eq. (1). Rates per second, moments per rad per s^2, angles in rad, g/V in 1/s.

    Validation on construction: every field must be a finite real number, and the decoupling matrix
    D1 of Eq. (4) must be invertible at trim (set M of Eq. 5): ``(l_da*n_dr - n_da*l_dr)*mbar_de != 0``.
    """

    l_beta: float
    l_q: float
    l_r: float
    l_betaalpha: float
    l_ralpha: float
    l_p: float
    i1: float
    mbar_alpha: float
    mbar_q: float
    i2: float
    m_alphadot: float
    n_beta: float
    n_r: float
    n_p: float
    n_palpha: float
    i3: float
    n_q: float
    z_alpha: float
    y_beta: float
    l_da: float
    l_alphada: float
    l_dr: float
    mbar_de: float
    n_da: float
    n_alphada: float
    n_dr: float
    z_de: float
    y_da: float
    y_dr: float
    g_over_V: float
    alpha0: float
    theta0: float

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            object.__setattr__(self, field.name, number(f"AircraftParams.{field.name}", getattr(self, field.name)))
        lateral = self.l_da * self.n_dr - self.n_da * self.l_dr
        scale = abs(self.l_da * self.n_dr) + abs(self.n_da * self.l_dr)
        if scale == 0.0 or abs(lateral) <= 1e-9 * scale:
            raise ValueError(
                "AircraftParams: D1 is singular at trim (set M, Eq. 5): l_da*n_dr - n_da*l_dr = "
                f"{lateral:.3g} (fields l_da, n_dr, n_da, l_dr)"
            )
        if self.mbar_de == 0.0:
            raise ValueError("AircraftParams: D1 is singular at trim (set M, Eq. 5): field mbar_de is 0")

    # -- views --------------------------------------------------------------------------------------
    @functools.cached_property
    def array(self) -> np.ndarray:
        """The parameters as a read-only float64 vector for the kernels, laid out as ``AP``: the fields in
        ``PARAM_NAMES`` order, then sin(alpha0), cos(alpha0), cos(theta0)."""
        values = [getattr(self, n) for n in PARAM_NAMES]
        values += [math.sin(self.alpha0), math.cos(self.alpha0), math.cos(self.theta0)]
        arr = np.array(values, dtype=np.float64)
        arr.flags.writeable = False
        return arr

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_array(cls, values: Iterable[float]) -> AircraftParams:
        """From the fields in ``PARAM_NAMES`` order (any derived entries after them are ignored)."""
        values = list(values)
        if len(values) not in (len(PARAM_NAMES), PARAM_SIZE):
            raise ValueError(f"AircraftParams.from_array needs {len(PARAM_NAMES)} values, got {len(values)}")
        return cls(**dict(zip(PARAM_NAMES, values[: len(PARAM_NAMES)], strict=False)))

    @classmethod
    def from_mapping(cls, values: Mapping[str, float]) -> AircraftParams:
        """Build from a mapping with exactly the field names (trim angles in rad)."""
        unknown = sorted(set(values) - set(PARAM_NAMES))
        missing = [n for n in PARAM_NAMES if n not in values]
        if unknown:
            raise ValueError(f"AircraftParams: unknown field(s) {unknown}; valid fields are {list(PARAM_NAMES)}")
        if missing:
            raise ValueError(f"AircraftParams: missing field(s) {missing}")
        return cls(**{n: values[n] for n in PARAM_NAMES})

    # -- derived models -----------------------------------------------------------------------------
    def replace(self, **changes: float) -> AircraftParams:
        unknown = sorted(set(changes) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"AircraftParams: unknown field(s) {unknown}; valid fields are {list(PARAM_NAMES)}")
        return dataclasses.replace(self, **changes)

    def design_model(self) -> AircraftParams:
        """The controller's model (Sec. IV): the small control forces y_da = y_dr = z_de = 0."""
        return self.replace(y_da=0.0, y_dr=0.0, z_de=0.0)

    def scaled(self, factors: Mapping[str, float]) -> AircraftParams:
        """A copy with each named field multiplied by its factor."""
        unknown = sorted(set(factors) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"AircraftParams.scaled: unknown field(s) {unknown}; valid fields are {list(PARAM_NAMES)}")
        return self.replace(**{n: getattr(self, n) * float(k) for n, k in factors.items()})

    def perturbed(
        self,
        rng: np.random.Generator | int | None,
        spread: float,
        names: Iterable[str] | None = None,
    ) -> AircraftParams:
        """Scale each derivative in ``names`` by an independent factor drawn from U[1-spread, 1+spread].

        ``names`` defaults to ``UNCERTAIN_DERIVATIVES`` (every aerodynamic stability and control
        derivative; not the inertia ratios, g/V or trim angles). ``rng`` is a numpy Generator or a seed,
        so equal seeds give equal aircraft. ``spread`` must lie in [0, 1).
        """
        spread = number("perturbed: spread", spread, low=0.0, high=1.0, high_open=True)
        names = tuple(UNCERTAIN_DERIVATIVES if names is None else names)
        unknown = sorted(set(names) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"perturbed: unknown field(s) {unknown}; valid fields are {list(PARAM_NAMES)}")
        rng = np.random.default_rng(rng)
        factors = rng.uniform(1.0 - spread, 1.0 + spread, size=len(names))
        return self.scaled(dict(zip(names, factors, strict=False)))


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(AircraftParams))
#: Layout of ``AircraftParams.array`` (``packing.Layout``): the kernels read ``P[AP.l_beta]``, ...
AP = Layout(
    "AircraftParams.array",
    (
        *((name, 1, f"the field {name}") for name in PARAM_NAMES),
        ("sin_alpha0", 1, "sin(alpha0), derived"),
        ("cos_alpha0", 1, "cos(alpha0), derived"),
        ("cos_theta0", 1, "cos(theta0), derived"),
    ),
)
#: Length of ``AircraftParams.array``.
PARAM_SIZE = AP.size

#: The derivatives that ``perturbed`` (and the env's ``uncertainty="uniform"``) scale by default.
UNCERTAIN_DERIVATIVES: tuple[str, ...] = (
    "l_beta",
    "l_q",
    "l_r",
    "l_betaalpha",
    "l_ralpha",
    "l_p",
    "mbar_alpha",
    "mbar_q",
    "m_alphadot",
    "n_beta",
    "n_r",
    "n_p",
    "n_palpha",
    "n_q",
    "z_alpha",
    "y_beta",
    "l_da",
    "l_alphada",
    "l_dr",
    "mbar_de",
    "n_da",
    "n_alphada",
    "n_dr",
    "z_de",
    "y_da",
    "y_dr",
)

CONDITIONS: tuple[str, ...] = ("I", "II")


@functools.lru_cache(maxsize=1)
def _raw() -> dict:
    text = resources.files("inversion_gym").joinpath("data/aircraft_parameters.json").read_text()
    return json.loads(text)


def provenance(name: str | None = None) -> str:
    """The provenance text shipped with the data: of the file (``name=None``) or of one condition."""
    raw = _raw()
    if name is None:
        return raw["about"]
    _check_condition(name)
    cond = raw["conditions"][name]
    return f"{cond['description']}. {cond['source']}"


def _check_condition(name: object) -> None:
    if name not in CONDITIONS:
        raise ValueError(f"unknown flight condition {name!r}; valid conditions are {list(CONDITIONS)}")


@functools.cache
def load_condition(name: str) -> AircraftParams:
    """The aircraft of flight condition ``"I"`` (M 0.9, 20,000 ft) or ``"II"`` (M 0.7, sea level)."""
    _check_condition(name)
    raw = dict(_raw()["conditions"][name]["parameters"])
    raw["alpha0"] = math.radians(raw.pop("alpha0_deg"))
    raw["theta0"] = math.radians(raw.pop("theta0_deg"))
    return AircraftParams.from_mapping(raw)
