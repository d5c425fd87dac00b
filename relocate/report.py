"""Results as files: CSV and JSON export and matplotlib figures (Agg, no display).

Figures are drawn on a ``matplotlib.figure.Figure`` with the Agg canvas, so nothing here
touches pyplot's global state or the user's backend. Library functions: they write the
file and return its path, they never print.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping
from contextlib import contextmanager
from datetime import date, datetime
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_errors", "plot_convergence", "plot_eigenvalues", "write_csv", "write_json",
           "to_jsonable"]


@contextmanager
def _atomic(path, mode: str = "w", **kwargs):
    """Open a temporary file beside ``path`` and move it onto ``path`` once written, so
    that a reader (the service streams a job's artifacts while the job runs) sees the
    old file or the whole new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open(mode, **kwargs) as fh:
            yield fh
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _figure(figsize, title: str | None) -> tuple[Figure, object]:
    """A figure with one axes at fixed margins. A layout engine ("constrained") measures
    every text twice and cost about half of a figure's time (the artifacts of a swarm:
    3 figures, 3.1 s); fixed margins leave room for the labels these figures have."""
    fig = Figure(figsize=figsize)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.13, top=0.9 if title else 0.95)
    ax = fig.add_subplot()
    if title:
        ax.set_title(title, fontsize=9)
    return fig, ax


def _plain_log_ticks(axis) -> None:
    """Log-axis tick labels as plain text (1e-05, 0.001): the default labels are
    mathtext, whose parser alone took a second per command."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _save(fig: Figure, path) -> Path:
    path = Path(path)
    FigureCanvasAgg(fig)
    with _atomic(path, "wb") as fh:
        fig.savefig(fh, dpi=150, format=path.suffix.lstrip(".") or "png")
    return path


def plot_errors(t, e_ip, e_op, e_abs, path, title: str | None = None) -> Path:
    """End-effector errors over time in mm, like the paper's Fig. 3 and 4.

    Parameters
    ----------
    t : times (s)
    e_ip, e_op, e_abs : error along the path, orthogonal to it and absolute (m)
    path : output image file (the suffix picks the format: .png, .pdf, .svg)
    title : figure title
    """
    fig, ax = _figure((7.0, 4.0), title)
    mm = 1e3
    ax.plot(t, mm * np.asarray(e_ip), label="e_ip (in path direction)")
    ax.plot(t, mm * np.asarray(e_op), label="e_op (orthogonal to path)")
    ax.plot(t, mm * np.asarray(e_abs), "k", lw=1.2, label="e_abs")
    ax.axhline(0.0, color="0.7", lw=0.6)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("end-effector error [mm]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_convergence(history, path, title: str | None = None) -> Path:
    """Best criterion value f per optimizer iteration on a log scale.

    ``history`` is a sequence of best values, or of mappings with a ``best_cost`` /
    ``best`` / ``f`` entry (e.g. the optimizer's per-iteration records)."""
    vals = []
    for h in history:
        if isinstance(h, Mapping):
            for key in ("best_cost", "best", "f", "cost"):
                if key in h:
                    vals.append(float(h[key]))
                    break
            else:
                raise ValueError("history entries need a 'best_cost', 'best' or 'f' value")
        else:
            vals.append(float(getattr(h, "best_cost", h)))
    fig, ax = _figure((6.0, 3.8), title)
    ax.semilogy(np.arange(1, len(vals) + 1), vals, "o-", ms=3)
    _plain_log_ticks(ax.yaxis)
    ax.set_xlabel("iteration")
    ax.set_ylabel("best f(p) [m]")
    ax.grid(True, which="both", lw=0.3)
    return _save(fig, path)


def plot_eigenvalues(eigenvalues: Mapping, path, title: str | None = None) -> Path:
    """Eigenvalues in the complex plane, one marker set per label, the imaginary axis
    (the stability boundary of Eq. (19)) marked.

    ``eigenvalues`` maps a label to complex eigenvalues (any shape, 1/s) or to real
    ``[re, im]`` pairs (shape (..., 2), as in ZeroDynamics.to_dict)."""
    fig, ax = _figure((6.0, 4.5), title)
    markers = "oxs^vD+*"
    for i, (label, ev) in enumerate(eigenvalues.items()):
        z = np.asarray(ev)
        if not np.iscomplexobj(z) and z.ndim >= 2 and z.shape[-1] == 2:
            z = z[..., 0] + 1j * z[..., 1]  # [re, im] pairs (ZeroDynamics.to_dict)
        z = z.ravel()
        ax.plot(z.real, z.imag, markers[i % len(markers)], ls="none", label=str(label),
                mfc="none")
    ax.axvline(0.0, color="r", lw=1.0, label="imaginary axis")
    ax.axhline(0.0, color="0.7", lw=0.5)
    ax.set_xlabel("Re λ [1/s]")
    ax.set_ylabel("Im λ [1/s]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", fontsize=8)
    return _save(fig, path)


def write_csv(path, columns: Mapping[str, np.ndarray]) -> Path:
    """Write equally long columns (in the mapping's order) to a CSV file with a header
    row; floats with 10 significant digits."""
    names = list(columns)
    data = [np.asarray(columns[n]).ravel() for n in names]
    lengths = {d.size for d in data}
    if len(lengths) > 1:
        raise ValueError(f"CSV columns differ in length: "
                         f"{dict(zip(names, (d.size for d in data), strict=True))}")
    path = Path(path)
    with _atomic(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*data, strict=True):
            w.writerow([f"{v:.10g}" if isinstance(v, float | np.floating) else v for v in row])
    return path


def to_jsonable(obj):
    """``obj`` as strict JSON data: numpy arrays/scalars to lists/numbers, tuples to
    lists, complex to [re, im], NaN/inf (which JSON cannot carry) to None, paths to
    strings, dates to ISO 8601 strings. The one converter of the project: the job store,
    the API and the nightly report use it too."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, complex | np.complexfloating):
        return [to_jsonable(float(obj.real)), to_jsonable(float(obj.imag))]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, datetime | date):
        return obj.isoformat()
    return obj


def write_json(path, obj, indent: int = 2) -> Path:
    """Write ``obj`` (dicts, lists, numpy arrays, numbers) as JSON."""
    path = Path(path)
    with _atomic(path) as fh:
        fh.write(json.dumps(to_jsonable(obj), indent=indent) + "\n")
    return path
