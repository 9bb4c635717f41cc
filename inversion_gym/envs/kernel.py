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

import numba
import numpy as np
from numba import njit, prange

from ..aircraft import PARAM_SIZE
from ..dynamics import ALPHA0, xdot_kernel
from ..inversion import control_given_ref
from ..reference import reference_kernel


def _layout(*fields):
    """Consecutive offsets for (name, size) fields, and the total size."""
    offsets, at = [], 0
    for _, size in fields:
        offsets.append(at)
        at += size
    return (*offsets, at)


# ---- S: dynamic state (the delay FIFO, 3 x delay_steps, comes last) ---------------------------------
(S_X, S_XI, S_T, S_K, S_ACT, S_PREV, S_UINV, S_YC, S_REF, S_SSE, S_SAE, S_N, S_RMIN, S_RMAX, S_DONE, S_HEAD,
 S_FPOS, S_FLAT, S_DELAY) = _layout(
    ("x", 7), ("xi", 4), ("t", 1), ("k", 1), ("actuators", 3), ("applied", 3), ("u_inv", 3), ("yc", 3),
    ("ref at t", 9), ("sum sq err", 3), ("sum abs err", 3), ("n", 1), ("ref min", 3), ("ref max", 3),
    ("done", 1), ("fifo head", 1), ("stuck position", 3), ("fault latched", 1))  # fmt: skip
# ---- C: constants of the episode ---------------------------------------------------------------------
(C_PP, C_PD, C_REF, C_GAINS, C_TASK, C_DT, C_NSUB, C_REPEAT, C_DUR, C_MODE, C_RSCALE, C_LIM, C_RATE, C_TAU,
 C_ACT, C_DELAY, C_ESCALE, C_RPEN, C_DPEN, C_AMAX, C_BMAX, C_THMAX, C_FTYPE, C_FSURF, C_FTIME, C_FVAL, C_FHASVAL,
 C_OSCALE, NC) = _layout(
    ("plant", PARAM_SIZE), ("design", PARAM_SIZE), ("reference", 10), ("gains", 7), ("task", 1), ("dt", 1),
    ("substeps", 1), ("repeat", 1), ("duration", 1), ("mode", 1), ("residual scale", 3), ("limits", 3),
    ("rate limits", 3), ("tau", 1), ("actuator model", 1), ("delay", 1), ("reward scales", 3),
    ("residual penalty", 1), ("departure penalty", 1), ("alpha max", 1), ("beta max", 1), ("theta max", 1),
    ("fault type", 1), ("fault surface", 1), ("fault time", 1), ("fault value", 1), ("fault has value", 1),
    ("observation scales", 36))  # fmt: skip
# ---- OUT --------------------------------------------------------------------------------------------
O_REW, O_TERM, O_TRUNC, O_REASON, O_ERR, O_UINV, O_UAPP, O_RMS, O_NMAE, O_T = 0, 1, 2, 3, 4, 7, 10, 13, 14, 15
NOUT = 16
OBS_DIM = 36
# reason codes (TERMINATION_REASONS in config.py)
R_NONE, R_TIME, R_ALPHA, R_BETA, R_THETA, R_SING, R_NONFINITE = 0, 1, 2, 3, 4, 5, 8

_D = math.pi / 180.0
# Observation scales per task (rows follow TASKS; copied into C); see ManeuverEnv's card.
_OBS_SCALE = np.ones((3, OBS_DIM))
for _k in range(3):
    _s = _OBS_SCALE[_k]
    _s[0:3] = 2 * _D
    _s[3:7] = 1 * _D
    _s[7:10] = 10 * _D
    _s[10:17] = (3.0, 1.0, 1.0, 0.5, 0.25, math.pi, 1.0)
    _s[17:20] = (math.pi, 0.5, 0.25)
    _s[20:23] = 1.0
    _s[23:26] = 5.0
    _s[32:35] = (3.0, 1.0, 1.0)
_OBS_SCALE[1, 18] = 1.0  # theta reference
_OBS_SCALE[2, 0] = 10 * _D  # p - p_c
_OBS_SCALE[2, 17] = 3.0  # p_c
OBS_SCALE = _OBS_SCALE
OBS_CLIP = 10.0
# Workspace layout: [0:16] law (drift, reference), [16:76] RK4 stages, [76:89] law outputs, [89:92] errors,
# [92:128] observation values, [128:151] step temporaries.
WORK = 160


def state_size(delay_steps: int) -> int:
    return S_DELAY + 3 * max(delay_steps, 1)


@njit(cache=True, inline="always")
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


@njit(cache=True)
def _rk4_with_integrators(task, x, xi, u, t, h, refp, P, ref_t, W):
    """One RK4 step of Eq. (1) (u held) with the integrators xi' = z - z_c(t), in place.

    ``ref_t`` holds the reference at t on entry and at t + h on return.
    """
    k1, k2, k3, k4 = W[16:23], W[23:30], W[30:37], W[37:44]
    j1, j2, j3, j4 = W[44:48], W[48:52], W[52:56], W[56:60]
    xs, ref = W[60:67], W[67:76]
    xdot_kernel(x, u, P, k1)
    _xi_rate(task, x, ref_t, j1)
    for i in range(7):
        xs[i] = x[i] + 0.5 * h * k1[i]
    reference_kernel(refp, t + 0.5 * h, ref)
    xdot_kernel(xs, u, P, k2)
    _xi_rate(task, xs, ref, j2)
    for i in range(7):
        xs[i] = x[i] + 0.5 * h * k2[i]
    xdot_kernel(xs, u, P, k3)
    _xi_rate(task, xs, ref, j3)
    for i in range(7):
        xs[i] = x[i] + h * k3[i]
    reference_kernel(refp, t + h, ref_t)
    xdot_kernel(xs, u, P, k4)
    _xi_rate(task, xs, ref_t, j4)
    for i in range(7):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    for i in range(4):
        xi[i] += h / 6.0 * (j1[i] + 2.0 * j2[i] + 2.0 * j3[i] + j4[i])


@njit(cache=True)
def _evaluate_law(s, c, W):
    """The law at the present sample (reference at t in s[S_REF]): writes u_inv, y_c into s; returns
    the kernel status."""
    task = int(c[C_TASK])
    u, yc, ycd, xid = W[76:79], W[79:82], W[82:85], W[85:89]
    status, nd, ng = control_given_ref(task, s[S_X:S_X + 7], s[S_XI:S_XI + 4], s[S_REF:S_REF + 9],
                                       c[C_PD:C_PD + PARAM_SIZE], c[C_GAINS:C_GAINS + 7], u, yc, ycd, xid, W[0:7])
    for i in range(3):
        s[S_UINV + i] = u[i]
        s[S_YC + i] = yc[i]
    return status


@njit(cache=True)
def _output_errors(task, s, ref, err):
    """z - z_c at the present sample (slot 0 of the p task: p - p_c)."""
    x = s[S_X:S_X + 7]
    if task == 2:
        err[0] = x[0] - ref[0]
    else:
        err[0] = x[5] - ref[0]
    err[1] = (x[6] if task == 1 else x[3]) - ref[1]
    err[2] = x[4] - ref[2]


@njit(cache=True)
def _write_obs(s, c, obs, W):
    task = int(c[C_TASK])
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
        v[26 + i] = s[S_UINV + i] / c[C_LIM + i]
        v[29 + i] = s[S_PREV + i] / c[C_LIM + i]
        v[32 + i] = s[S_YC + i]
    for i in range(4):
        v[3 + i] = s[S_XI + i]
    for i in range(7):
        v[10 + i] = s[S_X + i]
    v[35] = s[S_T] / c[C_DUR]
    for i in range(OBS_DIM):
        o = v[i] / c[C_OSCALE + i]
        if not (o <= OBS_CLIP):  # also NaN
            o = OBS_CLIP if o > 0 else (-OBS_CLIP if o < 0 else 0.0)
        elif o < -OBS_CLIP:
            o = -OBS_CLIP
        obs[i] = o


@njit(cache=True)
def _stats(task, s, err, out):
    """Running RMS error (deg) over the tracked angles and nMAE; errors (deg or deg/s) into out."""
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


@njit(cache=True)
def _apply_faults(s, c, applied, effective, x):
    ftype = int(c[C_FTYPE])
    for i in range(3):
        effective[i] = applied[i]
    if ftype == 0 or s[S_T] < c[C_FTIME] - 1e-12:
        return
    j = int(c[C_FSURF])
    if ftype == 1:  # stuck
        if s[S_FLAT] == 0.0:
            s[S_FLAT] = 1.0
            s[S_FPOS + j] = c[C_FVAL] if c[C_FHASVAL] > 0 else s[S_ACT + j]
        applied[j] = s[S_FPOS + j]
        s[S_ACT + j] = applied[j]
        effective[j] = applied[j]
    elif ftype == 2:  # loss of effectiveness: column j of B scaled
        effective[j] = applied[j] * c[C_FVAL]
    else:  # floating: trails the local flow through the actuator lag
        flow = 0.0
        if j == 2:
            flow = x[3] - c[C_PP + ALPHA0]
        elif j == 1:
            flow = x[4]
        target = c[C_FVAL] * flow
        s[S_ACT + j] += (target - s[S_ACT + j]) * (1.0 - math.exp(-c[C_DT] / c[C_TAU]))
        applied[j] = s[S_ACT + j]
        effective[j] = applied[j]


@njit(cache=True)
def _finite(a, n):
    for i in range(n):
        if not math.isfinite(a[i]):
            return False
    return True


@njit(cache=True)
def step_one(s, c, a_in, obs, out, W):
    """One agent step of one env (``action_repeat`` control steps)."""
    task = int(c[C_TASK])
    dt = c[C_DT]
    nsub = int(c[C_NSUB])
    a = W[128:131]
    pen = 0.0
    for i in range(3):
        ai = min(max(a_in[i], -1.0), 1.0)
        a[i] = ai
        pen += ai * ai
    pen *= c[C_RPEN] / 3.0
    ucmd, applied, effective = W[131:134], W[134:137], W[137:140]
    err = W[89:92]
    x = s[S_X:S_X + 7]
    xi = s[S_XI:S_XI + 4]
    xold = W[140:147]
    xiold = W[147:151]
    reason = R_NONE
    track = 0.0
    nrep = int(c[C_REPEAT])
    done_reps = 0
    delay = int(c[C_DELAY])
    for rep in range(nrep):
        for i in range(3):
            out[O_UINV + i] = s[S_UINV + i]
            if c[C_MODE] == 0.0:
                ucmd[i] = s[S_UINV + i] + c[C_RSCALE + i] * a[i]
            else:
                ucmd[i] = c[C_LIM + i] * a[i]
        if delay > 0:  # FIFO of `delay` control steps
            head = int(s[S_HEAD])
            for i in range(3):
                old = s[S_DELAY + 3 * head + i]
                s[S_DELAY + 3 * head + i] = ucmd[i]
                ucmd[i] = old
            s[S_HEAD] = (head + 1) % delay
        if c[C_ACT] == 1.0:  # position limit, first-order lag, rate limit
            lag = 1.0 - math.exp(-dt / c[C_TAU])
            for i in range(3):
                lim = c[C_LIM + i]
                target = min(max(ucmd[i], -lim), lim)
                move = (target - s[S_ACT + i]) * lag
                rmax = c[C_RATE + i] * dt
                move = min(max(move, -rmax), rmax)
                s[S_ACT + i] += move
                applied[i] = s[S_ACT + i]
        else:
            for i in range(3):
                s[S_ACT + i] = ucmd[i]
                applied[i] = ucmd[i]
        _apply_faults(s, c, applied, effective, x)
        for i in range(7):
            xold[i] = x[i]
        for i in range(4):
            xiold[i] = xi[i]
        h = dt / nsub
        t0 = s[S_T]
        ref_t = s[S_REF:S_REF + 9]
        for k in range(nsub):
            _rk4_with_integrators(task, x, xi, effective, t0 + k * h, h, c[C_REF:C_REF + 10],
                                  c[C_PP:C_PP + PARAM_SIZE], ref_t, W)
        s[S_T] = t0 + dt
        s[S_K] += 1.0
        for i in range(3):
            s[S_PREV + i] = applied[i]
            out[O_UAPP + i] = applied[i]
        if not (_finite(x, 7) and _finite(xi, 4)):
            for i in range(7):
                x[i] = xold[i]
            for i in range(4):
                xi[i] = xiold[i]
            reason = R_NONFINITE
        elif abs(x[3]) > c[C_AMAX]:
            reason = R_ALPHA
        elif abs(x[4]) > c[C_BMAX]:
            reason = R_BETA
        elif abs(x[6]) > c[C_THMAX]:
            reason = R_THETA
        status = _evaluate_law(s, c, W)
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
            scale = c[C_ESCALE + i]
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
    reward = track / done_reps - pen
    truncated = reason == R_NONE and s[S_T] >= c[C_DUR] - 1e-9
    if reason != R_NONE:
        reward -= c[C_DPEN]
        s[S_DONE] = 1.0
    elif truncated:
        s[S_DONE] = 1.0
    out[O_REW] = reward
    out[O_TERM] = 1.0 if reason != R_NONE else 0.0
    out[O_TRUNC] = 1.0 if truncated else 0.0
    out[O_REASON] = float(R_TIME if truncated else reason)
    out[O_T] = s[S_T]
    _stats(task, s, err, out)
    _write_obs(s, c, obs, W)


@njit(cache=True)
def reset_one(s, c, obs, out, W):
    """Start an episode from the state already written in s (x0): zero everything else, evaluate the
    law at t = 0 and write the observation. Returns the law's status."""
    for i in range(S_XI, s.shape[0]):
        s[i] = 0.0
    reference_kernel(c[C_REF:C_REF + 10], 0.0, s[S_REF:S_REF + 9])
    status = _evaluate_law(s, c, W)
    task = int(c[C_TASK])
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
    _stats(task, s, err, out)
    _write_obs(s, c, obs, W)
    return status


@njit(cache=True)
def _check_actions(A):
    for n in range(A.shape[0]):
        for i in range(3):
            if not math.isfinite(A[n, i]):
                return n
    return -1


@njit(cache=True)
def step_single(s, c, a, obs, out):
    """One env's step from 1-D rows; returns False (nothing done) if the action is not finite."""
    for i in range(3):
        if not math.isfinite(a[i]):
            return False
    step_one(s, c, a, obs, out, np.empty(WORK))
    return True


@njit(cache=True)
def step_serial(S, C, A, OBS, OUT):
    bad = _check_actions(A)
    if bad >= 0:
        return bad
    W = np.empty(WORK)
    for n in range(S.shape[0]):
        step_one(S[n], C[n], A[n], OBS[n], OUT[n], W)
    return -1


@njit(cache=True, parallel=True)
def step_parallel(S, C, A, OBS, OUT):
    bad = _check_actions(A)
    if bad >= 0:
        return bad
    N = S.shape[0]
    nchunk = min(N, 8 * numba.get_num_threads())
    for ch in prange(nchunk):
        W = np.empty(WORK)
        for n in range(ch * N // nchunk, (ch + 1) * N // nchunk):
            step_one(S[n], C[n], A[n], OBS[n], OUT[n], W)
    return -1


@njit(cache=True)
def reset_rows(S, C, OBS, OUT, rows, status):
    W = np.empty(WORK)
    for k in range(rows.shape[0]):
        n = rows[k]
        status[k] = reset_one(S[n], C[n], OBS[n], OUT[n], W)
