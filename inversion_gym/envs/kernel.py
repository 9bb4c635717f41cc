"""Sampled-data closed loop of the environments, compiled with numba (one code path for 1 or N envs).

Per control step of ``dt``: the inversion command computed at the sample (Eqs. 6-39, design model) plus
the agent's residual (or the agent's direct command) passes through an optional transport delay and the
actuator model, is held, and the plant of Eq. (1) with the controller's integrators is advanced by RK4
substeps. The law is then evaluated at the new sample for the next step and the observation.

Each env is a row of three arrays: ``S`` (dynamic state), ``C`` (constants of the episode) and the
outputs ``OBS`` (float32 observation) and ``OUT`` (reward, flags, info values). The layouts are below.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..aircraft import PARAM_SIZE
from ..dynamics import ALPHA0, xdot_kernel
from ..inversion import control_given_ref
from ..reference import reference_from_phase, reference_phase


def _layout(*fields):
    """Consecutive offsets for (name, size) fields, and the total size."""
    offsets, at = [], 0
    for _, size in fields:
        offsets.append(at)
        at += size
    return (*offsets, at)


# ---- S: dynamic state (the delay FIFO, 3 x delay_steps, comes last) ---------------------------------
(S_X, S_XI, S_T, S_ACT, S_PREV, S_UINV, S_YC, S_REF, S_PHASE, S_USQ, S_UMAX, S_SSE, S_SAE, S_N, S_RMIN, S_RMAX,
 S_HEAD, S_FPOS, S_FLAT, S_GATE, S_DELAY) = _layout(
    ("x", 7), ("xi", 4), ("t", 1), ("actuators", 3), ("applied", 3), ("u_inv", 3), ("yc", 3),
    ("ref at t", 9), ("ref phase at t", 4), ("sum sq surfaces", 3), ("max abs surfaces", 3), ("sum sq err", 3),
    ("sum abs err", 3), ("n", 1), ("ref min", 3), ("ref max", 3), ("fifo head", 1), ("stuck position", 3),
    ("fault latched", 1), ("residual gate", 1))  # fmt: skip
# ---- C: constants of one env's episode -------------------------------------------------------------
(C_PP, C_PD, C_REF, C_HALF, C_FTYPE, C_FSURF, C_FTIME, C_FVAL, C_FHASVAL, NC) = _layout(
    ("plant", PARAM_SIZE), ("design", PARAM_SIZE), ("reference", 10), ("phase half-step", 4),
    ("fault type", 1), ("fault surface", 1), ("fault time", 1), ("fault value", 1), ("fault has value", 1))
# ---- G: constants shared by all envs (the config) ---------------------------------------------------
(G_GAINS, G_TASK, G_DT, G_NSUB, G_REPEAT, G_DUR, G_MODE, G_RSCALE, G_GATE, G_LIM, G_RATE, G_TAU, G_ACT,
 G_DELAY, G_ESCALE, G_RPEN, G_DPEN, G_AMAX, G_BMAX, G_THMAX, G_CLIP, G_CLIPINV, G_OSCALE, NG) = _layout(
    ("gains", 7), ("task", 1), ("dt", 1), ("substeps", 1), ("repeat", 1), ("duration", 1), ("mode", 1),
    ("residual scale", 3), ("residual gate (low, high) deg/s^2; high 0 = off", 2), ("limits", 3), ("rate limits", 3), ("tau", 1), ("actuator model", 1), ("delay", 1),
    ("reward scales", 3), ("residual penalty", 1), ("departure penalty", 1), ("alpha max", 1), ("beta max", 1),
    ("theta max", 1), ("clip command", 1), ("clip inversion", 1), ("observation inverse scales", 39))  # fmt: skip
# ---- OUT --------------------------------------------------------------------------------------------
(O_REW, O_TERM, O_TRUNC, O_REASON, O_ERR, O_UINV, O_UAPP, O_RMS, O_NMAE, O_T, O_RMSO, O_UMAX, O_URMS, O_N,
 O_GATE, NOUT) = _layout(("reward", 1), ("terminated", 1), ("truncated", 1), ("reason", 1), ("errors", 3),
                         ("u_inv", 3), ("u_applied", 3), ("rms", 1), ("nmae", 1), ("t", 1), ("rms per output", 3),
                         ("max abs u", 3), ("rms u", 3), ("samples", 1), ("residual gate", 1))  # fmt: skip
OBS_DIM = 36
OBS_DIM_MISMATCH = 39  # with observe_mismatch: + the model mismatch in (p, q, r) accelerations
# reason codes (TERMINATION_REASONS in config.py)
R_NONE, R_TIME, R_ALPHA, R_BETA, R_THETA, R_SING, R_NONFINITE = 0, 1, 2, 3, 4, 5, 8

_D = math.pi / 180.0
# Observation scales per task (rows follow TASKS; copied into C); see ManeuverEnv's card.
OBS_SCALE = np.ones((3, OBS_DIM_MISMATCH))  # entries 36-38 (mismatch): 1 rad/s^2
for _k in range(3):
    _s = OBS_SCALE[_k]
    _s[0:3] = 2 * _D
    _s[3:7] = 1 * _D
    _s[7:10] = 10 * _D
    _s[10:17] = (3.0, 1.0, 1.0, 0.5, 0.25, math.pi, 1.0)
    _s[17:20] = (math.pi, 0.5, 0.25)
    _s[20:23] = 1.0
    _s[23:26] = 5.0
    _s[32:35] = (3.0, 1.0, 1.0)
OBS_SCALE[1, 18] = 1.0  # theta reference
OBS_SCALE[2, 0] = 10 * _D  # p - p_c
OBS_SCALE[2, 17] = 3.0  # p_c
OBS_CLIP = 10.0
# Workspace layout: [0:16] law (drift, reference), [16:76] RK4 stages, [76:89] law outputs, [89:92] errors,
# [92:128] observation values, [128:151] step temporaries, [151:165] model mismatch (measured and design-model
# x'), [165:168] mismatch observation values.
WORK = 168


def state_size(delay_steps: int) -> int:
    return S_DELAY + 3 * max(delay_steps, 1)


@njit(cache=True, error_model="numpy", inline="always")
def _xi_rate(task, x, ref, out):
    if task == 2:
        out[0] = x[3] - ref[1]
        out[1] = x[4] - ref[2]
        out[2] = 0.0
        out[3] = x[0] - ref[0]
    else:
        out[0] = x[5] - ref[0]
        out[1] = (x[3] if task == 0 else x[6]) - ref[1]
        out[2] = x[4] - ref[2]
        out[3] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _advance_phase(ph, half):
    """Advance the reference phase (exp, cos, sin, exp) by half a substep, by angle addition."""
    ex, cs, sn, er = ph[0], ph[1], ph[2], ph[3]
    ph[0] = ex * half[0]
    ph[1] = cs * half[1] - sn * half[2]
    ph[2] = sn * half[1] + cs * half[2]
    ph[3] = er * half[3]


@njit(cache=True, error_model="numpy")
def _rk4_with_integrators(task, x, xi, u, h, refp, half, P, ref_t, phase, W):
    """One RK4 step of Eq. (1) (u held) with the integrators xi' = z - z_c(t), in place.

    ``ref_t`` and ``phase`` hold the reference and its phase at t on entry and at t + h on return.
    """
    k1, k2, k3, k4 = W[16:23], W[23:30], W[30:37], W[37:44]
    j1, j2, j3, j4 = W[44:48], W[48:52], W[52:56], W[56:60]
    xs, ref = W[60:67], W[67:76]
    xdot_kernel(x, u, P, k1)
    _xi_rate(task, x, ref_t, j1)
    for i in range(7):
        xs[i] = x[i] + 0.5 * h * k1[i]
    _advance_phase(phase, half)
    reference_from_phase(refp, phase[0], phase[1], phase[2], phase[3], ref)
    xdot_kernel(xs, u, P, k2)
    _xi_rate(task, xs, ref, j2)
    for i in range(7):
        xs[i] = x[i] + 0.5 * h * k2[i]
    xdot_kernel(xs, u, P, k3)
    _xi_rate(task, xs, ref, j3)
    for i in range(7):
        xs[i] = x[i] + h * k3[i]
    _advance_phase(phase, half)
    reference_from_phase(refp, phase[0], phase[1], phase[2], phase[3], ref_t)
    xdot_kernel(xs, u, P, k4)
    _xi_rate(task, xs, ref_t, j4)
    for i in range(7):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    for i in range(4):
        xi[i] += h / 6.0 * (j1[i] + 2.0 * j2[i] + 2.0 * j3[i] + j4[i])


@njit(cache=True, error_model="numpy")
def _evaluate_law(s, c, g, W):
    """The law at the present sample (reference at t in s[S_REF]): writes u_inv, y_c into s; returns
    the kernel status."""
    task = int(g[G_TASK])
    u, yc, ycd, xid = W[76:79], W[79:82], W[82:85], W[85:89]
    status, nd, ng = control_given_ref(task, s[S_X:S_X + 7], s[S_XI:S_XI + 4], s[S_REF:S_REF + 9],
                                       c[C_PD:C_PD + PARAM_SIZE], g[G_GAINS:G_GAINS + 7], u, yc, ycd, xid, W[0:7])
    for i in range(3):
        s[S_UINV + i] = u[i]
        s[S_YC + i] = yc[i]
    return status


@njit(cache=True, error_model="numpy")
def _output_errors(task, s, ref, err):
    """z - z_c at the present sample (slot 0 of the p task: p - p_c)."""
    x = s[S_X:S_X + 7]
    if task == 2:
        err[0] = x[0] - ref[0]
    else:
        err[0] = x[5] - ref[0]
    err[1] = (x[6] if task == 1 else x[3]) - ref[1]
    err[2] = x[4] - ref[2]


@njit(cache=True, error_model="numpy")
def model_mismatch(c, x, applied, effective, W):
    """Measured angular acceleration - the design model's, (p, q, r) into W[165:168] (rad/s^2): the
    plant's f + B u with the surfaces in effect against the design model's with the measured surface
    positions, both at the present state x."""
    measured, predicted = W[151:158], W[158:165]
    xdot_kernel(x, effective, c[C_PP:C_PP + PARAM_SIZE], measured)
    xdot_kernel(x, applied, c[C_PD:C_PD + PARAM_SIZE], predicted)
    for i in range(3):
        W[165 + i] = measured[i] - predicted[i]


@njit(cache=True, error_model="numpy")
def update_residual_gate(s, g, W):
    """Raise the residual gate s[S_GATE] on the model mismatch W[165:168] (``model_mismatch``) at the end
    of a control step: the running maximum over the episode of clip((m - low) / (high - low), 0, 1), m the
    max over (p, q, r) of |mismatch| in deg/s^2, (low, high) = g[G_GATE:G_GATE + 2].
    """
    m = max(abs(W[165]), abs(W[166]), abs(W[167])) / _D
    low, high = g[G_GATE], g[G_GATE + 1]
    s[S_GATE] = max(s[S_GATE], min(max((m - low) / (high - low), 0.0), 1.0))


@njit(cache=True, error_model="numpy", inline="always")
def _clipped(o):
    """o clipped to [-OBS_CLIP, OBS_CLIP]; NaN -> 0."""
    if not (o <= OBS_CLIP):  # also NaN
        return OBS_CLIP if o > 0 else (-OBS_CLIP if o < 0 else 0.0)
    return -OBS_CLIP if o < -OBS_CLIP else o


@njit(cache=True, error_model="numpy")
def _write_obs(s, c, g, obs, W):
    task = int(g[G_TASK])
    ref = s[S_REF:S_REF + 9]
    err = W[89:92]
    _output_errors(task, s, ref, err)
    v = W[92:92 + OBS_DIM]
    for i in range(3):
        v[i] = err[i]
        v[7 + i] = s[S_X + i] - s[S_YC + i]
        v[17 + i] = ref[i]
        v[20 + i] = ref[3 + i]
        v[23 + i] = ref[6 + i]
        v[26 + i] = s[S_UINV + i] / g[G_LIM + i]
        v[29 + i] = s[S_PREV + i] / g[G_LIM + i]
        v[32 + i] = s[S_YC + i]
    for i in range(4):
        v[3 + i] = s[S_XI + i]
    for i in range(7):
        v[10 + i] = s[S_X + i]
    v[35] = s[S_T] / g[G_DUR]
    for i in range(OBS_DIM):
        obs[i] = _clipped(v[i] * g[G_OSCALE + i])
    for i in range(OBS_DIM, obs.shape[0]):  # with observe_mismatch: the mismatch of W[165:168]
        obs[i] = _clipped(W[165 + i - OBS_DIM] * g[G_OSCALE + i])


@njit(cache=True, error_model="numpy")
def _stats(task, s, err, out, final):
    """Running RMS error (deg) over the tracked angles and nMAE; errors (deg or deg/s) into out; and,
    on the episode's last step (``final``), the per-output RMS, max |u| and RMS u (else zeros)."""
    first = 1 if task == 2 else 0
    sse = 0.0
    nmae = 0.0
    n = s[S_N]
    for i in range(3):
        out[O_ERR + i] = err[i] / _D
    for i in range(first, 3):
        sse += s[S_SSE + i]
        rng = max(s[S_RMAX + i] - s[S_RMIN + i], 1.0)
        nmae += (s[S_SAE + i] / max(n, 1.0)) / rng
    out[O_RMS] = math.sqrt(sse / (max(n, 1.0) * (3 - first)))
    out[O_NMAE] = nmae / (3 - first)
    out[O_N] = n
    for i in range(3):
        if final:
            out[O_RMSO + i] = math.sqrt(s[S_SSE + i] / max(n, 1.0))
            out[O_UMAX + i] = s[S_UMAX + i] / _D
            out[O_URMS + i] = math.sqrt(s[S_USQ + i] / max(n, 1.0)) / _D
        else:
            out[O_RMSO + i] = 0.0
            out[O_UMAX + i] = 0.0
            out[O_URMS + i] = 0.0


@njit(cache=True, error_model="numpy")
def _apply_faults(s, c, g, applied, effective, x):
    ftype = int(c[C_FTYPE])
    for i in range(3):
        effective[i] = applied[i]
    if ftype == 0 or s[S_T] < c[C_FTIME] - 1e-12:
        return
    j = int(c[C_FSURF])
    if ftype == 1:  # stuck: where the surface was when the fault struck (or at the given deflection)
        if s[S_FLAT] == 0.0:
            s[S_FLAT] = 1.0
            s[S_FPOS + j] = c[C_FVAL] if c[C_FHASVAL] > 0 else s[S_PREV + j]
        applied[j] = s[S_FPOS + j]
        s[S_ACT + j] = applied[j]
        effective[j] = applied[j]
    elif ftype == 2:  # loss of effectiveness: column j of B scaled
        effective[j] = applied[j] * c[C_FVAL]
    else:  # floating: ignores its command and trails the local flow through the actuator lag
        flow = 0.0
        if j == 2:
            flow = x[3] - c[C_PP + ALPHA0]
        elif j == 1:
            flow = x[4]
        prev = s[S_PREV + j]
        s[S_ACT + j] = prev + (c[C_FVAL] * flow - prev) * (1.0 - math.exp(-g[G_DT] / g[G_TAU]))
        applied[j] = s[S_ACT + j]
        effective[j] = applied[j]


@njit(cache=True, error_model="numpy")
def _finite(a, n):
    for i in range(n):
        if not math.isfinite(a[i]):
            return False
    return True


@njit(cache=True, error_model="numpy")
def step_one(s, c, g, a_in, obs, out, W):
    """One agent step of one env (``action_repeat`` control steps)."""
    task = int(g[G_TASK])
    dt = g[G_DT]
    nsub = int(g[G_NSUB])
    a = W[128:131]
    asq = 0.0
    for i in range(3):
        ai = min(max(a_in[i], -1.0), 1.0)
        a[i] = ai
        asq += ai * ai
    pen = 0.0
    ucmd, applied, effective = W[131:134], W[134:137], W[137:140]
    err = W[89:92]
    x = s[S_X:S_X + 7]
    xi = s[S_XI:S_XI + 4]
    xold = W[140:147]
    xiold = W[147:151]
    reason = R_NONE
    track = 0.0
    nrep = int(g[G_REPEAT])
    done_reps = 0
    delay = int(g[G_DELAY])
    for _rep in range(nrep):
        gate = s[S_GATE]
        pen += gate * gate * asq
        for i in range(3):
            out[O_UINV + i] = s[S_UINV + i]
            if g[G_MODE] == 0.0:
                base = s[S_UINV + i]
                if g[G_CLIPINV] > 0.0:
                    base = min(max(base, -g[G_LIM + i]), g[G_LIM + i])
                ucmd[i] = base + gate * g[G_RSCALE + i] * a[i]
            else:
                ucmd[i] = g[G_LIM + i] * a[i]
            if g[G_CLIP] > 0.0:
                ucmd[i] = min(max(ucmd[i], -g[G_LIM + i]), g[G_LIM + i])
        if delay > 0:  # FIFO of `delay` control steps
            head = int(s[S_HEAD])
            for i in range(3):
                old = s[S_DELAY + 3 * head + i]
                s[S_DELAY + 3 * head + i] = ucmd[i]
                ucmd[i] = old
            s[S_HEAD] = (head + 1) % delay
        if g[G_ACT] == 1.0:  # position limit, first-order lag, rate limit
            lag = 1.0 - math.exp(-dt / g[G_TAU])
            for i in range(3):
                lim = g[G_LIM + i]
                target = min(max(ucmd[i], -lim), lim)
                move = (target - s[S_ACT + i]) * lag
                rmax = g[G_RATE + i] * dt
                move = min(max(move, -rmax), rmax)
                s[S_ACT + i] += move
                applied[i] = s[S_ACT + i]
        else:
            for i in range(3):
                s[S_ACT + i] = ucmd[i]
                applied[i] = ucmd[i]
        _apply_faults(s, c, g, applied, effective, x)
        for i in range(7):
            xold[i] = x[i]
        for i in range(4):
            xiold[i] = xi[i]
        h = dt / nsub
        t0 = s[S_T]
        ref_t, phase = s[S_REF:S_REF + 9], s[S_PHASE:S_PHASE + 4]
        for _k in range(nsub):
            _rk4_with_integrators(task, x, xi, effective, h, c[C_REF:C_REF + 10], c[C_HALF:C_HALF + 4],
                                  c[C_PP:C_PP + PARAM_SIZE], ref_t, phase, W)
        s[S_T] = t0 + dt
        for i in range(3):
            s[S_PREV + i] = applied[i]
            out[O_UAPP + i] = applied[i]
            s[S_USQ + i] += applied[i] * applied[i]
            s[S_UMAX + i] = max(s[S_UMAX + i], abs(applied[i]))
        if not (_finite(x, 7) and _finite(xi, 4)):
            for i in range(7):
                x[i] = xold[i]
            for i in range(4):
                xi[i] = xiold[i]
            reason = R_NONFINITE
        elif abs(x[3]) > g[G_AMAX]:
            reason = R_ALPHA
        elif abs(x[4]) > g[G_BMAX]:
            reason = R_BETA
        elif abs(x[6]) > g[G_THMAX]:
            reason = R_THETA
        if g[G_GATE + 1] > 0.0:  # x is finite here (restored if need be)
            model_mismatch(c, x, applied, effective, W)
            if reason != R_NONFINITE:
                update_residual_gate(s, g, W)
        status = _evaluate_law(s, c, g, W)
        if status != 0 and reason == R_NONE:
            reason = R_SING + status - 1
        if not _finite(s[S_UINV:S_UINV + 3], 3):
            for i in range(3):
                s[S_UINV + i] = 0.0
            if reason == R_NONE:
                reason = R_NONFINITE
        ref = s[S_REF:S_REF + 9]
        _output_errors(task, s, ref, err)
        e = 0.0
        for i in range(3):
            scale = g[G_ESCALE + i]
            e += min(abs(err[i]) / scale, 1.0)
            ed = err[i] / _D
            s[S_SSE + i] += ed * ed
            s[S_SAE + i] += abs(ed)
            rd = ref[i] / _D
            s[S_RMIN + i] = min(s[S_RMIN + i], rd)
            s[S_RMAX + i] = max(s[S_RMAX + i], rd)
        s[S_N] += 1.0
        track += 1.0 - e / 3.0
        done_reps += 1
        if reason != R_NONE:
            break
    reward = (track - pen * g[G_RPEN] / 3.0) / done_reps
    truncated = reason == R_NONE and s[S_T] >= g[G_DUR] - 1e-9
    if reason != R_NONE:
        reward -= g[G_DPEN]
    out[O_REW] = reward
    out[O_TERM] = 1.0 if reason != R_NONE else 0.0
    out[O_TRUNC] = 1.0 if truncated else 0.0
    out[O_REASON] = float(R_TIME if truncated else reason)
    out[O_T] = s[S_T]
    out[O_GATE] = s[S_GATE]
    if obs.shape[0] > OBS_DIM and not g[G_GATE + 1] > 0.0:  # the gate has it from the last control step
        model_mismatch(c, x, applied, effective, W)
    _stats(task, s, err, out, reason != R_NONE or truncated)
    _write_obs(s, c, g, obs, W)


@njit(cache=True, error_model="numpy")
def reset_one(s, c, g, obs, out, W):
    """Start an episode from the state already written in s (x0): zero everything else, evaluate the
    law at t = 0 and write the observation. Returns the law's status."""
    for i in range(S_XI, s.shape[0]):
        s[i] = 0.0
    phase = s[S_PHASE:S_PHASE + 4]
    reference_phase(c[C_REF:C_REF + 10], 0.0, phase)
    reference_from_phase(c[C_REF:C_REF + 10], phase[0], phase[1], phase[2], phase[3], s[S_REF:S_REF + 9])
    status = _evaluate_law(s, c, g, W)
    task = int(g[G_TASK])
    ref = s[S_REF:S_REF + 9]
    for i in range(3):
        s[S_RMIN + i] = ref[i] / _D
        s[S_RMAX + i] = ref[i] / _D
        out[i] = 0.0
    err = W[89:92]
    _output_errors(task, s, ref, err)
    out[O_REASON] = 0.0
    for i in range(3):
        out[O_UINV + i] = s[S_UINV + i]
        out[O_UAPP + i] = 0.0
    out[O_T] = 0.0
    s[S_GATE] = 0.0 if g[G_GATE + 1] > 0.0 else 1.0
    out[O_GATE] = s[S_GATE]
    if obs.shape[0] > OBS_DIM:  # at rest in trim: the surfaces (s[S_PREV], zeroed above) are zero
        model_mismatch(c, s[S_X:S_X + 7], s[S_PREV:S_PREV + 3], s[S_PREV:S_PREV + 3], W)
    _stats(task, s, err, out, False)
    _write_obs(s, c, g, obs, W)
    return status


@njit(cache=True, error_model="numpy")
def _check_actions(A):
    for n in range(A.shape[0]):
        for i in range(3):
            if not math.isfinite(A[n, i]):
                return n
    return -1


@njit(cache=True, error_model="numpy")
def step_single(s, c, g, a, obs, out):
    """One env's step from 1-D rows; returns False (nothing done) if the action is not finite."""
    for i in range(3):
        if not math.isfinite(a[i]):
            return False
    step_one(s, c, g, a, obs, out, np.empty(WORK))
    return True


@njit(cache=True, error_model="numpy")
def step_serial(S, C, g, A, OBS, OUT):
    bad = _check_actions(A)
    if bad >= 0:
        return bad
    W = np.empty(WORK)
    for n in range(S.shape[0]):
        step_one(S[n], C[n], g, A[n], OBS[n], OUT[n], W)
    return -1


@njit(cache=True, error_model="numpy", parallel=True)
def step_parallel(S, C, g, A, OBS, OUT, nchunk):
    """``step_serial`` over ``nchunk`` chunks of envs run in parallel threads."""
    bad = _check_actions(A)
    if bad >= 0:
        return bad
    N = S.shape[0]
    nchunk = min(N, nchunk)
    for ch in prange(nchunk):
        W = np.empty(WORK)
        for n in range(ch * N // nchunk, (ch + 1) * N // nchunk):
            step_one(S[n], C[n], g, A[n], OBS[n], OUT[n], W)
    return -1


@njit(cache=True, error_model="numpy")
def reset_rows(S, C, g, OBS, OUT, rows, status):
    W = np.empty(WORK)
    for k in range(rows.shape[0]):
        n = rows[k]
        status[k] = reset_one(S[n], C[n], g, OBS[n], OUT[n], W)

