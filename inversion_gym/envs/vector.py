"""The native batched environment: N aircraft stepped together in one numba kernel."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import validation
from ..jit import announce_compile
from .batch import INFO_ARRAYS, INFO_FINAL_ARRAYS, EpisodeBatch
from .config import EnvConfig, draw_episode
from .kernel import step_serial
from .layout import OBS_CLIP, OUT, TERMINATION_REASONS, S
from .maneuver import ManeuverEnv, check_action

__all__ = ["ManeuverVectorEnv", "MAX_ENVS"]

#: The most sub-envs one batch takes (their state and constant rows alone are then about 1.4 GB).
MAX_ENVS = 1_000_000

_REASONS = np.array(TERMINATION_REASONS)


def _reasons(codes: np.ndarray) -> np.ndarray:
    """TERMINATION_REASONS of the codes, as fixed-width strings ("" where the episode goes on)."""
    names = np.zeros(codes.shape, dtype=_REASONS.dtype)  # all "": cheaper than gathering every entry
    ended = np.flatnonzero(codes)
    names[ended] = _REASONS[codes[ended].astype(np.int64)]
    return names


class ManeuverVectorEnv(VectorEnv):
    """N ``ManeuverEnv``s in array code, with the same semantics (see ``ManeuverEnv``'s card).

    ``gym.make_vec("InversionGym/Maneuver-v0", num_envs=N, vectorization_mode="vector_entry_point", **kwargs)``.

    * Seeding: ``reset(seed=s)`` seeds sub-env i with ``s + i`` (a list seeds each); sub-env i then
      draws exactly what a single env reset with seed ``s + i`` draws, episode after episode.
    * ``autoreset_mode`` (gymnasium 1.x): ``"NextStep"`` (default) — the step after an episode ends
      resets that sub-env and returns its first observation with reward 0 and no flags;
      ``"SameStep"`` — the ended sub-env is reset within the step that ended it, and the step returns
      its first observation and info; the last observation and info of the ended episode are in
      ``info["final_obs"]`` and ``info["final_info"]`` (masks ``_final_obs``, ``_final_info``);
      ``"Disabled"`` — ended sub-envs stay ended until ``reset(options={"reset_mask": m})``.
    * ``info`` holds arrays over the sub-envs: ``t``, ``termination``, ``u_inv``, ``u_applied``,
      ``tracking_error_deg``, ``rms_error_deg``, ``nmae``, ``residual_gate``, ``samples``, and the episode summaries
      ``rms_error_deg_per_output``, ``max_abs_u_deg``, ``rms_u_deg`` (filled on a sub-env's last step,
      zero otherwise). Each key has gymnasium's mask ``_key``: all True for the per-step keys, the
      sub-envs whose episode ended at this step for the episode summaries and ``samples``.
    * Steps run in parallel threads (numba) from ``parallel_threshold`` sub-envs on (default 64).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        parallel_threshold: int = 64,
        render_mode: str | None = None,
        **kwargs,
    ):
        validation.integer("num_envs", num_envs, low=1, high=MAX_ENVS)
        validation.integer("parallel_threshold", parallel_threshold, low=1)
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            valid = [m.value for m in AutoresetMode]
            raise ValueError(f"unknown autoreset_mode {autoreset_mode!r}; valid choices are {valid}") from None
        if render_mode is not None:
            raise ValueError("ManeuverVectorEnv does not render; use a single ManeuverEnv with render_mode")
        self.config = EnvConfig.from_kwargs(**kwargs)
        announce_compile(step_serial)  # a fresh install or a new code version compiles the kernels once
        self.num_envs = int(num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.single_observation_space = spaces.Box(-OBS_CLIP, OBS_CLIP, (self.config.obs_dim,), np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._batch = EpisodeBatch(self.config, self.num_envs)
        self._rngs = [None] * self.num_envs
        self._obs = np.zeros((self.num_envs, self.config.obs_dim), np.float32)
        self._pending = np.zeros(self.num_envs, dtype=bool)  # NextStep: reset on the next step
        self._parallel = self.num_envs >= parallel_threshold
        self._options = None
        self._started = False  # set by the first reset of every sub-env

    @property
    def episodes(self):
        return list(self._batch.episodes)

    @property
    def states(self) -> np.ndarray:
        """A copy of the sub-envs' aircraft states x (N, 7) at the present samples."""
        return self._batch.states()

    @property
    def commanded(self) -> np.ndarray:
        """A copy of the commanded outputs z_c (N, 3) at the present samples (the active task's outputs)."""
        return self._batch.S[:, S["ref"]][:, :3].copy()

    @property
    def active_tasks(self) -> np.ndarray:
        """The TASKS index of each sub-env's outer loop flying now (N,) (a sequence switches it)."""
        return self._batch.S[:, S.task].astype(np.int64)

    @property
    def rate_commands(self) -> np.ndarray:
        """A copy of the sub-envs' rate commands y_c = (p_c, q_c, r_c) (N, 3) at the present samples."""
        return self._batch.rate_commands()

    def _seeds_of(self, seed) -> list:
        """One seed per sub-env, each None or an integer >= 0 (checked before anything changes)."""
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            return [validation.seed("reset seed", seed) + i for i in range(self.num_envs)]
        try:
            if isinstance(seed, (str, bytes)):
                raise TypeError
            seeds = list(seed)
        except TypeError:
            raise ValueError(f"reset seed must be None, an integer >= 0 or one per sub-env, got {seed!r}") from None
        if len(seeds) != self.num_envs:
            raise ValueError(f"reset: {len(seeds)} seeds given for {self.num_envs} envs")
        return [validation.seed(f"reset seed[{i}]", s) for i, s in enumerate(seeds)]

    def _seed(self, seeds: list, rows: np.ndarray) -> None:
        """Seed the sub-envs of ``rows`` (the ones reset): a sub-env outside a reset mask keeps its own
        stream, as in gymnasium's ``SyncVectorEnv``."""
        for i in rows:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])

    def _reset_rows(self, rows: np.ndarray, obs: np.ndarray, out: np.ndarray, options) -> None:
        for i in rows:
            self._batch.load(int(i), draw_episode(self.config, self._rngs[i], options))
        self._batch.reset_rows(rows.astype(np.int64), obs, out)

    def reset(self, *, seed=None, options: dict | None = None):
        self._check_open()
        options = validation.mapping("reset options", options)
        seeds = self._seeds_of(seed)
        mask = options.pop("reset_mask", None)
        if mask is not None and np.asarray(mask).shape != (self.num_envs,):
            raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {np.asarray(mask).shape}")
        rows = np.arange(self.num_envs) if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))
        saved = self._snapshot()
        try:
            self._seed(seeds, rows)
            out = np.zeros((self.num_envs, OUT.size))
            obs = self._obs.copy()
            self._reset_rows(rows, obs, out, options)
        except Exception:  # a rejected reset leaves every sub-env, its RNG and the stored options as they were
            self._restore(saved)
            raise
        self._obs[:] = obs
        self._options = options
        self._started = all(ep is not None for ep in self._batch.episodes)
        self._pending[rows] = False
        return self._obs.copy(), self._info(out)

    def _snapshot(self):
        states = [None if r is None else r.bit_generator.state for r in self._rngs]
        return list(self._rngs), states, self._batch.S.copy(), self._batch.C.copy(), list(self._batch.episodes)

    def _restore(self, saved) -> None:
        rngs, states, S, C, episodes = saved
        for rng, state in zip(rngs, states, strict=True):
            if rng is not None:
                rng.bit_generator.state = state
        self._rngs = rngs
        self._batch.S[:] = S
        self._batch.C[:] = C
        self._batch.episodes[:] = episodes

    def _check_open(self) -> None:
        if self.closed:  # VectorEnv.close sets it
            raise RuntimeError("the env is closed; make a new one")

    def step(self, actions):
        self._check_open()
        if not self._started:
            raise RuntimeError("call reset() before step()")
        A = check_action(actions, (self.num_envs, 3))
        if not A.flags.c_contiguous:
            A = np.ascontiguousarray(A)
        obs = np.empty((self.num_envs, self.config.obs_dim), np.float32)
        out = np.empty((self.num_envs, OUT.size))
        bad = self._batch.step(A, obs, out, self._parallel)
        if bad >= 0:
            raise ValueError(f"actions must be finite, got {A[bad].tolist()} for env {bad}")
        mode = self.metadata["autoreset_mode"]
        info_extra = {}
        if mode == AutoresetMode.NEXT_STEP and self._pending.any():
            rows = np.flatnonzero(self._pending)
            self._reset_rows(rows, obs, out, self._options)
            out[rows, OUT.reward] = 0.0
            out[rows, OUT.terminated] = 0.0
            out[rows, OUT.truncated] = 0.0
        terminated = out[:, OUT.terminated] > 0
        truncated = out[:, OUT.truncated] > 0
        done = terminated | truncated
        rewards = out[:, OUT.reward].copy()
        if mode == AutoresetMode.NEXT_STEP:
            self._pending = done.copy()
        elif mode == AutoresetMode.SAME_STEP and done.any():
            rows = np.flatnonzero(done)
            final_info = self._info(out.copy())
            info_extra = {
                "final_obs": obs.copy(),
                "_final_obs": done.copy(),
                "final_info": final_info,
                "_final_info": done.copy(),
            }
            reset_out = out.copy()
            self._reset_rows(rows, obs, reset_out, self._options)
            out[rows] = reset_out[rows]
        info = self._info(out)
        info.update(info_extra)
        return obs, rewards, terminated, truncated, info

    def _info(self, out: np.ndarray) -> dict:
        """Per-key arrays with gymnasium's ``_key`` masks: every sub-env's entry is valid for the per-step
        keys; the episode-end keys (``rms_error_deg_per_output``, ``max_abs_u_deg``, ``rms_u_deg``,
        ``samples``) are valid where that sub-env's episode ended at this step."""
        ended = (out[:, OUT.terminated] > 0) | (out[:, OUT.truncated] > 0)
        info = {
            "t": out[:, OUT.t],
            "termination": _reasons(out[:, OUT.reason]),
            "rms_error_deg": out[:, OUT.rms],
            "nmae": out[:, OUT.nmae],
            "residual_gate": out[:, OUT.gate],
            "reference_time": out[:, OUT.reference_time],
            "elevator_out": out[:, OUT.elevator_out] > 0.0,
            "samples": out[:, OUT.samples].astype(np.int64),
            "tracked_errors": out[:, OUT.tracked_errors].astype(np.int64),
        }
        for key, field in INFO_ARRAYS + INFO_FINAL_ARRAYS:
            info[key] = out[:, OUT[field]]
        final_keys = {"samples", "tracked_errors", *(key for key, _ in INFO_FINAL_ARRAYS)}
        for key in list(info):
            info[f"_{key}"] = ended.copy() if key in final_keys else np.ones(self.num_envs, dtype=bool)
        return info


ManeuverVectorEnv.__doc__ += "\n\nSingle-env card:\n" + (ManeuverEnv.__doc__ or "")
