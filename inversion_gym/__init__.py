"""inversion_gym: the nonlinear-inversion flight controller of a roll-coupled fighter as an RL benchmark."""

from .aircraft import AircraftParams, load_condition
from .inversion import TASKS, Gains, SingularSetError
from .law import InversionController
from .reference import Reference

__version__ = "0.1.0"

#: The lag compensation's lambda (the env's ``lag_compensation``: the share of a surface's gap to its command
#: closed in one control sample) of the compensated agents' bases and of the benchmark's ``compensated+NAME``
#: rows; chosen on the benchmark's validation draws among 0.3 and 0.6 (docs/actuators.md).
LAG_COMPENSATION = 0.6
#: The complementary attitude filter's time constant, s (the env's ``attitude_filter_s``) of the benchmark's
#: ``filtered+NAME`` rows; chosen on the benchmark's validation draws among 0.25, 0.5, 1, 2 and 4
#: (docs/sensors.md).
ATTITUDE_FILTER_S = 2.0

ENV_IDS = {
    "InversionGym/Maneuver-v0": {},
    "InversionGym/PhiAlphaBeta-v0": {"task": "phi_alpha_beta"},
    "InversionGym/PhiThetaBeta-v0": {"task": "phi_theta_beta"},
    "InversionGym/PAlphaBeta-v0": {"task": "p_alpha_beta"},
    "InversionGym/Sequence-v0": {"sequence": "random", "duration": 12.0},
}

#: The envs the shipped agents (``agents/pretrained``) were trained on, each under an id of its own, so that a
#: zip flies with plain Stable-Baselines3 on ``gym.make`` of the id it records. "Authority": rolls to +-180 deg
#: at lambda_c 1 to 1.5; "FullRoll": lambda_c 1 to 2; "Hedged": the anti-windup + governor law as the base;
#: "Allocation": the prioritized allocation as the base; "Incremental": the base law with the incremental
#: correction at every control sample (``incremental_deg``); "Direct": the agent commands the surfaces.
_AGENT_COMMON = {"uncertainty": "uniform", "spread": 0.3, "actuators": "realistic", "action_repeat": 4}
_RESIDUAL = {"clip_command": True, "observe_mismatch": True, "residual_scale_deg": [5, 5, 5]}
_GATED = {**_RESIDUAL, "residual_gate_deg_s2": [1.0, 5.0], "residual_penalty": 0.01}
_AUTHORITY = {"envelope": {"phi": [-180, 180], "lambda_c": [1, 1.5]}}
_REAL = {"turbulence": "moderate", "sensor_noise": "typical"}
#: The incremental agents' settings: the base law with its incremental correction (20 deg per surface, the
#: incremental expert's), a gated 5 deg residual, the model mismatch and the commanded maneuver observed.
_INCREMENTAL = {**_AGENT_COMMON, **_GATED, "observe_command": True, "incremental_deg": [20, 20, 20]}
#: Each incremental agent's env settings with its task, its recipe's env_kwargs (agents/hyperparams/<zip
#: name>.yml): the correction held while the anti-windup holds, on the law of the fewest departures on the
#: task's validation draws (docs/learning.md).
_HELD = {**_INCREMENTAL, "incremental_hold": True}
INCREMENTAL_AGENTS = {
    "InversionGym/PhiAlphaBetaIncrementalReconfigureResidual-v0": {
        "task": "phi_alpha_beta",
        **_HELD,
        "saturation": "anti_windup+governor+attitude+reconfigure",
        "reward_error_scale_deg": [2.0, 0.1, 0.1],
    },
    "InversionGym/PhiThetaBetaIncrementalAllocationResidual-v0": {
        "task": "phi_theta_beta",
        **_HELD,
        "saturation": "anti_windup+allocation",
        "reward_error_scale_deg": [0.5, 0.1, 0.1],
    },
    "InversionGym/PAlphaBetaIncrementalReconfigureResidual-v0": {
        "task": "p_alpha_beta",
        **_HELD,
        "saturation": "anti_windup+governor+attitude+reconfigure",
        "reward_error_scale_deg": 0.1,
    },
}
#: The same agents' settings with the actuators' lag compensation in their base (docs/actuators.md), each under
#: its id with "Compensated" before "Incremental"; their recipes are agents/hyperparams/sac_compensated_*.yml.
COMPENSATED_AGENTS = {
    env_id.replace("Incremental", "CompensatedIncremental"): {**kwargs, "lag_compensation": LAG_COMPENSATION}
    for env_id, kwargs in INCREMENTAL_AGENTS.items()
}
#: The sequence agent's settings (agents/hyperparams/sac_compensated_allocation_sequence.yml): random maneuver
#: sequences on the sequences' best non-learned base, the anti-windup with the prioritized allocation and the
#: lag compensation, a gated 5 deg residual, the model mismatch and the commanded maneuver observed.
SEQUENCE_AGENTS = {
    "InversionGym/SequenceCompensatedAllocationResidual-v0": {
        **ENV_IDS["InversionGym/Sequence-v0"],
        **_AGENT_COMMON,
        **_GATED,
        "observe_command": True,
        "saturation": "anti_windup+allocation",
        "lag_compensation": LAG_COMPENSATION,
        "reward_error_scale_deg": [0.5, 0.1, 0.1],
    },
}
#: The compensated (phi, alpha, beta) and (phi, theta, beta) agents' settings with the complementary attitude
#: filter in their base as well (``attitude_filter_s`` at ``ATTITUDE_FILTER_S``, docs/turbulence.md), each
#: under its twin's id with "Filtered" before "Compensated"; and the sequence agent's on the sequences' best
#: row of the validation draws, the filtered, compensated, held incremental correction on the anti-windup with
#: the allocation. Their recipes are agents/hyperparams/sac_filtered_*.yml. The (p, alpha, beta) agent has
#: none: its task flies no attitude, so the filter changes little there.
_FILTER = {"attitude_filter_s": ATTITUDE_FILTER_S}
FILTERED_AGENTS = {
    **{
        env_id.replace("Compensated", "FilteredCompensated"): {**COMPENSATED_AGENTS[env_id], **_FILTER}
        for env_id in (
            "InversionGym/PhiAlphaBetaCompensatedIncrementalReconfigureResidual-v0",
            "InversionGym/PhiThetaBetaCompensatedIncrementalAllocationResidual-v0",
        )
    },
    "InversionGym/SequenceFilteredCompensatedIncrementalAllocationResidual-v0": {
        **SEQUENCE_AGENTS["InversionGym/SequenceCompensatedAllocationResidual-v0"],
        "incremental_deg": _INCREMENTAL["incremental_deg"],
        "incremental_hold": True,
        **_FILTER,
    },
}
AGENT_ENV_IDS = {
    **INCREMENTAL_AGENTS,
    **COMPENSATED_AGENTS,
    **FILTERED_AGENTS,
    **SEQUENCE_AGENTS,
    "InversionGym/PhiAlphaBetaIncrementalReconfigureUngatedResidual-v0": {
        **INCREMENTAL_AGENTS["InversionGym/PhiAlphaBetaIncrementalReconfigureResidual-v0"],
        "residual_gate_deg_s2": None,
    },
    "InversionGym/PhiAlphaBetaAuthorityResidual-v0": {
        "task": "phi_alpha_beta",
        **_AGENT_COMMON,
        **_AUTHORITY,
        **_GATED,
        "reward_error_scale_deg": 0.1,
    },
    "InversionGym/PhiAlphaBetaAuthorityDirect-v0": {
        "task": "phi_alpha_beta",
        **_AGENT_COMMON,
        **_AUTHORITY,
        "clip_command": True,
        "observe_mismatch": True,
        "action_mode": "direct",
        "reward_error_scale_deg": [180, 10, 10],
    },
    "InversionGym/PhiAlphaBetaFullRollDirect-v0": {
        "task": "phi_alpha_beta",
        **_AGENT_COMMON,
        "envelope": {"lambda_c": [1, 2]},
        "clip_command": True,
        "residual_scale_deg": [10, 15, 10],
        "residual_gate_deg_s2": None,
        "action_mode": "direct",
        "reward_error_scale_deg": [180, 10, 10],
    },
    "InversionGym/PhiAlphaBetaFullRollHedgedResidual-v0": {
        "task": "phi_alpha_beta",
        **_AGENT_COMMON,
        "envelope": {"lambda_c": [1, 2]},
        "saturation": "anti_windup+governor",
        **_REAL,
        **_GATED,
        "reward_error_scale_deg": [2.0, 0.1, 0.1],
    },
    "InversionGym/PhiAlphaBetaHedgedResidual-v0": {
        "task": "phi_alpha_beta",
        **_AGENT_COMMON,
        "saturation": "anti_windup+governor",
        "clip_command": True,
        "clip_inversion": True,
        "observe_mismatch": True,
        "observe_command": True,
        "residual_scale_deg": [43.0, 60.0, 50.0],
    },
    "InversionGym/PhiThetaBetaAllocationResidual-v0": {
        "task": "phi_theta_beta",
        **_AGENT_COMMON,
        "saturation": "anti_windup+allocation",
        **_REAL,
        **_GATED,
        "reward_error_scale_deg": [0.5, 0.1, 0.1],
    },
    "InversionGym/PAlphaBetaAllocationResidual-v0": {
        "task": "p_alpha_beta",
        **_AGENT_COMMON,
        "saturation": "allocation",
        **_GATED,
        "reward_error_scale_deg": 0.1,
    },
}


def _register() -> None:
    import gymnasium as gym

    for env_id, kwargs in {**ENV_IDS, **AGENT_ENV_IDS}.items():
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
    "AGENT_ENV_IDS",
    "LAG_COMPENSATION",
    "ATTITUDE_FILTER_S",
    "INCREMENTAL_AGENTS",
    "COMPENSATED_AGENTS",
    "FILTERED_AGENTS",
    "SEQUENCE_AGENTS",
    "load_condition",
]
