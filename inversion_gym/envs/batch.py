"""Array state of N maneuver envs: writes an episode's constants into the kernel's rows."""

from __future__ import annotations

import math

import numpy as np

from ..aircraft import PARAM_SIZE
from ..inversion import Gains, task_index
from ..simulation import initial_state
from . import kernel as K
from .config import FAULT_TYPES, SURFACES, TERMINATION_REASONS, EnvConfig, Episode

__all__ = ["EpisodeBatch", "info_from_out"]


def _common_constants(cfg: EnvConfig) -> np.ndarray:
    d = math.radians
    c = np.zeros(K.NC)
    c[K.C_GAINS:K.C_GAINS + 6] = Gains.paper(cfg.task).array
    c[K.C_GAINS + 6] = cfg.singular_tol
    c[K.C_TASK] = task_index(cfg.task)
    c[K.C_DT] = cfg.control_dt
    c[K.C_NSUB] = cfg.substeps
    c[K.C_REPEAT] = cfg.action_repeat
    c[K.C_DUR] = cfg.duration
    c[K.C_MODE] = 0.0 if cfg.action_mode == "residual" else 1.0
    c[K.C_RSCALE:K.C_RSCALE + 3] = np.radians(cfg.residual_scale_deg)
    c[K.C_LIM:K.C_LIM + 3] = np.radians(cfg.position_limits_deg)
    c[K.C_RATE:K.C_RATE + 3] = np.radians(cfg.rate_limits_deg_s)
    c[K.C_TAU] = cfg.actuator_tau
    c[K.C_ACT] = 1.0 if cfg.actuators == "realistic" else 0.0
    c[K.C_DELAY] = cfg.delay_steps
    err = d(cfg.reward_error_scale_deg)
    c[K.C_ESCALE:K.C_ESCALE + 3] = (d(cfg.reward_rate_scale_deg_s) if cfg.task == "p_alpha_beta" else err, err, err)
    c[K.C_RPEN] = cfg.residual_penalty
    c[K.C_DPEN] = cfg.departure_penalty
    c[K.C_AMAX] = d(cfg.alpha_limit_deg)
    c[K.C_BMAX] = d(cfg.beta_limit_deg)
    c[K.C_THMAX] = d(cfg.theta_limit_deg)
    c[K.C_OSCALE:K.C_OSCALE + K.OBS_DIM] = K.OBS_SCALE[task_index(cfg.task)]
    return c


class EpisodeBatch:
    """S, C for N envs and the episodes they fly."""

    def __init__(self, cfg: EnvConfig, n: int):
        self.cfg = cfg
        self.n = n
        self.S = np.zeros((n, K.state_size(cfg.delay_steps)))
        self.C = np.tile(_common_constants(cfg), (n, 1))
        self.episodes: list[Episode | None] = [None] * n

    def load(self, i: int, ep: Episode) -> None:
        c = self.C[i]
        c[K.C_PP:K.C_PP + PARAM_SIZE] = ep.plant.array
        c[K.C_PD:K.C_PD + PARAM_SIZE] = ep.design.array
        c[K.C_REF:K.C_REF + 10] = ep.reference.packed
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
        K.reset_rows(self.S, self.C, obs, out, rows, status)
        bad = np.flatnonzero(status)
        if bad.size:
            i = int(rows[bad[0]])
            raise ValueError(
                f"reset: env {i}'s law is singular at the initial state "
                f"({TERMINATION_REASONS[K.R_SING + status[bad[0]] - 1]}); check design_params"
            )


def info_from_out(out: np.ndarray, ep: Episode) -> dict:
    """The info dict of one env from its OUT row (views of a fresh array; nothing is shared)."""
    v = out.tolist()
    return {
        "t": v[K.O_T],
        "termination": TERMINATION_REASONS[int(v[K.O_REASON])],
        "u_inv": out[K.O_UINV:K.O_UINV + 3],
        "u_applied": out[K.O_UAPP:K.O_UAPP + 3],
        "tracking_error_deg": out[K.O_ERR:K.O_ERR + 3],
        "rms_error_deg": v[K.O_RMS],
        "nmae": v[K.O_NMAE],
        "plant_params": ep.plant,
        "design_params": ep.design,
        "scenario": ep.scenario,
    }
