"""An env's step, reset and resample composed from the stages (``envs.stages``), and the entry points that
run them over the rows of one env or a batch (one code path for 1 or N envs, numba-compiled).

* ``step_single``: one env's rows; ``step_serial`` and ``step_parallel``: every row of a batch, one after the
  other or in parallel threads (numba's ``prange``); each refuses a non-finite action before doing anything;
* ``reset_rows``: start the episodes of some rows (their x0 written in S already);
* ``resample_rows``: after a sequence's switch, the law and the observation again at the same sample;
* ``TIERED``: the entry points and the kernels the env calls from Python, as ``jit.Tiered``: while a fresh
  install compiles them in a background process (``envs.compile``), the same source runs interpreted.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..dynamics import U, trig
from ..jit import BackgroundCompile, Tiered, kernel
from ..law import law_at_sample
from ..reference import PHASE, REF, RV, reference_from_phase, reference_phase
from ..saturation import SAT
from .layout import NU, NX, NXI, OUT, C, G, S, W
from .stages import (
    _D,
    NG_OUT,
    R_NONE,
    R_NONFINITE,
    R_OF_STATUS,
    _reference_at_phase,
    actuate,
    apply_fault,
    check_state,
    clip_action,
    evaluate_law,
    finish_step,
    incremental_stage,
    integrate,
    measure,
    model_mismatch,
    output_errors,
    score_sample,
    sensed_mismatch,
    start_gust,
    start_sensors,
    surface_command,
    transport_delay,
    update_residual_gate,
    watch_elevator,
    write_observation,
    write_stats,
)

__all__ = ["step_single", "step_serial", "step_parallel", "reset_rows", "resample_rows", "BACKGROUND", "TIERED"]


@kernel
def step_one(s, c, g, a_in, obs, out, w):
    """One agent step of one env: ``action_repeat`` control steps (the stages 1-9 of ``envs.stages``), then
    the outputs."""
    a, ucmd = w[W.action : W.action + NU], w[W.command : W.command + NU]
    applied, effective = w[W.applied : W.applied + NU], w[W.effective : W.effective + NU]
    asq = clip_action(a_in, a)
    gated = g[G.gate + 1] > 0.0
    incremental = g[G.incremental] > 0.0
    mismatched = gated or incremental  # the mismatch is needed at every sample
    sensing = g[G.sensor_noise] > 0.0 and (mismatched or g[G.observe] > 0.0)  # the filters run every sample
    pen, track, reps, reason = 0.0, 0.0, 0, R_NONE
    for _rep in range(int(g[G.repeat])):
        gate = s[S.gate]
        pen += gate * gate * asq
        surface_command(s, g, a, gate, out, ucmd)
        transport_delay(s, g, ucmd)
        actuate(s, g, ucmd, applied)
        predicted = applied[U.de]  # the healthy actuator's elevator, for the surface monitor
        apply_fault(s, c, g, applied, effective)
        if g[G.saturation + SAT.reconfigure] > 0.0:
            watch_elevator(s, g, predicted, applied[U.de])
        for i in range(NX):
            w[W.x_before + i] = s[S.x + i]
        for i in range(NXI):
            w[W.xi_before + i] = s[S.xi + i]
        integrate(s, c, g, effective, w)
        for i in range(NU):
            s[S.applied + i] = applied[i]
            out[OUT.u_applied + i] = applied[i]
            s[S.sum_sq_u + i] += applied[i] * applied[i]
            s[S.max_abs_u + i] = max(s[S.max_abs_u + i], abs(applied[i]))
        reason = check_state(s, g, w)
        if g[G.sensor_noise] > 0.0:  # the sensors at the new sample (in still-air envs nothing reads them)
            measure(s, c, g, int(s[S.n]) + 1)
        if sensing:
            sensed_mismatch(s, c, g, applied, w)
        if mismatched:  # the state is finite here (restored if need be)
            model_mismatch(s, c, g, applied, effective, w)
            if gated and reason != R_NONFINITE:
                update_residual_gate(s, g, w)
        status = evaluate_law(s, c, g, w)
        if incremental:
            incremental_stage(s, c, g, w)
        if reason == R_NONE:
            reason = R_NONFINITE if status < 0 else R_OF_STATUS[status]
        track += score_sample(s, g, w[W.error : W.error + 3])
        reps += 1
        if reason != R_NONE:
            break
    finish_step(s, c, g, obs, out, w, track, pen, reps, reason)


@kernel
def reset_one(s, c, g, obs, out, w):
    """Start an episode from the state already written in s (x0): zero everything else, evaluate the
    law at t = 0 and write the observation. Returns the law's status."""
    for i in range(S.xi, s.shape[0]):
        s[i] = 0.0
    s[S.task] = c[C.task]
    refp = c[C.reference : C.reference + REF.size]
    phase = s[S.phase : S.phase + PHASE.size]
    reference_phase(refp, 0.0, phase)
    _reference_at_phase(refp, phase, s[S.ref : S.ref + RV.size])
    s[S.kappa], s[S.kappa_target] = 1.0, 1.0  # tau = 0: the references' time starts with the episode's
    if g[G.turbulence] > 0.0:
        start_gust(s, c, g)
    if g[G.sensor_noise] > 0.0:
        start_sensors(s, c, g)
    status = evaluate_law(s, c, g, w)
    for i in range(3):
        s[S.ref_min + i] = s[S.ref + i] / _D
        s[S.ref_max + i] = s[S.ref + i] / _D
    for i in range(OUT.size):
        out[i] = 0.0
    for i in range(NU):
        out[OUT.u_inv + i] = s[S.u_inv + i]
    for i in range(NG_OUT):
        out[OUT.gust + i] = s[S.gust + i]
    s[S.gate] = 0.0 if g[G.gate + 1] > 0.0 else 1.0
    out[OUT.gate] = s[S.gate]
    if g[G.observe] > 0.0 or g[G.incremental] > 0.0:  # at rest in trim: the surfaces (zeroed above) are zero
        zero = s[S.applied : S.applied + NU]
        model_mismatch(s, c, g, zero, zero, w)
        if g[G.incremental] > 0.0:
            incremental_stage(s, c, g, w)
    err = w[W.error : W.error + 3]
    output_errors(s, g, err)
    write_stats(s, g, err, out, False)
    write_observation(s, c, g, err, obs, w)
    for i in range(out.shape[0]):  # reset's info: as finite as a step's (see finite_outputs)
        if not math.isfinite(out[i]):
            out[i] = 0.0
    return max(status, 0)


# ---- entry points ------------------------------------------------------------------------------------
@kernel
def _first_non_finite(actions):
    for n in range(actions.shape[0]):
        for i in range(NU):
            if not math.isfinite(actions[n, i]):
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
def step_serial(ss, cc, g, actions, observations, outs):
    """Every env's step (rows ss, cc, actions, observations, outs), one after the other; returns the first
    env with a non-finite action (nothing done), else -1."""
    bad = _first_non_finite(actions)
    if bad >= 0:
        return bad
    w = np.empty(W.size)
    for n in range(ss.shape[0]):
        step_one(ss[n], cc[n], g, actions[n], observations[n], outs[n], w)
    return -1


@njit(cache=True, error_model="numpy", parallel=True)
def step_parallel(ss, cc, g, actions, observations, outs, nchunk):
    """``step_serial`` over ``nchunk`` chunks of envs run in parallel threads."""
    bad = _first_non_finite(actions)
    if bad >= 0:
        return bad
    n_envs = ss.shape[0]
    nchunk = min(n_envs, nchunk)
    for ch in prange(nchunk):
        w = np.empty(W.size)
        for n in range(ch * n_envs // nchunk, (ch + 1) * n_envs // nchunk):
            step_one(ss[n], cc[n], g, actions[n], observations[n], outs[n], w)
    return -1


@njit(cache=True, error_model="numpy")
def reset_rows(ss, cc, g, observations, outs, rows, status):
    """``reset_one`` of each of ``rows``, its law's status into ``status``."""
    w = np.empty(W.size)
    for k in range(rows.shape[0]):
        n = rows[k]
        status[k] = reset_one(ss[n], cc[n], g, observations[n], outs[n], w)


@kernel
def resample_one(s, c, g, obs, out, w):
    """After the outer loop changed at the present sample (a sequence's switch): the law, the errors, the
    running statistics and the observation again, for the new loop. The model-mismatch entries of
    ``obs`` are left to the caller (they do not depend on the loop). Returns the law's status."""
    status = evaluate_law(s, c, g, w)
    err = w[W.error : W.error + 3]
    output_errors(s, g, err)
    for i in range(NU):
        out[OUT.u_inv + i] = s[S.u_inv + i]
    write_stats(s, g, err, out, False)
    write_observation(s, c, g, err, obs, w)
    return max(status, 0)


@njit(cache=True, error_model="numpy")
def resample_rows(ss, cc, g, observations, outs, rows, status):
    """``resample_one`` of each of ``rows``, its law's status into ``status``."""
    w = np.empty(W.size)
    for k in range(rows.shape[0]):
        n = rows[k]
        status[k] = resample_one(ss[n], cc[n], g, observations[n], outs[n], w)


#: The background compile of a fresh install, started by the first tiered call where ``step_single`` is cold.
BACKGROUND = BackgroundCompile("inversion_gym.envs.compile", step_single)
#: The kernels the env calls from Python, tiered (``jit.Tiered``); the action (``step_single``'s fourth
#: argument) may be float32, which numba reads as float64.
TIERED = {
    "step_single": Tiered(step_single, BACKGROUND, promote=(3,)),
    "reset_rows": Tiered(reset_rows, BACKGROUND),
    "resample_rows": Tiered(resample_rows, BACKGROUND),
    "reference_phase": Tiered(reference_phase, BACKGROUND),
    "reference_from_phase": Tiered(reference_from_phase, BACKGROUND),
    "law_at_sample": Tiered(law_at_sample, BACKGROUND),
    "trig": Tiered(trig, BACKGROUND),
}
