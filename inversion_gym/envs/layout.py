"""Named layouts (``packing.Layout``) of the packed float64 rows that the env kernel reads and writes, and the
observation's.

Each env is a row of ``S`` (dynamic state), ``C`` (constants of its episode), ``OBS`` (float32 observation)
and ``OUT`` (reward, flags and info values); ``G`` holds the constants all envs share (the config) and ``W``
is a thread's scratch. The kernel reads a field's offset as ``S.x``, Python code its slice as ``S["x"]``.
"""

from __future__ import annotations

import math

import numpy as np

from ..aircraft import PARAM_SIZE
from ..dynamics import GUST, NU, NX, RK4
from ..inversion import GAINS, SINGULAR_SETS, TASKS
from ..packing import Layout
from ..reference import PHASE, REF, RV
from ..saturation import SAT
from ..turbulence import NG_OUT, NG_STATE
from ..turbulence import PACKED as GUST_FILTER

__all__ = [
    "OBS",
    "OBS_CLIP",
    "OBS_COMMAND_SIZE",
    "OBS_DIM",
    "OBS_DIM_MISMATCH",
    "OBS_MISMATCH_SIZE",
    "OBS_SCALE",
    "TERMINATION_REASONS",
    "S",
    "C",
    "G",
    "OUT",
    "W",
    "NX",
    "NXI",
    "NU",
    "NTASK",
]


NXI = 4  # the law's integrators
NTASK = len(TASKS)

#: Dynamic state of one env; the transport-delay FIFO (3 x delay_steps) comes last.
S = Layout(
    "S",
    (
        ("x", NX, "aircraft state (p, q, r, alpha, beta, phi, theta)"),
        ("xi", NXI, "controller integrators"),
        ("t", 1, "time, s"),
        ("actuators", NU, "actuator positions"),
        ("applied", NU, "surfaces applied in the last control step"),
        ("u_inv", NU, "inversion command at the present sample"),
        ("yc", 3, "rate command (p_c, q_c, r_c) at the present sample"),
        ("ref", RV.size, "the commanded reference at t (RV: values, first, second derivatives)"),
        ("phase", PHASE.size, "the commanded reference's phase at t (reference.PHASE)"),
        ("trig", 4, "sin, cos of phi and theta where the law last took them (the next RK4 step's first slope)"),
        ("trig_at", 2, "the (phi, theta) of trig"),
        ("sum_sq_u", NU, "sum of squared surfaces"),
        ("max_abs_u", NU, "max |surface|"),
        ("sum_sq_err", 3, "sum of squared output errors, deg^2"),
        ("sum_abs_err", 3, "sum of |output errors|, deg"),
        ("n", 1, "control samples so far"),
        ("ref_min", 3, "smallest reference value so far, deg"),
        ("ref_max", 3, "largest reference value so far, deg"),
        ("fifo_head", 1, "head of the delay FIFO"),
        ("stuck_position", NU, "where a stuck surface stays"),
        ("fault_latched", 1, "1 once a stuck fault has struck"),
        ("gate", 1, "residual gate (authority of the residual)"),
        ("tau", 1, "the references' time under the reference governor (saturation.py)"),
        ("kappa", 1, "its rate"),
        ("kappa_target", 1, "the governor's target rate, from the last sample's command"),
        ("held", 1, "1 while the anti-windup holds the integrators (from the last sample's command)"),
        ("law_ref", RV.size, "the reference the law flies at the present sample (law.law_at_sample)"),
        ("monitor_count", 1, "samples in a row the elevator has missed the surface monitor's prediction"),
        ("elevator_out", 1, "1 once the surface monitor has found the elevator not answering (latched)"),
        ("gust_state", NG_STATE, "the Dryden filters' state (turbulence.py)"),
        ("gust", NG_OUT, "the gust at the present sample: u_g, v_g, w_g ft/s; p_g, q_g, r_g rad/s"),
        (
            "measured",
            NX,
            "the state as the sensors measure it at the present sample (sensors.py); with attitude_filter_s its "
            "(phi, theta) are the complementary filter's estimate (sensors.complementary_attitude)",
        ),
        ("sensor_bias", NX, "the sensors' biases in this episode"),
        ("xi_rate", NXI, "the law's integrator rates at the present sample (with sensor noise)"),
        ("rate_before", 3, "the measured (p, q, r) at the previous sample"),
        ("accel_filtered", 3, "the low-passed differentiated measured rates"),
        ("model_filtered", 3, "the design model's (p, q, r) accelerations, low-passed alike"),
        ("task", 1, "the TASKS index of the outer loop flying now (a sequence switches it)"),
        ("sum_sq_tracked", 1, "sum of squared errors of the tracked angles, deg^2 (over a sequence's phases)"),
        ("n_tracked", 1, "the tracked-angle errors counted in sum_sq_tracked"),
        ("sequence_phase", 1, "the index of a sequence's phase flying now"),
        ("next_switch", 1, "the time of a sequence's next switch, s (its duration after the last)"),
        ("incremental", NU, "the incremental correction of the base law at the present sample, rad (incremental_deg)"),
        ("fifo", 0, "transport-delay FIFO, 3 x delay_steps (sized per config)"),
    ),
)

#: Constants of one env's episode.
C = Layout(
    "C",
    (
        ("plant", PARAM_SIZE, "the aircraft flown (AircraftParams.array)"),
        ("design", PARAM_SIZE, "the controller's design model"),
        ("reference", REF.size, "the packed reference (reference.REF)"),
        ("half_step", PHASE.size, "the reference's phase advance over half an RK4 substep"),
        ("fault_type", 1, "0 none, else 1 + FAULT_TYPES index"),
        ("fault_surface", 1, "the faulty surface's index in u (dynamics.U)"),
        ("fault_time", 1, "s"),
        ("fault_value", 1, "deflection (rad) or factor"),
        ("fault_has_value", 1, "1 if fault_value was given"),
        ("noise_key", 2, "the episode's key of the turbulence noise, two 32-bit halves"),
        ("task", 1, "the TASKS index the episode starts with"),
    ),
)

#: Observation entries (``ManeuverEnv``'s card is generated from this): name, size, description, scale.
OBS_FIELDS = (
    (
        "tracking_error",
        3,
        "tracking error z - z_c of the task's outputs (p task: p - p_c, alpha~, beta~)",
        "2 deg (p - p_c: 10 deg/s)",
    ),
    ("integrators", NXI, "controller integrators xi (w1, w2, w3, 0), p task (w_alpha, w_beta, 0, w_p)", "1 deg s"),
    ("rate_error", 3, "rate errors p - p_c, q - q_c, r - r_c", "10 deg/s"),
    ("state", NX, "state p, q, r, alpha, beta, phi, theta", "3, 1, 1 rad/s; 0.5, 0.25, pi, 1 rad"),
    ("reference", 3, "reference z_c", "phi pi, alpha 0.5, theta 1, beta 0.25 rad; p_c 3 rad/s"),
    ("reference_rate", 3, "reference first derivative", "1"),
    ("reference_accel", 3, "reference second derivative", "5"),
    ("u_inv", NU, "inversion command this step (da, dr, de)", "position limits"),
    ("u_prev", NU, "surfaces applied in the previous step", "position limits"),
    ("rate_command", 3, "rate command y_c = (p_c, q_c, r_c)", "3, 1, 1 rad/s"),
    ("time", 1, "t / duration", "1"),
    (
        "mismatch",
        3,
        "only with ``observe_mismatch``: model mismatch, measured (p, q, r) accelerations - the design "
        "model's at the measured state and surface positions",
        "1 rad/s^2",
    ),
    (
        "command",
        9,
        "only with ``observe_command`` (then from index 36 without ``observe_mismatch``): the commanded "
        "maneuver gamma_c of Eq. (40) at t, values, first and second derivatives (equal to the reference "
        "entries unless the reference governor slows the law's)",
        "as the reference entries",
    ),
    (
        "command_to_go",
        3,
        "only with ``observe_command``: the commanded maneuver's terminal values less its values, "
        "gamma* - gamma_c (with the values, they fix the commanded maneuver ahead)",
        "as the reference values",
    ),
    ("command_lambda", 1, "only with ``observe_command``: the filter constant lambda_c of Eq. (40)", "3 1/s"),
)
OBS = Layout("OBS", tuple((name, size, doc) for name, size, doc, _ in OBS_FIELDS))
OBS_SCALE_TEXT = {name: scale for name, _, _, scale in OBS_FIELDS}
OBS_DIM = OBS.mismatch  # without observe_mismatch or observe_command the observation stops before the mismatch
OBS_MISMATCH_SIZE = OBS.command - OBS.mismatch
OBS_DIM_MISMATCH = OBS_DIM + OBS_MISMATCH_SIZE
OBS_COMMAND_SIZE = OBS.size - OBS.command  # the command block, after the mismatch (or in its place)
OBS_CLIP = 10.0


def _observation_scales() -> np.ndarray:
    """Scale of each observation entry per task (rows follow TASKS); the kernel divides by it."""
    d = math.pi / 180.0
    scales = np.ones((len(TASKS), OBS.size))
    for row in scales:
        row[OBS["tracking_error"]] = 2 * d
        row[OBS["integrators"]] = 1 * d
        row[OBS["rate_error"]] = 10 * d
        row[OBS["state"]] = (3.0, 1.0, 1.0, 0.5, 0.25, math.pi, 1.0)
        row[OBS["reference"]] = (math.pi, 0.5, 0.25)
        row[OBS["reference_accel"]] = 5.0
        row[OBS["u_inv"]] = 1.0  # the kernel divides by the position limits
        row[OBS["u_prev"]] = 1.0
        row[OBS["rate_command"]] = (3.0, 1.0, 1.0)
        row[OBS.command + RV.value : OBS.command + RV.value + 3] = row[OBS["reference"]]
        row[OBS.command + RV.accel : OBS.command + RV.accel + 3] = row[OBS["reference_accel"]]
        row[OBS["command_to_go"]] = row[OBS["reference"]]
        row[OBS["command_lambda"]] = 3.0
    theta, p_task = TASKS.index("phi_theta_beta"), TASKS.index("p_alpha_beta")
    for at in (OBS.reference, OBS.command, OBS.command_to_go):
        scales[theta, at + 1] = 1.0  # theta reference
        scales[p_task, at] = 3.0  # p_c
    scales[p_task, OBS.tracking_error] = 10 * d  # p - p_c
    return scales


OBS_SCALE = _observation_scales()

#: Constants shared by all envs (the config), written once by ``EpisodeBatch``.
G = Layout(
    "G",
    (
        ("gains", GAINS.size * NTASK, "per task (TASKS order): Gains.paper(task).packed(singular_tol)"),
        ("task", 1, "TASKS index of the config's task"),
        ("dt", 1, "control_dt"),
        ("substeps", 1, "RK4 substeps per control step"),
        ("repeat", 1, "action_repeat"),
        ("duration", 1, "s"),
        ("samples", 1, "the control samples of a whole episode: ceil(duration / dt), counted, not summed in time"),
        ("mode", 1, "0 residual, 1 direct"),
        ("residual_scale", NU, "rad"),
        ("gate", 2, "residual gate (low, high) deg/s^2; high 0 = off"),
        ("limits", NU, "position limits, rad"),
        ("rate_limits", NU, "rad/s"),
        ("lag", 1, "first-order actuator lag over a control step, 1 - exp(-dt / tau)"),
        ("actuator_model", 1, "0 ideal, 1 realistic"),
        ("delay", 1, "delay_steps"),
        ("reward_scale", 3 * NTASK, "per task: the reward's error scales, rad (rad/s for p - p_c)"),
        ("residual_penalty", 1, ""),
        ("departure_penalty", 1, ""),
        ("alpha_max", 1, "rad"),
        ("beta_max", 1, "rad"),
        ("theta_max", 1, "rad"),
        ("clip_command", 1, "0 or 1"),
        ("clip_inversion", 1, "0 or 1"),
        ("observe", 2, "observe_mismatch, observe_command: 0 or 1"),
        ("saturation", SAT.size, "Saturation.packed (saturation.SAT): the law's saturation-aware options"),
        ("obs_inverse_scale", OBS.size * NTASK, "per task: 1 / OBS_SCALE"),
        ("turbulence", 1, "1 with turbulence, else 0"),
        ("inverse_airspeed", 1, "1 / V of the turbulence field, s/ft"),
        ("gust_filter", GUST_FILTER.size, "turbulence.packed: the sampled Dryden filters (turbulence.PACKED)"),
        ("sensor_noise", 1, "1 with sensor errors, else 0"),
        ("sensor_sigma", NX, "white-noise standard deviation per measured state, rad or rad/s"),
        ("bias_sigma", NX, "bias standard deviation per measured state"),
        ("accel_filter", 1, "low-pass of the measured accelerations over a control step, 1 - exp(-dt / tau)"),
        ("attitude_filter", 1, "the complementary attitude filter's gain, 1 - exp(-dt / attitude_filter_s); 0 = off"),
        ("incremental", NU, "the incremental correction's bound per surface, rad (incremental_deg; 0 = off)"),
        ("incremental_hold", 1, "1: the correction is zero while the anti-windup holds the integrators"),
        ("lag_compensation", 1, "lambda / lag: the compensated command's gain on its gap to the surface; 0 = off"),
    ),
)

#: Outputs of one env's step.
OUT = Layout(
    "OUT",
    (
        ("reward", 1, ""),
        ("terminated", 1, ""),
        ("truncated", 1, ""),
        ("reason", 1, "TERMINATION_REASONS index"),
        ("error", 3, "output errors, deg (deg/s for p - p_c)"),
        ("u_inv", NU, "inversion command flown, rad"),
        ("u_applied", NU, "surfaces applied, rad"),
        ("rms", 1, "running RMS over the tracked angles, deg"),
        ("nmae", 1, "running normalised mean absolute error"),
        ("t", 1, "s"),
        ("rms_per_output", 3, "episode RMS per output (last step only), deg"),
        ("max_abs_u", NU, "episode max |u| (last step only), deg"),
        ("rms_u", NU, "episode RMS u (last step only), deg"),
        ("samples", 1, "control samples of the episode"),
        ("tracked_errors", 1, "tracked-angle errors the episode's RMS pools (last step only)"),
        ("gate", 1, "residual gate"),
        ("reference_time", 1, "tau: the references' time (t without the governor), s"),
        ("elevator_out", 1, "1 once the reconfiguration's surface monitor has found the elevator not answering"),
        ("gust", NG_OUT, "the gust at the present sample (zeros in still air)"),
    ),
)

#: A thread's scratch.
W = Layout(
    "W",
    (
        ("rk4", RK4.size, "dynamics.rk4_kernel's scratch (dynamics.RK4)"),
        ("ref_mid", RV.size, "reference at the middle of an RK4 substep"),
        ("ref_end", RV.size, "reference at the end of an RK4 substep"),
        ("u", NU, "law: surfaces"),
        ("yc", 3, "law: rate command"),
        ("ycd", 3, "law: its derivative"),
        ("xid", NXI, "law: integrator rates"),
        ("fd", NX, "law: design-model drift"),
        ("error", 3, "output errors at the sample, rad"),
        ("action", NU, "the clipped action"),
        ("command", NU, "surface command"),
        ("applied", NU, "surfaces applied"),
        ("effective", NU, "surfaces in effect (after faults)"),
        ("x_before", NX, "state before the control step"),
        ("xi_before", NXI, "integrators before the control step"),
        ("measured", NX, "plant x' at the sample"),
        ("predicted", NX, "design model's x' at the sample"),
        ("mismatch", 3, "measured - predicted (p, q, r) accelerations"),
        ("law_ref_start", RV.size, "governed reference at the start of an RK4 substep"),
        ("law_ref_mid", RV.size, "... at its middle"),
        ("law_ref_end", RV.size, "... at its end"),
        ("gust_air", GUST.size, "the gust as Eq. (1) reads it (dynamics.GUST)"),
        ("gust_noise", NG_STATE, "the filters' white noise of a step"),
        ("gust_old", NG_STATE, "the filters' state before a step"),
        ("error_measured", 3, "output errors of the measured state, rad"),
    ),
)

#: info["termination"] values; the kernel's reason codes are their indices.
TERMINATION_REASONS = (
    "",
    "time_limit",
    "alpha_limit",
    "beta_limit",
    "theta_limit",
    *(f"singular_{name}" for name in SINGULAR_SETS[1:]),
    "non_finite",
)
