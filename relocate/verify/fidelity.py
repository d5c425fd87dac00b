"""The project's reduced models against the engine: natural frequencies with the joints
locked and free, and the open-loop end-effector response to given torques
(``relocate fidelity SYSTEM --engine exudyn``).

The project's frequencies are computed here from its model's matrices alone (relocate.model:
``mass_matrix``, ``stiffness``), the way relocate/describe.py does: undamped, about the rest
state at the start of the trajectory; locked joints ``K_ee v = w^2 M_ee v``, free joints
``K_ee v = w^2 (M_ee - M_er M_rr^-1 M_re) v``. The engine's are the eigenvalues of its
linearization (Exudyn's ComputeODE2Eigenvalues, the constraints by null-space projection),
with locked joints constrained and, free, the mechanism's rigid-body modes dropped.

The open-loop response integrates the project's model M(q) qdd + k = g + B u (the
inputs of the CSV, cubic splines; Radau, rtol 1e-8) from the CSV's start at rest and
compares its end-effector with the engine's driven by the same inputs.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

from .engine import DEFAULT_ELEMENTS, DEFAULT_STEP, EngineModel
from .replay import path_errors

__all__ = [
    "run_engine_fidelity",
    "FIDELITY_TOLERANCE",
    "REDUCTIONS",
    "project_frequencies",
    "engine_frequencies",
    "model_response",
    "engine_fidelity",
    "engine_fidelity_markdown",
    "response_gaps",
]

#: relative frequency error below which a reduced model counts as faithful
FIDELITY_TOLERANCE = 1e-2
#: the compared settings: (reduction, shape functions per part); None = unreduced
REDUCTIONS = (("bare", 2), ("arm", 3), ("arm", 4), ("arm", 6), ("full", None))


def _eig_hz(K, M, n):
    size = K.shape[0]
    n = min(n, size)
    # flexibility form (accurate low frequencies, see relocate/describe.py)
    mu = scipy.linalg.eigh(M, K, eigvals_only=True, subset_by_index=[size - n, size - 1])
    return np.sort(np.sqrt(1.0 / mu) / (2 * np.pi))


def _null_space(C, tol=1e-10):
    u, sv, vt = np.linalg.svd(C)
    rank = int(np.sum(sv > tol * max(sv.max(), 1e-300))) if sv.size else 0
    return vt[rank:].T


def project_frequencies(spec, q_r0, n: int = 6, f_max: float | None = None, system=None):
    """Locked- and free-joint natural frequencies (Hz) of the project's model of ``spec``
    (its own reduction) about the rest state at ``q_r0``.

    Parameters
    ----------
    spec : ManipulatorSpec (with loops: the linearized constraints C v = 0 are eliminated
        by a null-space basis; locked joints leave C_e q_e = 0 on the elastic coordinates,
        free joints C [q_r; q_e] = 0 and the mechanism's n_r - n_c rigid modes dropped)
    q_r0 : joint coordinates (n_r,), a closed configuration for a spec with loops
    n : how many of the lowest frequencies
    f_max : keep only those below f_max (Hz)
    system : the built linear model of ``spec`` if the caller has it (default: built here)

    Returns
    -------
    dict ``locked_hz``, ``free_hz`` (lists), ``coordinates`` (elastic coordinates)
    Linear kinematics for any ``spec.kinematics``: at rest (q_e = 0) both have the same
    M and K, and the quadratic kernels' data grow as n^4 in an unreduced model. M by
    the array reference (one state; no linear kernel compiled for a quadratic model)."""
    system = spec.with_options(kinematics="linear").build() if system is None else system
    tree = system.tree if spec.loops else system
    q = np.zeros(tree.f)
    q[: tree.n_r] = q_r0
    M = np.asarray(tree._dynamics_numpy(q[None], np.zeros((1, tree.f)))[0])[0]
    K = tree.stiffness
    r, e = tree.r_slice, tree.e_slice
    if not spec.loops:
        locked = _eig_hz(K[e, e], M[e, e], n)
        Mc = M[e, e] - M[e, r] @ np.linalg.solve(M[r, r], M[r, e])
        free = _eig_hz(K[e, e], 0.5 * (Mc + Mc.T), n)
    else:
        C = np.asarray(system.constraints(q).C)
        Ne = _null_space(C[:, e])
        locked = _eig_hz(Ne.T @ K[e, e] @ Ne, Ne.T @ M[e, e] @ Ne, n)
        N = _null_space(C)
        Kn, Mn = N.T @ K @ N, N.T @ M @ N
        # K vanishes on the joint coordinates and is definite on the elastic ones, so its
        # null space on C v = 0 is the rigid mechanism's: n_r - rank(C_r) modes
        rigid = tree.n_r - np.linalg.matrix_rank(C[:, r])
        w2 = scipy.linalg.eigh(0.5 * (Kn + Kn.T), 0.5 * (Mn + Mn.T), eigvals_only=True)
        free = np.sqrt(np.maximum(np.sort(w2)[rigid:rigid + n], 0.0)) / (2 * np.pi)
    if f_max is not None:
        locked, free = locked[locked <= f_max], free[free <= f_max]
    return {"locked_hz": locked.tolist(), "free_hz": free.tolist(),
            "coordinates": int(tree.n_e)}


def engine_frequencies(spec, q_r0, n: int = 6, elements: int = DEFAULT_ELEMENTS,
                       f_max: float | None = None) -> dict:
    """Locked- and free-joint natural frequencies (Hz) of the engine model.

    Parameters
    ----------
    spec : ManipulatorSpec
    q_r0 : joint coordinates (n_r,)
    n : how many of the lowest
    elements : ANCF elements per elastic part
    f_max : keep only those below f_max (Hz)

    Returns
    -------
    dict ``locked_hz``, ``free_hz``, ``elements``
    """
    out = {"elements": elements}
    for key, lock in (("locked_hz", True), ("free_hz", False)):
        f = EngineModel(spec, q_r0, lock=lock, elements=elements).frequencies(n)
        out[key] = (f[f <= f_max] if f_max is not None else f).tolist()
    return out


def _input_matrix(spec, f):
    act = [i for i, b in enumerate(spec.bodies) if b.joint.actuated]
    B = np.zeros((f, len(act)))
    for c, i in enumerate(act):
        B[i, c] = 1.0
    return B


def model_response(spec, ff, horizon: float | None = None, rtol: float = 1e-8) -> dict:
    """The open-loop response of the project's model of ``spec`` to the inputs of ``ff``.

    Parameters
    ----------
    spec : ManipulatorSpec of a tree (its reduction and shape functions are used)
    ff : Feedforward (its inputs, and its joint coordinates at t = 0 as the start)
    horizon : end time (default: the CSV's)
    rtol : Radau's relative tolerance (absolute: rtol * 1e-2 on every coordinate)

    Returns
    -------
    dict ``t``, ``r`` (T, 2) end-effector and ``q_r`` (T, n_r) joint coordinates on the
    CSV grid, ``status``, ``seconds``
    """
    from scipy.interpolate import CubicSpline

    t_wall = time.perf_counter()
    system = spec.build()
    f = system.f
    B = _input_matrix(spec, f)
    su = CubicSpline(ff.t, ff.u, axis=0)
    T = float(ff.t[-1]) if horizon is None else float(horizon)
    t_eval = ff.t[ff.t <= T + 1e-12]

    def rhs(t, x):
        X = np.atleast_2d(np.asarray(x).T)
        q, qd = X[:, :f], X[:, f:]
        M, k, g = system.dynamics(q, qd)
        u = su(min(max(t, ff.t[0]), ff.t[-1]))
        qdd = np.linalg.solve(M, (g - k + (B @ u)[None, :])[..., None])[..., 0]
        out = np.concatenate([qd, qdd], axis=1)
        return out[0] if np.ndim(x) == 1 else out.T

    x0 = np.zeros(2 * f)
    x0[: system.n_r] = ff.q[0]
    x0[f : f + system.n_r] = ff.qd[0]
    sol = solve_ivp(rhs, (0.0, T), x0, method="Radau", t_eval=t_eval, rtol=rtol,
                    atol=rtol * 1e-2, vectorized=True)
    ok = sol.status == 0
    r = np.asarray(system.point(sol.y[:f].T, sol.y[f:].T).r) if ok else None
    q_r = sol.y[: system.n_r].T if ok else None
    return {"t": t_eval, "r": r, "q_r": q_r, "status": "ok" if ok else "failed",
            "message": "" if ok else sol.message, "seconds": time.perf_counter() - t_wall,
            "coordinates": int(system.n_e)}


def response_gaps(spec, ff, kinematics=("linear", "quadratic"),
                  elements: int = DEFAULT_ELEMENTS, step: float = DEFAULT_STEP) -> dict:
    """``engine_fidelity``'s response columns for one Feedforward ``ff`` on the spec's own
    reduction, a row per deformation kinematics (trees only): ``engine_max_e_abs_m`` and,
    per kinematics, ``status``, ``max_e_abs_m``, ``max_diff_m`` (the largest distance of
    the model's end-effector from the engine's, both driven open loop from ff's start)."""
    out = engine_fidelity(spec, ff.q[0], [("ff", ff)], [(spec.reduction, None)],
                          elements=elements, step=step, kinematics=tuple(kinematics))
    gaps = {"engine_max_e_abs_m": out["engine"]["responses"]["ff"]["max_e_abs_m"]}
    gaps.update({r["kinematics"]: r["responses"]["ff"] for r in out["rows"]})
    return gaps


def _rel(a, b):
    k = min(len(a), len(b))
    return (np.asarray(a[:k]) / np.asarray(b[:k]) - 1.0).tolist()


def engine_fidelity(spec, q_r0, feedforwards=(), reductions=REDUCTIONS,
                    elements: int = DEFAULT_ELEMENTS, step: float = DEFAULT_STEP,
                    f_max: float = 100.0, n: int = 8, full_elements: int = 16,
                    horizon: float | None = None, progress=None,
                    kinematics=("linear",)) -> dict:
    """Every compared reduction against the engine: frequencies up to ``f_max`` and the
    open-loop end-effector response to each feedforward's inputs.

    Parameters
    ----------
    spec : ManipulatorSpec of a tree (the serial preset or a user spec without loops)
    q_r0 : the start configuration (n_r,)
    feedforwards : sequence of (label, Feedforward) whose inputs drive both models
    reductions : sequence of (reduction, shape functions per part); ``full`` ignores the
        count and uses ``full_elements`` elements per elastic part
    elements, step : the engine's elements per elastic part and time step
    f_max : compare the frequencies below this (Hz, of the engine)
    n : at most this many frequencies of each kind
    full_elements : element count of the project's unreduced model
    horizon : response horizon (default: each CSV's)
    progress : optional callable(str) told what runs
    kinematics : the deformation kinematics of the project's model compared, each a row
        per reduction (``linear``, ``quadratic``: relocate.model.quadratic; the
        frequencies about the rest state are the same for both, the responses differ)

    Returns
    -------
    dict ``engine`` (``locked_hz``, ``free_hz``, ``elements``, ``step``, ``responses``:
    per feedforward the engine's max e_abs against the desired path) and ``rows``: per
    setting ``reduction``, ``modes``, ``locked_hz``, ``free_hz`` and their relative
    errors against the engine, ``max_rel_err``, ``within_1pct``, and per feedforward
    ``max_e_abs_m`` (the model's own, against the desired path), ``max_diff_m`` (largest
    distance of the model's end-effector from the engine's) and ``rel_diff`` (that over
    the engine's max e_abs).
    """
    say = progress or (lambda s: None)
    say("engine frequencies")
    eng = engine_frequencies(spec, q_r0, n, elements, f_max)
    eng.update(step=step, responses={})
    eng_runs = {}
    from .replay import replay

    for label, ff in feedforwards:
        say(f"engine response to {label}")
        r = replay(spec, ff, gains=None, elements=elements, step=step, horizon=horizon)
        eng_runs[label] = r
        eng["responses"][label] = {k: r[k] for k in ("status", "max_e_abs_m", "max_e_ip_m",
                                                     "max_e_op_m", "seconds")}
    rows = []
    settings = [(red, m, kin) for red, m in reductions for kin in kinematics]
    for red, m, kin in settings:
        sp = (spec.with_options(reduction="full", elements=full_elements, kinematics=kin)
              if red == "full" else spec.with_options(modes=m, reduction=red, kinematics=kin))
        say(f"project model {red} {m if m else ''} {kin}")
        pf = project_frequencies(sp, q_r0, n + 4)
        nl, nf = len(eng["locked_hz"]), len(eng["free_hz"])
        row = {"reduction": red, "modes": m, "kinematics": kin,
               "coordinates": pf["coordinates"],
               "elements": full_elements if red == "full" else None,
               "paper": red == "bare" and m == 2 and not spec.loops,
               "locked_hz": pf["locked_hz"][:nl], "free_hz": pf["free_hz"][:nf]}
        row["locked_rel_err"] = _rel(row["locked_hz"], eng["locked_hz"])
        row["free_rel_err"] = _rel(row["free_hz"], eng["free_hz"])
        errs = np.abs(row["locked_rel_err"] + row["free_rel_err"])
        row["max_rel_err"] = float(errs.max()) if errs.size else None
        row["within_1pct"] = bool(errs.size and errs.max() < FIDELITY_TOLERANCE)
        row["responses"] = {}
        for label, ff in feedforwards:
            er = eng_runs[label]
            if spec.loops:
                row["responses"][label] = {"status": "not run (loop)"}
                continue
            if red == "full":
                # every FE DOF, axial ones included (1e5-1e6 rad/s): too stiff for the
                # implicit scipy integrator within minutes; arm x 6 stands for it
                row["responses"][label] = {"status": "not run"}
                continue
            if er["series"] is None:
                row["responses"][label] = {"status": "engine failed"}
                continue
            mr = model_response(sp, ff, horizon=horizon)
            if mr["status"] != "ok":
                row["responses"][label] = {"status": mr["status"], "message": mr["message"]}
                continue
            k = er["series"]["t"].size
            r_eng = np.stack([er["series"]["x"], er["series"]["y"]], 1)
            r_mod = mr["r"][:k]
            _, _, e_mod = path_errors(ff.r_d[:k], r_mod, ff.direction)
            diff = float(np.linalg.norm(r_mod - r_eng, axis=1).max())
            row["responses"][label] = {
                "status": "ok", "max_e_abs_m": float(e_mod.max()), "max_diff_m": diff,
                "rel_diff": diff / max(er["max_e_abs_m"], 1e-300),
                "seconds": mr["seconds"]}
        rows.append(row)
    ok = [r for r in rows if r["within_1pct"] and r["reduction"] != "full"
          and r["kinematics"] == kinematics[0]]
    smallest = min(ok, key=lambda r: (r["coordinates"], r["modes"])) if ok else None
    return {"engine": eng, "rows": rows, "f_max": f_max,
            "smallest_within_1pct": None if smallest is None else
            {"reduction": smallest["reduction"], "modes": smallest["modes"]}}


def _fhz(v):
    return ", ".join(f"{x:.2f}" for x in v)


def _ferr(v):
    return ", ".join(f"{100 * x:+.2f}".replace("-0.00", "+0.00") for x in v)


def engine_fidelity_markdown(result: dict) -> str:
    """The result of engine_fidelity as Markdown: a frequency table and a response table.

    Parameters
    ----------
    result : the dict of engine_fidelity

    Returns
    -------
    str
    """
    eng = result["engine"]
    lines = [f"Engine (exudyn, {eng['elements']} ANCF elements per elastic part): locked "
             f"{_fhz(eng['locked_hz'])} Hz; free {_fhz(eng['free_hz'])} Hz "
             f"(below {result['f_max']:g} Hz).", "",
             "| reduction | shape functions per part | elastic coords | locked f (Hz) | "
             "locked err vs engine (%) | free f (Hz) | free err vs engine (%) | max err (%) "
             "| within 1 % |", "|" + " --- |" * 9]
    for r in result["rows"]:
        label = r["reduction"] + (" (paper)" if r["paper"] else "")
        if r.get("kinematics", "linear") != "linear":
            label += f", {r['kinematics']}"
        modes = f"all FE DOFs ({r['elements']} elements)" if r["modes"] is None \
            else str(r["modes"])
        mx = "-" if r["max_rel_err"] is None else f"{100 * r['max_rel_err']:.2g}"
        lines.append(f"| {label} | {modes} | {r['coordinates']} | {_fhz(r['locked_hz'])} | "
                     f"{_ferr(r['locked_rel_err'])} | {_fhz(r['free_hz'])} | "
                     f"{_ferr(r['free_rel_err'])} | {mx} | "
                     f"{'yes' if r['within_1pct'] else 'no'} |")
    labels = list(eng["responses"])
    if labels:
        lines += ["", "Open-loop end-effector response to the CSVs' inputs: max e_abs "
                  "against the desired path, and the largest distance of the model's "
                  "end-effector from the engine's (relative to the engine's max e_abs).", ""]
        head = "| model | " + " | ".join(f"{lb}: max e_abs (mm) | {lb}: distance from the "
                                         f"engine (mm, %)" for lb in labels) + " |"
        lines += [head, "|" + " --- |" * (1 + 2 * len(labels))]
        cells = []
        for lb in labels:
            e = eng["responses"][lb]
            cells += ["-" if e["max_e_abs_m"] is None else f"{1e3 * e['max_e_abs_m']:.4g}", "0"]
        lines.append("| engine | " + " | ".join(cells) + " |")
        for r in result["rows"]:
            cells = []
            for lb in labels:
                x = r["responses"].get(lb, {})
                if x.get("status") != "ok":
                    cells += [x.get("status", "-"), "-"]
                    continue
                cells += [f"{1e3 * x['max_e_abs_m']:.4g}",
                          f"{1e3 * x['max_diff_m']:.3g} ({100 * x['rel_diff']:.2g} %)"]
            name = f"{r['reduction']} {r['modes'] if r['modes'] else ''}".strip()
            if r.get("kinematics", "linear") != "linear":
                name += f", {r['kinematics']}"
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    s = result["smallest_within_1pct"]
    lines += ["", "Smallest reduction with every compared frequency within 1 % of the "
              "engine: " + ("none" if s is None else f"{s['reduction']} x {s['modes']}") + "."]
    return "\n".join(lines)


def run_engine_fidelity(system, feedforwards=(), modes=(2, 3, 4, 6), elements=DEFAULT_ELEMENTS,
                        step=DEFAULT_STEP, f_max=100.0, full_elements=16, progress=None,
                        kinematics=("linear",)):
    """``relocate fidelity SYSTEM --engine exudyn``: the settings bare x 2 (the paper's),
    arm x each of ``modes`` and the unreduced model against the engine.

    Parameters
    ----------
    system : preset name, spec file or ManipulatorSpec. The start configuration is the
        rigid inverse kinematics of the trajectory's start (two-link arms, see
        relocate.verify.engine.start_configuration), or, with loops, the first
        feedforward's first row
    feedforwards : ``LABEL=FILE.csv`` strings (or (label, path) pairs) whose inputs drive
        both models (tree systems only: the responses of a spec with loops are not run)
    modes : shape functions per part of the ``arm`` rows
    elements, step : the engine's elements per elastic part and time step (s)
    f_max : frequencies compared up to this (Hz)
    full_elements : element count of the unreduced model's row
    progress : optional callable(str)
    kinematics : deformation kinematics of the project's model, a row each per setting
        (``linear``, ``quadratic``)

    Returns
    -------
    dict of engine_fidelity, plus ``system``
    """
    from ..systems import resolve
    from .engine import start_configuration
    from .feedforward import read_feedforward

    spec = resolve(system)
    ffs = []
    for item in feedforwards:
        label, path = item if isinstance(item, tuple) else (
            item.split("=", 1) if "=" in item else (str(item), item))
        ffs.append((label, read_feedforward(path, spec)))
    if ffs and spec.loops:
        q0 = ffs[0][1].q[0]
    else:
        q0 = start_configuration(spec)
    reductions = [("bare", 2)] + [("arm", int(m)) for m in modes] + [("full", None)]
    out = engine_fidelity(spec, q0, ffs, reductions, elements=elements, step=step,
                          f_max=f_max, full_elements=full_elements, progress=progress,
                          kinematics=tuple(kinematics))
    out["system"] = spec.name
    return out
