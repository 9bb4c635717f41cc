"""The law at a sample: the inversion law of Eqs. (6)-(39) composed with its saturation-aware options, once.

``law_at_sample`` is the one composition, in this order:

1. the reference the law flies: the commanded one, or with the reference governor z_c(tau) slowed by kappa
   (``saturation.governed_reference``);
2. the pitch-attitude protection's move of the alpha reference (``inversion.protect_attitude``);
3. the law: Eqs. (6)-(39) (``inversion.control_given_trig``), or, with the reconfiguration option once the
   elevator is out, ``inversion.elevator_out_law``;
4. what the options make of the command (``saturation.saturation_response``): the anti-windup's hold and
   the governor's target, read from the law's command before
5. the prioritized allocation (``saturation.prioritized_allocation``);
6. the integrator hold: the integrators' rates are zero while the anti-windup holds them, the attitude
   protection acts or the elevator-out law flies.

The env kernel (``envs.kernel.evaluate_law``), the continuous simulation (``simulation``), the controller
below and the sequence env's bumpless switch (``envs.sequence``) all call it. With every option off it is
the paper's law, bit for bit.

``InversionController`` is its Python interface, with the command selector of Fig. 1 (``switch``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .aircraft import AircraftParams
from .dynamics import trig
from .inversion import (
    OUTPUT_INDEX,
    SINGULAR_SETS,
    TASKS,
    XI_SLOT,
    Gains,
    SingularSetError,
    control_given_trig,
    elevator_out_law,
    protect_attitude,
    reconfigures,
    task_index,
    tracked_slots,
)
from .jit import kernel
from .reference import RV, Reference, reference_kernel
from .saturation import (
    SAT,
    Saturation,
    governed_reference,
    governor_rate,
    prioritized_allocation,
    saturation_response,
)
from .validation import flag, number

__all__ = ["law_at_sample", "bumpless_integrators", "ControlOutput", "InversionController"]


@kernel
def law_at_sample(
    task,
    x,
    xi,
    commanded,
    refp,
    t,
    tau,
    kappa,
    govern,
    P,
    gains,
    sat,
    elevator_out,
    surfaces,
    sphi,
    cphi,
    sth,
    cth,
    law_ref,
    u,
    yc,
    ycd,
    xid,
    fd,
):
    """The law at one sample (the module docstring's steps 1-6).

    In: the TASKS index ``task``; the state x as the law sees it, with sin, cos of phi and theta there; the
    integrators xi; the commanded reference's values ``commanded`` (``RV``) at time t, the packed reference
    ``refp`` and the governor's (tau, kappa), which with the governor (and ``govern``) replace it; the design model
    ``P``, ``gains`` (``GAINS``) and ``sat`` (``SAT``); whether the surface monitor has found the elevator
    out, and the measured surface positions (the elevator-out law reads them).

    Out: the reference the law flew into ``law_ref`` (9,), the surfaces ``u``, the rate command ``yc`` and
    its rate ``ycd``, the integrators' rates ``xid`` (zero while they hold), the design drift ``fd`` (7,).
    Returns (status, nearness of D1, nearness of G, command excess, hold, kappa*): the status is the
    law's (0, or the singular set reached, whose u is zero); hold says whether the integrators hold.
    """
    if govern and sat[SAT.governor] > 0.0:
        governed_reference(refp, tau, kappa, law_ref)
    else:
        for i in range(RV.size):
            law_ref[i] = commanded[i]
    protected = protect_attitude(task, x, law_ref, sat)
    reconfigured = elevator_out and reconfigures(task, sat)
    near_g = 1.0
    if reconfigured:  # the elevator has stopped answering: pitch through the roll coupling, xi held
        status, near_d = elevator_out_law(x, law_ref, P, gains, sat, surfaces, u, yc, ycd, fd)
    else:
        status, near_d, near_g = control_given_trig(
            task, x, xi, law_ref, P, gains, u, yc, ycd, xid, fd, sphi, cphi, sth, cth
        )
    excess, held, target = saturation_response(u, t - tau, sat)  # the law's command, before the allocation
    prioritized_allocation(u, x, P, sat)
    hold = held or protected or reconfigured
    if hold:
        for i in range(xid.shape[0]):
            xid[i] = 0.0
    return status, near_d, near_g, excess, hold, target


def bumpless_integrators(task: int, rate_command, yc_old) -> np.ndarray | None:
    """The integrators xi of loop ``task`` (a TASKS index) for which its rate command equals ``yc_old``:
    y_c is affine in xi, so ``rate_command(xi)`` at three xi (two for the p task, whose p_c is its
    reference) and a linear solve give them exactly. None where ``rate_command`` returns None (the loop is
    singular there); ``numpy.linalg.LinAlgError`` where y_c does not depend on them."""
    rows = np.arange(3)[tracked_slots(TASKS[task])]
    slots = XI_SLOT[task, rows]
    base = rate_command(np.zeros(4))
    if base is None:
        return None
    jac = np.empty((len(rows), len(slots)))
    for k, slot in enumerate(slots):
        e = np.zeros(4)
        e[slot] = 1.0
        jac[:, k] = (rate_command(e) - base)[rows]
    xi = np.zeros(4)
    xi[slots] = np.linalg.solve(jac, (np.asarray(yc_old) - base)[rows])
    return xi


@dataclasses.dataclass(frozen=True)
class ControlOutput:
    u: np.ndarray  # surfaces (da, dr, de), rad
    yc: np.ndarray  # rate command (p_c, q_c, r_c), rad/s
    yc_dot: np.ndarray  # its analytic time derivative, rad/s^2
    xi_dot: np.ndarray  # integrator derivative (zero while the anti-windup holds the integrators)
    nearness: dict  # {"M": ..., "M1"|"M2": ...} determinant / trim determinant
    excess: float = 0.0  # max_i |u_i| / limit_i (saturation.command_excess)
    governor_dot: tuple[float, float] | None = None  # (tau', kappa') with the reference governor


class InversionController:
    """The inversion law of Fig. 1 with its command selector.

    Holds the design parameters, the active outer loop (``task``), its ``reference`` and the integrator
    state ``xi``. ``command(x, t)`` evaluates the law; the integrators are advanced by whoever integrates
    the plant (``xi_dot`` is returned), and can be read, set and reset. ``switch`` changes the outer loop
    in flight without a jump in the rate command (bumpless transfer).

    ``saturation`` (``inversion_gym.saturation``): the saturation-aware options; default the paper's law.
    With the reconfiguration option, ``elevator_out`` switches to the elevator-out law. With the governor
    the controller also holds the references' time and rate ``governor_state = (tau, kappa)``, advanced
    like xi by whoever integrates (``governor_dot``).
    """

    def __init__(
        self,
        design_params: AircraftParams,
        task: str = "phi_alpha_beta",
        reference: Reference | None = None,
        gains: Gains | None = None,
        singular_tol: float = 1e-2,
        saturation: Saturation | str | None = None,
    ):
        if not isinstance(design_params, AircraftParams):
            raise ValueError(f"design_params must be an AircraftParams, got {type(design_params).__name__}")
        self.singular_tol = number("singular_tol", singular_tol, low=0.0, high=1.0, low_open=True, high_open=True)
        self.design_params = design_params
        self.saturation = Saturation.parse(saturation)
        self._sat = self.saturation.packed
        self._elevator_out = False
        self._xi = np.zeros(4)
        self._set_task(task, reference, gains)

    def _set_task(self, task: str, reference: Reference | None, gains: Gains | None) -> None:
        self.task_id = task_index(task)
        self.task = task
        self.gains = Gains.paper(task) if gains is None else gains
        roll = task == "p_alpha_beta"
        if reference is None:
            reference = Reference((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, roll_rate=1.5 if roll else 0.0)
        if not isinstance(reference, Reference):
            raise ValueError(f"reference must be a Reference, got {type(reference).__name__}")
        if roll != (reference.roll_rate > 0):
            need = "a roll-rate profile (roll_rate > 0)" if roll else "roll_rate = 0"
            raise ValueError(f"reference for task {task!r} needs {need}, got roll_rate = {reference.roll_rate}")
        self.reference = reference
        self._refp = reference.packed
        self._gains = self.gains.packed(self.singular_tol)
        self._governor = (reference.t0, 1.0)

    # integrator state ---------------------------------------------------------------------------
    @property
    def xi(self) -> np.ndarray:
        """A copy of the integrator state (4,)."""
        return self._xi.copy()

    @xi.setter
    def xi(self, value) -> None:
        value = np.asarray(value, dtype=np.float64)
        if value.shape != (4,) or not np.all(np.isfinite(value)):
            raise ValueError(f"xi must be a finite array of shape (4,), got {value!r}")
        self._xi = value.copy()

    def reset(self, xi=None) -> None:
        """Zero the integrators (or set them to ``xi``); the governor restarts at (t0, 1)."""
        self.xi = np.zeros(4) if xi is None else xi
        self._governor = (self.reference.t0, 1.0)

    @property
    def governor_state(self) -> tuple[float, float]:
        """(tau, kappa): the references' time and its rate (the reference governor's state)."""
        return self._governor

    @governor_state.setter
    def governor_state(self, value) -> None:
        tau, kappa = (number(f"governor_state[{i}]", v) for i, v in enumerate(value))
        sat = self.saturation  # kappa* is at most 1 + c L / 4 (saturation.governor_target)
        high = 1.0 + sat.governor_catch_up * sat.governor_catch_up_lag / 4.0
        self._governor = (tau, number("governor_state[1] (kappa)", kappa, low=0.0, high=high))

    @property
    def elevator_out(self) -> bool:
        """Whether the elevator has stopped answering. With the reconfiguration option and a task that
        tracks alpha, the law is then ``elevator_out_law``; the env's surface monitor sets this itself,
        a user of the controller sets it from their own monitor."""
        return self._elevator_out

    @elevator_out.setter
    def elevator_out(self, value) -> None:
        self._elevator_out = flag("elevator_out", value)

    # evaluation ---------------------------------------------------------------------------------
    def _evaluate(self, x, t, commanded, xi, surfaces=None, govern: bool = True):
        """The law at state x with the commanded reference values ``commanded`` (9,) at time t (None: the
        references' own time tau), governed with the governor unless ``govern`` is False:
        (status, ControlOutput)."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (7,) or not np.all(np.isfinite(x)):
            raise ValueError(f"state x must be a finite array of shape (7,), got {x!r}")
        xi = self._xi if xi is None else np.asarray(xi, dtype=np.float64)
        reconfigured = self.elevator_out and reconfigures(self.task_id, self._sat)
        if reconfigured:
            surfaces = np.zeros(3) if surfaces is None else np.asarray(surfaces, dtype=np.float64)
            if surfaces.shape != (3,) or not np.all(np.isfinite(surfaces)):
                raise ValueError(f"surfaces must be a finite array of shape (3,), got {surfaces!r}")
        else:
            surfaces = np.zeros(3)
        law_ref, u, yc, ycd, xid, fd = np.empty(9), np.empty(3), np.empty(3), np.empty(3), np.empty(4), np.empty(7)
        tau, kappa = self._governor
        status, near_d, near_g, excess, _, target = law_at_sample(
            self.task_id,
            x,
            xi,
            np.asarray(commanded, dtype=np.float64),
            self._refp,
            tau if t is None else float(t),
            tau,
            kappa,
            govern,
            self.design_params.array,
            self._gains,
            self._sat,
            self.elevator_out,
            surfaces,
            *trig(x),
            law_ref,
            u,
            yc,
            ycd,
            xid,
            fd,
        )
        g_name = {0: "M1", 1: "M2", 2: "G3"}[self.task_id]
        nearness = {"M": near_d} if reconfigured else {"M": near_d, g_name: near_g}
        governor_dot = None
        if self.saturation.governor:
            governor_dot = (kappa, governor_rate(kappa, target, self._sat))
        return status, ControlOutput(u, yc, ycd, xid, nearness, excess, governor_dot)

    def _commanded(self, t: float) -> np.ndarray:
        """The commanded reference at t (the governor, if on, flies its own; ``law_at_sample``)."""
        ref = np.empty(9)
        reference_kernel(self._refp, float(t), ref)
        return ref

    @staticmethod
    def _checked(status: int, out: ControlOutput, t: float | None) -> ControlOutput:
        if status:
            name = SINGULAR_SETS[status]
            raise SingularSetError(name, out.nearness.get(name, out.nearness["M"]), t)
        return out

    def command(self, x, t: float, xi=None, surfaces=None) -> ControlOutput:
        """Evaluate the law at state x, time t (integrators ``xi`` or the held ones). ``surfaces``: the
        measured surface positions (rad), which the elevator-out law reads (``elevator_out``).

        Raises ``SingularSetError`` naming the set when D1, G1 or G2 is (near) singular.
        """
        return self._checked(*self._evaluate(x, t, self._commanded(t), xi, surfaces), t)

    def command_with_reference(self, x, reference_values, xi=None) -> ControlOutput:
        """Evaluate the law with the reference given as values: a (3, 3) array of the outputs'
        reference, first and second derivative (rows), as an observation carries them."""
        ref = np.asarray(reference_values, dtype=np.float64)
        if ref.shape != (3, 3) or not np.all(np.isfinite(ref)):
            raise ValueError(f"reference values must be a finite (3, 3) array, got shape {ref.shape}")
        return self._checked(*self._evaluate(x, None, ref.ravel(), xi, govern=False), None)

    def margins(self, x, t: float = 0.0) -> dict:
        """Nearness of the state to the singular sets of the active law (1 at trim, 0 on the set)."""
        return self._evaluate(x, t, self._commanded(t), None)[1].nearness

    # command selector (Fig. 1) ------------------------------------------------------------------
    def switch(
        self,
        task: str,
        x,
        t: float,
        terminal=None,
        lambda_c: float = 1.5,
        roll_rate: float = 1.5,
        gains: Gains | None = None,
    ) -> None:
        """Switch the outer loop to ``task`` in flight, bumpless.

        The new reference starts at rest at ``t`` from the present outputs (for the p task, from the
        present roll-rate command p_c) and goes to ``terminal`` (default: hold the present values) by
        Eq. (40). The new loop's integrators are chosen so that the rate command y_c is continuous at the
        switch: y_c is affine in them, so they solve a linear system exactly.
        """
        yc_old = self.command(x, t).yc
        x = np.asarray(x, dtype=np.float64)
        new_id = task_index(task)
        initial = x[OUTPUT_INDEX[new_id]].astype(float)
        if task == "p_alpha_beta":
            initial[0] = yc_old[0]
        terminal = initial if terminal is None else terminal
        rate = roll_rate if task == "p_alpha_beta" else 0.0
        self._set_task(task, Reference(initial, terminal, lambda_c, t0=t, roll_rate=rate), gains)
        self._xi = bumpless_integrators(new_id, lambda xi: self.command(x, t, xi=xi).yc, yc_old)
