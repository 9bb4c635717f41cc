"""Gymnasium environments: ``ManeuverEnv`` (single) and ``ManeuverVectorEnv`` (native batched)."""

from .config import DEFAULT_ENVELOPES, EnvConfig, Fault
from .layout import TERMINATION_REASONS
from .maneuver import ManeuverEnv
from .vector import ManeuverVectorEnv

__all__ = ["DEFAULT_ENVELOPES", "EnvConfig", "Fault", "ManeuverEnv", "ManeuverVectorEnv", "TERMINATION_REASONS"]
