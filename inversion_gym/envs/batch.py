"""Array state of N maneuver envs: writes an episode's constants into the kernel's rows."""

from __future__ import annotations

import math

import numpy as np

from ..aircraft import PARAM_SIZE
from ..inversion import Gains, task_index
from ..reference import reference_phase
from ..simulation import initial_state
from . import kernel as K
from .config import FAULT_TYPES, SURFACES, TERMINATION_REASONS, EnvConfig, Episode

__all__ = ["EpisodeBatch", "info_from_out"]


def _common_constants(cfg: EnvConfig) -> np.ndarray:
    d = math.radians
    c = np.zeros(K.NG)
    c[K.G_GAINS:K.G_GAINS + 6] = Gains.paper(cfg.task).array
    c[K.G_GAINS + 6] = cfg.singular_tol
    c[K.G_TASK] = task_index(cfg.task)
    c[K.G_DT] = cfg.control_dt
    c[K.G_NSUB] = cfg.substeps
    c[K.G_REPEAT] = cfg.action_repeat
    c[K.G_DUR] = cfg.duration
    c[K.G_MODE] = 0.0 if cfg.action_mode == "residual" else 1.0
    c[K.G_RSCALE:K.G_RSCALE + 3] = np.radians(cfg.residual_scale_deg)
    c[K.G_GATE:K.G_GATE + 2] = cfg.residual_gate_deg_s2 or (0.0, 0.0)
    c[K.G_LIM:K.G_LIM + 3] = np.radians(cfg.position_limits_deg)
    c[K.G_RATE:K.G_RATE + 3] = np.radians(cfg.rate_limits_deg_s)
    c[K.G_TAU] = cfg.actuator_tau
    c[K.G_ACT] = 1.0 if cfg.actuators == "realistic" else 0.0
    c[K.G_DELAY] = cfg.delay_steps
    err = [d(v) for v in cfg.reward_error_scale_deg]
    c[K.G_ESCALE:K.G_ESCALE + 3] = (d(cfg.reward_rate_scale_deg_s) if cfg.task == "p_alpha_beta" else err[0], err[1], err[2])
    c[K.G_RPEN] = cfg.residual_penalty
    c[K.G_DPEN] = cfg.departure_penalty
    c[K.G_AMAX] = d(cfg.alpha_limit_deg)
    c[K.G_BMAX] = d(cfg.beta_limit_deg)
    c[K.G_THMAX] = d(cfg.theta_limit_deg)
    c[K.G_CLIP] = 1.0 if cfg.clip_command else 0.0
    c[K.G_CLIPINV] = 1.0 if cfg.clip_inversion else 0.0
    c[K.G_OSCALE:K.G_OSCALE + K.OBS_DIM_MISMATCH] = 1.0 / K.OBS_SCALE[task_index(cfg.task)]
    return c


class EpisodeBatch:
    """The kernel arrays of N envs (S dynamic rows, C episode rows, G the shared config) and their episodes."""

    def __init__(self, cfg: EnvConfig, n: int):
        self.cfg = cfg
        self.n = n
        self.S = np.zeros((n, K.state_size(cfg.delay_steps)))
        self.G = _common_constants(cfg)
        self.C = np.zeros((n, K.NC))
        self.episodes: list[Episode | None] = [None] * n

    def load(self, i: int, ep: Episode) -> None:
        c = self.C[i]
        c[K.C_PP:K.C_PP + PARAM_SIZE] = ep.plant.array
        c[K.C_PD:K.C_PD + PARAM_SIZE] = ep.design.array
        c[K.C_REF:K.C_REF + 10] = ep.reference.packed
        if ep.reference.t0 != 0.0:
            raise ValueError(f"reset option reference must start at t0 = 0 (episodes start at t = 0), got {ep.reference.t0}")
        reference_phase(c[K.C_REF:K.C_REF + 10], 0.5 * self.cfg.control_dt / self.cfg.substeps, c[K.C_HALF:K.C_HALF + 4])
        f = ep.fault
        c[K.C_FTYPE:K.C_FHASVAL + 1] = 0.0
        if f is not None:
            c[K.C_FTYPE] = FAULT_TYPES.index(f.type) + 1
            c[K.C_FSURF] = SURFACES.index(f.surface)
            c[K.C_FTIME] = f.time
            value = -1.0 if (f.value is None and f.type == "floating") else f.value
            c[K.C_FVAL] = 0.0 if value is None else value
            c[K.C_FHASVAL] = 0.0 if value is None else 1.0
        self.S[i, K.S_X:K.S_X + 7] = initial_state(ep.plant.alpha0)
        self.episodes[i] = ep

    def reset_rows(self, rows: np.ndarray, obs: np.ndarray, out: np.ndarray) -> None:
        status = np.zeros(len(rows), dtype=np.int64)
        K.reset_rows(self.S, self.C, self.G, obs, out, rows, status)
        bad = np.flatnonzero(status)
        if bad.size:
            i = int(rows[bad[0]])
            raise ValueError(
                f"reset: env {i}'s law is singular at the initial state "
                f"({TERMINATION_REASONS[K.R_SING + status[bad[0]] - 1]}); check design_params"
            )


def info_from_out(out: np.ndarray, ep: Episode) -> dict:
    """The info dict of one env from its OUT row (views of a fresh array; nothing is shared). The
    episode summaries (per-output RMS, max |u|, RMS u) are added on the episode's last step."""
    v = out.tolist()
    info = {
        "t": v[K.O_T],
        "termination": TERMINATION_REASONS[int(v[K.O_REASON])],
        "u_inv": out[K.O_UINV:K.O_UINV + 3],
        "u_applied": out[K.O_UAPP:K.O_UAPP + 3],
        "tracking_error_deg": out[K.O_ERR:K.O_ERR + 3],
        "rms_error_deg": v[K.O_RMS],
        "nmae": v[K.O_NMAE],
        "residual_gate": v[K.O_GATE],
        "plant_params": ep.plant,
        "design_params": ep.design,
        "scenario": ep.scenario,
    }
    if v[K.O_TERM] or v[K.O_TRUNC]:
        info["rms_error_deg_per_output"] = out[K.O_RMSO:K.O_RMSO + 3]
        info["max_abs_u_deg"] = out[K.O_UMAX:K.O_UMAX + 3]
        info["rms_u_deg"] = out[K.O_URMS:K.O_URMS + 3]
        info["samples"] = int(v[K.O_N])
    return info
