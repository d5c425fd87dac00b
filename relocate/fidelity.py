"""The fidelity of a modal reduction (``relocate fidelity``): the locked- and free-joint
natural frequencies of the reduced models at the start of the test trajectory against
the unreduced finite-element model of the whole manipulator (converged in the element
count), for each reduction and shape-function count (relocate.describe computes the
frequencies).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .describe import (
    build_tree,
    free_frequencies,
    locked_frequencies,
    spec_of,
    start_configuration,
)
from .systems import ManipulatorSpec

__all__ = ["reference_convergence", "fidelity_table", "fidelity_summary",
           "fidelity_markdown", "FIDELITY_TOLERANCE", "CONVERGENCE_TOLERANCE"]

#: Relative frequency error below which a reduced model counts as faithful (1 %).
FIDELITY_TOLERANCE = 1e-2
#: Largest relative change of the reference frequencies between the two finest element
#: counts for the finest to count as converged.
CONVERGENCE_TOLERANCE = 1e-4


def _spec_source(spec) -> Callable[[], ManipulatorSpec]:
    if callable(spec) and not isinstance(spec, ManipulatorSpec | dict):
        return lambda: spec_of(spec())
    base = spec_of(spec)
    return lambda: base


def _frequencies(spec: ManipulatorSpec, q_r: np.ndarray, n: int):
    system = build_tree(spec)
    q0 = np.zeros(system.f)
    q0[: system.n_r] = q_r
    return (system.n_e, locked_frequencies(system, q0, n), free_frequencies(system, q0, n))


def reference_convergence(spec="serial", elements: Sequence[int] = (16, 32, 64),
                          n_frequencies: int = 4) -> list[dict]:
    """The unreduced finite-element model (reduction ``full``: every element degree of
    freedom a coordinate) at increasing element counts per elastic part.

    Parameters
    ----------
    spec : preset name, path, dict, ManipulatorSpec or a callable returning one
    elements : element counts per elastic part, ascending; the last is the reference
    n_frequencies : how many of the lowest locked and free frequencies to compare

    Returns
    -------
    list of rows (dicts) as in fidelity_table, errors relative to the finest count. The
    finest row has ``reference`` True, ``converged`` (the change from the second finest
    count is below CONVERGENCE_TOLERANCE) and ``error_estimate``, a Richardson estimate
    of its own error (Hermite cubic elements: frequency errors O(h^4), so the finest
    error is about the second finest's change / (2^4 - 1) for a halving of h).
    """
    elements = list(elements)
    if elements != sorted(elements) or len(set(elements)) != len(elements):
        raise ValueError(f"element counts must be ascending and distinct: {elements}")
    make = _spec_source(spec)
    base = make()
    q0, _ = start_configuration(build_tree(base), base)
    q_r = q0[: len(base.bodies)]
    results = [_frequencies(base.with_options(reduction="full", elements=n), q_r,
                            n_frequencies) for n in elements]
    ref = results[-1]
    rows = [_row("full", None, n, res, ref) for n, res in zip(elements, results, strict=True)]
    rows[-1]["reference"] = True
    if len(rows) > 1:
        change = rows[-2]["max_rel_err"]
        ratio = elements[-1] / elements[-2]
        rows[-1]["converged"] = bool(change < CONVERGENCE_TOLERANCE)
        rows[-1]["error_estimate"] = change / (ratio**4 - 1.0)
    return rows


def _row(reduction, modes, elements, res, ref) -> dict:
    n_e, locked, free = res
    _, locked_ref, free_ref = ref
    k = min(len(locked), len(locked_ref))
    le = (locked[:k] / locked_ref[:k] - 1.0)
    fe = (free[:k] / free_ref[:k] - 1.0)
    max_err = float(max(np.abs(le).max(), np.abs(fe).max()))
    return {
        "reduction": reduction,
        "modes": modes,
        "elements": elements,
        "coordinates": int(n_e),
        "locked_hz": locked.tolist(),
        "free_hz": free.tolist(),
        "locked_rel_err": le.tolist(),
        "free_rel_err": fe.tolist(),
        "max_rel_err": max_err,
        "within_1pct": bool(max_err < FIDELITY_TOLERANCE),
        "reference": False,
    }


def fidelity_table(spec="serial", modes_list: Sequence[int] = (2, 3, 4, 6),
                   reductions: Sequence[str] = ("bare", "arm"),
                   reference_elements: Sequence[int] = (16, 32, 64),
                   n_frequencies: int = 4) -> list[dict]:
    """Fidelity of the modal reduction: locked- and free-joint natural frequencies at the
    trajectory's start of each reduced model against the unreduced FE model.

    Parameters
    ----------
    spec : preset name (default ``serial``), path, dict, ManipulatorSpec, or a callable
        returning a ManipulatorSpec; modes and reduction are overridden per row, the
        element count of the reduced models is the spec's own
    modes_list : shape functions per elastic part
    reductions : ``bare`` (clamped-free eigenmodes of each bare elastic part, the
        paper's choice) and/or ``arm`` (eigenmodes of the FE model of the whole arm)
    reference_elements : element counts per elastic part of the unreduced FE model,
        ascending; the finest is the reference (see reference_convergence)
    n_frequencies : number of the lowest locked and free frequencies compared

    Returns
    -------
    list of dicts, one per setting, the reference study first: ``reduction``, ``modes``
    (None for ``full``), ``elements``, ``coordinates`` (elastic coordinates n_e),
    ``locked_hz``, ``free_hz`` (the lowest n_frequencies), their relative errors
    ``locked_rel_err``, ``free_rel_err`` against the reference, ``max_rel_err`` and
    ``within_1pct`` (every compared frequency within FIDELITY_TOLERANCE), ``paper``
    (True for 2 bare modes per arm, the paper's Sec. 4 model) and ``reference``.

    Notes
    -----
    A reduced model is a Ritz approximation of the FE model with the same elements, and
    the FE model one of the finer FE model (nested Hermite spaces), so every error is
    >= 0 up to rounding: reduction only stiffens.
    """
    make = _spec_source(spec)
    base = make()
    rows = reference_convergence(make, reference_elements, n_frequencies)
    ref_row = rows[-1]
    ref = (ref_row["coordinates"], np.array(ref_row["locked_hz"]), np.array(ref_row["free_hz"]))
    q0, _ = start_configuration(build_tree(base), base)
    q_r = q0[: len(base.bodies)]
    for red in reductions:
        for m in modes_list:
            spec_m = base.with_options(modes=m, reduction=red)
            counts = [p.elements for b in spec_m.bodies for p in b.parts
                      if p.kind == "elastic"]
            el = spec_m.elements or (counts[0] if len(set(counts)) == 1 else counts)
            row = _row(red, m, el, _frequencies(spec_m, q_r, n_frequencies), ref)
            rows.append(row)
    for row in rows:
        row["paper"] = row["reduction"] == "bare" and row["modes"] == 2
    return rows


def fidelity_summary(rows: list[dict]) -> dict:
    """What the fidelity table says, in data.

    Parameters
    ----------
    rows : the output of fidelity_table

    Returns
    -------
    dict: ``reference`` (elements, converged, error_estimate), ``paper_max_rel_err``
    (2 bare modes per arm; None if not in the table), ``within_1pct`` (the settings
    ``{reduction, modes}`` whose every compared frequency is within 1 %) and
    ``smallest_within_1pct`` (per reduction, the fewest shape functions that do).
    """
    ref = next(r for r in rows if r["reference"])
    reduced = [r for r in rows if r["reduction"] != "full"]
    paper = next((r for r in reduced if r["paper"]), None)
    ok = [{"reduction": r["reduction"], "modes": r["modes"]} for r in reduced if r["within_1pct"]]
    smallest = {}
    for r in reduced:
        if r["within_1pct"] and (r["reduction"] not in smallest
                                 or r["modes"] < smallest[r["reduction"]]):
            smallest[r["reduction"]] = r["modes"]
    return {
        "reference": {"elements": ref["elements"], "converged": ref.get("converged"),
                      "error_estimate": ref.get("error_estimate")},
        "paper_max_rel_err": None if paper is None else paper["max_rel_err"],
        "within_1pct": ok,
        "smallest_within_1pct": smallest,
    }


def _fmt_hz(values) -> str:
    return ", ".join(f"{v:.2f}" for v in values)


def _fmt_err(values) -> str:
    # percent, 3 decimals; a rounded-away sign is dropped (no "-0.000")
    return ", ".join(f"{100 * v:+.3f}".replace("-0.000", "+0.000") for v in values)


def fidelity_markdown(rows: list[dict]) -> str:
    """The fidelity table (see fidelity_table) as a Markdown table with a summary.

    Parameters
    ----------
    rows : the output of fidelity_table

    Returns
    -------
    str, Markdown: one table row per setting, frequencies in Hz, errors in percent.
    """
    head = ("| reduction | shape functions per part | elements per part | elastic coords "
            "| locked f (Hz) | locked err (%) | free f (Hz) | free err (%) | max err (%) "
            "| within 1 % |")
    lines = [head, "|" + " --- |" * 10]
    for r in rows:
        label = r["reduction"] + (" (reference)" if r["reference"] else "") + (
            " (paper)" if r.get("paper") else "")
        modes = "all FE DOFs" if r["modes"] is None else str(r["modes"])
        lines.append(
            f"| {label} | {modes} | {r['elements']} | {r['coordinates']} "
            f"| {_fmt_hz(r['locked_hz'])} | {_fmt_err(r['locked_rel_err'])} "
            f"| {_fmt_hz(r['free_hz'])} | {_fmt_err(r['free_rel_err'])} "
            f"| {100 * r['max_rel_err']:.2g} | {'yes' if r['within_1pct'] else 'no'} |")
    s = fidelity_summary(rows)
    ref = s["reference"]
    lines.append("")
    conv = ("converged" if ref["converged"] else "NOT converged") if ref["converged"] is not None \
        else "convergence not checked"
    est = "" if ref["error_estimate"] is None else \
        f", estimated error {100 * ref['error_estimate']:.2g} %"
    lines.append(f"Reference: unreduced FE model with {ref['elements']} elements per elastic "
                 f"part ({conv}{est}).")
    if s["paper_max_rel_err"] is not None:
        lines.append(f"Paper's choice (2 bare modes per arm): largest error "
                     f"{100 * s['paper_max_rel_err']:.3f} % over the compared frequencies.")
    if s["within_1pct"]:
        within = ", ".join(f"{w['reduction']} x {w['modes']}" for w in s["within_1pct"])
        lines.append(f"Within 1 % in every compared frequency: {within}.")
    else:
        lines.append("No reduced setting is within 1 % in every compared frequency.")
    return "\n".join(lines)
