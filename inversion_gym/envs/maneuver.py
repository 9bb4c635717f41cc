"""The single maneuver environment (``InversionGym/Maneuver-v0`` and the per-task ids)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import validation
from ..inversion import tracked_slots
from .batch import EpisodeBatch, info_from_out
from .config import EnvConfig, draw_episode
from .kernel import TIERED
from .layout import OBS, OBS_CLIP, OBS_SCALE_TEXT, OUT, S, W

__all__ = ["ManeuverEnv", "check_action", "RENDER_HISTORY"]

#: Samples of the present episode that a rendering env keeps (the most recent; memory stays bounded).
RENDER_HISTORY = 20_000


class Trace:
    """The samples a rendering env keeps: time, state, surfaces, rate command, tracking errors, the
    commanded outputs and the TASKS index of the loop flying, in growing arrays. Past ``maxlen`` samples the
    oldest half is dropped, so between ``maxlen // 2`` and ``maxlen`` of the most recent stay."""

    FIELDS = (("t", 1), ("x", 7), ("u", 3), ("yc", 3), ("error", 3), ("commanded", 3), ("task", 1))

    def __init__(self, maxlen: int = RENDER_HISTORY, capacity: int = 2048):
        self.maxlen = maxlen
        self._data = np.empty((min(capacity, maxlen), sum(n for _, n in self.FIELDS)))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, values) -> None:
        """Keep one sample: a sequence of the fields' values in ``FIELDS`` order."""
        if self._n == len(self._data):
            if self._n >= self.maxlen:
                keep = self.maxlen // 2
                self._data[:keep] = self._data[self._n - keep : self._n]
                self._n = keep
            else:
                grown = np.empty((min(2 * len(self._data), self.maxlen), self._data.shape[1]))
                grown[: self._n] = self._data[: self._n]
                self._data = grown
        self._data[self._n] = np.concatenate([np.atleast_1d(v) for v in values])
        self._n += 1

    def arrays(self) -> list[np.ndarray]:
        """Views of each field over the kept samples (``t`` as a 1-D array)."""
        out, at = [], 0
        for name, n in self.FIELDS:
            block = self._data[: self._n, at : at + n]
            out.append(block[:, 0] if name in ("t", "task") else block)
            at += n
        return out

    def __getitem__(self, i: int) -> tuple:
        row = self._data[: self._n][i]
        out, at = [], 0
        for name, n in self.FIELDS:
            out.append(row[at] if name in ("t", "task") else row[at : at + n])
            at += n
        return tuple(out)


def check_action(action, shape: tuple) -> np.ndarray:
    """A valid action (float32 kept, else as float64); ValueError naming the problem otherwise. NaN
    and inf are caught by the kernels, before anything changes."""
    if type(action) is not np.ndarray:
        try:
            action = np.asarray(action)
        except Exception as exc:  # ragged lists and the like
            raise ValueError(f"action must be an array of shape {shape}: {exc}") from None
    if action.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {action.shape}")
    if action.dtype.kind not in "fiu":
        raise ValueError(f"action must have a real numeric dtype, got {action.dtype}")
    if action.dtype == np.float32:
        return action
    return action.astype(np.float64, copy=False)


class ManeuverEnv(gym.Env):
    """
    ## Description

    A roll-coupled fighter (7 states: p, q, r, alpha, beta, phi, theta; 3 surfaces: aileron, rudder,
    elevator) flies a nonlinear maneuver under the nonlinear-inversion controller of the seed paper
    (inner loop Eq. 6 / 31, outer loop of the chosen ``task``). The aircraft's stability derivatives may
    differ from the controller's design model (``uncertainty``). The agent either adds a **residual**
    to the inversion command (default) or commands the surfaces **directly** (pure RL).

    The inversion runs at ``1 / control_dt`` Hz (default 200 Hz) holding the surfaces between samples;
    the plant and the controller's integrators are integrated by ``substeps`` RK4 steps per sample. The
    agent acts every ``action_repeat`` samples (default 1: 200 Hz), its action held meanwhile.

    Tasks: ``"phi_alpha_beta"`` (Eqs. 12, 21), ``"phi_theta_beta"`` (Eqs. 25, 30), ``"p_alpha_beta"``
    (Eqs. 31, 35, 39).

    **Maneuver sequences** (``sequence``; ``InversionGym/Sequence-v0``: random three-phase sequences over
    12 s): the command selector of the paper's Fig. 1 switches the outer loop in flight. Each phase
    (``envs.sequence.Phase``: task, terminal values, lambda_c, start, whole ``rolls``) flies its loop from
    its start; at a switch the new reference starts at rest from the outputs of that moment (the p task's
    from the present p_c), the new loop's integrators are solved so that the rate command y_c does not jump
    (bumpless, as ``InversionController.switch``), and a phase's terminal bank is an attitude (the angle equal
    to it modulo 360 deg nearest the bank at the switch, plus ``rolls`` turns). Random sequences cycle a
    roll (phi*, alpha*, beta*), a pull-up (phi*, theta*, beta*) and a roll-rate hold (p*, alpha*, beta*),
    phase k starting at k * duration / n_phases, values from ``envs.sequence.SEQUENCE_ENVELOPES``: roll
    phi* [-60, 60] deg plus -1 to 1 turns, alpha* [0, 10], beta* [-3, 3], lambda_c [1, 1.5]; pull-up phi*
    [-60, 60], theta* [-20, 40], beta* [-3, 3], lambda_c [1.5, 3]; roll-rate hold p* [-150, 150] deg/s,
    alpha* [0, 15], beta* [-3, 3], lambda_c [1.5, 3]. A sequence with one phase is the single-task env
    bit for bit.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``: (aileron, rudder, elevator). Finite values outside [-1, 1] are
    clipped; NaN or inf, a wrong shape or a non-numeric dtype raise ``ValueError``.

    * ``action_mode="residual"``: surface command = inversion command + ``action * residual_scale_deg``
      (default 4 deg per surface). A zero action is exactly the inversion baseline.
      ``residual_gate_deg_s2=(low, high)`` engages the residual where the design model is wrong: the
      residual is multiplied by a gate, the running maximum over the episode of
      ``clip((m - low) / (high - low), 0, 1)`` with m the model mismatch at the end of each control
      step, ``max over (p, q, r) of |measured angular acceleration - the design model's|`` in deg/s^2
      (the design model fed the measured state and surface positions). Once engaged it stays engaged
      (``info["residual_gate"]``). On the nominal aircraft the design model's moment equations are
      exact, m = 0 and any action is the baseline. Default None: no gate, authority 1.
      ``incremental_deg=(da, dr, de)`` adds to the base law the incremental correction of every control
      sample (``inversion_gym.incremental``): ``-D1_d(alpha)^-1 m`` with m the mismatch at the sample (as
      for the gate) and D1_d the design model's (p, q, r) rows of B, each surface's entry within the given
      bound (deg). A zero action then flies the incremental expert at the control rate, whatever
      ``action_repeat``; the gate scales the residual only. Default None: no correction.
      ``incremental_hold=True`` zeroes it while the anti-windup holds the integrators (the law commanding a
      surface beyond its limit; with a ``saturation`` that has the anti-windup), so that it acts within the
      surfaces' authority only. Default False.
      ``lag_compensation=lambda`` (0 < lambda <= 1; realistic actuators) passes the total command through
      the inverse of the actuators' first-order lag at every control sample: the surface is commanded to
      ``delta + (u - delta) lambda / (1 - exp(-control_dt / actuator_tau))`` from its measured position
      delta, so that it closes the share lambda of its gap to the law's u in one sample instead of
      ``1 - exp(-dt / tau)`` (lambda = 1: the next sample reaches u while the rate and position limits
      allow). Default None: off (with ideal actuators it has nothing to compensate).
    * ``action_mode="direct"``: surface command = ``action * position_limits_deg``.
    * ``clip_command=True`` clips the total command to ``position_limits_deg`` (default False; the
      realistic actuators limit the position in any case). ``clip_inversion=True`` (residual mode)
      clips the inversion command to the limits before the residual is added, so that the residual
      keeps its authority when the law asks for more than a surface has (default False).

    ## Observation Space

    ``Box(-10, 10, (36,), float32)`` (3 more with ``observe_mismatch=True``, then 13 more with
    ``observe_command=True``, then 4 more with ``sequence``),
    each entry divided by a fixed scale (the active task's) and clipped to [-10, 10]:

    @@OBSERVATION_TABLE@@

    Everything the inversion law reads (state, integrators, reference and its derivatives) is in it,
    and so is the command the law produced. The mismatch (entries 36-38) is what incremental NDI feeds
    back (``agents.IncrementalExpert``); it is zero on the nominal aircraft, where the design model's
    moment equations are exact. The command block (``observe_command``) is the commanded maneuver that
    scores the flight, with how far it still has to go and its lambda_c: with them the maneuver ahead is
    known (Eq. 40 is a fixed linear filter), which a saturation-aware policy needs to plan a roll it cannot
    fly at the commanded rate. With ``sequence`` the last four entries are the active task one-hot
    (TASKS order: phi_alpha_beta, phi_theta_beta, p_alpha_beta) and the time to the next switch (to the
    episode's end after the last one) over ``duration``; the other entries follow the active task.

    ## Rewards

    Per control sample, ``1 - mean_i min(|e_i| / s_i, 1)`` with the three tracking errors e_i and
    ``s_i = reward_error_scale_deg`` (one number or one per output; default 1 deg;
    ``reward_rate_scale_deg_s`` = 5 deg/s for p - p_c);
    averaged over the ``action_repeat`` samples, minus ``residual_penalty * mean(action^2)`` (default
    0.1; times the gate squared, averaged over the samples, with ``residual_gate_deg_s2``), minus
    ``departure_penalty`` (default 100) on a termination. The best possible step reward
    is 1; the inversion baseline on the nominal aircraft earns about 0.98 to 0.995 per step.

    ## Starting State

    Trim: x(0) = 0 except alpha(0) = alpha0 = 1.5 deg, surfaces and integrators zero, the reference at
    rest at the initial outputs (Sec. V). The maneuver is a paper scenario (``options={"scenario": case}``,
    case in nominal, offnominal_II, offnominal_I) or random: terminal values and lambda_c drawn uniformly
    from ``envelope`` (defaults: phi_alpha_beta phi* [-360, 360], alpha* [0, 10], beta* [-3, 3] deg,
    lambda_c [1, 3]; phi_theta_beta phi* [-60, 60], theta* [-20, 40], beta* [-3, 3] deg, lambda_c
    [1.5, 3]; p_alpha_beta p* [-150, 150] deg/s with p_c = p* (1 - exp(-1.5 t)), alpha* [0, 15],
    beta* [-3, 3] deg, lambda_c [1.5, 3]).

    Reset options: ``scenario``, ``plant_params``, ``design_params`` (AircraftParams, condition name or
    mapping), ``reference`` (a ``Reference``), ``fault`` (``Fault``, mapping or ``"type:surface[:time[:value]]"``),
    ``sequence`` (a list of phases, for an env made with ``sequence``; such an env takes no ``scenario``
    or ``reference``).
    Unknown options raise ``ValueError`` listing the valid ones.

    ## Episode End

    * Truncation after ``duration`` seconds (default 8 s; 1600 steps at the defaults), with
      ``info["termination"] = "time_limit"``.
    * Termination, ``info["termination"]`` naming the reason: ``"alpha_limit"`` (|alpha| >
      ``alpha_limit_deg`` = 35; the paper's (phi, theta, beta) maneuver reaches 33.4 deg and D1 is singular
      near 41 deg), ``"beta_limit"`` (|beta| > 15 deg), ``"theta_limit"`` (|theta| > 80 deg,
      near the Euler singularity), ``"singular_M"``, ``"singular_M1"``, ``"singular_M2"`` (the law's D1, G1
      or G2 has |det| below ``singular_tol`` = 1e-2 of its trim value), ``"non_finite"`` (the integration
      overflowed; the last finite state is kept). Observations and rewards are always finite. In a sequence,
      a switch into a loop singular at the present state ends the episode with that loop's
      ``"singular_..."`` reason.

    ## Arguments

    ```python
    gym.make("InversionGym/Maneuver-v0", task="phi_alpha_beta", uncertainty="none", spread=0.3,
             action_mode="residual", actuators="ideal", render_mode=None)  # and any argument below
    ```

    * ``task``: one of the three above. Per-task ids ``InversionGym/PhiAlphaBeta-v0``,
      ``InversionGym/PhiThetaBeta-v0``, ``InversionGym/PAlphaBeta-v0``.
    * ``uncertainty``: ``"none"`` (aircraft = ``design_condition``, keeping the small control forces the
      design model drops), ``"paper"`` (aircraft on the other flight condition, as in Sec. V),
      ``"uniform"`` (each of ``uncertain_derivatives``, default every aerodynamic derivative, scaled by
      an independent factor in [1 - spread, 1 + spread], drawn per episode from the reset seed; with
      ``nominal_fraction`` > 0 that fraction of the episodes flies the unperturbed aircraft).
    * ``design_condition``: ``"I"`` (default) or ``"II"``: the controller's model.
    * ``actuators``: ``"ideal"`` (the paper's: surfaces follow commands) or ``"realistic"``: position
      limits ``position_limits_deg`` (21.5, 30, 25), rate limits ``rate_limits_deg_s`` (80, 120, 60) and a
      first-order lag ``actuator_tau`` = 1/20.2 s (AeroBench F-16 figures). ``delay_steps``: transport
      delay of k control steps. The inversion law does not know the limits.
    * ``control_dt`` (0.005 s), ``substeps`` (1), ``action_repeat`` (1), ``duration`` (8 s).
    * ``observe_mismatch`` (False): append the model mismatch to the observation (39 entries).
    * ``observe_command`` (False): append the commanded maneuver, its distance to go and lambda_c (13 entries).
    * ``saturation`` (None: the paper's law): the law's saturation-aware options (``inversion_gym.saturation``),
      ``"anti_windup"`` (the integrators hold while the law commands a surface beyond its position limit),
      ``"governor"`` (the Eq. (40) references run on their own time tau, slowed while the commands exceed the
      limits), ``"allocation"`` (an aileron beyond its limit is set to it and the rudder re-solved from the
      yaw row of the design model's D1, so that the sideslip keeps what the law asks), ``"attitude"`` (beyond
      |theta| = 70 deg the law's alpha reference moves, 3 deg per deg of theta, in the direction that turns
      theta away from its limit, and the integrators hold; not for the (phi, theta, beta) task),
      ``"reconfigure"`` (a surface monitor compares the elevator's measured position with the actuator
      model's one-step prediction; once it has missed by more than 0.1 deg on 4 samples in a row, the
      elevator floats or sticks and the law latches to one that gives up the roll angle, holds the sideslip
      at -12 deg and flies alpha toward the commanded alpha clipped to +-1 deg with the roll rate, through
      the -p beta term of alpha'; not for the (phi, theta, beta) task), any of them joined by "+" in that
      order (``"anti_windup+governor"``, ``"anti_windup+governor+attitude"``,
      ``"anti_windup+governor+attitude+reconfigure"``, ...), a mapping of ``Saturation``'s fields or a
      ``Saturation``. The law knows the position limits, the actuator model and its design model and
      measures the surface positions, never knows the aircraft. The maneuver is scored against the commanded
      references z_c(t) in any case: the tracking errors in the reward, the info and observation entries
      0-2 are against them, while entries 17-25 hold the reference the law flies (the governed one).
    * ``turbulence`` (``"none"``): Dryden turbulence of MIL-F-8785C at condition I's airspeed and altitude
      (933.2 ft/s, 20,000 ft; ``inversion_gym.turbulence``): ``"light"``, ``"moderate"``, ``"severe"``
      (sigma 3.65, 7.3, 21.05 ft/s on u, v and w, scales 1750 ft, from the spec's high-altitude chart at
      probabilities of exceedance 1e-2, 1e-3, 1e-5), a sigma in ft/s, or a mapping (``level``,
      ``airspeed_ft_s``, ``altitude_ft``, ``wingspan_ft`` = 38.4, ``condition``). The gusts (u_g, v_g,
      w_g; p_g, q_g, r_g) are sampled exactly at ``control_dt`` from an episode key drawn from the reset
      seed (after the maneuver and the aircraft, which are those of still air), held over each control
      step, and move the aerodynamic terms of Eq. (1) to alpha - w_g/V, beta - v_g/V, p - p_g, q - q_g,
      r - r_g (docs/turbulence.md). ``info["gust"]`` holds them at each sample (zeros in still air).
    * ``sensor_noise`` (``"none"``): ``"typical"`` (white noise of sigma 0.14 deg/s on the rate gyros, 0.573
      deg on the attitude, 0.1 deg on alpha and beta, ISRN Aerospace Eng. 2014 Table 3, plus a constant bias
      per episode of sigma 0.0057, 0.0115, 0.0286 deg/s on p, q, r and 0.09 deg on theta, the magnitudes of
      NASA's flight-estimated biases of the GTM T-2; docs/turbulence.md), or a mapping ``{"rate_gyro" |
      "attitude" | "air_data": sigma or (noise, bias)}`` (``inversion_gym.sensors``). The law, its integrators
      and the observation see the measured state; the reward, the info errors and the episode statistics score
      the true one. The mismatch (``observe_mismatch``, the gate) is then the measured rates differentiated
      over each control step, low-passed with 0.02 s, minus the design model's accelerations at the measured
      state through the same low-pass.
    * ``attitude_filter_s`` (None: off): with ``sensor_noise``, the law and the agent see (phi, theta) from a
      complementary filter of this time constant in s (0 < tau <= 100; the benchmark's ``filtered+NAME`` rows
      fly ``inversion_gym.ATTITUDE_FILTER_S`` = 2): the estimate is carried over each sample by the Euler
      kinematics of Eq. (1) from the measured rates (Heun's rule) and pulled toward the measured attitude by
      1 - exp(-control_dt / tau) (``inversion_gym.sensors.complementary_attitude``). It starts converged, as
      if it had flown the steady flight before the episode. At tau = 2 s the typical noise (0.573 deg on the
      attitude, 0.14 deg/s on the gyros) leaves 0.023 deg on the estimate; a roll-gyro bias b leaves about
      b tau. Without sensor errors the law sees the true state and the filter is off.
    * ``sequence`` (None: one task per episode): ``"random"`` (three phases drawn per episode), a phase
      count, a list of phases (``Phase`` or mappings ``{"task", "terminal", "lambda_c", "start",
      "rolls"}``; the first starting at 0, each start on the agent's step grid and before ``duration``), or
      ``{"phases" | "n_phases" | "tasks": ...}`` (``envs.sequence.SequenceSpec``); see the Description.
      ``task`` and ``envelope`` are then not read. ``info["rms_error_deg"]`` pools every tracked-angle
      error of every phase (``info["tracked_errors"]`` of them on the last step); the per-output entries
      are slot by slot across phases.
    * ``residual_scale_deg``, ``residual_gate_deg_s2``, ``incremental_deg``, ``incremental_hold``, ``lag_compensation``,
      ``reward_error_scale_deg``, ``reward_rate_scale_deg_s``, ``residual_penalty``, ``departure_penalty``,
      ``alpha_limit_deg``, ``beta_limit_deg``, ``theta_limit_deg``, ``singular_tol``, ``envelope``, ``fault``:
      as above.
    * Every numeric argument has a physical range (``inversion_gym.envs.config.BOUNDS``,
      ``INTEGER_BOUNDS``, ``ENVELOPE_BOUNDS``, ``FAULT_BOUNDS``; for example ``control_dt`` in [1e-5, 1] s,
      ``substeps`` up to 1000, envelope rolls within +-1080 deg and lambda_c up to 100/s, one agent step
      ``control_dt * action_repeat`` no longer than ``duration``); beyond it the argument is a ValueError
      naming it, within it the output is finite.
    * ``render_mode``: ``"rgb_array"`` returns the episode so far (at least its last 10,000 samples, at
      most ``RENDER_HISTORY`` = 20,000) as paper-style time histories with the commanded outputs, beside an
      attitude indicator (the horizon and pitch ladder against a fixed aircraft symbol, the bank pointer,
      and in magenta the commanded attitude: the horizon the aircraft would see on command) and the
      aircraft seen by a chase camera (its attitude, the velocity vector from alpha and beta, the surfaces'
      deflections drawn 3x), with the time and, in a sequence, the loop flying; ``"human"`` shows them
      in a matplotlib window. ``metadata["render_fps"]`` is the agent's rate, 1 / (control_dt *
      action_repeat), so that gymnasium's ``RecordVideo`` (``pip install moviepy``, in the ``[video]``
      extra) plays an episode in real time; frames after the first are blitted (``plotting.LiveFigure``).

    ## Info

    ``t``, ``termination`` ("" while flying), ``u_inv`` (inversion command, rad), ``u_applied``
    (surfaces, rad), ``tracking_error_deg`` (deg; deg/s for p - p_c), ``rms_error_deg`` (running RMS
    over the tracked angles: phi/alpha|theta/beta, or alpha/beta for the p task), ``nmae`` (running mean
    absolute error of each tracked angle divided by the range its reference has covered, at least 1
    deg, averaged), ``residual_gate`` (the residual's present authority, 1 without a gate),
    ``reference_time`` (tau, the time of the references the law flies: t unless the governor slows them),
    ``elevator_out`` (True once the reconfiguration option's surface monitor has found the elevator not
    answering and the law flies the elevator-out law; False without the option),
    ``gust`` (u_g, v_g, w_g in ft/s, p_g, q_g, r_g in rad/s at the present sample; zeros in still air),
    ``plant_params``, ``design_params`` and ``scenario``; on the episode's last step
    also ``rms_error_deg_per_output``, ``max_abs_u_deg``, ``rms_u_deg`` (per output or surface, over
    every control sample of the episode), ``samples`` and ``tracked_errors`` (the tracked-angle errors
    ``rms_error_deg`` pools).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid choices are {self.metadata['render_modes']}")
        self.config = EnvConfig.from_kwargs(**kwargs)
        self.render_mode = render_mode
        # frames at the agent's rate: a recorded video (gymnasium's RecordVideo) plays in real time
        step = self.config.control_dt * self.config.action_repeat
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / step}
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Box(-OBS_CLIP, OBS_CLIP, (self.config.obs_dim,), np.float32)
        self._batch = EpisodeBatch(self.config, 1)
        self._history: Trace | None = None
        self._frame = None  # (the history it shows, LiveFigure) of the last render
        self._fig = None
        self._closed = False
        self._bind_rows()

    def _bind_rows(self) -> None:
        """Views of the batch's row and a scratch array for the kernel (rebuilt after a copy)."""
        self._s, self._c, self._g = self._batch.S[0], self._batch.C[0], self._batch.G
        self._w = np.empty(W.size)

    def _snapshot(self):
        rng = self._np_random
        return (
            rng,
            None if rng is None else rng.bit_generator.state,
            self._np_random_seed,
            self._batch.S.copy(),
            self._batch.C.copy(),
            list(self._batch.episodes),
        )

    def _restore(self, saved) -> None:
        rng, rng_state, seed, S, C, episodes = saved
        if rng is not None:
            rng.bit_generator.state = rng_state
        self._np_random, self._np_random_seed = rng, seed
        self._batch.S[:] = S
        self._batch.C[:] = C
        self._batch.episodes[:] = episodes

    def __getstate__(self):
        state = dict(self.__dict__)
        for key in ("_s", "_c", "_g", "_w", "_fig", "_frame"):
            state.pop(key, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._fig = self._frame = None
        self._bind_rows()

    @property
    def episode(self):
        return self._batch.episodes[0]

    @property
    def state(self) -> np.ndarray:
        """A copy of the aircraft state x = (p, q, r, alpha, beta, phi, theta) at the present sample."""
        return self._batch.states()[0]

    @property
    def rate_command(self) -> np.ndarray:
        """A copy of the rate command y_c = (p_c, q_c, r_c) at the present sample."""
        return self._batch.rate_commands()[0]

    @property
    def measured_state(self) -> np.ndarray:
        """A copy of the state as the sensors measure it at the present sample (the true state without
        ``sensor_noise``): what the law and the agent see."""
        if self.config.sensor_noise is None:
            return self.state
        return self._s[S["measured"]].copy()

    @property
    def law_command(self) -> np.ndarray:
        """A copy of the law's surface command (da, dr, de) at the present sample, rad (the residual's base)."""
        return self._s[S["u_inv"]].copy()

    @property
    def actuator_positions(self) -> np.ndarray:
        """A copy of the actuators' positions (da, dr, de) at the present sample, rad."""
        return self._s[S["actuators"]].copy()

    @property
    def time(self) -> float:
        """The present sample's time, s."""
        return float(self._s[S.t])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._check_open()
        seed = validation.seed("reset seed", seed)
        options = validation.mapping("reset options", options)
        saved = self._snapshot()
        try:
            super().reset(seed=seed)
            ep = draw_episode(self.config, self.np_random, options)
            self._batch.load(0, ep)
            obs = np.empty((1, self.config.obs_dim), np.float32)
            out = np.zeros((1, OUT.size))
            self._batch.reset_rows(np.zeros(1, dtype=np.int64), obs, out)
        except Exception:  # a rejected reset leaves the env, its episode and its RNG as they were
            self._restore(saved)
            raise
        if self.render_mode is not None:
            self._history = Trace()
            self._record(out[0])
        return obs[0], info_from_out(out[0], ep)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the env is closed; make a new one")

    def step(self, action):
        self._check_open()
        ep = self._batch.episodes[0]
        if ep is None:
            raise RuntimeError("call reset() before step()")
        a = check_action(action, (3,))
        obs = np.empty(self.observation_space.shape, np.float32)
        out = np.empty(OUT.size)
        kobs = obs if self.config.sequence is None else np.empty(self.config.kernel_obs_dim, np.float32)
        if not TIERED["step_single"](self._s, self._c, self._g, a, kobs, out, self._w):
            raise ValueError(f"action must be finite, got {np.asarray(action).tolist()}")
        if self.config.sequence is not None:  # the selector: a due switch, then the sequence's entries
            if out[OUT.terminated] == 0.0 and out[OUT.truncated] == 0.0:
                self._batch.switch_due(np.zeros(1, np.int64), kobs[None], out[None])
            self._batch.sequence_obs(np.zeros(1, np.int64), kobs[None], obs[None])
        if self._history is not None:
            self._record(out)
        info = info_from_out(out, ep)
        return obs, float(out[OUT.reward]), bool(out[OUT.terminated]), bool(out[OUT.truncated]), info

    # rendering --------------------------------------------------------------------------------------
    def _record(self, out) -> None:
        commanded = self._s[S["ref"]][:3].copy()  # the commanded maneuver z_c(t) (the score's reference)
        self._history.append(
            (
                out[OUT.t],
                self.state,
                out[OUT["u_applied"]].copy(),
                self.rate_command,
                np.radians(out[OUT["error"]]),
                commanded,
                self._s[S.task],
            )
        )

    def _caption(self) -> str:
        ep, cfg = self._batch.episodes[0], self.config
        if ep.scenario is not None:
            flown = f"the paper's {ep.scenario} scenario"
        elif cfg.uncertainty == "uniform":
            flown = f"uncertainty uniform (spread {cfg.spread})"
        else:
            flown = f"uncertainty {cfg.uncertainty}"
        if cfg.sequence is not None:
            return f"sequence of outer loops, {flown}, actuators {cfg.actuators}"
        return f"{cfg.task}, {flown}, actuators {cfg.actuators}"

    def _figure(self):
        """The episode's frame drawer: built once per episode, then drawn over (``plotting.LiveFigure``)."""
        from ..plotting import LiveFigure

        if self._frame is None or self._frame[0] is not self._history:
            task = "sequence" if self.config.sequence is not None else self.config.task
            self._frame = (self._history, LiveFigure(task, self.config.duration))
        return self._frame[1]

    def _rgb(self) -> np.ndarray:
        t, x, u, yc, err, ref, tasks = self._history.arrays()
        if self.config.sequence is None:
            err, tasks = err[:, tracked_slots(self.config.task)], None
        return self._figure().frame(t, x, u, yc, err, ref, self._caption(), tasks)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if not len(self._history or ()):
            raise RuntimeError("call reset() before render()")
        rgb = self._rgb()
        if self.render_mode == "rgb_array":
            return rgb
        import matplotlib.pyplot as plt

        if self._fig is None:
            self._fig = plt.figure(figsize=(rgb.shape[1] / 100, rgb.shape[0] / 100), dpi=100)
        self._fig.clf()
        self._fig.figimage(rgb, resize=True)
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self):
        self._closed = True
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None


def observation_table() -> str:
    """The card's observation table, from the observation layout."""
    lines = ["| index | entry | scale |", "|---|---|---|"]
    for span, name, doc in OBS.table():
        lines.append(f"| {span} | {doc} | {OBS_SCALE_TEXT[name]} |")
    return "\n    ".join(lines)


ManeuverEnv.__doc__ = ManeuverEnv.__doc__.replace("@@OBSERVATION_TABLE@@", observation_table())
