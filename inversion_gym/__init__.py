"""inversion_gym: the nonlinear-inversion flight controller of a roll-coupled fighter as an RL benchmark."""

from .aircraft import AircraftParams, load_condition
from .inversion import TASKS, Gains, InversionController, SingularSetError
from .reference import Reference

__version__ = "0.1.0"
__all__ = ["AircraftParams", "Gains", "InversionController", "Reference", "SingularSetError", "TASKS",
           "load_condition"]
