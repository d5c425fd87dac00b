"""The figure of the engine verification (matplotlib's object API, no pyplot state); its
JSON and CSV are written by relocate.report."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_verification"]


def plot_verification(curves, path, title: str = "") -> Path:
    """e_abs, e_ip and e_op (mm) of several runs over time, one panel each.

    Parameters
    ----------
    curves : list of (label, t, (e_ip, e_op, e_abs)); the first style is solid, the
        project's prediction is drawn dashed when its label starts with ``project``
    path : image file (suffix picks the format)
    title : figure title

    Returns
    -------
    Path
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 7.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    names = [r"$e_{abs}$", r"$e_{ip}$ (along the path)", r"$e_{op}$ (normal to it)"]
    for label, t, (e_ip, e_op, e_abs) in curves:
        style = "--" if label.startswith("project") else "-"
        for ax, e in zip(axes, (e_abs, e_ip, e_op), strict=True):
            ax.plot(t, 1e3 * np.asarray(e), style, lw=1.0, label=label)
    for ax, n in zip(axes, names, strict=True):
        ax.set_ylabel(f"{n} [mm]")
        ax.grid(True, lw=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("time t [s]")
    if title:
        axes[0].set_title(title, fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
