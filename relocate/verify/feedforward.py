"""Read a feedforward CSV (what ``relocate invert --csv`` writes) for the engine replay.

Columns of a serial manipulator (relocate/commands/invert.py): ``t``, the inputs
``T1..Tm`` (N m), the joint angles (``alpha``, ``beta`` for two joints, else
``q1..qn``) and their rates (``<name>_dot``), the desired end-effector ``x_d``, ``y_d``,
the elastic coordinates ``qe1..``, the inverse model's end-effector ``x``, ``y`` and, if
the project's verification simulation ran, ``x_sim``, ``y_sim``, ``e_ip``, ``e_op``,
``e_abs``. Parallel manipulator: ``t``, ``F1``, ``F2`` (N), ``s1``, ``s2``, ``s1_dot``,
``s2_dot``, ``x_d``, ``y_d``, ``alpha``, ``beta``, ``qe..``, ``x``, ``y`` and the same
simulation columns.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = ["Feedforward", "read_feedforward", "joint_names"]


def joint_names(spec) -> list[str]:
    """The CSV column names of the joint coordinates of ``spec`` (body order).

    Parameters
    ----------
    spec : ManipulatorSpec

    Returns
    -------
    list of str: prismatic joints ``s1, s2, ..``; with exactly two revolute joints
    ``alpha, beta`` (the serial arm's and the parallel arms' angles); otherwise ``q1..qn``
    by body index (the project's convention for other serial chains).
    """
    kinds = [b.joint.kind for b in spec.bodies]
    n_rev = kinds.count("revolute")
    if "prismatic" not in kinds:
        return ["alpha", "beta"] if len(kinds) == 2 else [f"q{i + 1}" for i in
                                                          range(len(kinds))]
    names, k_p, k_r = [], 0, 0
    rev = ["alpha", "beta"] if n_rev == 2 else None
    for i, kind in enumerate(kinds):
        if kind == "prismatic":
            k_p += 1
            names.append(f"s{k_p}")
        else:
            names.append(rev[k_r] if rev else f"q{i + 1}")
            k_r += 1
    return names


@dataclass
class Feedforward:
    """A feedforward read from a CSV.

    ``t`` (T,); ``u`` (T, m) inputs (``input_names``); ``q`` (T, n_r) and ``qd`` (T, n_r)
    joint coordinates and rates of the inverse model (rates from ``<name>_dot`` columns,
    else differentiated by a cubic spline); ``r_d`` (T, 2) the desired end-effector;
    ``r_model`` (T, 2) the inverse model's end-effector (or None); ``predicted`` the
    project's simulated errors ``{"e_ip", "e_op", "e_abs"}`` when the CSV carries them
    (else None); ``path`` the file; ``phi_d`` (T,) the desired orientation of a pose
    task's CSV and ``phi_model`` the inverse model's (else None).
    """

    t: np.ndarray
    u: np.ndarray
    input_names: list
    q: np.ndarray
    qd: np.ndarray
    r_d: np.ndarray
    r_model: np.ndarray | None
    predicted: dict | None
    path: str = ""
    phi_d: np.ndarray | None = None
    phi_model: np.ndarray | None = None

    def splines(self):
        """(u_ff(t), references(t) -> (q, qd)) as cubic splines (not-a-knot) through the
        grid, held constant outside it; the references cover every joint."""
        t0, t1 = float(self.t[0]), float(self.t[-1])
        su = CubicSpline(self.t, self.u, axis=0)
        sq = CubicSpline(self.t, self.q, axis=0)
        sqd = CubicSpline(self.t, self.qd, axis=0)

        def u_ff(t):
            return su(min(max(t, t0), t1))

        def refs(t):
            tc = min(max(t, t0), t1)
            return sq(tc), sqd(tc)

        return u_ff, refs

    @property
    def direction(self) -> np.ndarray:
        """Unit vector of the desired path (its start to its end)."""
        d = self.r_d[-1] - self.r_d[0]
        n = np.linalg.norm(d)
        return d / n if n > 0 else np.array([1.0, 0.0])


def read_feedforward(path, spec) -> Feedforward:
    """Read a feedforward CSV for ``spec``.

    Parameters
    ----------
    path : the CSV file (``relocate invert --csv``)
    spec : the ManipulatorSpec it belongs to (its joints name the columns)

    Returns
    -------
    Feedforward

    Raises
    ------
    ValueError if a needed column is missing or the grid is not increasing.
    """
    path = Path(path)
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if len(rows) < 3:
        raise ValueError(f"{path}: no data rows")
    head = rows[0]
    data = np.array([[float(x) for x in r] for r in rows[1:] if r], float)
    col = {h: data[:, i] for i, h in enumerate(head)}
    names = joint_names(spec)
    n_act = sum(1 for b in spec.bodies if b.joint.actuated)
    inputs = [h for h in head[1:1 + n_act]]
    missing = [c for c in ["t", "x_d", "y_d", *names] if c not in col]
    kinds = [b.joint.kind for b in spec.bodies if b.joint.actuated]
    prefix = ["T" if k == "revolute" else "F" for k in kinds]
    if missing or len(inputs) != n_act or [h[:1] for h in inputs] != prefix:
        raise ValueError(f"{path}: not a feedforward CSV of {spec.name!r} (needs the inputs "
                         f"{', '.join(f'{c}{i + 1}' for i, c in enumerate(prefix))} and the "
                         f"columns {', '.join(['t', 'x_d', 'y_d', *names])}; missing "
                         f"{missing or inputs}); write it with relocate invert ... --csv")
    t = col["t"]
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"{path}: the time column is not increasing")
    q = np.stack([col[n] for n in names], axis=1)
    qd = np.stack([col[f"{n}_dot"] if f"{n}_dot" in col
                   else CubicSpline(t, col[n])(t, 1) for n in names], axis=1)
    r_model = np.stack([col["x"], col["y"]], 1) if "x" in col and "y" in col else None
    pred = ({k: col[k] for k in ("e_ip", "e_op", "e_abs")}
            if all(k in col for k in ("e_ip", "e_op", "e_abs")) else None)
    return Feedforward(t, np.stack([col[h] for h in inputs], 1), inputs, q, qd,
                       np.stack([col["x_d"], col["y_d"]], 1), r_model, pred, str(path),
                       col.get("phi_d"), col.get("phi"))
