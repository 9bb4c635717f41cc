"""Time-history figures in the layout of the paper's Figs. 2-10 (matplotlib, Agg backend).

Panels: a) p, q, r rates with their commands, b) tracking errors, c) bank and pitch angles,
d) angle of attack and sideslip, e) control deflections.
"""

from __future__ import annotations

import numpy as np

__all__ = ["time_history_figure", "figure_to_rgb"]

_ERR_LABELS = {
    "phi_alpha_beta": ("phi~", "alpha~", "beta~"),
    "phi_theta_beta": ("phi~", "theta~", "beta~"),
    "p_alpha_beta": ("alpha~", "beta~"),
}


def time_history_figure(t, x, u, yc, tracking_error, task: str, title: str = "", overlay=None):
    """A matplotlib Figure of one run. Arrays in rad (rad/s); plotted in degrees.

    ``overlay``: optional ``(label, t, x, u)`` or ``(label, t, x, u, tracking_error)`` of a second run
    drawn dashed (e.g. baseline vs agent).
    """
    from matplotlib.figure import Figure

    d = np.degrees
    fig = Figure(figsize=(11, 8.5), dpi=80)
    axes = fig.subplots(3, 2).ravel()
    t = np.asarray(t)
    ax = axes[0]
    for i, name in enumerate("pqr"):
        (line,) = ax.plot(t, d(x[:, i]), label=name)
        ax.plot(t, d(yc[:, i]), ":", color=line.get_color(), label=f"{name}_c")
    ax.set_title("a) angular rates (deg/s)")
    ax = axes[1]
    for j, name in enumerate(_ERR_LABELS[task]):
        ax.plot(t, d(tracking_error[:, j]), label=name)
    ax.set_title("b) tracking errors (deg)")
    ax = axes[2]
    ax.plot(t, d(x[:, 5]), label="phi")
    ax.plot(t, d(x[:, 6]), label="theta")
    ax.set_title("c) bank and pitch angles (deg)")
    ax = axes[3]
    ax.plot(t, d(x[:, 3]), label="alpha")
    ax.plot(t, d(x[:, 4]), label="beta")
    ax.set_title("d) angle of attack and sideslip (deg)")
    ax = axes[4]
    for i, name in enumerate(("da", "dr", "de")):
        ax.plot(t, d(u[:, i]), label=name)
    ax.set_title("e) control deflections (deg)")
    if overlay is not None:
        label, t2, x2, u2 = overlay[:4]
        if len(overlay) > 4:
            for j, name in enumerate(_ERR_LABELS[task]):
                axes[1].plot(t2, d(overlay[4][:, j]), "--", color=f"C{j}", alpha=0.7, label=f"{name} ({label})")
        for i in range(3):
            axes[4].plot(t2, d(u2[:, i]), "--", color=f"C{i}", alpha=0.7)
        axes[2].plot(t2, d(x2[:, 5]), "--", color="C0", alpha=0.7, label=f"phi ({label})")
        axes[3].plot(t2, d(x2[:, 3]), "--", color="C0", alpha=0.7, label=f"alpha ({label})")
    axes[5].axis("off")
    axes[5].text(0.0, 0.5, title, fontsize=12, va="center", wrap=True)
    for ax in axes[:5]:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        ax.set_xlabel("t (s)")
    fig.tight_layout()
    return fig


def figure_to_rgb(fig) -> np.ndarray:
    """Render a Figure to an (H, W, 3) uint8 array."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
