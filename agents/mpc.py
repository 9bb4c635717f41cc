"""The offset-free model-predictive controller: the benchmark's accuracy ceiling and the distillation's teacher.

Every agent step (0.02 s) it linearises Eq. (1) at the state it sees and the actuators' positions (central
differences of its model), adds the actuators' first-order lag, and solves a QP over the next ``horizon_s``
seconds: the three surface commands that minimise the squared errors of the task's three outputs against
the commanded maneuver ahead (the Eq. (40) filter from the drawn terminal values), within the surfaces'
position limits and the actuators' rate limits, with soft bounds (a heavily weighted slack) on |beta| <=
``beta_limit_deg`` and on theta, ``THETA_MARGIN_DEG`` inside the env's limit (Clarabel). It applies the first
command through the env's residual mode, with a residual of ``SCALE_DEG`` on the law's clipped command
(``ENV_KWARGS``), and flies the full nonlinear aircraft; the score is against the commanded maneuver, as for
every method.

``model="design"`` plans on the law's design model (condition I: what the law knows); ``"true"`` on the
draw's own aircraft (an oracle, not a candidate controller). ``offset_free`` adds to every step of the plan
the miss of the last step's prediction (the state reached minus the one predicted for the surfaces flown):
a constant-disturbance estimate, so that a design-model plan follows the true aircraft without knowing it.
It sees the state the sensors measure (``measured=True``) or the true one (a teacher that labels from the
true state what a student seeing measurements should do).

Needs the ``mpc`` extra (``pip install -e ".[mpc]"``: clarabel).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from inversion_gym.dynamics import NU, NX, X, state_derivative
from inversion_gym.inversion import OUTPUT_INDEX, task_index
from inversion_gym.validation import choice, flag, number

__all__ = [
    "ENV_KWARGS",
    "MPCSettings",
    "MPCController",
    "discrete_model",
    "dynamics_rows",
    "solve_qp",
    "mpc_input",
    "fly",
]

SCALE_DEG = 90.0  # the residual scale that lets the MPC set every surface anywhere within its limits
THETA_MARGIN_DEG = 5.0  # the pitch angle's soft bound lies this far inside the env's theta limit
SLACK_WEIGHT = 100.0  # the weight of a soft bound's squared slack (rad^2), against 1 on each output error
#: The env arguments the MPC flies with (on top of a cell's): 50 Hz agent steps, its command as a residual on
#: the law's clipped one that reaches every surface position.
ENV_KWARGS = {
    "action_repeat": 4,
    "clip_command": True,
    "clip_inversion": True,
    "action_mode": "residual",
    "residual_scale_deg": (SCALE_DEG,) * 3,
}


@dataclasses.dataclass(frozen=True)
class MPCSettings:
    """The MPC's settings (see the module docstring)."""

    horizon_s: float = 0.5
    beta_limit_deg: float = 5.0
    model: str = "design"
    offset_free: bool = True
    measured: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "horizon_s", number("MPCSettings.horizon_s", self.horizon_s, low=0.02, high=10.0))
        beta = number("MPCSettings.beta_limit_deg", self.beta_limit_deg, low=0.0, low_open=True, high=90.0)
        object.__setattr__(self, "beta_limit_deg", beta)
        choice("MPCSettings.model", self.model, ("design", "true"))
        object.__setattr__(self, "offset_free", flag("MPCSettings.offset_free", self.offset_free))
        object.__setattr__(self, "measured", flag("MPCSettings.measured", self.measured))


def _linearised(plant, x, u):
    """Eq. (1) linearised at the state x and surface positions u (central differences): x' = A x + B u + c."""
    h = 1e-6
    a, b = np.zeros((NX, NX)), np.zeros((NX, NU))
    for j in range(NX):
        e = np.zeros(NX)
        e[j] = h
        a[:, j] = (state_derivative(x + e, u, plant) - state_derivative(x - e, u, plant)) / (2 * h)
    for j in range(NU):
        e = np.zeros(NU)
        e[j] = h
        b[:, j] = (state_derivative(x, u + e, plant) - state_derivative(x, u - e, plant)) / (2 * h)
    return a, b, state_derivative(x, u, plant) - a @ x - b @ u


def discrete_model(plant, x, u_now, tau, dt):
    """The prediction model over one sample dt, linearised at (x, u_now): the state s = (x, actuator
    positions), the inputs the surface commands, which the actuators follow with their first-order lag tau;
    ``s_next = M[:, :10] s + M[:, 10:13] commands + M[:, 13]`` (zero-order hold)."""
    from scipy.linalg import expm

    nx = NX + NU
    a, b, c = _linearised(plant, x, u_now)
    block = np.zeros((nx + NU + 1, nx + NU + 1))
    block[:NX, :NX], block[:NX, NX:nx], block[:NX, -1] = a, b, c
    block[NX:nx, NX:nx] = -np.eye(NU) / tau
    block[NX:nx, nx : nx + NU] = np.eye(NU) / tau
    return expm(block * dt)[:nx]


def dynamics_rows(steps, s0, n_unknowns: int):
    """The equality constraints of a QP over the states s_1..s_n and the inputs u_0..u_n-1 (the unknowns'
    first n * nx entries, then n * nu), for s_{k+1} = Ad_k s_k + Bd_k u_k + cd_k with ``steps`` the n
    triples (Ad_k, Bd_k, cd_k) and s_0 given: the sparse matrix (n * nx, n_unknowns) and its right-hand side."""
    import scipy.sparse as sp

    n, nx, nu = len(steps), steps[0][0].shape[0], steps[0][1].shape[1]
    rows, cols, vals = [], [], []
    rhs = np.concatenate([cd for _, _, cd in steps])
    rhs[:nx] += steps[0][0] @ s0
    for k, (ad, bd, _) in enumerate(steps):
        r = nx * k + np.arange(nx)
        rows.append(r), cols.append(r), vals.append(np.ones(nx))
        if k > 0:
            rows.append(np.repeat(r, nx)), cols.append(np.tile(nx * (k - 1) + np.arange(nx), nx))
            vals.append(-ad.ravel())
        rows.append(np.repeat(r, nu)), cols.append(np.tile(nx * n + nu * k + np.arange(nu), nx))
        vals.append(-bd.ravel())
    matrix = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), (nx * n, n_unknowns))
    return matrix, rhs


def solve_qp(weight, target, equalities, equality_rhs, inequalities, inequality_hi):
    """min sum_i weight_i (z_i - target_i)^2 subject to equalities z = rhs and inequalities z <= hi, with
    Clarabel; the solution, or None if Clarabel did not solve it."""
    try:
        import clarabel
    except ImportError as exc:
        raise ImportError(f"the MPC needs clarabel ({exc}); pip install -e '.[mpc]'") from None
    import scipy.sparse as sp

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(
        sp.diags(weight).tocsc(),
        -weight * target,
        sp.vstack([equalities, inequalities]).tocsc(),
        np.concatenate([equality_rhs, inequality_hi]),
        [clarabel.ZeroConeT(equalities.shape[0]), clarabel.NonnegativeConeT(inequalities.shape[0])],
        settings,
    )
    solution = solver.solve()
    return np.asarray(solution.x) if str(solution.status) in ("Solved", "AlmostSolved") else None


def mpc_input(
    reference,
    t,
    x,
    u_now,
    limits,
    rates,
    beta_limit,
    horizon,
    m,
    dt,
    outputs=OUTPUT_INDEX[0],
    theta_limit=1e3,
    disturbance=None,
    weights=(1.0, 1.0, 1.0),
):
    """The first surface commands of the QP from the state x and actuator positions u_now at t, or None if
    the QP was not solved. ``m`` is the prediction model (``discrete_model`` at (x, u_now)); ``outputs`` the
    state indices of the reference's three slots (the task's, ``inversion.OUTPUT_INDEX``) and ``weights`` their
    squared errors' weights; ``disturbance`` (the state's, per sample) is added to every predicted step
    (offset-free MPC)."""
    import scipy.sparse as sp

    n = int(round(horizon / dt))
    tk = t + np.arange(n) * dt
    ref = reference(tk + dt)[:, 0, :]  # the commanded outputs at the predicted samples
    nx = NX + NU
    if disturbance is not None:
        m = m.copy()
        m[:NX, -1] += disturbance
    ns, nu = nx * n, NU * n
    bounds = ((X.beta, beta_limit), (X.theta, theta_limit))  # soft bounds on the sideslip and the pitch angle
    nb = len(bounds) * n
    nz = ns + nu + nb  # unknowns: the states, the commands and one slack per bound and sample
    step = (m[:, :nx], m[:, nx : nx + NU], m[:, -1])
    dynamics, rhs = dynamics_rows([step] * n, np.concatenate([x, u_now]), nz)
    pick_u = sp.hstack([sp.csc_matrix((nu, ns)), sp.eye(nu), sp.csc_matrix((nu, nb))])
    diff = sp.eye(n) - sp.eye(n, k=-1)
    act_cols = (nx * np.arange(n)[:, None] + NX + np.arange(NU)).ravel()
    pick_act = sp.csc_matrix((np.ones(nu), (np.arange(nu), act_cols)), shape=(nu, nz))
    rate = sp.kron(diff, sp.eye(NU)) @ pick_act  # actuator motion per sample
    box = sp.vstack([pick_u, rate]).tocsc()
    hi = np.concatenate([np.tile(limits, n), np.tile(rates * dt, n)])
    lo = -hi.copy()
    hi[nu : nu + NU] += u_now  # the first rate row is a_1 - a_0
    lo[nu : nu + NU] += u_now
    # |x_k| <= bound + slack_k, slack_k >= 0, the slack's square weighted heavily: soft bounds, so that the QP
    # stays feasible when a state cannot be brought within its bound in time
    soft_rows, soft_hi = [], []
    for i, (slot, bound) in enumerate(bounds):
        pick = sp.csc_matrix((np.ones(n), (np.arange(n), nx * np.arange(n) + slot)), shape=(n, nz))
        slack = sp.csc_matrix((np.ones(n), (np.arange(n), ns + nu + i * n + np.arange(n))), shape=(n, nz))
        soft_rows += [pick - slack, -pick - slack, -slack]
        soft_hi += [np.full(2 * n, bound), np.zeros(n)]
    weight = np.zeros(nz)
    target = np.zeros(nz)
    for j, slot in enumerate(outputs):  # the task's outputs
        weight[slot:ns:nx] = weights[j]
        target[slot:ns:nx] = ref[:, j]
    weight[ns : ns + nu] = 1e-6  # a touch of input cost keeps the solution unique
    weight[ns + nu :] = SLACK_WEIGHT
    z = solve_qp(
        weight,
        target,
        dynamics,
        rhs,
        sp.vstack([box, -box, *soft_rows]),
        np.concatenate([hi, -lo, *soft_hi]),
    )
    return None if z is None else z[ns : ns + NU]


class MPCController:
    """The MPC as a controller of a ``ManeuverEnv`` (unwrapped) in residual mode on the law's clipped command
    (``ENV_KWARGS``, or another residual scale): ``reset(env)`` after each ``env.reset``, ``command(env)``
    the surface commands (rad) for the next agent step, ``applied(u)`` the commands the env was given (for
    the offset-free estimate), ``action(env)`` all three as the env's action."""

    def __init__(self, settings: MPCSettings | None = None):
        self.settings = MPCSettings() if settings is None else settings
        self.failures = 0

    def reset(self, env) -> None:
        cfg = env.config
        if cfg.sequence is not None:
            raise ValueError("the MPC flies single-task envs; a sequence switches its outputs")
        if cfg.action_mode != "residual" or not cfg.clip_inversion:
            raise ValueError("the MPC flies an env in residual mode on the clipped law (clip_inversion=True)")
        episode = env.episode
        self.plant = episode.plant if self.settings.model == "true" else episode.design
        self.reference = episode.reference
        self.outputs = OUTPUT_INDEX[task_index(cfg.task)]
        # the outputs' weights: the reward's error scales, squared (a roll rate's in deg/s against 1 deg)
        scales = np.broadcast_to(np.asarray(cfg.reward_error_scale_deg, dtype=float), (3,)).copy()
        if cfg.task == "p_alpha_beta":
            scales[0] = cfg.reward_rate_scale_deg_s
        self.weights = tuple(float(v) for v in (scales[1] / scales) ** 2)
        self.limits, self.rates = np.radians(cfg.position_limits_deg), np.radians(cfg.rate_limits_deg_s)
        self.scale = np.radians(cfg.residual_scale_deg)
        self.theta = math.radians(cfg.theta_limit_deg - THETA_MARGIN_DEG)
        self.tau = cfg.actuator_tau
        self.dt = cfg.control_dt * cfg.action_repeat
        self.failures = 0
        self._predicted = self._step = None

    def law(self, env) -> np.ndarray:
        """The law's command this step, clipped to the position limits (what the residual adds to)."""
        return np.clip(env.law_command, -self.limits, self.limits)

    def command(self, env) -> np.ndarray:
        x = env.measured_state if self.settings.measured else env.state
        u_now = env.actuator_positions
        m = discrete_model(self.plant, x, u_now, self.tau, self.dt)
        disturbance = x - self._predicted if self.settings.offset_free and self._predicted is not None else None
        u = mpc_input(
            self.reference,
            env.time,
            x,
            u_now,
            self.limits,
            self.rates,
            math.radians(self.settings.beta_limit_deg),
            self.settings.horizon_s,
            m,
            self.dt,
            self.outputs,
            self.theta,
            disturbance,
            self.weights,
        )
        if u is None:  # no solution: the law's own surfaces this step
            self.failures += 1
            u = self.law(env)
        self._step = (m, x, u_now)
        return u

    def applied(self, u) -> None:
        """The surface commands the env flew this step: the model's prediction of the next state from them,
        without the disturbance (its miss is the next disturbance)."""
        m, x, u_now = self._step
        self._predicted = m[:NX, : NX + NU] @ np.concatenate([x, u_now]) + m[:NX, NX + NU : -1] @ u + m[:NX, -1]

    def action(self, env) -> np.ndarray:
        """The env's action for the MPC's command this step: the residual on the law's clipped command, at
        the env's residual scale (clipped to [-1, 1] where that scale does not reach the command)."""
        law = self.law(env)
        u = self.command(env)
        action = (u - law) / self.scale
        if np.all(np.abs(action) <= 1.0):
            self.applied(u)
        else:
            action = np.clip(action, -1.0, 1.0)
            self.applied(np.clip(law + action * self.scale, -self.limits, self.limits))
        return action.astype(np.float32)


def fly(env, seed, settings: MPCSettings | None = None, options=None):
    """One episode of the MPC in ``env`` (unwrapped, made with ``ENV_KWARGS``): (the last info, the QP
    failures)."""
    controller = MPCController(settings)
    env.reset(seed=seed, options=options)
    controller.reset(env)
    while True:
        _, _, terminated, truncated, info = env.step(controller.action(env))
        if terminated or truncated:
            return info, controller.failures
