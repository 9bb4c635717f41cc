"""The single maneuver environment (``InversionGym/Maneuver-v0`` and the per-task ids)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import kernel as K
from .batch import EpisodeBatch, info_from_out
from .config import EnvConfig, draw_episode

__all__ = ["ManeuverEnv", "check_action"]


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
    * ``action_mode="direct"``: surface command = ``action * position_limits_deg``.
    * ``clip_command=True`` clips the total command to ``position_limits_deg`` (default False; the
      realistic actuators limit the position in any case). ``clip_inversion=True`` (residual mode)
      clips the inversion command to the limits before the residual is added, so that the residual
      keeps its authority when the law asks for more than a surface has (default False).

    ## Observation Space

    ``Box(-10, 10, (36,), float32)`` (``(39,)`` with ``observe_mismatch=True``), each entry divided by a
    fixed scale and clipped to [-10, 10]:

    | index | entry | scale |
    |---|---|---|
    | 0-2 | tracking error z - z_c of the task's outputs (p task: p - p_c, alpha~, beta~) | 2 deg (p - p_c: 10 deg/s) |
    | 3-6 | controller integrators xi (w1, w2, w3, 0), p task (w_alpha, w_beta, 0, w_p) | 1 deg s |
    | 7-9 | rate errors p - p_c, q - q_c, r - r_c | 10 deg/s |
    | 10-16 | state p, q, r, alpha, beta, phi, theta | 3, 1, 1 rad/s; 0.5, 0.25, pi, 1 rad |
    | 17-19 | reference z_c | phi pi, alpha 0.5, theta 1, beta 0.25 rad; p_c 3 rad/s |
    | 20-22 | reference first derivative | 1 |
    | 23-25 | reference second derivative | 5 |
    | 26-28 | inversion command this step (da, dr, de) | position limits |
    | 29-31 | surfaces applied in the previous step | position limits |
    | 32-34 | rate command y_c = (p_c, q_c, r_c) | 3, 1, 1 rad/s |
    | 35 | t / duration | 1 |
    | 36-38 | only with ``observe_mismatch``: model mismatch, measured (p, q, r) accelerations - the design model's at the measured state and surface positions | 1 rad/s^2 |

    Everything the inversion law reads (state, integrators, reference and its derivatives) is in it,
    and so is the command the law produced. The mismatch (entries 36-38) is what incremental NDI feeds
    back (``agents.IncrementalExpert``); it is zero on the nominal aircraft, where the design model's
    moment equations are exact.

    ## Rewards

    Per control sample, ``1 - mean_i min(|e_i| / s_i, 1)`` with the three tracking errors e_i and
    ``s_i = reward_error_scale_deg`` (one number or one per output; default 1 deg;
    ``reward_rate_scale_deg_s`` = 5 deg/s for p - p_c);
    averaged over the ``action_repeat`` samples, minus ``residual_penalty * mean(action^2)`` (default
    0.1; times the gate squared, averaged over the samples, with ``residual_gate_deg_s2``), minus ``departure_penalty`` (default 100) on a termination. The best possible step reward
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
    mapping), ``reference`` (a ``Reference``), ``fault`` (``Fault``, mapping or ``"type:surface[:time[:value]]"``).
    Unknown options raise ``ValueError`` listing the valid ones.

    ## Episode End

    * Truncation after ``duration`` seconds (default 8 s; 1600 steps at the defaults), with
      ``info["termination"] = "time_limit"``.
    * Termination, ``info["termination"]`` naming the reason: ``"alpha_limit"`` (|alpha| >
      ``alpha_limit_deg`` = 35; the paper's (phi, theta, beta) maneuver reaches 33.4 deg and D1 is singular near 41 deg), ``"beta_limit"`` (|beta| > 15 deg), ``"theta_limit"`` (|theta| > 80 deg,
      near the Euler singularity), ``"singular_M"``, ``"singular_M1"``, ``"singular_M2"`` (the law's D1, G1
      or G2 has |det| below ``singular_tol`` = 1e-2 of its trim value), ``"non_finite"`` (the integration
      overflowed; the last finite state is kept). Observations and rewards are always finite.

    ## Arguments

    ```python
    gym.make("InversionGym/Maneuver-v0", task="phi_alpha_beta", uncertainty="none", spread=0.3,
             action_mode="residual", actuators="ideal", render_mode=None, **more)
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
    * ``residual_scale_deg``, ``residual_gate_deg_s2``, ``reward_error_scale_deg``, ``reward_rate_scale_deg_s``,
      ``residual_penalty``, ``departure_penalty``, ``alpha_limit_deg``, ``beta_limit_deg``,
      ``theta_limit_deg``, ``singular_tol``, ``envelope``, ``fault``: as above.
    * ``render_mode``: ``"rgb_array"`` returns the episode so far as paper-style time histories;
      ``"human"`` shows them in a matplotlib window.

    ## Info

    ``t``, ``termination`` ("" while flying), ``u_inv`` (inversion command, rad), ``u_applied``
    (surfaces, rad), ``tracking_error_deg`` (deg; deg/s for p - p_c), ``rms_error_deg`` (running RMS
    over the tracked angles: phi/alpha|theta/beta, or alpha/beta for the p task), ``nmae`` (running mean
    absolute error of each tracked angle divided by the range its reference has covered, at least 1
    deg, averaged), ``residual_gate`` (the residual's present authority, 1 without a gate),
    ``plant_params``, ``design_params`` and ``scenario``; on the episode's last step
    also ``rms_error_deg_per_output``, ``max_abs_u_deg``, ``rms_u_deg`` (per output or surface, over
    every control sample of the episode) and ``samples``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid choices are {self.metadata['render_modes']}")
        self.config = EnvConfig(**kwargs)
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Box(-K.OBS_CLIP, K.OBS_CLIP, (self.config.obs_dim,), np.float32)
        self._batch = EpisodeBatch(self.config, 1)
        self._s, self._c = self._batch.S[0], self._batch.C[0]
        self._history: list | None = None
        self._fig = None

    @property
    def episode(self):
        return self._batch.episodes[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        ep = draw_episode(self.config, self.np_random, options)
        self._batch.load(0, ep)
        obs = np.empty((1, self.config.obs_dim), np.float32)
        out = np.zeros((1, K.NOUT))
        self._batch.reset_rows(np.zeros(1, dtype=np.int64), obs, out)
        if self.render_mode is not None:
            self._history = []
            self._record(out[0])
        return obs[0], info_from_out(out[0], ep)

    def step(self, action):
        if self._batch.episodes[0] is None:
            raise RuntimeError("call reset() before step()")
        a = check_action(action, (3,))
        obs = np.empty(self.config.obs_dim, np.float32)
        out = np.empty(K.NOUT)
        if not K.step_single(self._s, self._c, self._batch.G, a, obs, out):
            raise ValueError(f"action must be finite, got {np.asarray(action).tolist()}")
        if self._history is not None:
            self._record(out)
        info = info_from_out(out, self._batch.episodes[0])
        return obs, out[K.O_REW].item(), bool(out[K.O_TERM]), bool(out[K.O_TRUNC]), info

    # rendering --------------------------------------------------------------------------------------
    def _record(self, out) -> None:
        s = self._batch.S[0]
        self._history.append((s[K.S_T], s[K.S_X:K.S_X + 7].copy(), out[K.O_UAPP:K.O_UAPP + 3].copy(),
                              s[K.S_YC:K.S_YC + 3].copy(), np.radians(out[K.O_ERR:K.O_ERR + 3])))  # fmt: skip

    def _figure(self):
        from ..plotting import time_history_figure

        t, x, u, yc, err = (np.array(v) for v in zip(*self._history, strict=False))
        if self.config.task == "p_alpha_beta":
            err = err[:, 1:]
        title = f"{self.config.task}, uncertainty {self.config.uncertainty}\nt = {t[-1]:.2f} s"
        return time_history_figure(t, x, u, yc, err, self.config.task, title=title)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if not self._history:
            raise RuntimeError("call reset() before render()")
        from ..plotting import figure_to_rgb

        fig = self._figure()
        if self.render_mode == "rgb_array":
            return figure_to_rgb(fig)
        import matplotlib.pyplot as plt

        if self._fig is None:
            self._fig = plt.figure(figsize=fig.get_size_inches())
        self._fig.clf()
        self._fig.figimage(figure_to_rgb(fig), resize=True)
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self):
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
