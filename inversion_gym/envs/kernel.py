"""The sampled-data closed loop of the environments, compiled with numba (one code path for 1 or N envs).

One agent step is ``action_repeat`` control steps of ``dt``; each control step runs these stages, in order:

1. ``surface_command``: the inversion command computed at the sample (Eqs. 6-39, design model) plus the
   agent's residual times the gate, or the agent's direct command; optionally clipped;
2. ``transport_delay``: a FIFO of ``delay_steps`` control steps;
3. ``actuate``: ideal, or position limit, first-order lag and rate limit;
4. ``apply_fault``: a stuck, weakened or floating surface; with the reconfiguration option the surface
   monitor (``watch_elevator``) then compares the elevator's position with the healthy actuator's;
5. ``integrate``: the plant of Eq. (1) (``dynamics.rk4_air_trig_kernel``, in still or moving air) with the
   controller's integrators (``inversion.integrate_over_rk4_step``) over ``substeps`` RK4 substeps, the
   surfaces held;
6. ``check_state``: a non-finite state is restored and ends the episode; so do the envelope limits;
7. the residual gate (with ``residual_gate_deg_s2``), on the model mismatch at the new sample;
8. ``evaluate_law``: the law at the new sample, for the next control step and the observation;
9. ``score_sample``: output errors, the reward's tracking term and the episode statistics.

``finish_step`` then writes the reward, flags, info values and observation. The packed rows are laid out
in ``layout``; every offset below is a field of it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..dynamics import (
    ALPHA0,
    RK4_AIR,
    RK4_SIZE,
    RK4_STAGES,
    X_ALPHA,
    X_BETA,
    X_PHI,
    X_THETA,
    rk4_air_trig_kernel,
    xdot_air_kernel,
    xdot_kernel,
)
from ..inversion import (
    FIRST_TRACKED,
    control_given_trig,
    elevator_out_law,
    integrate_over_rk4_step,
    protect_attitude,
    reconfigures,
    z_tilde,
)
from ..jit import kernel
from ..reference import REF_LAMBDA, REF_TERMINAL, reference_from_phase, reference_kernel, reference_phase
from ..saturation import (
    SAT_ANTI_WINDUP,
    SAT_ATTITUDE,
    SAT_GOVERNOR,
    SAT_RECONFIGURE,
    SAT_SIZE,
    advance_governor,
    elevator_monitor,
    elevator_out,
    governed_reference,
    prioritized_allocation,
    saturation_response,
)
from ..sensors import BIAS_CHANNEL, NOISE_CHANNEL
from ..turbulence import NG_OUT, NG_STATE, gaussian, gust_output, gust_start, gust_step
from .layout import NU, NX, NXI, OBS, OBS_CLIP, OBS_DIM, OBS_MISMATCH_SIZE, OUT, TERMINATION_REASONS, C, G, S, W

OBS_SIZE = OBS.size

# ---- offsets (see layout) ---------------------------------------------------------------------------
S_X, S_XI, S_T, S_ACT, S_APPLIED, S_UINV, S_YC, S_REF, S_PHASE = (
    S.x,
    S.xi,
    S.t,
    S.actuators,
    S.applied,
    S.u_inv,
    S.yc,
    S.ref,
    S.phase,
)
S_USQ, S_UMAX, S_SSE, S_SAE, S_N, S_RMIN, S_RMAX = (
    S.sum_sq_u,
    S.max_abs_u,
    S.sum_sq_err,
    S.sum_abs_err,
    S.n,
    S.ref_min,
    S.ref_max,
)
S_HEAD, S_STUCK, S_LATCHED, S_GATE, S_FIFO = S.fifo_head, S.stuck_position, S.fault_latched, S.gate, S.fifo
S_TRIG, S_TRIG_AT = S.trig, S.trig_at
S_TAU, S_KAPPA, S_KT, S_HELD, S_LREF = S.tau, S.kappa, S.kappa_target, S.held, S.law_ref
S_MONITOR, S_ELEV_OUT = S.monitor_count, S.elevator_out
S_TASK, S_SSQT, S_NT, S_SEQP = S.task, S.sum_sq_tracked, S.n_tracked, S.sequence_phase
O_NTRACKED = OUT.tracked_errors
S_GSTATE, S_GUST = S.gust_state, S.gust
S_XM, S_BIAS, S_XIRATE, S_RATE0, S_ACCF, S_MODF = (
    S.measured,
    S.sensor_bias,
    S.xi_rate,
    S.rate_before,
    S.accel_filtered,
    S.model_filtered,
)
C_PLANT, C_DESIGN, C_REF, C_HALF = C.plant, C.design, C.reference, C.half_step
C_FTYPE, C_FSURF, C_FTIME, C_FVAL, C_FHASVAL, C_KEY, NC = (
    C.fault_type,
    C.fault_surface,
    C.fault_time,
    C.fault_value,
    C.fault_has_value,
    C.noise_key,
    C.size,
)
C_TASK = C.task
P_SIZE, R_SIZE = C.design - C.plant, C.half_step - C.reference
G_GAINS, G_TASK, G_DT, G_NSUB, G_REPEAT, G_DUR, G_MODE = G.gains, G.task, G.dt, G.substeps, G.repeat, G.duration, G.mode
G_RSCALE, G_GATE, G_LIM, G_RATE, G_LAG, G_ACT, G_DELAY = (
    G.residual_scale,
    G.gate,
    G.limits,
    G.rate_limits,
    G.lag,
    G.actuator_model,
    G.delay,
)
G_ESCALE, G_RPEN, G_DPEN, G_AMAX, G_BMAX, G_THMAX = (
    G.reward_scale,
    G.residual_penalty,
    G.departure_penalty,
    G.alpha_max,
    G.beta_max,
    G.theta_max,
)
G_CLIP, G_CLIPINV, G_OSCALE, NG = G.clip_command, G.clip_inversion, G.obs_inverse_scale, G.size
G_OBSERVE = G.observe  # observe_mismatch, observe_command
G_SAT = G.saturation
G_TURB, G_INV_V, G_GUSTF = G.turbulence, G.inverse_airspeed, G.gust_filter
#: Offsets of the sampled filters' matrices in G's gust_filter (turbulence.packed: Ad, Ld, C, Lp).
GF_AD, GF_LD, GF_C = G_GUSTF, G_GUSTF + NG_STATE * NG_STATE, G_GUSTF + 2 * NG_STATE * NG_STATE
GF_LP = GF_C + NG_OUT * NG_STATE
G_SENS, G_SSIG, G_BSIG, G_AFILT = G.sensor_noise, G.sensor_sigma, G.bias_sigma, G.accel_filter
O_REW, O_TERM, O_TRUNC, O_REASON, O_ERR, O_UINV, O_UAPP = (
    OUT.reward,
    OUT.terminated,
    OUT.truncated,
    OUT.reason,
    OUT.error,
    OUT.u_inv,
    OUT.u_applied,
)
O_RMS, O_NMAE, O_T, O_RMSO, O_UMAX, O_URMS, O_N, O_GATE, NOUT = (
    OUT.rms,
    OUT.nmae,
    OUT.t,
    OUT.rms_per_output,
    OUT.max_abs_u,
    OUT.rms_u,
    OUT.samples,
    OUT.gate,
    OUT.size,
)
W_RK4, W_REF_MID, W_REF_END, W_U, W_YC, W_YCD, W_XID, W_FD = W.rk4, W.ref_mid, W.ref_end, W.u, W.yc, W.ycd, W.xid, W.fd
W_ERR, W_ACTION, W_CMD, W_APPLIED, W_EFFECTIVE, W_XOLD, W_XIOLD = (
    W.error,
    W.action,
    W.command,
    W.applied,
    W.effective,
    W.x_before,
    W.xi_before,
)
W_MEASURED, W_PREDICTED, W_MISMATCH, WORK = W.measured, W.predicted, W.mismatch, W.size
W_LREF0, W_LREF_MID, W_LREF_END = W.law_ref_start, W.law_ref_mid, W.law_ref_end
O_TAU, O_GUST, O_ELEV_OUT = OUT.reference_time, OUT.gust, OUT.elevator_out
W_GAIR, W_GNOISE, W_GOLD, W_ERRM = W.gust_air, W.gust_noise, W.gust_old, W.error_measured
OB_ERR, OB_XI, OB_RATE_ERR, OB_X, OB_REF = OBS.tracking_error, OBS.integrators, OBS.rate_error, OBS.state, OBS.reference
OB_REFD, OB_REFDD, OB_UINV, OB_UPREV, OB_YC, OB_TIME, OB_MISMATCH = (
    OBS.reference_rate,
    OBS.reference_accel,
    OBS.u_inv,
    OBS.u_prev,
    OBS.rate_command,
    OBS.time,
    OBS.mismatch,
)
OB_CMD, OB_TOGO, OB_LAMBDA = OBS.command, OBS.command_to_go, OBS.command_lambda

# ---- reason codes: indices into TERMINATION_REASONS ---------------------------------------------------
R_NONE, R_TIME, R_ALPHA, R_BETA, R_THETA, R_NONFINITE = (
    TERMINATION_REASONS.index(n) for n in ("", "time_limit", "alpha_limit", "beta_limit", "theta_limit", "non_finite")
)
#: Reason code of each law status (inversion.SINGULAR_SETS order: regular, M, M1, M2).
R_OF_STATUS = (R_NONE, *(TERMINATION_REASONS.index(f"singular_{n}") for n in ("M", "M1", "M2")))
#: Codes of the fault types (1 + config.FAULT_TYPES index; 0 is no fault).
F_NONE, F_STUCK, F_LOSS, F_FLOATING = 0, 1, 2, 3
#: Surface indices.
DA, DR, DE = 0, 1, 2

_D = math.pi / 180.0


def state_size(delay_steps: int) -> int:
    return S_FIFO + NU * max(delay_steps, 1)


# ---- stage 1-4: from the action to the surfaces in effect --------------------------------------------
@kernel
def clip_action(a_in, a):
    """The action clipped to [-1, 1] into ``a``; returns its squared norm."""
    asq = 0.0
    for i in range(NU):
        ai = min(max(a_in[i], -1.0), 1.0)
        a[i] = ai
        asq += ai * ai
    return asq


@kernel
def surface_command(s, g, a, gate, out, ucmd):
    """Residual mode: the inversion command (clipped to the limits with ``clip_inversion``) plus gate x
    residual scale x action; direct mode: limits x action. Clipped to the limits with ``clip_command``."""
    for i in range(NU):
        out[O_UINV + i] = s[S_UINV + i]
        lim = g[G_LIM + i]
        if g[G_MODE] == 0.0:
            base = s[S_UINV + i]
            if g[G_CLIPINV] > 0.0:
                base = min(max(base, -lim), lim)
            ucmd[i] = base + gate * g[G_RSCALE + i] * a[i]
        else:
            ucmd[i] = lim * a[i]
        if g[G_CLIP] > 0.0:
            ucmd[i] = min(max(ucmd[i], -lim), lim)


@kernel
def transport_delay(s, g, ucmd):
    """Swap the command with the one ``delay`` control steps old (a FIFO in s)."""
    delay = int(g[G_DELAY])
    if delay == 0:
        return
    head = int(s[S_HEAD])
    for i in range(NU):
        slot = S_FIFO + NU * head + i
        old = s[slot]
        s[slot] = ucmd[i]
        ucmd[i] = old
    s[S_HEAD] = (head + 1) % delay


@kernel
def actuate(s, g, ucmd, applied):
    """Ideal actuators follow the command; realistic ones clip it to the position limit, follow it through a
    first-order lag and move no faster than the rate limit."""
    if g[G_ACT] == 1.0:
        for i in range(NU):
            lim = g[G_LIM + i]
            target = min(max(ucmd[i], -lim), lim)
            move = (target - s[S_ACT + i]) * g[G_LAG]
            rmax = g[G_RATE + i] * g[G_DT]
            move = min(max(move, -rmax), rmax)
            s[S_ACT + i] += move
            applied[i] = s[S_ACT + i]
    else:
        for i in range(NU):
            s[S_ACT + i] = ucmd[i]
            applied[i] = ucmd[i]


@kernel
def apply_fault(s, c, g, applied, effective):
    """The surfaces in effect (``effective``: what B multiplies) and, for stuck or floating surfaces, the
    positions applied, from the fault of the episode once it has struck."""
    ftype = int(c[C_FTYPE])
    for i in range(NU):
        effective[i] = applied[i]
    if ftype == F_NONE or s[S_T] < c[C_FTIME] - 1e-12:
        return
    j = int(c[C_FSURF])
    if ftype == F_STUCK:  # where the surface was when the fault struck (or at the given deflection)
        if s[S_LATCHED] == 0.0:
            s[S_LATCHED] = 1.0
            s[S_STUCK + j] = c[C_FVAL] if c[C_FHASVAL] > 0 else s[S_APPLIED + j]
        applied[j] = s[S_STUCK + j]
        s[S_ACT + j] = applied[j]
        effective[j] = applied[j]
    elif ftype == F_LOSS:  # column j of B scaled
        effective[j] = applied[j] * c[C_FVAL]
    else:  # floating: ignores its command and trails the local flow through the actuator lag
        x = s[S_X : S_X + NX]
        flow = 0.0
        if j == DE:
            flow = x[X_ALPHA] - c[C_PLANT + ALPHA0]
        elif j == DR:
            flow = x[X_BETA]
        prev = s[S_APPLIED + j]
        s[S_ACT + j] = prev + (c[C_FVAL] * flow - prev) * g[G_LAG]
        applied[j] = s[S_ACT + j]
        effective[j] = applied[j]


@kernel
def watch_elevator(s, g, predicted, measured):
    """The reconfiguration's surface monitor (``saturation.elevator_monitor``) on the elevator's position
    ``measured`` against ``predicted``, what the healthy actuator made of the command from the surface's
    last position; latches ``elevator_out``."""
    sat = g[G_SAT : G_SAT + SAT_SIZE]
    s[S_MONITOR] = elevator_monitor(s[S_MONITOR], predicted, measured, sat)
    if elevator_out(s[S_MONITOR], sat):
        s[S_ELEV_OUT] = 1.0


# ---- stage 5: plant and integrators ------------------------------------------------------------------
@kernel
def _advance_phase(ph, half):
    """Advance the reference phase (exp, cos, sin, exp) by half a substep, by angle addition."""
    ex, cs, sn, er = ph[0], ph[1], ph[2], ph[3]
    ph[0] = ex * half[0]
    ph[1] = cs * half[1] - sn * half[2]
    ph[2] = sn * half[1] + cs * half[2]
    ph[3] = er * half[3]


@kernel
def integrate(s, c, g, effective, w):
    """Advance the plant (Eq. 1, the surfaces ``effective`` held) and the integrators xi' = z - z_c(t) over
    one control step by RK4 substeps; the reference and its phase in s follow to the new time."""
    task = int(s[S_TASK])
    nsub = int(g[G_NSUB])
    h = g[G_DT] / nsub
    x, xi = s[S_X : S_X + NX], s[S_XI : S_XI + NXI]
    ref, phase = s[S_REF : S_REF + 9], s[S_PHASE : S_PHASE + 4]
    refp, half, plant = c[C_REF : C_REF + R_SIZE], c[C_HALF : C_HALF + 4], c[C_PLANT : C_PLANT + P_SIZE]
    ref_mid, ref_end = w[W_REF_MID : W_REF_MID + 9], w[W_REF_END : W_REF_END + 9]
    rk4 = w[W_RK4 : W_RK4 + RK4_SIZE]
    moving = g[G_TURB] > 0.0
    sampled = g[G_SENS] > 0.0  # the law integrates its measured errors (xi_rate) over the step
    if moving:
        air_gust(s, g, w[W_GAIR : W_GAIR + 5])
    t0 = s[S_T]
    for k in range(nsub):
        _advance_phase(phase, half)
        reference_from_phase(refp, phase[0], phase[1], phase[2], phase[3], ref_mid)
        _advance_phase(phase, half)
        reference_from_phase(refp, phase[0], phase[1], phase[2], phase[3], ref_end)
        if k == 0 and s[S_TRIG_AT] == x[X_PHI] and s[S_TRIG_AT + 1] == x[X_THETA]:  # the law's, at this x
            sp, cp, st, ct = s[S_TRIG], s[S_TRIG + 1], s[S_TRIG + 2], s[S_TRIG + 3]
        else:
            sp, cp, st, ct = math.sin(x[X_PHI]), math.cos(x[X_PHI]), math.sin(x[X_THETA]), math.cos(x[X_THETA])
        rk4_air_trig_kernel(x, effective, w[W_GAIR : W_GAIR + 5], h, plant, rk4, sp, cp, st, ct, moving)
        stages = rk4[RK4_STAGES : RK4_STAGES + 4 * NX]
        if g[G_SAT + SAT_GOVERNOR] > 0.0:
            integrate_governed(s, c, g, stages, h, xi, w, k == 0, not sampled)
        elif s[S_HELD] == 0.0 and not sampled:
            integrate_over_rk4_step(task, stages, ref, ref_mid, ref_end, h, xi)
        for i in range(9):
            ref[i] = ref_end[i]
    s[S_T] = t0 + g[G_DT]
    if sampled and s[S_HELD] == 0.0:
        for i in range(NXI):
            xi[i] += g[G_DT] * s[S_XIRATE + i]
    if moving:
        advance_gust(s, c, g, w)


@kernel
def air_gust(s, g, gust):
    """The present sample's gust as Eq. (1) reads it (dynamics.air_state_kernel): p_g, q_g, r_g, w_g / V,
    v_g / V."""
    gust[0], gust[1], gust[2] = s[S_GUST + 3], s[S_GUST + 4], s[S_GUST + 5]
    gust[3] = s[S_GUST + 2] * g[G_INV_V]
    gust[4] = s[S_GUST + 1] * g[G_INV_V]


@kernel
def advance_gust(s, c, g, w):
    """The Dryden filters over one control step (turbulence.gust_step, counter = the samples so far), and the
    gust at the new sample into s."""
    xg = s[S_GSTATE : S_GSTATE + NG_STATE]
    ad, ld = g[GF_AD : GF_AD + NG_STATE * NG_STATE], g[GF_LD : GF_LD + NG_STATE * NG_STATE]
    noise, old = w[W_GNOISE : W_GNOISE + NG_STATE], w[W_GOLD : W_GOLD + NG_STATE]
    gust_step(xg, ad, ld, c[C_KEY], c[C_KEY + 1], int(s[S_N]), noise, old)
    gust_output(xg, g[GF_C : GF_C + NG_OUT * NG_STATE], s[S_GUST : S_GUST + NG_OUT])


@kernel
def start_gust(s, c, g):
    """The filters' state at t = 0 from their stationary distribution, and the gust there."""
    xg = s[S_GSTATE : S_GSTATE + NG_STATE]
    gust_start(xg, g[GF_LP : GF_LP + NG_STATE * NG_STATE], c[C_KEY], c[C_KEY + 1])
    gust_output(xg, g[GF_C : GF_C + NG_OUT * NG_STATE], s[S_GUST : S_GUST + NG_OUT])


@kernel
def integrate_governed(s, c, g, stages, h, xi, w, first, integrate_xi):
    """With the reference governor: the integrators follow the governed reference z_c(tau) over the RK4
    substep (unless the anti-windup holds them), and (tau, kappa) advance by h toward kappa*."""
    refp, sat = c[C_REF : C_REF + R_SIZE], g[G_SAT : G_SAT + SAT_SIZE]
    start, mid, end = w[W_LREF0 : W_LREF0 + 9], w[W_LREF_MID : W_LREF_MID + 9], w[W_LREF_END : W_LREF_END + 9]
    tau, kappa, target = s[S_TAU], s[S_KAPPA], s[S_KT]
    if first:  # the law's reference at this sample: its values are z_c(tau) (the derivatives are not read)
        for i in range(9):
            start[i] = s[S_LREF + i]
    tau_mid, _ = advance_governor(tau, kappa, target, 0.5 * h, sat)
    tau_end, kappa_end = advance_governor(tau, kappa, target, h, sat)
    reference_kernel(refp, tau_mid, mid)
    reference_kernel(refp, tau_end, end)
    if s[S_HELD] == 0.0 and integrate_xi:
        integrate_over_rk4_step(int(s[S_TASK]), stages, start, mid, end, h, xi)
    for i in range(9):
        start[i] = end[i]
    s[S_TAU], s[S_KAPPA] = tau_end, kappa_end


# ---- stage 6-9: the new sample -----------------------------------------------------------------------
@kernel
def _finite(a, n):
    for i in range(n):
        if not math.isfinite(a[i]):
            return False
    return True


@kernel
def check_state(s, g, w):
    """A reason code: non-finite state (the state before the step is restored), or an envelope limit."""
    x, xi = s[S_X : S_X + NX], s[S_XI : S_XI + NXI]
    if not (_finite(x, NX) and _finite(xi, NXI)):
        for i in range(NX):
            x[i] = w[W_XOLD + i]
        for i in range(NXI):
            xi[i] = w[W_XIOLD + i]
        return R_NONFINITE
    if abs(x[X_ALPHA]) > g[G_AMAX]:
        return R_ALPHA
    if abs(x[X_BETA]) > g[G_BMAX]:
        return R_BETA
    if abs(x[X_THETA]) > g[G_THMAX]:
        return R_THETA
    return R_NONE


@kernel
def measure(s, c, g, counter):
    """The sensors at the present sample: x + bias + white noise (turbulence.gaussian at ``counter``) into
    s's measured state."""
    key_hi, key_lo = c[C_KEY], c[C_KEY + 1]
    for i in range(NX):
        s[S_XM + i] = s[S_X + i] + s[S_BIAS + i] + g[G_SSIG + i] * gaussian(key_hi, key_lo, counter, NOISE_CHANNEL + i)


@kernel
def start_sensors(s, c, g):
    """The episode's sensor biases (counter 0) and the first measurement."""
    for i in range(NX):
        s[S_BIAS + i] = g[G_BSIG + i] * gaussian(c[C_KEY], c[C_KEY + 1], 0, BIAS_CHANNEL + i)
    measure(s, c, g, 0)
    for i in range(3):
        s[S_RATE0 + i] = s[S_XM + i]


@kernel
def sensed_mismatch(s, c, g, applied, w):
    """With sensor errors: the measured rates differentiated over the control step and low-passed, minus
    the design model's accelerations at the measured state and surface positions passed through the same
    low-pass, into w's mismatch. Updates the filters: call once per control sample."""
    xm = s[S_XM : S_XM + NX]
    predicted = w[W_PREDICTED : W_PREDICTED + NX]
    xdot_kernel(xm, applied, c[C_DESIGN : C_DESIGN + P_SIZE], predicted)
    a = g[G_AFILT]
    for i in range(3):
        raw = (xm[i] - s[S_RATE0 + i]) / g[G_DT]
        s[S_RATE0 + i] = xm[i]
        s[S_ACCF + i] += a * (raw - s[S_ACCF + i])
        s[S_MODF + i] += a * (predicted[i] - s[S_MODF + i])
        w[W_MISMATCH + i] = s[S_ACCF + i] - s[S_MODF + i]


@kernel
def model_mismatch(s, c, g, applied, effective, w):
    """Measured angular acceleration - the design model's, (p, q, r) into w's mismatch (rad/s^2): the
    plant's f + B u with the surfaces in effect against the design model's with the measured surface
    positions, both at the present state."""
    if g[G_SENS] > 0.0:
        for i in range(3):
            w[W_MISMATCH + i] = s[S_ACCF + i] - s[S_MODF + i]  # sensed_mismatch's, at this sample
        return
    x = s[S_X : S_X + NX]
    measured, predicted = w[W_MEASURED : W_MEASURED + NX], w[W_PREDICTED : W_PREDICTED + NX]
    if g[G_TURB] > 0.0:  # the aircraft's acceleration in the gust of the present sample
        gust = w[W_GAIR : W_GAIR + 5]
        air_gust(s, g, gust)
        xdot_air_kernel(
            x, effective, gust, c[C_PLANT : C_PLANT + P_SIZE], measured, w[W_RK4 + RK4_AIR : W_RK4 + RK4_AIR + NX]
        )
    else:
        xdot_kernel(x, effective, c[C_PLANT : C_PLANT + P_SIZE], measured)
    xdot_kernel(x, applied, c[C_DESIGN : C_DESIGN + P_SIZE], predicted)
    for i in range(3):
        w[W_MISMATCH + i] = measured[i] - predicted[i]


@kernel
def update_residual_gate(s, g, w):
    """Raise the residual gate on the model mismatch (``model_mismatch``) at the end of a control step: the
    running maximum over the episode of clip((m - low) / (high - low), 0, 1), m the max over (p, q, r) of
    |mismatch| in deg/s^2."""
    m = max(abs(w[W_MISMATCH]), abs(w[W_MISMATCH + 1]), abs(w[W_MISMATCH + 2])) / _D
    low, high = g[G_GATE], g[G_GATE + 1]
    s[S_GATE] = max(s[S_GATE], min(max((m - low) / (high - low), 0.0), 1.0))


@kernel
def evaluate_law(s, c, g, w):
    """The law at the present sample (reference at t in s): u_inv and y_c into s; returns the law's
    status. A non-finite command is zeroed (status -1)."""
    u, yc = w[W_U : W_U + NU], w[W_YC : W_YC + 3]
    sx = S_XM if g[G_SENS] > 0.0 else S_X  # the law sees what the sensors measure
    phi, theta = s[sx + X_PHI], s[sx + X_THETA]
    sphi, cphi, sth, cth = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    s[S_TRIG], s[S_TRIG + 1], s[S_TRIG + 2], s[S_TRIG + 3] = sphi, cphi, sth, cth
    s[S_TRIG_AT], s[S_TRIG_AT + 1] = phi, theta
    x, xi, ref = s[sx : sx + NX], s[S_XI : S_XI + NXI], s[S_REF : S_REF + 9]
    sat = g[G_SAT : G_SAT + SAT_SIZE]
    governed, protecting = sat[SAT_GOVERNOR] > 0.0, sat[SAT_ATTITUDE] > 0.0
    task = int(s[S_TASK])
    if governed or protecting:  # the law flies its own reference; the commanded one (in ref) is scored
        lref = s[S_LREF : S_LREF + 9]
        if governed:
            governed_reference(c[C_REF : C_REF + R_SIZE], s[S_TAU], s[S_KAPPA], lref)
        else:
            for i in range(9):
                lref[i] = ref[i]
        ref = lref
    protected = protecting and protect_attitude(task, x, ref, sat)
    design, gains = c[C_DESIGN : C_DESIGN + P_SIZE], g[G_GAINS + 7 * task : G_GAINS + 7 * task + 7]
    ycd, xid, fd = w[W_YCD : W_YCD + 3], w[W_XID : W_XID + NXI], w[W_FD : W_FD + NX]
    reconfigured = s[S_ELEV_OUT] > 0.0 and reconfigures(task, sat)
    if reconfigured:  # the elevator has stopped answering: pitch through the roll coupling, xi held
        status, _ = elevator_out_law(x, ref, design, gains, sat, s[S_APPLIED : S_APPLIED + NU], u, yc, ycd, fd)
        for i in range(NXI):
            xid[i] = 0.0
    else:
        status, _, _ = control_given_trig(task, x, xi, ref, design, gains, u, yc, ycd, xid, fd, sphi, cphi, sth, cth)
    if governed or protecting or sat[SAT_ANTI_WINDUP] > 0.0 or sat[SAT_RECONFIGURE] > 0.0:
        _, held, s[S_KT] = saturation_response(u, sat)  # they see the law's command before the allocation
        s[S_HELD] = 1.0 if (held or protected or reconfigured) else 0.0
    prioritized_allocation(u, x, design, sat)
    for i in range(3):
        s[S_UINV + i] = u[i]
        s[S_YC + i] = yc[i]
    if g[G_SENS] > 0.0:  # with sensor errors the integrators follow the law's rates (integrate)
        for i in range(NXI):
            s[S_XIRATE + i] = xid[i]
    if status == 0 and not _finite(u, NU):
        for i in range(NU):
            s[S_UINV + i] = 0.0
        return -1
    return status


@kernel
def output_errors(s, g, err):
    """z - z_c at the present sample into ``err`` (rad; rad/s for p - p_c)."""
    e0, e1, e2 = z_tilde(int(s[S_TASK]), s[S_X : S_X + NX], s[S_REF : S_REF + 9])
    err[0], err[1], err[2] = e0, e1, e2


@kernel
def score_sample(s, g, err):
    """The reward's tracking term of the present sample, 1 - mean_i min(|e_i| / scale_i, 1), and the
    episode statistics (errors and reference ranges in deg)."""
    output_errors(s, g, err)
    task = int(s[S_TASK])
    scale, first = G_ESCALE + 3 * task, FIRST_TRACKED[task]
    e = 0.0
    for i in range(3):
        e += min(abs(err[i]) / g[scale + i], 1.0)
        ed = err[i] / _D
        if i >= first:
            s[S_SSQT] += ed * ed
            s[S_NT] += 1.0
        s[S_SSE + i] += ed * ed
        s[S_SAE + i] += abs(ed)
        rd = s[S_REF + i] / _D
        s[S_RMIN + i] = min(s[S_RMIN + i], rd)
        s[S_RMAX + i] = max(s[S_RMAX + i], rd)
    s[S_N] += 1.0
    return 1.0 - e / 3.0


# ---- outputs -----------------------------------------------------------------------------------------
@kernel
def write_stats(s, g, err, out, final):
    """Errors (deg or deg/s), running RMS error (deg) over the tracked angles and nMAE into out; and, on the
    episode's last step (``final``), the per-output RMS, max |u| and RMS u (else zeros)."""
    first = FIRST_TRACKED[int(s[S_TASK])]
    sse = 0.0
    nmae = 0.0
    n = s[S_N]
    for i in range(3):
        out[O_ERR + i] = err[i] / _D
    for i in range(first, 3):
        sse += s[S_SSE + i]
        rng = max(s[S_RMAX + i] - s[S_RMIN + i], 1.0)
        nmae += (s[S_SAE + i] / max(n, 1.0)) / rng
    if s[S_SEQP] > 0.0:  # a sequence has switched: its phases track different outputs, pooled sample by sample
        out[O_RMS] = math.sqrt(s[S_SSQT] / max(s[S_NT], 1.0))
    else:
        out[O_RMS] = math.sqrt(sse / (max(n, 1.0) * (3 - first)))
    out[O_NMAE] = nmae / (3 - first)
    out[O_N] = n
    for i in range(3):
        out[O_NTRACKED] = s[S_NT] if final else 0.0
        if final:
            out[O_RMSO + i] = math.sqrt(s[S_SSE + i] / max(n, 1.0))
            out[O_UMAX + i] = s[S_UMAX + i] / _D
            out[O_URMS + i] = math.sqrt(s[S_USQ + i] / max(n, 1.0)) / _D
        else:
            out[O_RMSO + i] = 0.0
            out[O_UMAX + i] = 0.0
            out[O_URMS + i] = 0.0


@kernel
def _clipped(o):
    """o clipped to [-OBS_CLIP, OBS_CLIP]; NaN -> 0."""
    if not (o <= OBS_CLIP):  # also NaN
        return OBS_CLIP if o > 0 else (-OBS_CLIP if o < 0 else 0.0)
    return -OBS_CLIP if o < -OBS_CLIP else o


@kernel
def _put_at(obs, at, g, scale, i, value):
    """Observation entry ``at`` holds the layout's entry ``i`` (an optional block may sit earlier)."""
    obs[at] = _clipped(value * g[scale + i])


@kernel
def _put(obs, g, scale, i, value):
    _put_at(obs, i, g, scale, i, value)


@kernel
def write_observation(s, c, g, err, obs, w):
    """The observation (see OBS): each entry times its inverse scale, clipped; the mismatch entries (with
    ``observe_mismatch``) from w's mismatch; the commanded maneuver's (with ``observe_command``) from s's
    reference and c's terminal values and lambda_c. The reference entries are the law's (the governed one
    with the governor); the tracking errors are against the commanded maneuver."""
    lref = S_LREF if (g[G_SAT + SAT_GOVERNOR] > 0.0 or g[G_SAT + SAT_ATTITUDE] > 0.0) else S_REF
    sx = S_X
    task = int(s[S_TASK])
    sc = G_OSCALE + OBS_SIZE * task
    if g[G_SENS] > 0.0:  # the agent sees what the sensors measure; the score (err) is of the true state
        sx = S_XM
        e0, e1, e2 = z_tilde(task, s[S_XM : S_XM + NX], s[S_REF : S_REF + 9])
        w[W_ERRM], w[W_ERRM + 1], w[W_ERRM + 2] = e0, e1, e2
        err = w[W_ERRM : W_ERRM + 3]
    for i in range(3):
        _put(obs, g, sc, OB_ERR + i, err[i])
        _put(obs, g, sc, OB_RATE_ERR + i, s[sx + i] - s[S_YC + i])
        _put(obs, g, sc, OB_REF + i, s[lref + i])
        _put(obs, g, sc, OB_REFD + i, s[lref + 3 + i])
        _put(obs, g, sc, OB_REFDD + i, s[lref + 6 + i])
        _put(obs, g, sc, OB_UINV + i, s[S_UINV + i] / g[G_LIM + i])
        _put(obs, g, sc, OB_UPREV + i, s[S_APPLIED + i] / g[G_LIM + i])
        _put(obs, g, sc, OB_YC + i, s[S_YC + i])
    for i in range(NXI):
        _put(obs, g, sc, OB_XI + i, s[S_XI + i])
    for i in range(NX):
        _put(obs, g, sc, OB_X + i, s[sx + i])
    _put(obs, g, sc, OB_TIME, s[S_T] / g[G_DUR])
    at = OBS_DIM
    if g[G_OBSERVE] > 0.0:
        for i in range(OBS_MISMATCH_SIZE):
            _put(obs, g, sc, OB_MISMATCH + i, w[W_MISMATCH + i])
        at += OBS_MISMATCH_SIZE
    if g[G_OBSERVE + 1] > 0.0:  # the command block follows the mismatch, or takes its place (at)
        for i in range(9):
            _put_at(obs, at + i, g, sc, OB_CMD + i, s[S_REF + i])
        for i in range(3):
            to_go = c[C_REF + REF_TERMINAL + i] - s[S_REF + i]
            _put_at(obs, at + OB_TOGO - OB_CMD + i, g, sc, OB_TOGO + i, to_go)
        _put_at(obs, at + OB_LAMBDA - OB_CMD, g, sc, OB_LAMBDA, c[C_REF + REF_LAMBDA])


@kernel
def finish_step(s, c, g, obs, out, w, track, pen, reps, reason):
    """Reward, flags, info values and observation of an agent step of ``reps`` control steps."""
    reward = (track - pen * g[G_RPEN] / 3.0) / reps
    truncated = reason == R_NONE and s[S_T] >= g[G_DUR] - 1e-9
    if reason != R_NONE:
        reward -= g[G_DPEN]
    out[O_REW] = reward
    out[O_TERM] = 1.0 if reason != R_NONE else 0.0
    out[O_TRUNC] = 1.0 if truncated else 0.0
    out[O_REASON] = float(R_TIME if truncated else reason)
    out[O_T] = s[S_T]
    out[O_GATE] = s[S_GATE]
    out[O_TAU] = s[S_TAU] if g[G_SAT + SAT_GOVERNOR] > 0.0 else s[S_T]
    out[O_ELEV_OUT] = s[S_ELEV_OUT]
    for i in range(NG_OUT):
        out[O_GUST + i] = s[S_GUST + i]
    if g[G_OBSERVE] > 0.0 and not g[G_GATE + 1] > 0.0:  # the gate has it from the last control step
        model_mismatch(s, c, g, w[W_APPLIED : W_APPLIED + NU], w[W_EFFECTIVE : W_EFFECTIVE + NU], w)
    err = w[W_ERR : W_ERR + 3]
    write_stats(s, g, err, out, reason != R_NONE or truncated)
    write_observation(s, c, g, err, obs, w)
    finite_outputs(out, g)


@kernel
def finite_outputs(out, g):
    """The backstop of the promise that the env never returns NaN or inf: a non-finite reward becomes the
    departure penalty's and ends the episode (``non_finite``), any other non-finite output becomes 0."""
    if not math.isfinite(out[O_REW]):
        out[O_REW] = -g[G_DPEN]
        if out[O_TERM] == 0.0:
            out[O_TERM], out[O_TRUNC], out[O_REASON] = 1.0, 0.0, float(R_NONFINITE)
    for i in range(out.shape[0]):
        if not math.isfinite(out[i]):
            out[i] = 0.0


# ---- the step ----------------------------------------------------------------------------------------
@kernel
def step_one(s, c, g, a_in, obs, out, w):
    """One agent step of one env: ``action_repeat`` control steps (stages 1-9 above), then the outputs."""
    a, ucmd = w[W_ACTION : W_ACTION + NU], w[W_CMD : W_CMD + NU]
    applied, effective = w[W_APPLIED : W_APPLIED + NU], w[W_EFFECTIVE : W_EFFECTIVE + NU]
    asq = clip_action(a_in, a)
    gated = g[G_GATE + 1] > 0.0
    sensing = g[G_SENS] > 0.0 and (gated or g[G_OBSERVE] > 0.0)  # the filters run every sample
    pen, track, reps, reason = 0.0, 0.0, 0, R_NONE
    for _rep in range(int(g[G_REPEAT])):
        gate = s[S_GATE]
        pen += gate * gate * asq
        surface_command(s, g, a, gate, out, ucmd)
        transport_delay(s, g, ucmd)
        actuate(s, g, ucmd, applied)
        predicted = applied[DE]  # the healthy actuator's elevator, for the surface monitor
        apply_fault(s, c, g, applied, effective)
        if g[G_SAT + SAT_RECONFIGURE] > 0.0:
            watch_elevator(s, g, predicted, applied[DE])
        for i in range(NX):
            w[W_XOLD + i] = s[S_X + i]
        for i in range(NXI):
            w[W_XIOLD + i] = s[S_XI + i]
        integrate(s, c, g, effective, w)
        for i in range(NU):
            s[S_APPLIED + i] = applied[i]
            out[O_UAPP + i] = applied[i]
            s[S_USQ + i] += applied[i] * applied[i]
            s[S_UMAX + i] = max(s[S_UMAX + i], abs(applied[i]))
        reason = check_state(s, g, w)
        if g[G_SENS] > 0.0:  # the sensors at the new sample (in still-air envs nothing reads them)
            measure(s, c, g, int(s[S_N]) + 1)
        if sensing:
            sensed_mismatch(s, c, g, applied, w)
        if gated:  # the state is finite here (restored if need be)
            model_mismatch(s, c, g, applied, effective, w)
            if reason != R_NONFINITE:
                update_residual_gate(s, g, w)
        status = evaluate_law(s, c, g, w)
        if reason == R_NONE:
            reason = R_NONFINITE if status < 0 else R_OF_STATUS[status]
        track += score_sample(s, g, w[W_ERR : W_ERR + 3])
        reps += 1
        if reason != R_NONE:
            break
    finish_step(s, c, g, obs, out, w, track, pen, reps, reason)


@kernel
def reset_one(s, c, g, obs, out, w):
    """Start an episode from the state already written in s (x0): zero everything else, evaluate the
    law at t = 0 and write the observation. Returns the law's status."""
    for i in range(S_XI, s.shape[0]):
        s[i] = 0.0
    s[S_TASK] = c[C_TASK]
    refp = c[C_REF : C_REF + R_SIZE]
    phase = s[S_PHASE : S_PHASE + 4]
    reference_phase(refp, 0.0, phase)
    reference_from_phase(refp, phase[0], phase[1], phase[2], phase[3], s[S_REF : S_REF + 9])
    s[S_KAPPA], s[S_KT] = 1.0, 1.0  # tau = 0: the references' time starts with the episode's
    if g[G_TURB] > 0.0:
        start_gust(s, c, g)
    if g[G_SENS] > 0.0:
        start_sensors(s, c, g)
    status = evaluate_law(s, c, g, w)
    for i in range(3):
        s[S_RMIN + i] = s[S_REF + i] / _D
        s[S_RMAX + i] = s[S_REF + i] / _D
    for i in range(NOUT):
        out[i] = 0.0
    for i in range(NU):
        out[O_UINV + i] = s[S_UINV + i]
    for i in range(NG_OUT):
        out[O_GUST + i] = s[S_GUST + i]
    s[S_GATE] = 0.0 if g[G_GATE + 1] > 0.0 else 1.0
    out[O_GATE] = s[S_GATE]
    if g[G_OBSERVE] > 0.0:  # at rest in trim: the surfaces (s's applied, zeroed above) are zero
        zero = s[S_APPLIED : S_APPLIED + NU]
        model_mismatch(s, c, g, zero, zero, w)
    err = w[W_ERR : W_ERR + 3]
    output_errors(s, g, err)
    write_stats(s, g, err, out, False)
    write_observation(s, c, g, err, obs, w)
    for i in range(out.shape[0]):  # reset's info: as finite as a step's (see finite_outputs)
        if not math.isfinite(out[i]):
            out[i] = 0.0
    return max(status, 0)


# ---- entry points ------------------------------------------------------------------------------------
@kernel
def _first_non_finite(A):
    for n in range(A.shape[0]):
        for i in range(NU):
            if not math.isfinite(A[n, i]):
                return n
    return -1


@kernel
def step_single(s, c, g, a, obs, out, w):
    """One env's step from 1-D rows; returns False (nothing done) if the action is not finite."""
    for i in range(NU):
        if not math.isfinite(a[i]):
            return False
    step_one(s, c, g, a, obs, out, w)
    return True


@njit(cache=True, error_model="numpy")
def step_serial(S, C, g, A, OBS, OUT):
    """Every env's step, one after the other; returns the first env with a non-finite action (nothing done),
    else -1."""
    bad = _first_non_finite(A)
    if bad >= 0:
        return bad
    w = np.empty(WORK)
    for n in range(S.shape[0]):
        step_one(S[n], C[n], g, A[n], OBS[n], OUT[n], w)
    return -1


@njit(cache=True, error_model="numpy", parallel=True)
def step_parallel(S, C, g, A, OBS, OUT, nchunk):
    """``step_serial`` over ``nchunk`` chunks of envs run in parallel threads."""
    bad = _first_non_finite(A)
    if bad >= 0:
        return bad
    N = S.shape[0]
    nchunk = min(N, nchunk)
    for ch in prange(nchunk):
        w = np.empty(WORK)
        for n in range(ch * N // nchunk, (ch + 1) * N // nchunk):
            step_one(S[n], C[n], g, A[n], OBS[n], OUT[n], w)
    return -1


@njit(cache=True, error_model="numpy")
def reset_rows(S, C, g, OBS, OUT, rows, status):
    w = np.empty(WORK)
    for k in range(rows.shape[0]):
        n = rows[k]
        status[k] = reset_one(S[n], C[n], g, OBS[n], OUT[n], w)


@kernel
def resample_one(s, c, g, obs, out, w):
    """After the outer loop changed at the present sample (a sequence's switch): the law, the errors, the
    running statistics and the observation again, for the new loop. The model-mismatch entries of
    ``obs`` are left to the caller (they do not depend on the loop). Returns the law's status."""
    status = evaluate_law(s, c, g, w)
    err = w[W_ERR : W_ERR + 3]
    output_errors(s, g, err)
    for i in range(NU):
        out[O_UINV + i] = s[S_UINV + i]
    write_stats(s, g, err, out, False)
    write_observation(s, c, g, err, obs, w)
    return max(status, 0)


@njit(cache=True, error_model="numpy")
def resample_rows(S, C, g, OBS, OUT, rows, status):
    w = np.empty(WORK)
    for k in range(rows.shape[0]):
        n = rows[k]
        status[k] = resample_one(S[n], C[n], g, OBS[n], OUT[n], w)
