"""The incremental correction of the base law: a model-mismatch canceller in the style of incremental
nonlinear dynamic inversion (INDI; Sieberling, Chu and Mulder 2010). Not the paper's law: a base the agents
may fly on, and the incremental expert's law.

The inversion law of Eqs. (6) / (31) assumes the design model's angular accelerations. Where the aircraft's
differ by the mismatch m = omega_dot_measured - omega_dot_model (rad/s^2, at the measured state and surface
positions), the surface correction

    du = -D1_d(alpha)^-1 m,

with D1_d the (p, q, r) rows of Eq. (1)'s input matrix of the design model (the decoupling matrix of
Eq. (4)), cancels that difference to first order; added to the law's command at every sample it converges
while ``|D1_d^-1 (D1 - D1_d)| < 1``. Each surface's entry is clipped to a bound. On the nominal aircraft m
is zero and so is du.

``incremental_correction`` is the one kernel: the env's stage (``envs.stages.incremental_stage``) and
``agents.IncrementalExpert`` (through ``incremental_corrections``, a batch of observations) call it.
"""

from __future__ import annotations

import numpy as np

from .dynamics import NX, U, X, control_derivatives
from .jit import kernel

__all__ = ["incremental_correction", "incremental_corrections"]


@kernel
def incremental_correction(x, mismatch, P, bound, du):
    """du = clip(-D1_d(alpha)^-1 mismatch, -bound, bound) into ``du`` (aileron, rudder, elevator; rad), D1_d
    the (p, q, r) rows of B(x) of the design model ``P`` (Eq. 4's D1; it depends on alpha alone). With a
    singular D1_d the correction is zero."""
    b_pa, b_pr, b_qe, b_ra, b_rr, _, _, _ = control_derivatives(x, P)
    det = b_pa * b_rr - b_pr * b_ra  # the lateral block: (p, r) rows by (aileron, rudder)
    mp, mq, mr = mismatch[0], mismatch[1], mismatch[2]
    if det == 0.0 or b_qe == 0.0:
        du[U.da], du[U.dr], du[U.de] = 0.0, 0.0, 0.0
        return
    du[U.da] = -(mp * b_rr - b_pr * mr) / det
    du[U.dr] = -(b_pa * mr - b_ra * mp) / det
    du[U.de] = -mq / b_qe
    for i in range(3):
        du[i] = min(max(du[i], -bound[i]), bound[i])


@kernel
def _corrections(alpha, mismatch, P, bound, x, out):
    for n in range(alpha.shape[0]):
        x[X.alpha] = alpha[n]
        incremental_correction(x, mismatch[n], P, bound, out[n])


def incremental_corrections(alpha, mismatch, P, bound) -> np.ndarray:
    """``incremental_correction`` of N samples: alpha (N,) rad, mismatch (N, 3) rad/s^2, the design model's
    packed parameters ``P``, ``bound`` (3,) rad; returns du (N, 3) rad."""
    alpha = np.ascontiguousarray(alpha, dtype=np.float64).reshape(-1)
    mismatch = np.ascontiguousarray(mismatch, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((len(alpha), 3))
    bound = np.ascontiguousarray(bound, dtype=np.float64).reshape(3)
    _corrections(alpha, mismatch, np.ascontiguousarray(P, dtype=np.float64), bound, np.zeros(NX), out)
    return out
