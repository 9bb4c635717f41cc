"""inversion_gym: the nonlinear-inversion flight controller of a roll-coupled fighter as an RL benchmark."""

from .aircraft import AircraftParams, load_condition
from .inversion import TASKS, Gains, SingularSetError
from .law import InversionController
from .reference import Reference

__version__ = "0.1.0"

ENV_IDS = {
    "InversionGym/Maneuver-v0": {},
    "InversionGym/PhiAlphaBeta-v0": {"task": "phi_alpha_beta"},
    "InversionGym/PhiThetaBeta-v0": {"task": "phi_theta_beta"},
    "InversionGym/PAlphaBeta-v0": {"task": "p_alpha_beta"},
    "InversionGym/Sequence-v0": {"sequence": "random", "duration": 12.0},
}


def _register() -> None:
    import gymnasium as gym

    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                env_id,
                entry_point="inversion_gym.envs.maneuver:ManeuverEnv",
                vector_entry_point="inversion_gym.envs.vector:ManeuverVectorEnv",
                kwargs=kwargs,
            )


_register()
__all__ = [
    "AircraftParams",
    "Gains",
    "InversionController",
    "Reference",
    "SingularSetError",
    "TASKS",
    "ENV_IDS",
    "load_condition",
]
