"""Array state of N maneuver envs: writes an episode's constants into the kernel's rows, reads the info."""

from __future__ import annotations

import contextlib
import math
import threading

import numba
import numpy as np

from ..dynamics import SURFACES
from ..inversion import TASKS, Gains, task_index
from ..scenarios import initial_state
from ..sensors import attitude_filter_gain
from ..turbulence import packed as turbulence_packed
from . import kernel
from .config import FAULT_TYPES, EnvConfig, Episode, episode_samples
from .layout import OBS_DIM, OBS_MISMATCH_SIZE, OBS_SCALE, OUT, TERMINATION_REASONS, C, G, S
from .sequence import next_switch, sequence_features, switch_row
from .stages import R_OF_STATUS, state_size

__all__ = ["EpisodeBatch", "info_from_out", "INFO_ARRAYS"]

#: Serialises the parallel steps of envs stepped from several Python threads where numba runs on its
#: workqueue layer (the one it falls back to without TBB or OpenMP), which aborts the process on concurrent
#: use; the TBB and OpenMP layers are threadsafe and run concurrent steps side by side.
_WORKQUEUE_LOCK = threading.Lock()


def _parallel_guard():
    try:
        threadsafe = numba.threading_layer() in ("tbb", "omp")
    except ValueError:  # no parallel region has run yet: the layer is not chosen
        threadsafe = False
    return contextlib.nullcontext() if threadsafe else _WORKQUEUE_LOCK


#: info entries that are slices of an OUT row (name, OUT field).
INFO_ARRAYS = (
    ("u_inv", "u_inv"),
    ("u_applied", "u_applied"),
    ("tracking_error_deg", "error"),
    ("gust", "gust"),
)
#: ... and those of the episode's last step only.
INFO_FINAL_ARRAYS = (
    ("rms_error_deg_per_output", "rms_per_output"),
    ("max_abs_u_deg", "max_abs_u"),
    ("rms_u_deg", "rms_u"),
)


def shared_constants(cfg: EnvConfig) -> np.ndarray:
    """The G row of a config (see layout.G)."""
    d = math.radians
    g = np.zeros(G.size)
    g[G["gains"]] = np.concatenate([Gains.paper(task).packed(cfg.singular_tol) for task in TASKS])
    g[G.task] = task_index(cfg.task)
    g[G.dt] = cfg.control_dt
    g[G.substeps] = cfg.substeps
    g[G.repeat] = cfg.action_repeat
    g[G.duration] = cfg.duration
    g[G.samples] = episode_samples(cfg.duration, cfg.control_dt)
    g[G.mode] = 0.0 if cfg.action_mode == "residual" else 1.0
    g[G["residual_scale"]] = np.radians(cfg.residual_scale_deg)
    g[G["gate"]] = cfg.residual_gate_deg_s2 or (0.0, 0.0)
    if cfg.incremental_deg is not None:
        g[G["incremental"]] = np.radians(cfg.incremental_deg)
        g[G.incremental_hold] = 1.0 if cfg.incremental_hold else 0.0
    g[G["limits"]] = np.radians(cfg.position_limits_deg)
    g[G["rate_limits"]] = np.radians(cfg.rate_limits_deg_s)
    g[G.lag] = 1.0 - math.exp(-cfg.control_dt / cfg.actuator_tau)
    g[G.actuator_model] = 1.0 if cfg.actuators == "realistic" else 0.0
    if cfg.lag_compensation is not None and cfg.actuators == "realistic":
        g[G.lag_compensation] = cfg.lag_compensation / g[G.lag]
    g[G.delay] = cfg.delay_steps
    err = [d(v) for v in cfg.reward_error_scale_deg]
    rate = d(cfg.reward_rate_scale_deg_s)
    g[G["reward_scale"]] = np.concatenate(
        [(rate if task == "p_alpha_beta" else err[0], err[1], err[2]) for task in TASKS]
    )
    g[G.residual_penalty] = cfg.residual_penalty
    g[G.departure_penalty] = cfg.departure_penalty
    g[G.alpha_max] = d(cfg.alpha_limit_deg)
    g[G.beta_max] = d(cfg.beta_limit_deg)
    g[G.theta_max] = d(cfg.theta_limit_deg)
    g[G.clip_command] = 1.0 if cfg.clip_command else 0.0
    g[G.clip_inversion] = 1.0 if cfg.clip_inversion else 0.0
    g[G["observe"]] = (float(cfg.observe_mismatch), float(cfg.observe_command))
    g[G["saturation"]] = cfg.saturation.packed
    g[G["obs_inverse_scale"]] = (1.0 / OBS_SCALE).ravel()
    if cfg.turbulence is not None:
        g[G.turbulence] = 1.0
        g[G.inverse_airspeed] = 1.0 / cfg.turbulence.airspeed_ft_s
        g[G["gust_filter"]] = turbulence_packed(cfg.turbulence, cfg.control_dt)
    if cfg.sensor_noise is not None:
        g[G.sensor_noise] = 1.0
        g[G["sensor_sigma"]] = cfg.sensor_noise.noise_rad
        g[G["bias_sigma"]] = cfg.sensor_noise.bias_rad
        g[G.accel_filter] = 1.0 - math.exp(-cfg.control_dt / cfg.sensor_noise.accel_filter_tau_s)
        if cfg.attitude_filter_s is not None:
            g[G.attitude_filter] = attitude_filter_gain(cfg.control_dt, cfg.attitude_filter_s)
    return g


class EpisodeBatch:
    """The kernel arrays of N envs (S dynamic rows, C episode rows, G the shared config) and their episodes."""

    def __init__(self, cfg: EnvConfig, n: int):
        self.cfg = cfg
        self.n = n
        self.S = np.zeros((n, state_size(cfg.delay_steps)))
        self.G = shared_constants(cfg)
        self.C = np.zeros((n, C.size))
        self.episodes: list[Episode | None] = [None] * n

    def load(self, i: int, ep: Episode) -> None:
        if ep.reference.t0 != 0.0:
            raise ValueError(
                f"reset option reference must start at t0 = 0 (episodes start at t = 0), got {ep.reference.t0}"
            )
        c = self.C[i]
        c[C["plant"]] = ep.plant.array
        c[C["design"]] = ep.design.array
        c[C["reference"]] = ep.reference.packed
        half = 0.5 * self.cfg.control_dt / self.cfg.substeps
        kernel.TIERED["reference_phase"](c[C["reference"]], half, c[C["half_step"]])
        f = ep.fault
        c[C.fault_type : C.size] = 0.0
        if f is not None:
            c[C.fault_type] = FAULT_TYPES.index(f.type) + 1
            c[C.fault_surface] = SURFACES.index(f.surface)
            c[C.fault_time] = f.time
            value = -1.0 if (f.value is None and f.type == "floating") else f.value
            c[C.fault_value] = 0.0 if value is None else value
            c[C.fault_has_value] = 0.0 if value is None else 1.0
        key = ep.noise_key or 0
        c[C["noise_key"]] = (float(key >> 32), float(key & 0xFFFFFFFF))
        c[C.task] = task_index(ep.phases[0].task if ep.phases else self.cfg.task)
        self.S[i, S["x"]] = initial_state(ep.plant.alpha0)
        self.episodes[i] = ep

    def reset_rows(self, rows: np.ndarray, obs: np.ndarray, out: np.ndarray) -> None:
        """Start the loaded episodes of ``rows``: their observations (N, obs_dim) and outputs written."""
        status = np.zeros(len(rows), dtype=np.int64)
        kobs = self._kernel_obs(obs)
        kernel.TIERED["reset_rows"](self.S, self.C, self.G, kobs, out, rows, status)
        bad = np.flatnonzero(status)
        if bad.size:
            i = int(rows[bad[0]])
            reason = TERMINATION_REASONS[R_OF_STATUS[status[bad[0]]]]
            raise ValueError(f"reset: env {i}'s law is singular at the initial state ({reason}); check design_params")
        if self.cfg.sequence is not None:
            for i in rows:
                self.S[i, S.next_switch] = next_switch(self.episodes[i].phases, 0, self.cfg.duration)
        self.sequence_obs(rows, kobs, obs)

    def step(self, A: np.ndarray, obs: np.ndarray, out: np.ndarray, parallel: bool) -> int:
        """One agent step of every row (then a sequence's due switches): -1, or the first row whose action
        is not finite (nothing done)."""
        kobs = self._kernel_obs(obs)
        if parallel:
            with _parallel_guard():
                bad = kernel.step_parallel(self.S, self.C, self.G, A, kobs, out, 8 * numba.get_num_threads())
        else:
            bad = kernel.step_serial(self.S, self.C, self.G, A, kobs, out)
        if bad < 0 and self.cfg.sequence is not None:
            going = np.flatnonzero((out[:, OUT.terminated] == 0.0) & (out[:, OUT.truncated] == 0.0))
            self.switch_due(going, kobs, out)
            self.sequence_obs(np.arange(self.n), kobs, obs)
        return bad

    def _kernel_obs(self, obs: np.ndarray) -> np.ndarray:
        """The kernel's part of the observations: ``obs`` itself, or for a sequence a copy of its first
        columns (the kernel writes its own width)."""
        if self.cfg.sequence is None:
            return obs
        return np.ascontiguousarray(obs[:, : self.cfg.kernel_obs_dim])

    def sequence_obs(self, rows: np.ndarray, kobs: np.ndarray, obs: np.ndarray) -> None:
        """A sequence's observation rows: the kernel's entries, the active task one-hot and the time to
        the next switch (``sequence.sequence_features``)."""
        if self.cfg.sequence is None:
            return
        kdim = self.cfg.kernel_obs_dim
        obs[rows, :kdim] = kobs[rows]
        s = self.S[rows]
        tasks = s[:, S.task].astype(np.int64)
        obs[rows, kdim:] = sequence_features(tasks, s[:, S.t], s[:, S.next_switch], self.cfg.duration)

    def switch_due(self, rows: np.ndarray, kobs: np.ndarray, out: np.ndarray) -> None:
        """Switch each of ``rows`` whose next phase starts at the present sample (bumpless,
        ``sequence.switch_row``), then evaluate the new loop there (kernel.resample_rows): the kernel's
        observation and output rows are rewritten. A law singular after the switch ends the episode."""
        half = 0.5 * self.cfg.control_dt / self.cfg.substeps
        elapsed = self.S[rows, S.n] * self.cfg.control_dt  # counted samples: no drift over long episodes
        due = rows[elapsed >= self.S[rows, S.next_switch] - 1e-9]
        due = np.array([i for i in due if self.S[i, S.sequence_phase] + 1 < len(self.episodes[i].phases)], np.int64)
        if not due.size:
            return
        for i in due:
            ep, s = self.episodes[i], self.S[i]
            k = int(s[S.sequence_phase]) + 1
            switch_row(s, self.C[i], self.G, ep.phases[k], half)
            s[S.sequence_phase] = k
            s[S.next_switch] = next_switch(ep.phases, k, self.cfg.duration)
        kept = slice(OBS_DIM, OBS_DIM + OBS_MISMATCH_SIZE * self.cfg.observe_mismatch)
        mismatch = kobs[due, kept].copy()  # the model mismatch does not depend on the loop
        status = np.zeros(len(due), dtype=np.int64)
        kernel.TIERED["resample_rows"](self.S, self.C, self.G, kobs, out, due, status)
        kobs[due, kept] = mismatch
        for i, st in zip(due, status, strict=True):
            if st:
                out[i, OUT.terminated], out[i, OUT.reason] = 1.0, float(R_OF_STATUS[st])
                out[i, OUT.reward] -= self.G[G.departure_penalty]

    # public views of the rows ---------------------------------------------------------------------------
    def states(self) -> np.ndarray:
        """A copy of the aircraft states x (N, 7)."""
        return self.S[:, S["x"]].copy()

    def rate_commands(self) -> np.ndarray:
        """A copy of the rate commands y_c = (p_c, q_c, r_c) at the present samples (N, 3)."""
        return self.S[:, S["yc"]].copy()


_TAU, _ELEV_OUT = OUT.reference_time, OUT.elevator_out
_T, _REASON, _RMS, _NMAE, _GATE, _TERM, _TRUNC, _N = (
    OUT.t,
    OUT.reason,
    OUT.rms,
    OUT.nmae,
    OUT.gate,
    OUT.terminated,
    OUT.truncated,
    OUT.samples,
)
_NTR = OUT.tracked_errors
_ARRAYS = tuple((key, OUT[field]) for key, field in INFO_ARRAYS)
_FINAL = tuple((key, OUT[field]) for key, field in INFO_FINAL_ARRAYS)


def info_from_out(out: np.ndarray, ep: Episode) -> dict:
    """The info dict of one env from its OUT row (views of a fresh array; nothing is shared). The
    episode summaries (per-output RMS, max |u|, RMS u) are added on the episode's last step."""
    v = out.tolist()
    info = {
        "t": v[_T],
        "termination": TERMINATION_REASONS[int(v[_REASON])],
        "rms_error_deg": v[_RMS],
        "nmae": v[_NMAE],
        "residual_gate": v[_GATE],
        "reference_time": v[_TAU],
        "elevator_out": bool(v[_ELEV_OUT]),
        "plant_params": ep.plant,
        "design_params": ep.design,
        "scenario": ep.scenario,
    }
    for key, sl in _ARRAYS:
        info[key] = out[sl]
    if v[_TERM] or v[_TRUNC]:
        for key, sl in _FINAL:
            info[key] = out[sl]
        info["samples"] = int(v[_N])
        info["tracked_errors"] = int(v[_NTR])
    return info
