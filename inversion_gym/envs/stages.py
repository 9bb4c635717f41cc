"""The stages of the environments' sampled-data closed loop, compiled with numba.

One agent step is ``action_repeat`` control steps of ``dt``; each control step runs these stages, in order:

1. ``surface_command``: the inversion command computed at the sample (Eqs. 6-39, design model), with
   ``incremental_deg`` plus the incremental correction of the sample (``incremental``), plus the agent's
   residual times the gate, or the agent's direct command; optionally clipped;
2. ``transport_delay``: a FIFO of ``delay_steps`` control steps;
3. ``actuate``: ideal, or position limit, first-order lag and rate limit;
4. ``apply_fault``: a stuck, weakened or floating surface; with the reconfiguration option the surface
   monitor (``watch_elevator``) then compares the elevator's position with the healthy actuator's;
5. ``integrate``: the plant of Eq. (1) (``dynamics.rk4_air_trig_kernel``, in still or moving air) with the
   controller's integrators (``inversion.integrate_over_rk4_step``) over ``substeps`` RK4 substeps, the
   surfaces held;
6. ``check_state``: a non-finite state is restored and ends the episode; so do the envelope limits;
7. the residual gate (with ``residual_gate_deg_s2``), on the model mismatch at the new sample;
8. ``evaluate_law``: the law at the new sample, for the next control step and the observation; with
   ``incremental_deg``, ``incremental_stage``: the incremental correction from the mismatch at the new
   sample, for the next control step;
9. ``score_sample``: output errors, the reward's tracking term and the episode statistics.

``finish_step`` then writes the reward, flags, info values and observation. The packed rows are laid out
in ``layout`` (``packing.Layout``): ``s[S.x]`` is a field's first entry, ``s[S.x : S.x + NX]`` the field.
``envs.kernel`` composes the stages into an env's step and holds the batch entry points.
"""

from __future__ import annotations

import math

from ..aircraft import AP, PARAM_SIZE
from ..dynamics import GUST, RK4, U, X, rk4_air_trig_kernel, trig, xdot_air_kernel, xdot_kernel
from ..incremental import incremental_correction
from ..inversion import FIRST_TRACKED, GAINS, integrate_over_rk4_step, z_tilde
from ..jit import kernel
from ..law import law_at_sample
from ..reference import PHASE, REF, RV, reference_from_phase, reference_kernel
from ..saturation import SAT, advance_governor, elevator_monitor, elevator_out
from ..sensors import BIAS_CHANNEL, NOISE_CHANNEL, complementary_attitude, euler_rates
from ..turbulence import GUST_OUT, NG_OUT, NG_STATE, gaussian, gust_output, gust_start, gust_step
from ..turbulence import PACKED as GUST_FILTER
from .layout import NU, NX, NXI, OBS, OBS_CLIP, OBS_DIM, OBS_MISMATCH_SIZE, OUT, TERMINATION_REASONS, C, G, S, W

# ---- reason codes: indices into TERMINATION_REASONS ---------------------------------------------------
R_NONE, R_TIME, R_ALPHA, R_BETA, R_THETA, R_NONFINITE = (
    TERMINATION_REASONS.index(n) for n in ("", "time_limit", "alpha_limit", "beta_limit", "theta_limit", "non_finite")
)
#: Reason code of each law status (inversion.SINGULAR_SETS order: regular, M, M1, M2).
R_OF_STATUS = (R_NONE, *(TERMINATION_REASONS.index(f"singular_{n}") for n in ("M", "M1", "M2")))
#: Codes of the fault types (1 + config.FAULT_TYPES index; 0 is no fault).
F_NONE, F_STUCK, F_LOSS, F_FLOATING = 0, 1, 2, 3

_D = math.pi / 180.0


def state_size(delay_steps: int) -> int:
    return S.fifo + NU * max(delay_steps, 1)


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
    """Residual mode: the inversion command (clipped to the limits with ``clip_inversion``) plus the
    incremental correction (zero without ``incremental_deg``) plus gate x residual scale x action, through
    ``lag_compensation`` where it is on; direct mode: limits x action. Clipped to the limits with
    ``clip_command``."""
    for i in range(NU):
        out[OUT.u_inv + i] = s[S.u_inv + i]
        lim = g[G.limits + i]
        if g[G.mode] == 0.0:
            base = s[S.u_inv + i]
            if g[G.clip_inversion] > 0.0:
                base = min(max(base, -lim), lim)
            ucmd[i] = base + s[S.incremental + i] + gate * g[G.residual_scale + i] * a[i]
            if g[G.lag_compensation] > 0.0:
                ucmd[i] = lag_compensated(ucmd[i], s[S.actuators + i], g[G.lag_compensation])
        else:
            ucmd[i] = lim * a[i]
        if g[G.clip_command] > 0.0:
            ucmd[i] = min(max(ucmd[i], -lim), lim)


@kernel
def lag_compensated(u_des, position, gain):
    """The command that makes a first-order actuator at ``position`` close the share lambda of its gap to
    the demanded ``u_des`` in one control step, ``position + (u_des - position) lambda / (1 - exp(-dt/tau))``
    with ``gain`` = lambda / (1 - exp(-dt/tau)) (``lag_compensation``): the inverse of ``actuate``'s lag,
    exact while the rate and position limits are not reached."""
    return position + (u_des - position) * gain


@kernel
def transport_delay(s, g, ucmd):
    """Swap the command with the one ``delay`` control steps old (a FIFO in s)."""
    delay = int(g[G.delay])
    if delay == 0:
        return
    head = int(s[S.fifo_head])
    for i in range(NU):
        slot = S.fifo + NU * head + i
        old = s[slot]
        s[slot] = ucmd[i]
        ucmd[i] = old
    s[S.fifo_head] = (head + 1) % delay


@kernel
def actuate(s, g, ucmd, applied):
    """Ideal actuators follow the command; realistic ones clip it to the position limit, follow it through a
    first-order lag and move no faster than the rate limit."""
    if g[G.actuator_model] == 1.0:
        for i in range(NU):
            lim = g[G.limits + i]
            target = min(max(ucmd[i], -lim), lim)
            move = (target - s[S.actuators + i]) * g[G.lag]
            rmax = g[G.rate_limits + i] * g[G.dt]
            move = min(max(move, -rmax), rmax)
            s[S.actuators + i] += move
            applied[i] = s[S.actuators + i]
    else:
        for i in range(NU):
            s[S.actuators + i] = ucmd[i]
            applied[i] = ucmd[i]


@kernel
def elapsed(s, g):
    """The time since the episode began, s, as the samples counted times dt: the decisions on time (a fault
    striking, a phase switching, the episode's end) do not drift as a sum of dt would over long episodes."""
    return s[S.n] * g[G.dt]


@kernel
def apply_fault(s, c, g, applied, effective):
    """The surfaces in effect (``effective``: what B multiplies) and, for stuck or floating surfaces, the
    positions applied, from the fault of the episode once it has struck."""
    ftype = int(c[C.fault_type])
    for i in range(NU):
        effective[i] = applied[i]
    if ftype == F_NONE or elapsed(s, g) < c[C.fault_time] - 1e-12:
        return
    j = int(c[C.fault_surface])
    if ftype == F_STUCK:  # where the surface was when the fault struck (or at the given deflection)
        if s[S.fault_latched] == 0.0:
            s[S.fault_latched] = 1.0
            s[S.stuck_position + j] = c[C.fault_value] if c[C.fault_has_value] > 0 else s[S.applied + j]
        applied[j] = s[S.stuck_position + j]
        s[S.actuators + j] = applied[j]
        effective[j] = applied[j]
    elif ftype == F_LOSS:  # column j of B scaled
        effective[j] = applied[j] * c[C.fault_value]
    else:  # floating: ignores its command and trails the local flow through the actuator lag
        x = s[S.x : S.x + NX]
        flow = 0.0
        if j == U.de:
            flow = x[X.alpha] - c[C.plant + AP.alpha0]
        elif j == U.dr:
            flow = x[X.beta]
        prev = s[S.applied + j]
        s[S.actuators + j] = prev + (c[C.fault_value] * flow - prev) * g[G.lag]
        applied[j] = s[S.actuators + j]
        effective[j] = applied[j]


@kernel
def watch_elevator(s, g, predicted, measured):
    """The reconfiguration's surface monitor (``saturation.elevator_monitor``) on the elevator's position
    ``measured`` against ``predicted``, what the healthy actuator made of the command from the surface's
    last position; latches ``elevator_out``."""
    sat = g[G.saturation : G.saturation + SAT.size]
    s[S.monitor_count] = elevator_monitor(s[S.monitor_count], predicted, measured, sat)
    if elevator_out(s[S.monitor_count], sat):
        s[S.elevator_out] = 1.0


# ---- stage 5: plant and integrators ------------------------------------------------------------------
@kernel
def _advance_phase(ph, half):
    """Advance the reference phase (``reference.PHASE``) by half a substep, by angle addition."""
    ex, cs, sn, er = ph[PHASE.decay], ph[PHASE.cos], ph[PHASE.sin], ph[PHASE.roll_decay]
    ph[PHASE.decay] = ex * half[PHASE.decay]
    ph[PHASE.cos] = cs * half[PHASE.cos] - sn * half[PHASE.sin]
    ph[PHASE.sin] = sn * half[PHASE.cos] + cs * half[PHASE.sin]
    ph[PHASE.roll_decay] = er * half[PHASE.roll_decay]


@kernel
def _reference_at_phase(refp, ph, out):
    """The reference at its phase ``ph`` into ``out`` (``RV``)."""
    reference_from_phase(refp, ph[PHASE.decay], ph[PHASE.cos], ph[PHASE.sin], ph[PHASE.roll_decay], out)


@kernel
def integrate(s, c, g, effective, w):
    """Advance the plant (Eq. 1, the surfaces ``effective`` held) and the integrators xi' = z - z_c(t) over
    one control step by RK4 substeps; the reference and its phase in s follow to the new time."""
    task = int(s[S.task])
    nsub = int(g[G.substeps])
    h = g[G.dt] / nsub
    x, xi = s[S.x : S.x + NX], s[S.xi : S.xi + NXI]
    ref, phase = s[S.ref : S.ref + RV.size], s[S.phase : S.phase + PHASE.size]
    refp, half = c[C.reference : C.reference + REF.size], c[C.half_step : C.half_step + PHASE.size]
    plant = c[C.plant : C.plant + PARAM_SIZE]
    ref_mid, ref_end = w[W.ref_mid : W.ref_mid + RV.size], w[W.ref_end : W.ref_end + RV.size]
    rk4, gust = w[W.rk4 : W.rk4 + RK4.size], w[W.gust_air : W.gust_air + GUST.size]
    moving = g[G.turbulence] > 0.0
    sampled = g[G.sensor_noise] > 0.0  # the law integrates its measured errors (xi_rate) over the step
    if moving:
        air_gust(s, g, gust)
    t0 = s[S.t]
    for k in range(nsub):
        _advance_phase(phase, half)
        _reference_at_phase(refp, phase, ref_mid)
        _advance_phase(phase, half)
        _reference_at_phase(refp, phase, ref_end)
        if k == 0 and s[S.trig_at] == x[X.phi] and s[S.trig_at + 1] == x[X.theta]:  # the law's, at this x
            sp, cp, st, ct = s[S.trig], s[S.trig + 1], s[S.trig + 2], s[S.trig + 3]
        else:
            sp, cp, st, ct = trig(x)
        rk4_air_trig_kernel(x, effective, gust, h, plant, rk4, sp, cp, st, ct, moving)
        stages = rk4[RK4.stages : RK4.stages + 4 * NX]
        if g[G.saturation + SAT.governor] > 0.0:
            integrate_governed(s, c, g, stages, h, xi, w, k == 0, not sampled)
        elif s[S.held] == 0.0 and not sampled:
            integrate_over_rk4_step(task, stages, ref, ref_mid, ref_end, h, xi)
        for i in range(RV.size):
            ref[i] = ref_end[i]
    s[S.t] = t0 + g[G.dt]
    if sampled and s[S.held] == 0.0:
        for i in range(NXI):
            xi[i] += g[G.dt] * s[S.xi_rate + i]
    if moving:
        advance_gust(s, c, g, w)


@kernel
def air_gust(s, g, gust):
    """The present sample's gust (``turbulence.GUST_OUT``) as Eq. (1) reads it (``dynamics.GUST``)."""
    gust[GUST.p] = s[S.gust + GUST_OUT.p_g]
    gust[GUST.q] = s[S.gust + GUST_OUT.q_g]
    gust[GUST.r] = s[S.gust + GUST_OUT.r_g]
    gust[GUST.w] = s[S.gust + GUST_OUT.w_g] * g[G.inverse_airspeed]
    gust[GUST.v] = s[S.gust + GUST_OUT.v_g] * g[G.inverse_airspeed]


@kernel
def advance_gust(s, c, g, w):
    """The Dryden filters over one control step (turbulence.gust_step, counter = the samples so far), and the
    gust at the new sample into s."""
    xg, f = s[S.gust_state : S.gust_state + NG_STATE], g[G.gust_filter : G.gust_filter + GUST_FILTER.size]
    noise, old = w[W.gust_noise : W.gust_noise + NG_STATE], w[W.gust_old : W.gust_old + NG_STATE]
    ad, ld = f[GUST_FILTER.ad : GUST_FILTER.ld], f[GUST_FILTER.ld : GUST_FILTER.c]
    gust_step(xg, ad, ld, c[C.noise_key], c[C.noise_key + 1], int(s[S.n]), noise, old)
    gust_output(xg, f[GUST_FILTER.c : GUST_FILTER.lp], s[S.gust : S.gust + NG_OUT])


@kernel
def start_gust(s, c, g):
    """The filters' state at t = 0 from their stationary distribution, and the gust there."""
    xg, f = s[S.gust_state : S.gust_state + NG_STATE], g[G.gust_filter : G.gust_filter + GUST_FILTER.size]
    gust_start(xg, f[GUST_FILTER.lp : GUST_FILTER.size], c[C.noise_key], c[C.noise_key + 1])
    gust_output(xg, f[GUST_FILTER.c : GUST_FILTER.lp], s[S.gust : S.gust + NG_OUT])


@kernel
def integrate_governed(s, c, g, stages, h, xi, w, first, integrate_xi):
    """With the reference governor: the integrators follow the governed reference z_c(tau) over the RK4
    substep (unless the anti-windup holds them), and (tau, kappa) advance by h toward kappa*."""
    refp, sat = c[C.reference : C.reference + REF.size], g[G.saturation : G.saturation + SAT.size]
    start, mid = w[W.law_ref_start : W.law_ref_start + RV.size], w[W.law_ref_mid : W.law_ref_mid + RV.size]
    end = w[W.law_ref_end : W.law_ref_end + RV.size]
    tau, kappa, target = s[S.tau], s[S.kappa], s[S.kappa_target]
    if first:  # the law's reference at this sample: its values are z_c(tau) (the derivatives are not read)
        for i in range(RV.size):
            start[i] = s[S.law_ref + i]
    tau_mid, _ = advance_governor(tau, kappa, target, 0.5 * h, sat)
    tau_end, kappa_end = advance_governor(tau, kappa, target, h, sat)
    reference_kernel(refp, tau_mid, mid)
    reference_kernel(refp, tau_end, end)
    if s[S.held] == 0.0 and integrate_xi:
        integrate_over_rk4_step(int(s[S.task]), stages, start, mid, end, h, xi)
    for i in range(RV.size):
        start[i] = end[i]
    s[S.tau], s[S.kappa] = tau_end, kappa_end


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
    x, xi = s[S.x : S.x + NX], s[S.xi : S.xi + NXI]
    if not (_finite(x, NX) and _finite(xi, NXI)):
        for i in range(NX):
            x[i] = w[W.x_before + i]
        for i in range(NXI):
            xi[i] = w[W.xi_before + i]
        return R_NONFINITE
    if abs(x[X.alpha]) > g[G.alpha_max]:
        return R_ALPHA
    if abs(x[X.beta]) > g[G.beta_max]:
        return R_BETA
    if abs(x[X.theta]) > g[G.theta_max]:
        return R_THETA
    return R_NONE


@kernel
def measure(s, c, g, counter):
    """The sensors at the present sample: x + bias + white noise (turbulence.gaussian at ``counter``) into
    s's measured state; with the attitude filter on, its (phi, theta) are the filter's estimate
    (``sensors.complementary_attitude``) from the last sample's estimate and the two samples' measured rates,
    and at the first sample the filter's start (``start_attitude_filter``)."""
    key_hi, key_lo = c[C.noise_key], c[C.noise_key + 1]
    gain = g[G.attitude_filter]
    filtered = gain > 0.0 and counter > 0
    phi_hat, theta_hat = s[S.measured + X.phi], s[S.measured + X.theta]
    p0, q0, r0 = s[S.measured + X.p], s[S.measured + X.q], s[S.measured + X.r]
    for i in range(NX):
        s[S.measured + i] = (
            s[S.x + i]
            + s[S.sensor_bias + i]
            + g[G.sensor_sigma + i] * gaussian(key_hi, key_lo, counter, NOISE_CHANNEL + i)
        )
    if gain > 0.0 and counter == 0:
        start_attitude_filter(s, g, key_hi, key_lo, gain)
    if filtered:
        m = S.measured
        s[m + X.phi], s[m + X.theta] = complementary_attitude(
            phi_hat,
            theta_hat,
            p0,
            q0,
            r0,
            s[m + X.p],
            s[m + X.q],
            s[m + X.r],
            s[m + X.phi],
            s[m + X.theta],
            g[G.dt],
            gain,
        )


@kernel
def start_attitude_filter(s, g, key_hi, key_lo, gain):
    """The attitude filter at the episode's first sample, as if it had flown the steady flight before it: the
    true (phi, theta) plus the attitude sensors' bias, the offset the rate gyros' biases leave, (1 - k) dt
    b / k with b their bias carried into phi' and theta' by the Euler kinematics, and a draw of the error's
    stationary spread, sqrt(s^2 k / (2 - k) + (1 - k)^2 dt^2 w^2 / (2 k)) with s the attitude noise and w the
    roll (for phi) or pitch (for theta) gyro's (``sensors.complementary_attitude``), from the first
    measurement's unit draw."""
    dt = g[G.dt]
    carry = (1.0 - gain) * dt / gain
    b = S.sensor_bias
    dphi, dtheta = euler_rates(s[S.x + X.phi], s[S.x + X.theta], s[b + X.p], s[b + X.q], s[b + X.r])
    for i, rate, offset in ((X.phi, X.p, carry * dphi), (X.theta, X.q, carry * dtheta)):
        a, w = g[G.sensor_sigma + i], g[G.sensor_sigma + rate]
        spread = math.sqrt(a * a * gain / (2.0 - gain) + carry * carry * gain * w * w / 2.0)
        s[S.measured + i] = (
            s[S.x + i] + s[S.sensor_bias + i] + offset + spread * gaussian(key_hi, key_lo, 0, NOISE_CHANNEL + i)
        )


@kernel
def start_sensors(s, c, g):
    """The episode's sensor biases (counter 0) and the first measurement."""
    for i in range(NX):
        s[S.sensor_bias + i] = g[G.bias_sigma + i] * gaussian(c[C.noise_key], c[C.noise_key + 1], 0, BIAS_CHANNEL + i)
    measure(s, c, g, 0)
    for i in range(3):
        s[S.rate_before + i] = s[S.measured + i]


@kernel
def sensed_mismatch(s, c, g, applied, w):
    """With sensor errors: the measured rates differentiated over the control step and low-passed, minus
    the design model's accelerations at the measured state and surface positions passed through the same
    low-pass, into w's mismatch. Updates the filters: call once per control sample."""
    xm = s[S.measured : S.measured + NX]
    predicted = w[W.predicted : W.predicted + NX]
    xdot_kernel(xm, applied, c[C.design : C.design + PARAM_SIZE], predicted)
    a = g[G.accel_filter]
    for i in range(3):
        raw = (xm[i] - s[S.rate_before + i]) / g[G.dt]
        s[S.rate_before + i] = xm[i]
        s[S.accel_filtered + i] += a * (raw - s[S.accel_filtered + i])
        s[S.model_filtered + i] += a * (predicted[i] - s[S.model_filtered + i])
        w[W.mismatch + i] = s[S.accel_filtered + i] - s[S.model_filtered + i]


@kernel
def model_mismatch(s, c, g, applied, effective, w):
    """Measured angular acceleration - the design model's, (p, q, r) into w's mismatch (rad/s^2): the
    plant's f + B u with the surfaces in effect against the design model's with the measured surface
    positions, both at the present state."""
    if g[G.sensor_noise] > 0.0:
        for i in range(3):
            w[W.mismatch + i] = s[S.accel_filtered + i] - s[S.model_filtered + i]  # sensed_mismatch's, at this sample
        return
    x = s[S.x : S.x + NX]
    measured, predicted = w[W.measured : W.measured + NX], w[W.predicted : W.predicted + NX]
    if g[G.turbulence] > 0.0:  # the aircraft's acceleration in the gust of the present sample
        gust, air = w[W.gust_air : W.gust_air + GUST.size], w[W.rk4 + RK4.air : W.rk4 + RK4.air + NX]
        air_gust(s, g, gust)
        xdot_air_kernel(x, effective, gust, c[C.plant : C.plant + PARAM_SIZE], measured, air)
    else:
        xdot_kernel(x, effective, c[C.plant : C.plant + PARAM_SIZE], measured)
    xdot_kernel(x, applied, c[C.design : C.design + PARAM_SIZE], predicted)
    for i in range(3):
        w[W.mismatch + i] = measured[i] - predicted[i]


@kernel
def incremental_stage(s, c, g, w):
    """The incremental correction (``incremental.incremental_correction``) of w's mismatch at the present
    sample, at the alpha the sensors measure, into s, for the next control step's command; with
    ``incremental_hold`` zero while the anti-windup holds the integrators (the law's command beyond a limit)."""
    if g[G.incremental_hold] > 0.0 and s[S.held] > 0.0:
        for i in range(NU):
            s[S.incremental + i] = 0.0
        return
    sx = S.measured if g[G.sensor_noise] > 0.0 else S.x
    incremental_correction(
        s[sx : sx + NX],
        w[W.mismatch : W.mismatch + 3],
        c[C.design : C.design + PARAM_SIZE],
        g[G.incremental : G.incremental + NU],
        s[S.incremental : S.incremental + NU],
    )


@kernel
def update_residual_gate(s, g, w):
    """Raise the residual gate on the model mismatch (``model_mismatch``) at the end of a control step: the
    running maximum over the episode of clip((m - low) / (high - low), 0, 1), m the max over (p, q, r) of
    |mismatch| in deg/s^2."""
    m = max(abs(w[W.mismatch]), abs(w[W.mismatch + 1]), abs(w[W.mismatch + 2])) / _D
    low, high = g[G.gate], g[G.gate + 1]
    s[S.gate] = max(s[S.gate], min(max((m - low) / (high - low), 0.0), 1.0))


@kernel
def evaluate_law(s, c, g, w):
    """The law at the present sample (``law.law_at_sample``, with the sensors' state where they measure):
    u_inv, y_c and the law's reference into s, its integrator hold and the governor's target too; returns
    the law's status. A non-finite command is zeroed (status -1)."""
    sx = S.measured if g[G.sensor_noise] > 0.0 else S.x  # the law sees what the sensors measure
    x = s[sx : sx + NX]
    sphi, cphi, sth, cth = trig(x)
    s[S.trig], s[S.trig + 1], s[S.trig + 2], s[S.trig + 3] = sphi, cphi, sth, cth  # integrate's first slope
    s[S.trig_at], s[S.trig_at + 1] = x[X.phi], x[X.theta]
    task = int(s[S.task])
    u, yc = w[W.u : W.u + NU], w[W.yc : W.yc + 3]
    ycd, xid, fd = w[W.ycd : W.ycd + 3], w[W.xid : W.xid + NXI], w[W.fd : W.fd + NX]
    status, _, _, _, hold, s[S.kappa_target] = law_at_sample(
        task,
        x,
        s[S.xi : S.xi + NXI],
        s[S.ref : S.ref + RV.size],
        c[C.reference : C.reference + REF.size],
        s[S.t],
        s[S.tau],
        s[S.kappa],
        True,
        c[C.design : C.design + PARAM_SIZE],
        g[G.gains + GAINS.size * task : G.gains + GAINS.size * (task + 1)],
        g[G.saturation : G.saturation + SAT.size],
        s[S.elevator_out] > 0.0,
        s[S.applied : S.applied + NU],
        sphi,
        cphi,
        sth,
        cth,
        s[S.law_ref : S.law_ref + RV.size],
        u,
        yc,
        ycd,
        xid,
        fd,
    )
    s[S.held] = 1.0 if hold else 0.0
    for i in range(3):
        s[S.u_inv + i] = u[i]
        s[S.yc + i] = yc[i]
    if g[G.sensor_noise] > 0.0:  # with sensor errors the integrators follow the law's rates (integrate)
        for i in range(NXI):
            s[S.xi_rate + i] = xid[i]
    if status == 0 and not _finite(u, NU):
        for i in range(NU):
            s[S.u_inv + i] = 0.0
        return -1
    return status


@kernel
def output_errors(s, g, err):
    """z - z_c at the present sample into ``err`` (rad; rad/s for p - p_c)."""
    e0, e1, e2 = z_tilde(int(s[S.task]), s[S.x : S.x + NX], s[S.ref : S.ref + RV.size])
    err[0], err[1], err[2] = e0, e1, e2


@kernel
def score_sample(s, g, err):
    """The reward's tracking term of the present sample, 1 - mean_i min(|e_i| / scale_i, 1), and the
    episode statistics (errors and reference ranges in deg)."""
    output_errors(s, g, err)
    task = int(s[S.task])
    scale, first = G.reward_scale + 3 * task, FIRST_TRACKED[task]
    e = 0.0
    for i in range(3):
        e += min(abs(err[i]) / g[scale + i], 1.0)
        ed = err[i] / _D
        if i >= first:
            s[S.sum_sq_tracked] += ed * ed
            s[S.n_tracked] += 1.0
        s[S.sum_sq_err + i] += ed * ed
        s[S.sum_abs_err + i] += abs(ed)
        rd = s[S.ref + i] / _D
        s[S.ref_min + i] = min(s[S.ref_min + i], rd)
        s[S.ref_max + i] = max(s[S.ref_max + i], rd)
    s[S.n] += 1.0
    return 1.0 - e / 3.0


# ---- outputs -----------------------------------------------------------------------------------------
@kernel
def write_stats(s, g, err, out, final):
    """Errors (deg or deg/s), running RMS error (deg) over the tracked angles and nMAE into out; and, on the
    episode's last step (``final``), the per-output RMS, max |u| and RMS u (else zeros)."""
    first = FIRST_TRACKED[int(s[S.task])]
    sse = 0.0
    nmae = 0.0
    n = s[S.n]
    for i in range(3):
        out[OUT.error + i] = err[i] / _D
    for i in range(first, 3):
        sse += s[S.sum_sq_err + i]
        rng = max(s[S.ref_max + i] - s[S.ref_min + i], 1.0)
        nmae += (s[S.sum_abs_err + i] / max(n, 1.0)) / rng
    if (
        s[S.sequence_phase] > 0.0
    ):  # a sequence has switched: its phases track different outputs, pooled sample by sample
        out[OUT.rms] = math.sqrt(s[S.sum_sq_tracked] / max(s[S.n_tracked], 1.0))
    else:
        out[OUT.rms] = math.sqrt(sse / (max(n, 1.0) * (3 - first)))
    out[OUT.nmae] = nmae / (3 - first)
    out[OUT.samples] = n
    for i in range(3):
        out[OUT.tracked_errors] = s[S.n_tracked] if final else 0.0
        if final:
            out[OUT.rms_per_output + i] = math.sqrt(s[S.sum_sq_err + i] / max(n, 1.0))
            out[OUT.max_abs_u + i] = s[S.max_abs_u + i] / _D
            out[OUT.rms_u + i] = math.sqrt(s[S.sum_sq_u + i] / max(n, 1.0)) / _D
        else:
            out[OUT.rms_per_output + i] = 0.0
            out[OUT.max_abs_u + i] = 0.0
            out[OUT.rms_u + i] = 0.0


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
    lref = S.law_ref
    sx = S.x
    task = int(s[S.task])
    sc = G.obs_inverse_scale + OBS.size * task
    if g[G.sensor_noise] > 0.0:  # the agent sees what the sensors measure; the score (err) is of the true state
        sx = S.measured
        e0, e1, e2 = z_tilde(task, s[S.measured : S.measured + NX], s[S.ref : S.ref + RV.size])
        w[W.error_measured], w[W.error_measured + 1], w[W.error_measured + 2] = e0, e1, e2
        err = w[W.error_measured : W.error_measured + 3]
    for i in range(3):
        _put(obs, g, sc, OBS.tracking_error + i, err[i])
        _put(obs, g, sc, OBS.rate_error + i, s[sx + i] - s[S.yc + i])
        _put(obs, g, sc, OBS.reference + i, s[lref + RV.value + i])
        _put(obs, g, sc, OBS.reference_rate + i, s[lref + RV.rate + i])
        _put(obs, g, sc, OBS.reference_accel + i, s[lref + RV.accel + i])
        _put(obs, g, sc, OBS.u_inv + i, s[S.u_inv + i] / g[G.limits + i])
        _put(obs, g, sc, OBS.u_prev + i, s[S.applied + i] / g[G.limits + i])
        _put(obs, g, sc, OBS.rate_command + i, s[S.yc + i])
    for i in range(NXI):
        _put(obs, g, sc, OBS.integrators + i, s[S.xi + i])
    for i in range(NX):
        _put(obs, g, sc, OBS.state + i, s[sx + i])
    _put(obs, g, sc, OBS.time, s[S.t] / g[G.duration])
    at = OBS_DIM
    if g[G.observe] > 0.0:
        for i in range(OBS_MISMATCH_SIZE):
            _put(obs, g, sc, OBS.mismatch + i, w[W.mismatch + i])
        at += OBS_MISMATCH_SIZE
    if g[G.observe + 1] > 0.0:  # the command block follows the mismatch, or takes its place (at)
        for i in range(RV.size):
            _put_at(obs, at + i, g, sc, OBS.command + i, s[S.ref + i])
        for i in range(3):
            to_go = c[C.reference + REF.terminal + i] - s[S.ref + i]
            _put_at(obs, at + OBS.command_to_go - OBS.command + i, g, sc, OBS.command_to_go + i, to_go)
        _put_at(obs, at + OBS.command_lambda - OBS.command, g, sc, OBS.command_lambda, c[C.reference + REF.lambda_c])


@kernel
def finish_step(s, c, g, obs, out, w, track, pen, reps, reason):
    """Reward, flags, info values and observation of an agent step of ``reps`` control steps."""
    reward = (track - pen * g[G.residual_penalty] / 3.0) / reps
    truncated = reason == R_NONE and s[S.n] >= g[G.samples]
    if reason != R_NONE:
        reward -= g[G.departure_penalty]
    out[OUT.reward] = reward
    out[OUT.terminated] = 1.0 if reason != R_NONE else 0.0
    out[OUT.truncated] = 1.0 if truncated else 0.0
    out[OUT.reason] = float(R_TIME if truncated else reason)
    out[OUT.t] = s[S.t]
    out[OUT.gate] = s[S.gate]
    out[OUT.reference_time] = s[S.tau] if g[G.saturation + SAT.governor] > 0.0 else s[S.t]
    out[OUT.elevator_out] = s[S.elevator_out]
    for i in range(NG_OUT):
        out[OUT.gust + i] = s[S.gust + i]
    if g[G.observe] > 0.0 and not (g[G.gate + 1] > 0.0 or g[G.incremental] > 0.0):  # else the last sample has it
        model_mismatch(s, c, g, w[W.applied : W.applied + NU], w[W.effective : W.effective + NU], w)
    err = w[W.error : W.error + 3]
    write_stats(s, g, err, out, reason != R_NONE or truncated)
    write_observation(s, c, g, err, obs, w)
    finite_outputs(out, g)


@kernel
def finite_outputs(out, g):
    """The backstop of the promise that the env never returns NaN or inf: a non-finite reward becomes the
    departure penalty's and ends the episode (``non_finite``), any other non-finite output becomes 0."""
    if not math.isfinite(out[OUT.reward]):
        out[OUT.reward] = -g[G.departure_penalty]
        if out[OUT.terminated] == 0.0:
            out[OUT.terminated], out[OUT.truncated], out[OUT.reason] = 1.0, 0.0, float(R_NONFINITE)
    for i in range(out.shape[0]):
        if not math.isfinite(out[i]):
            out[i] = 0.0
