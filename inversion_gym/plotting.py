"""Time-history figures in the layout of the paper's Figs. 2-10 (matplotlib, Agg backend).

Panels: a) p, q, r rates with their commands, b) tracking errors, c) bank and pitch angles,
d) angle of attack and sideslip, e) control deflections.
"""

from __future__ import annotations

import numpy as np

from .inversion import TASKS

__all__ = [
    "time_history_figure",
    "bifurcation_figure",
    "jump_figure",
    "aircraft_segments",
    "project",
    "draw_aircraft",
    "attitude_indicator",
    "commanded_attitude",
    "LiveFigure",
    "nice_limits",
    "sequence_figure",
]

_OVERLAY_STYLES = ("--", "-.", ":")
_ERR_LABELS = {
    "phi_alpha_beta": ("phi~", "alpha~", "beta~"),
    "phi_theta_beta": ("phi~", "theta~", "beta~"),
    "p_alpha_beta": ("alpha~", "beta~"),
    "sequence": ("output 1~", "output 2~", "output 3~"),  # the outputs of the loop flying at each sample
}


#: Where each task's commanded outputs are drawn (panel, state index of the output).
_REFERENCE_PANELS = {
    "phi_alpha_beta": ((2, 5, "phi_c"), (3, 3, "alpha_c"), (3, 4, "beta_c")),
    "phi_theta_beta": ((2, 5, "phi_c"), (2, 6, "theta_c"), (3, 4, "beta_c")),
    "p_alpha_beta": ((0, 0, "p* profile"), (3, 3, "alpha_c"), (3, 4, "beta_c")),
}

#: Where a sequence's commanded outputs are drawn: (panel, label, the (TASKS index, output slot) pairs
#: that command it); each is drawn while a task that commands it flies.
_SEQUENCE_REFERENCE = (
    (2, "phi_c", ((0, 0), (1, 0))),
    (2, "theta_c", ((1, 1),)),
    (3, "alpha_c", ((0, 1), (2, 1))),
    (3, "beta_c", ((0, 2), (1, 2), (2, 2))),
    (0, "p* profile", ((2, 0),)),
)


def _sequence_reference(reference, tasks) -> list[tuple[int, np.ndarray, str]]:
    """(panel, commanded values in rad or NaN where no flying task commands it, label) per output."""
    ref, tasks = np.asarray(reference), np.asarray(tasks).reshape(-1)
    out = []
    for panel, label, pairs in _SEQUENCE_REFERENCE:
        y = np.full(len(ref), np.nan)
        for task, slot in pairs:
            y = np.where(tasks == task, ref[:, slot], y)
        out.append((panel, y, label))
    return out


_TITLES = (
    "a) angular rates (deg/s)",
    "b) tracking errors (deg)",
    "c) bank and pitch angles (deg)",
    "d) angle of attack and sideslip (deg)",
    "e) control deflections (deg)",
)


# ---- the aircraft view ---------------------------------------------------------------------------------
#: The silhouette in body axes (x forward, y right, z down; one unit about 10 ft), as polylines.
_FUSELAGE = ((1.7, 0.0, 0.0), (-1.5, 0.0, 0.0))
_WING = (
    (0.5, 0.0, 0.0),
    (-0.55, 1.25, 0.0),
    (-0.8, 1.25, 0.0),
    (-0.6, 0.0, 0.0),
    (-0.8, -1.25, 0.0),
    (-0.55, -1.25, 0.0),
    (0.5, 0.0, 0.0),
)
_TAIL = (
    (-1.0, 0.0, 0.0),
    (-1.45, 0.55, 0.0),
    (-1.55, 0.55, 0.0),
    (-1.5, 0.0, 0.0),
    (-1.55, -0.55, 0.0),
    (-1.45, -0.55, 0.0),
    (-1.0, 0.0, 0.0),
)
_FIN = ((-0.95, 0.0, 0.0), (-1.45, 0.0, -0.75), (-1.6, 0.0, -0.75), (-1.5, 0.0, 0.0))
#: Each surface's hinge line (two points) and the direction its trailing edge moves per rad of deflection.
_SURFACES = {
    "aileron R": (((-0.72, 0.55, 0.0), (-0.8, 1.2, 0.0)), (0.0, 0.0, 1.0)),
    "aileron L": (((-0.72, -0.55, 0.0), (-0.8, -1.2, 0.0)), (0.0, 0.0, -1.0)),
    "elevator": (((-1.5, -0.5, 0.0), (-1.5, 0.5, 0.0)), (0.0, 0.0, 1.0)),
    "rudder": (((-1.5, 0.0, -0.05), (-1.58, 0.0, -0.7)), (0.0, -1.0, 0.0)),
}
#: The chase camera: azimuth (from behind, to the right) and elevation of the view, rad.
VIEW_AZIMUTH, VIEW_ELEVATION = np.radians(60.0), np.radians(30.0)
_CHORD = 0.35  # how far a surface's trailing edge sits behind its hinge, in the drawing's units


def body_to_earth(phi: float, theta: float) -> np.ndarray:
    """The rotation from body to earth axes (north, east, down) with heading 0: R = Ry(theta) Rx(phi)."""
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    return np.array([[ct, st * sp, st * cp], [0.0, cp, -sp], [-st, ct * sp, ct * cp]])


def project(points_earth: np.ndarray) -> np.ndarray:
    """Earth-axis points (n, 3) to the chase camera's screen (n, 2): orthographic, from behind the aircraft
    and to its right, ``VIEW_ELEVATION`` above the horizon; screen up is up."""
    n, e, d = points_earth[:, 0], points_earth[:, 1], points_earth[:, 2]
    ca, sa, ce, se = np.cos(VIEW_AZIMUTH), np.sin(VIEW_AZIMUTH), np.cos(VIEW_ELEVATION), np.sin(VIEW_ELEVATION)
    horizontal = e * ca - n * sa
    depth = n * ca + e * sa
    return np.stack([horizontal, -d * ce + depth * se], axis=1)


def aircraft_segments(phi, theta, alpha, beta, u) -> dict[str, np.ndarray]:
    """Screen polylines of the aircraft at attitude (phi, theta), its velocity vector from (alpha, beta) and
    its surfaces deflected by u = (da, dr, de) (rad; drawn 3x for legibility)."""
    r = body_to_earth(phi, theta)
    out = {}
    for name, pts in (("fuselage", _FUSELAGE), ("wing", _WING), ("tail", _TAIL), ("fin", _FIN)):
        out[name] = project(np.asarray(pts) @ r.T)
    da, dr, de = (float(v) for v in u)
    deflection = {"aileron R": da, "aileron L": da, "elevator": de, "rudder": dr}
    for name, (hinge, move) in _SURFACES.items():
        hinge = np.asarray(hinge)
        angle = 3.0 * deflection[name]
        back = np.array([-np.cos(angle), 0.0, 0.0]) * _CHORD + np.asarray(move) * np.sin(angle) * _CHORD
        edge = np.array([hinge[0], hinge[1], hinge[1] + back, hinge[0] + back, hinge[0]])
        out[name] = project(edge @ r.T)
    velocity = np.array([np.cos(alpha) * np.cos(beta), np.sin(beta), np.sin(alpha) * np.cos(beta)]) * 2.4
    out["velocity"] = project(np.array([[0.0, 0.0, 0.0], velocity]) @ r.T)
    horizon = np.array([[-3.0, 0.0, 0.0], [3.0, 0.0, 0.0], [np.nan] * 3, [0.0, -3.0, 0.0], [0.0, 3.0, 0.0]])
    out["horizon"] = project(horizon)
    return out


# ---- the attitude indicator ------------------------------------------------------------------------------
#: Where the indicator sits in the view's axes (its centre, radius) and the 3-D view beside it (its offset,
#: scale); the pitch scale (view units per rad) and the pitch ladder's rungs (deg).
INDICATOR_CENTRE, INDICATOR_RADIUS = np.array([-1.45, -0.15]), 1.05
VIEW_OFFSET, VIEW_SCALE = np.array([1.35, -0.1]), 0.62
PITCH_SCALE = INDICATOR_RADIUS / np.radians(40.0)
_RUNGS = (-30, -20, -10, 10, 20, 30)
_ROLL_TICKS = (-60, -45, -30, -20, -10, 0, 10, 20, 30, 45, 60)


def _rotate(points: np.ndarray, angle: float) -> np.ndarray:
    c, s_ = np.cos(angle), np.sin(angle)
    return points @ np.array([[c, s_], [-s_, c]])


def attitude_indicator(phi: float, theta: float, phi_c: float, theta_c: float) -> dict[str, np.ndarray]:
    """Polylines (n, 2), in the view's axes, of an attitude indicator at bank ``phi`` and pitch ``theta``
    (rad) with the commanded attitude (``phi_c``, ``theta_c``): the ground (below the horizon, a polygon), the
    pitch ladder, the bank pointer, and the commanded horizon and bank pointer (keys ``ai_*``). The aircraft symbol is
    fixed at the centre; the horizon lies ``PITCH_SCALE * theta`` below it and is turned by ``phi`` (a right
    bank raises its right end, as a pilot sees the world turn)."""

    def world(points):  # horizon-frame points (x along the horizon, y up from it) of an attitude
        return lambda ph, th: _rotate(np.asarray(points, float) - [0.0, PITCH_SCALE * th], ph) + INDICATOR_CENTRE

    out = {"ai_ground": world([(-4, 0), (4, 0), (4, -8), (-4, -8), (-4, 0)])(phi, theta)}
    ladder = []
    for deg in _RUNGS:
        half = 0.32 if deg % 20 == 0 else 0.2
        y = PITCH_SCALE * np.radians(deg)
        ladder += [(-half, y), (half, y), (np.nan, np.nan)]
    out["ai_ladder"] = world(ladder)(phi, theta)
    out["ai_horizon"] = world([(-4, 0), (4, 0)])(phi, theta)
    out["ai_horizon_c"] = world([(-4, 0), (4, 0)])(phi_c, theta_c)
    r = INDICATOR_RADIUS
    pointer = np.array([(0.0, 0.86 * r), (-0.07, 0.74 * r), (0.07, 0.74 * r), (0.0, 0.86 * r)])
    out["ai_bank"] = _rotate(pointer, phi) + INDICATOR_CENTRE
    out["ai_bank_c"] = _rotate(pointer, phi_c) + INDICATOR_CENTRE
    return out


def _indicator_static(ax):
    """The indicator's fixed parts, the sky disc (returned: the moving parts are clipped to it) and the roll
    scale."""
    from matplotlib.patches import Circle

    c, r = INDICATOR_CENTRE, INDICATOR_RADIUS
    disc = Circle(c, r, facecolor="#8fc3ea", edgecolor="k", lw=1.2, zorder=1, gid="ai_sky")
    ax.add_patch(disc)
    for deg in _ROLL_TICKS:
        a = np.radians(deg)
        inner = 0.9 if deg % 30 == 0 else 0.94
        tick = _rotate(np.array([(0.0, inner * r), (0.0, r)]), -a)
        ax.plot(*(tick + c).T, color="k", lw=1.0, zorder=6)
    ax.text(0.99, 0.02, "magenta: commanded", transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="m")
    return disc


def _draw_indicator(ax, phi, theta, phi_c, theta_c) -> None:
    """Draw (or update in place) the indicator's moving parts, clipped to its disc."""
    parts = attitude_indicator(phi, theta, phi_c, theta_c)
    artists = {a.get_gid(): a for a in [*ax.get_lines(), *ax.patches]}
    if "ai_ground" in artists:
        artists["ai_ground"].set_xy(parts["ai_ground"])
        for name in ("ai_ladder", "ai_horizon", "ai_horizon_c", "ai_bank", "ai_bank_c"):
            artists[name].set_data(parts[name][:, 0], parts[name][:, 1])
        return
    from matplotlib.patches import Polygon

    disc = _indicator_static(ax)
    ground = Polygon(parts["ai_ground"], closed=True, facecolor="#a9784f", edgecolor="none", zorder=2, gid="ai_ground")
    ax.add_patch(ground)
    ground.set_clip_path(disc)
    styles = {
        "ai_ladder": {"color": "w", "lw": 1.0, "zorder": 3},
        "ai_horizon": {"color": "w", "lw": 1.6, "zorder": 3},
        "ai_horizon_c": {"color": "m", "lw": 1.6, "ls": "--", "zorder": 4},
        "ai_bank": {"color": "k", "lw": 1.2, "zorder": 6},
        "ai_bank_c": {"color": "m", "lw": 1.6, "zorder": 6},
    }
    for name, style in styles.items():
        (line,) = ax.plot(parts[name][:, 0], parts[name][:, 1], gid=name, **style)
        if name in ("ai_ladder", "ai_horizon", "ai_horizon_c"):
            line.set_clip_path(disc)
    c = INDICATOR_CENTRE
    symbol = np.array([(-0.55, 0.0), (-0.18, 0.0), (-0.08, -0.08), (0.0, 0.0), (0.08, -0.08), (0.18, 0.0), (0.55, 0.0)])
    ax.plot(*(symbol + c).T, color="#f5c400", lw=2.6, zorder=5, gid="ai_symbol")
    ax.plot(*(symbol + c).T, color="k", lw=0.8, zorder=5, gid="ai_symbol_edge")


def commanded_attitude(task: str, x, reference) -> tuple[float, float]:
    """The commanded (phi_c, theta_c) of an outer loop at one sample (rad): the commanded outputs where the
    task commands them, else the aircraft's own (the p task commands p, the (phi, alpha, beta) task no
    theta)."""
    phi, theta = float(x[5]), float(x[6])
    if reference is None:
        return phi, theta
    ref = np.asarray(reference)
    if task == "phi_theta_beta":
        return float(ref[0]), float(ref[1])
    if task == "phi_alpha_beta":
        return float(ref[0]), theta
    return phi, theta


_VIEW_STYLE = {
    "horizon": {"color": "0.7", "lw": 0.8, "ls": "--"},
    "fuselage": {"color": "k", "lw": 2.5},
    "wing": {"color": "C0", "lw": 1.8},
    "tail": {"color": "C0", "lw": 1.5},
    "fin": {"color": "C0", "lw": 1.5},
    "aileron R": {"color": "C3", "lw": 1.5},
    "aileron L": {"color": "C3", "lw": 1.5},
    "elevator": {"color": "C2", "lw": 1.5},
    "rudder": {"color": "C1", "lw": 1.5},
    "velocity": {"color": "C4", "lw": 1.5, "marker": ">", "markevery": [1], "ms": 5},
}


def draw_aircraft(ax, phi, theta, alpha, beta, u, commanded=None) -> None:
    """Draw (or, on an axes it was drawn on, update in place) the aircraft view: the attitude indicator
    (``attitude_indicator``, the commanded attitude ``commanded`` = (phi_c, theta_c) in magenta; the
    aircraft's own where None) and beside it the aircraft from a chase camera, its surfaces and velocity."""
    phi_c, theta_c = (phi, theta) if commanded is None else commanded
    _draw_indicator(ax, phi, theta, phi_c, theta_c)
    segments = {k: v * VIEW_SCALE + VIEW_OFFSET for k, v in aircraft_segments(phi, theta, alpha, beta, u).items()}
    lines = {line.get_gid(): line for line in ax.get_lines()}
    if "fuselage" in lines:
        for name, xy in segments.items():
            lines[name].set_data(xy[:, 0], xy[:, 1])
        return
    for name, xy in segments.items():
        ax.plot(xy[:, 0], xy[:, 1], gid=name, **_VIEW_STYLE[name])
    ax.set_xlim(-2.6, 2.6)
    ax.set_ylim(-1.55, 1.15)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def panel_series(x, u, yc, tracking_error, task: str, reference=None, tasks=None) -> list[list]:
    """Per panel a) to e), the run's curves in drawing order: (values in deg, label, (line style, colour,
    width)). ``time_history_figure`` draws them; a renderer can update a drawn figure from them. With
    ``task`` ``"sequence"``, ``tasks`` (the TASKS index flying at each sample) says which output each
    column of ``reference`` commands."""
    d = np.degrees
    solid = [("-", f"C{i}", 1.5) for i in range(3)]
    panels = [
        [
            c
            for i, n in enumerate("pqr")
            for c in ((d(x[:, i]), n, solid[i]), (d(yc[:, i]), f"{n}_c", (":", f"C{i}", 1.5)))
        ],
        [(d(tracking_error[:, j]), name, solid[j]) for j, name in enumerate(_ERR_LABELS[task])],
        [(d(x[:, 5]), "phi", solid[0]), (d(x[:, 6]), "theta", solid[1])],
        [(d(x[:, 3]), "alpha", solid[0]), (d(x[:, 4]), "beta", solid[1])],
        [(d(u[:, i]), name, solid[i]) for i, name in enumerate(("da", "dr", "de"))],
    ]
    if reference is not None and task == "sequence":
        for panel, y, label in _sequence_reference(reference, tasks):
            panels[panel].append((d(y), label, (":", "k", 1.2)))
    elif reference is not None:
        for k, (panel, _, label) in enumerate(_REFERENCE_PANELS[task]):
            panels[panel].append((d(np.asarray(reference)[:, k]), label, (":", "k", 1.2)))
    return panels


def _caption_panel(ax, x, u, title: str, view: bool, commanded=None) -> None:
    """The sixth panel: the caption, or the aircraft at the run's last sample under the caption."""
    if not view:
        if ax.texts:
            ax.texts[0].set_text(title)
        else:
            ax.axis("off")
            ax.text(0.0, 0.5, title, fontsize=12, va="center", wrap=True)
        return
    last = np.asarray(x)[-1]
    draw_aircraft(ax, last[5], last[6], last[3], last[4], np.asarray(u)[-1], commanded)
    ax.set_title(title, fontsize=9)


def time_history_figure(
    t,
    x,
    u,
    yc,
    tracking_error,
    task: str,
    title: str = "",
    overlay=None,
    reference=None,
    fast: bool = False,
    view: bool = False,
    tasks=None,
):
    """A matplotlib Figure of one run. Arrays in rad (rad/s); plotted in degrees.

    ``overlay``: optional ``(label, t, x, u)`` or ``(label, t, x, u, tracking_error)`` of another run, or
    a list of them, drawn over the first in dashed, dash-dot and dotted lines (e.g. agents vs baseline).
    ``reference``: optional (n, 3) commanded outputs z_c(t), drawn dotted in black beside the outputs.
    ``fast``: a smaller figure for frames (rendering). ``view``: the sixth panel shows the aircraft at
    the last sample (``draw_aircraft``) under the caption. ``task`` ``"sequence"``: ``tasks`` gives the
    TASKS index flying at each sample (``panel_series``).
    """
    from matplotlib.figure import Figure

    d = np.degrees
    fig = Figure(figsize=(11, 8.5), dpi=56 if fast else 80)
    axes = fig.subplots(3, 2).ravel()
    t = np.asarray(t)
    for ax, series, panel_title in zip(
        axes, panel_series(x, u, yc, tracking_error, task, reference, tasks), _TITLES, strict=False
    ):
        for y, label, style in series:
            ax.plot(t, y, style[0], color=style[1], lw=style[2], label=label)
        ax.set_title(panel_title)
    overlays = [] if overlay is None else [overlay] if isinstance(overlay, tuple) else list(overlay)
    for k, run in enumerate(overlays):
        label, t2, x2, u2 = run[:4]
        style = {"ls": _OVERLAY_STYLES[k % len(_OVERLAY_STYLES)], "lw": 1.6, "alpha": 0.9, "zorder": 3}
        if len(run) > 4:
            for j, name in enumerate(_ERR_LABELS[task]):
                axes[1].plot(t2, d(run[4][:, j]), color=f"C{j}", label=f"{name} ({label})", **style)
        for i in range(3):
            axes[4].plot(t2, d(u2[:, i]), color=f"C{i}", **style)
        axes[2].plot(t2, d(x2[:, 5]), color="C0", label=f"phi ({label})", **style)
        axes[3].plot(t2, d(x2[:, 3]), color="C0", label=f"alpha ({label})", **style)
    commanded = None
    if view and reference is not None:
        active = TASKS[int(np.asarray(tasks)[-1])] if task == "sequence" else task
        commanded = commanded_attitude(active, np.asarray(x)[-1], np.asarray(reference)[-1])
    _caption_panel(axes[5], x, u, title, view, commanded)
    for ax in axes[:5]:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right" if fast else "best")  # "best" searches: slow for frames
        ax.set_xlabel("t (s)")
    if fast:
        fig.subplots_adjust(left=0.06, right=0.98, bottom=0.06, top=0.96, hspace=0.45, wspace=0.15)
    else:
        fig.tight_layout()
    return fig


#: The smallest axis half-range of each time-history panel in frames (deg, deg/s): small signals do not
#: zoom in.
FRAME_FLOORS = (10.0, 0.1, 10.0, 5.0, 5.0)


def _level(v: float, floor: float) -> float:
    """The smallest of floor and 1, 2, 5 x 10^k (k integer) that is >= v."""
    if not v > floor:
        return floor
    k = np.floor(np.log10(v))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0**k >= v:
            return float(m * 10.0**k)
    return float(10.0 ** (k + 1))


def nice_limits(values, floor: float = 1.0) -> tuple[float, float]:
    """Axis limits that cover ``values``: each side the smallest of ``floor`` and 1, 2, 5 x 10^k beyond
    the data's extreme. A function of the data alone, so that limits change only when the data outgrow
    them, and a frame drawn in steps equals one drawn at once."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return -floor, floor
    return -_level(-float(finite.min()), floor), _level(float(finite.max()), floor)


class LiveFigure:
    """A ``time_history_figure`` with the aircraft view, drawn frame after frame as fast as Agg allows.

    The axes, grids, legends and the caption are a background drawn again only when the data outgrow an
    axis's limits (``nice_limits``) or the time window moves; the curves, the aircraft and the time are
    drawn over a copy of it each frame (matplotlib's blitting). The time axis spans ``window`` seconds from
    the first sample; a curve is drawn through at most ``MAX_POINTS`` of its samples (evenly strided, the
    last always), more than a panel has pixels across.
    """

    MAX_POINTS = 250

    def __init__(self, task: str, window: float):
        self.task, self.window = task, float(window)
        self.fig = None
        self._key = None  # the limits the background was drawn with
        self._background = None

    def _build(self, t, x, u, yc, err, ref, title, tasks) -> None:
        self.fig = time_history_figure(
            t, x, u, yc, err, self.task, title, reference=ref, fast=True, view=True, tasks=tasks
        )
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        FigureCanvasAgg(self.fig)
        self._artists = []
        for ax in self.fig.axes:
            moving = [*ax.get_lines(), *(p for p in ax.patches if p.get_gid() == "ai_ground")]
            for artist in sorted(moving, key=lambda a: a.get_zorder()):  # drawn over the background in order
                artist.set_animated(True)
                self._artists.append((ax, artist))
        view = self.fig.axes[5]
        self._clock = view.text(0.02, 0.02, "", transform=view.transAxes, fontsize=9, animated=True)
        self._artists.append((view, self._clock))

    def frame(self, t, x, u, yc, err, ref, title: str, tasks=None) -> np.ndarray:
        """The (H, W, 3) uint8 image of the run so far (arrays as ``time_history_figure`` takes them), the
        caption ``title`` over the aircraft and the present time under it."""
        if self.fig is None:
            self._build(t, x, u, yc, err, ref, title, tasks)
        axes = self.fig.axes
        t_now = float(t[-1])
        stride = -(-len(t) // self.MAX_POINTS)
        if stride > 1:
            keep = np.r_[np.arange(0, len(t) - 1, stride), len(t) - 1]
            t, yc, err, ref = t[keep], yc[keep], err[keep], ref[keep]
            tasks = None if tasks is None else np.asarray(tasks)[keep]
            last_x, last_u = np.asarray(x)[-1], np.asarray(u)[-1]
            x, u = x[keep], u[keep]
        else:
            last_x, last_u = np.asarray(x)[-1], np.asarray(u)[-1]
        series = panel_series(x, u, yc, err, self.task, ref, tasks)
        t0 = float(t[0])
        key = [(t0, t0 + max(self.window, float(t[-1]) - t0))]
        for ax, panel in zip(axes[:5], series, strict=True):
            for line, (y, _, _) in zip(ax.get_lines(), panel, strict=True):
                line.set_data(t, y)
        for panel, floor in zip(series, FRAME_FLOORS, strict=True):
            key.append(nice_limits(np.concatenate([y for y, _, _ in panel]), floor))
        active = TASKS[int(np.asarray(tasks)[-1])] if tasks is not None else self.task
        commanded = commanded_attitude(active, last_x, np.asarray(ref)[-1])
        draw_aircraft(axes[5], last_x[5], last_x[6], last_x[3], last_x[4], last_u, commanded)
        flying = "" if tasks is None else f", flying {TASKS[int(np.asarray(tasks)[-1])].replace('_', ' ')}"
        self._clock.set_text(f"t = {t_now:.2f} s{flying}")
        canvas = self.fig.canvas
        if key != self._key:
            for ax, limits in zip(axes[:5], key[1:], strict=True):
                ax.set_xlim(*key[0])
                ax.set_ylim(*limits)
            canvas.draw()
            self._background = canvas.copy_from_bbox(self.fig.bbox)
            self._key = key
        else:
            canvas.restore_region(self._background)
        for ax, artist in self._artists:
            ax.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


#: Where a sequence figure draws each commanded output: (task, slot) -> (panel, state index).
_SEQUENCE_PANELS = {
    (0, 0): (1, 5),  # phi_c
    (0, 1): (3, 3),  # alpha_c
    (0, 2): (3, 4),  # beta_c
    (1, 0): (1, 5),
    (1, 1): (2, 6),  # theta_c
    (1, 2): (3, 4),
    (2, 0): (0, 0),  # p_c (the roll-rate profile)
    (2, 1): (3, 3),
    (2, 2): (3, 4),
}


def sequence_figure(runs, tasks: tuple[str, ...], title: str = ""):
    """A maneuver sequence in the paper's style: a) rates with their commands, b) bank, c) pitch, d) alpha
    and beta, e) surfaces, f) the outer loop flying; each output's commanded maneuver dotted black while
    a loop tracks it, the switches as vertical lines. ``runs``: ``[(label, trace), ...]`` with trace a
    mapping of arrays ``t``, ``x``, ``u``, ``yc``, ``ref`` (commanded outputs of the active task) and
    ``task`` (its TASKS index); the first run is drawn solid, the others dashed."""
    from matplotlib.figure import Figure

    d = np.degrees
    fig = Figure(figsize=(11, 8.5), dpi=80)
    axes = fig.subplots(3, 2).ravel()
    titles = (
        "a) angular rates (deg/s)",
        "b) bank angle (deg)",
        "c) pitch angle (deg)",
        "d) angle of attack and sideslip (deg)",
        "e) control deflections (deg)",
        "f) outer loop flying",
    )
    for k, (label, tr) in enumerate(runs):
        ls = "-" if k == 0 else _OVERLAY_STYLES[(k - 1) % len(_OVERLAY_STYLES)]
        t, x, u, task = tr["t"], tr["x"], tr["u"], np.asarray(tr["task"])
        tag = f" ({label})" if len(runs) > 1 else ""
        for i, n in enumerate("pqr"):
            axes[0].plot(t, d(x[:, i]), ls, color=f"C{i}", lw=1.4, label=f"{n}{tag}" if k == 0 or i == 0 else None)
        axes[1].plot(t, d(x[:, 5]), ls, color="C0", lw=1.4, label=f"phi{tag}")
        axes[2].plot(t, d(x[:, 6]), ls, color="C1", lw=1.4, label=f"theta{tag}")
        axes[3].plot(t, d(x[:, 3]), ls, color="C0", lw=1.4, label=f"alpha{tag}")
        axes[3].plot(t, d(x[:, 4]), ls, color="C1", lw=1.4, label=f"beta{tag}")
        for i, n in enumerate(("da", "dr", "de")):
            axes[4].plot(t, d(u[:, i]), ls, color=f"C{i}", lw=1.4, label=f"{n}{tag}" if k == 0 or i == 0 else None)
        axes[5].step(t, task, ls, where="post", color="k" if k == 0 else "C3", lw=1.4, label=label)
        if k == 0:  # the commanded maneuver, while its loop tracks it
            ref = np.asarray(tr["ref"])
            for (ti, slot), (panel, _) in _SEQUENCE_PANELS.items():
                y = np.where(task == ti, d(ref[:, slot]), np.nan)
                axes[panel].plot(t, y, ":", color="k", lw=1.3)
            switches = t[1:][np.diff(task) != 0]
    for ax, name in zip(axes, titles, strict=True):
        for ts in switches:
            ax.axvline(ts, color="0.5", lw=0.8, ls="--")
        ax.set_title(name)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("t (s)")
        if ax is not axes[5]:
            ax.legend(fontsize=7, loc="best")
    axes[5].set_yticks(range(len(tasks)), [n.replace("_", " ") for n in tasks])
    axes[5].set_ylim(-0.5, len(tasks) - 0.5)
    if len(runs) > 1:
        axes[5].legend(fontsize=7, loc="best")
    axes[0].plot([], [], ":", color="k", label="commanded")
    axes[0].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def _runs(flags) -> list[tuple[int, int]]:
    """(start, stop) index ranges of equal consecutive flags, each stop including the next run's first
    point so that the pieces join."""
    edges = [0, *(np.flatnonzero(np.diff(flags.astype(int))) + 1).tolist(), len(flags)]
    return [(a, min(b + 1, len(flags))) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def bifurcation_figure(branches: dict, title: str = ""):
    """p, alpha and beta against the aileron for each elevator's branches (``analysis.roll_coupling``):
    stable pieces solid, unstable dashed, limit points marked. Units rad and rad/s, as PITCON's."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 4.6), dpi=80)
    axes = fig.subplots(1, 3)
    for k, (elevator, pieces) in enumerate(branches.items()):
        color = f"C{k}"
        for branch in pieces:
            for a, b in _runs(branch.stable):
                style = "-" if branch.stable[a] else "--"
                for ax, col in zip(axes, (0, 3, 4), strict=True):
                    ax.plot(branch.aileron[a:b], branch.w[a:b, col], style, color=color, lw=1.2)
            for lp in branch.limit_points:
                for ax, col in zip(axes, (0, 3, 4), strict=True):
                    ax.plot(lp.aileron, lp.state[col], "o", color=color, ms=5, mfc="white")
        axes[0].plot([], [], "-", color=color, label=f"elevator {elevator:+.3f} rad")
    axes[0].plot([], [], "k-", label="stable")
    axes[0].plot([], [], "k--", label="unstable")
    axes[0].plot([], [], "ko", mfc="white", label="limit point")
    for ax, name in zip(axes, ("p (rad/s)", "alpha (rad)", "beta (rad)"), strict=True):
        ax.set_xlabel("aileron da (rad)")
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def jump_figure(open_loop, closed_loop, limit_aileron: float, limit_p: float, title: str = ""):
    """Left: an open-loop aileron ramp (``analysis.aileron_ramp``) jumping branches past the limit point
    at (``limit_aileron``, ``limit_p``); right: the paper's (p, alpha, beta) law flying to the far branch's roll rate
    (a ``SimResult``). Rates in deg/s, angles and surfaces in deg."""
    from matplotlib.figure import Figure

    d = np.degrees
    fig = Figure(figsize=(12, 8), dpi=80)
    axes = fig.subplots(3, 2, sharex="col")
    t, w = open_loop.t, open_loop.w
    axes[0, 0].plot(t, d(w[:, 0]), label="p")
    axes[0, 0].axhline(d(open_loop.landing[0]), color="k", ls=":", lw=1, label="far branch")
    axes[0, 0].axhline(d(limit_p), color="C3", ls=":", lw=1, label="limit point")
    axes[1, 0].plot(t, d(w[:, 3]), label="alpha")
    axes[1, 0].plot(t, d(w[:, 4]), label="beta")
    axes[2, 0].plot(t, d(w[:, 5]), label="da")
    axes[2, 0].axhline(d(limit_aileron), color="C3", ls=":", lw=1, label="limit point")
    axes[0, 0].set_title("open loop: aileron ramp past the limit point")
    r = closed_loop
    axes[0, 1].plot(r.t, d(r.x[:, 0]), label="p")
    axes[0, 1].plot(r.t, d(r.ref[:, 0, 0]), ":", label="p commanded")
    axes[1, 1].plot(r.t, d(r.x[:, 3]), label="alpha")
    axes[1, 1].plot(r.t, d(r.x[:, 4]), label="beta")
    for i, name in enumerate(("da", "dr", "de")):
        axes[2, 1].plot(r.t, d(r.u[:, i]), label=name)
    axes[0, 1].set_title("the paper's law, (p, alpha, beta) task")
    for row, name in enumerate(("rate (deg/s)", "angle (deg)", "surface (deg)")):
        for ax in axes[row]:
            ax.set_ylabel(name)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="best")
    for ax in axes[2]:
        ax.set_xlabel("t (s)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
