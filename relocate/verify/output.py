"""JSON, CSV and figure output of the engine verification (self-contained: matplotlib's
object API, no pyplot state)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["jsonable", "write_json", "write_series_csv", "plot_verification"]


def jsonable(obj):
    """numpy arrays and scalars to lists and numbers, NaN/inf to None (recursively).

    Parameters
    ----------
    obj : any nesting of dicts, lists, tuples, numpy arrays and scalars

    Returns
    -------
    the same structure, JSON-serialisable
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path, data) -> Path:
    """Write ``data`` as indented JSON.

    Parameters
    ----------
    path : the file (its folder is created)
    data : anything jsonable() accepts

    Returns
    -------
    Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(jsonable(data), indent=2) + "\n")
    return path


def write_series_csv(path, columns: dict) -> Path:
    """Write equally long columns as CSV with a header row, 10 significant digits.

    Parameters
    ----------
    path : the file (its folder is created)
    columns : mapping name -> 1-d array, in column order

    Returns
    -------
    Path

    Raises
    ------
    ValueError if the columns differ in length.
    """
    names = list(columns)
    data = [np.asarray(columns[n], float).ravel() for n in names]
    if len({d.size for d in data}) > 1:
        raise ValueError("CSV columns differ in length")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*data, strict=True):
            w.writerow([f"{v:.10g}" for v in row])
    return path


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
