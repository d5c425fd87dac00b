"""``relocate cases --check``: the long reproductions (the cases' full 100 x 50 swarms,
the S2* search, the engine's replays) rerun and compared with reference values stored as
JSON in relocate/cases/reference/ (one file per entry, written by ``relocate cases
--check --write-reference``, never by hand).

An entry names what it runs (``run``: a case on a system, or a task request such as an
engine ``verify`` job, whose output may be taken from another entry's reference), the
keys of the result it pins (dotted paths into the case's summary or the task's result),
their reference values and the tolerance with the spread it was chosen from. The test
suite pins the same tables at reduced size; this check, run nightly
(examples/nightly.yaml), pins them at full size.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

__all__ = ["REFERENCE_DIR", "ENTRIES", "compare_values", "load_reference", "run_entry",
           "check", "CheckResult"]

#: where the reference files live (package data)
REFERENCE_DIR = Path(__file__).with_name("reference")

#: how close a rerun must come, and why: a seeded swarm repeats to the bit on one machine
#: and every max e_abs, Gamma entry and best f moves by at most 9.7e-9 relative when the
#: BVP tolerance and the u_d grid are halved and the simulation's rtol tightened
#: (tests/test_readme_numbers.py); 1e-4 relative leaves room for another BLAS's rounding
#: and stays below every printed digit (4 significant digits: 5e-4 at worst). S3's peak
#: input sits on a fast transient of u_d + PID and moves by 0.6 % under that refinement,
#: hence 1 % for peak inputs.
TOLERANCE = {"rel": 1e-4, "abs": 1e-12,
             "why": "seeded runs repeat to the bit; refinement moves e_abs, Gamma and f by "
                    "<= 9.7e-9 relative (tests/test_readme_numbers.py); 1e-4 is below the "
                    "printed 4 digits"}
PEAK_TOLERANCE = {"rel": 1e-2, "abs": 1e-12,
                  "why": "S3's peak T2 moves by 0.6 % under refinement (a fast transient of "
                         "u_d + PID), tests/test_readme_numbers.py"}
ENGINE_TOLERANCE = {"rel": 1e-4, "abs": 1e-12,
                    "why": "the engine at 8 ANCF elements and 1e-4 s steps repeats to the bit; "
                           "refining it moves S3's open-loop error by 2e-5 relative "
                           "(tests/test_readme_engine.py)"}

#: below a nanometre an end-effector error is the servo solver's noise (case P4, the
#: exact output): pinned as the suite pins it (tests/readme_tables.py, SOLVER_NOISE_REL)
NOISE_TOLERANCE = {"rel": 0.35, "abs": 1e-12,
                   "why": "P4's error is the servo solver's noise (2.86e-8 mm with OpenBLAS's "
                          "default threads, 3.70e-8 mm with one): 35 %, as the suite's "
                          "SOLVER_NOISE_REL (tests/readme_tables.py)"}

_CASE_KEYS = ("status", "verdict", "max_e_abs_m", "optimization.best_cost_m")
_ENGINE_KEYS = ("status", "max_e_abs_m", "engine_open_loop_m", "engine_pid_m",
                "verify.open_loop.max_e_ip_m", "verify.open_loop.max_e_op_m",
                "verify.open_loop.max_joint_deviation")

def _swarm_keys(output: str) -> dict:
    """What a swarm case pins: its row, its output (``Gamma`` or ``weights``) and its
    peak inputs (at their own tolerance)."""
    return {**dict.fromkeys(_CASE_KEYS, TOLERANCE), output: TOLERANCE,
            "peak_input": PEAK_TOLERANCE}


#: the entries: name -> what runs, what it pins (keys -> tolerance) and where it is printed
ENTRIES: dict[str, dict] = {
    "S3-serial": {
        "run": {"kind": "case", "case": "S3", "system": "serial"},
        "keys": _swarm_keys("Gamma"),
        "printed": "docs/results.md, the serial case table on the default model, row S3; "
                   "the README's command 1"},
    "S3-serial-paper": {
        "run": {"kind": "case", "case": "S3", "system": "serial-paper"},
        "keys": _swarm_keys("Gamma"),
        "printed": "docs/results.md, the serial case table on the paper's model, row S3"},
    "S2*-serial-paper": {
        "run": {"kind": "case", "case": "S2*", "system": "serial-paper"},
        "keys": {"status": TOLERANCE, "verdict": TOLERANCE, "max_e_abs_m": TOLERANCE,
                 "nearest.found": TOLERANCE, "nearest.families": TOLERANCE,
                 "nearest.requested.status": TOLERANCE,
                 "nearest.requested.lambda_reached": TOLERANCE,
                 "peak_input": PEAK_TOLERANCE},
        "printed": "docs/results.md, the serial case table on the paper's model, row S2*, "
                   "and the nearest-invertible table (its whole search)"},
    "S3-serial-linear": {
        "run": {"kind": "case", "case": "S3", "system": "serial", "kinematics": "linear"},
        "keys": _swarm_keys("Gamma"),
        "printed": "docs/results.md, the serial case table on the default reduction with "
                   "linear kinematics, row S3; docs/verification.md, the gap table"},
    "P2-parallel": {
        "run": {"kind": "case", "case": "P2", "system": "parallel"},
        "keys": _swarm_keys("weights"),
        "printed": "docs/results.md, the parallel case table on the default model, row P2"},
    # the same swarms at reduced size (10 x 5, seed 1), which the test suite reruns: the
    # code path of the full runs (swarm, criterion, inversion, simulation) in seconds
    "S3-serial-reduced": {
        "run": {"kind": "case", "case": "S3", "system": "serial",
                "swarm": {"particles": 10, "iterations": 5, "seed": 1}},
        "keys": {**dict.fromkeys(_CASE_KEYS, TOLERANCE), "Gamma": TOLERANCE},
        "printed": "(not printed: tests/test_readme_numbers.py reruns it)"},
    # (P2's without the verification simulation, which tests/test_parallel_default.py
    # runs for the printed weights)
    "P2-parallel-reduced": {
        "run": {"kind": "case", "case": "P2", "system": "parallel", "simulate": False,
                "swarm": {"particles": 10, "iterations": 5, "seed": 1}},
        "keys": {k: TOLERANCE for k in ("status", "verdict", "max_e_inverse_m",
                                        "optimization.best_cost_m", "weights")},
        "printed": "(not printed: tests/test_parallel_default.py reruns it)"},
    "engine-S3-serial": {
        "run": {"kind": "task", "request": {"kind": "verify", "system": "serial",
                                            "method": "classical"},
                "output_from": ["S3-serial", "Gamma", "gamma"]},
        "keys": dict.fromkeys(_ENGINE_KEYS, ENGINE_TOLERANCE),
        "printed": "docs/verification.md, the verification table, row S3"},
    "engine-S3-serial-paper": {
        "run": {"kind": "task", "request": {"kind": "verify", "system": "serial-paper",
                                            "method": "classical"},
                "output_from": ["S3-serial-paper", "Gamma", "gamma"]},
        "keys": dict.fromkeys(_ENGINE_KEYS, ENGINE_TOLERANCE),
        "printed": "docs/verification.md, the verification table, row S3 on serial-paper"},
}
#: the parallel machine's table on the linear kinematics (P2 with its 100 x 50 swarm);
#: the suite recomputes P1 and P3 (tests/test_parallel_cases.py)
for _case in ("P1", "P2", "P3", "P4"):
    _keys = {k: TOLERANCE for k in ("status", "verdict", "margin", "max_e_abs_m",
                                    "max_e_inverse_m", "peak_input",
                                    "max_constraint_residual")}
    if _case == "P2":
        _keys.update({"weights": TOLERANCE, "optimization.best_cost_m": TOLERANCE})
    if _case == "P4":
        _keys.update({"max_e_abs_m": NOISE_TOLERANCE, "max_e_inverse_m": NOISE_TOLERANCE,
                      "bvp.residual_ends": NOISE_TOLERANCE})
    ENTRIES[f"{_case}-parallel-linear"] = {
        "run": {"kind": "case", "case": _case, "system": "parallel", "kinematics": "linear"},
        "keys": _keys,
        "printed": "docs/results.md, the parallel case table on the linear kinematics, row "
                   f"{_case}" + ("; its weights" if _case == "P2" else "")}
del _case, _keys
#: the engine's replays of the parallel machine's P1 and P4 on the default model
for _case, _output, _method in (("P1", "rigid", "classical"), ("P4", "exact", "stable")):
    ENTRIES[f"engine-{_case}-parallel"] = {
        "run": {"kind": "task", "request": {"kind": "verify", "system": "parallel",
                                            "output": _output, "method": _method}},
        "keys": {**dict.fromkeys(_ENGINE_KEYS, ENGINE_TOLERANCE),
                 **({"max_e_abs_m": NOISE_TOLERANCE} if _case == "P4" else {})},
        "printed": f"docs/verification.md, the verification table, row {_case}"
                   + ("; the sentence on P4's replay on the quadratic model" if _case == "P4"
                      else "")}
del _case, _output, _method
#: the engine with the joint PID at other bandwidths under S3's feedforward on the
#: default model (docs/verification.md, the bandwidth table's default-model row)
for _hz in (2.0, 10.0, 20.0):
    ENTRIES[f"engine-S3-serial-pid-{_hz:g}hz"] = {
        "run": {"kind": "task", "request": {"kind": "verify", "system": "serial",
                                            "method": "classical",
                                            "verify": {"bandwidth_hz": _hz}},
                "output_from": ["S3-serial", "Gamma", "gamma"]},
        "keys": {"status": ENGINE_TOLERANCE, "engine_pid_m": ENGINE_TOLERANCE},
        "printed": "docs/verification.md, the bandwidth table, row S3 (default model), "
                   f"{_hz:g} Hz"}
del _hz


def _get(data, dotted: str):
    """``data["a"]["b"]`` for ``"a.b"`` (KeyError naming the missing key)."""
    for part in dotted.split("."):
        if not isinstance(data, dict) or part not in data:
            raise KeyError(f"no {dotted!r} in the result")
        data = data[part]
    return data


def compare_values(expected, actual, tol: dict, what: str = "") -> list[str]:
    """The mismatches of ``actual`` against ``expected`` (numbers within ``tol['abs']``
    or ``tol['rel']`` relative, element by element in lists; everything else equal), one
    message each; empty when they match."""
    if isinstance(expected, bool) or expected is None or isinstance(expected, str):
        return [] if actual == expected else [f"{what}: {actual!r}, reference {expected!r}"]
    if isinstance(expected, (int, float)):
        if isinstance(actual, bool) or not isinstance(actual, (int, float)):
            return [f"{what}: {actual!r}, reference the number {expected!r}"]
        bound = max(tol["abs"], tol["rel"] * abs(expected))
        if math.isfinite(actual) and abs(actual - expected) <= bound:
            return []
        return [f"{what}: {actual!r}, reference {expected!r} (+/- {bound:.3g}, "
                f"{tol['rel']:g} relative)"]
    if isinstance(expected, list):
        if not isinstance(actual, list) or len(actual) != len(expected):
            return [f"{what}: {actual!r}, reference {expected!r} (shape differs)"]
        out = []
        for i, (e, a) in enumerate(zip(expected, actual, strict=True)):
            out += compare_values(e, a, tol, f"{what}[{i}]")
        return out
    if isinstance(expected, dict):
        if not isinstance(actual, dict) or set(actual) != set(expected):
            return [f"{what}: {actual!r}, reference {expected!r} (keys differ)"]
        out = []
        for k in expected:
            out += compare_values(expected[k], actual[k], tol, f"{what}.{k}")
        return out
    raise TypeError(f"{what}: cannot compare a reference of type {type(expected).__name__}")


def load_reference(name: str, folder: Path | None = None) -> dict:
    """The stored reference of entry ``name`` in ``folder`` (default REFERENCE_DIR;
    FileNotFoundError saying how to write it)."""
    path = Path(folder or REFERENCE_DIR) / f"{name}.json"
    if not path.is_file():
        raise FileNotFoundError(f"no reference {path}; write it with `relocate cases --check "
                                f"--write-reference --entry {name}`")
    return json.loads(path.read_text())


def _jsonable(x):
    from ..report import to_jsonable

    return json.loads(json.dumps(to_jsonable(x)))


def run_entry(name: str, run_task: Callable | None = None, folder: Path | None = None,
              workdir: Path | None = None) -> dict:
    """Run entry ``name`` and return its pinned keys' values (JSON data). A ``task``
    entry runs through ``run_task(request, workdir)`` (relocate.tasks.run_task, passed in
    by the command: tasks sit above the cases), its output from another entry's stored
    reference."""
    entry = ENTRIES[name]
    run = entry["run"]
    if run["kind"] == "case":
        from . import run_case

        result = run_case(run["case"], run["system"], kinematics=run.get("kinematics"),
                          swarm=run.get("swarm"), simulate=run.get("simulate", True))
    else:
        if run_task is None:
            raise ValueError(f"entry {name!r} runs a task: pass run_task")
        request = dict(run["request"])
        source, key, as_key = run.get("output_from") or (None, None, None)
        if source is not None:
            request["output"] = {as_key: load_reference(source, folder)["values"][key]}
        import tempfile

        with tempfile.TemporaryDirectory(prefix="relocate-check-") as tmp:
            result = run_task(request, Path(workdir or tmp))
    result = _jsonable(result)
    return {k: _get(result, k) for k in entry["keys"]}


class CheckResult(dict):
    """``{name: {"mismatches": [...], "values": {...}, "seconds": s}}`` of a check."""

    @property
    def mismatches(self) -> list[str]:
        return [f"{n}: {m}" for n, r in self.items() for m in r["mismatches"]]


def check_values(name: str, values: dict, reference: dict) -> list[str]:
    """The mismatches of an entry's computed ``values`` against its ``reference``
    (the tolerances of ENTRIES)."""
    keys = ENTRIES[name]["keys"]
    out = []
    for k, tol in keys.items():
        if k not in reference["values"]:
            out.append(f"{k}: not in the reference (rewrite it with --write-reference)")
            continue
        out += compare_values(reference["values"][k], values.get(k), tol, k)
    return out


def check(names=None, *, write: bool = False, run_task: Callable | None = None,
          folder: Path | None = None, log: Callable[[str], None] | None = None,
          runner: Callable | None = None) -> CheckResult:
    """Run the entries ``names`` (default all, in ENTRIES' order) and compare each with its
    reference in ``folder`` (default REFERENCE_DIR); with ``write``, store what was
    computed as the new reference instead. ``runner(name)`` replaces run_entry."""
    import time

    import relocate

    folder = Path(folder or REFERENCE_DIR)
    names = list(names or ENTRIES)
    for n in names:
        if n not in ENTRIES:
            raise KeyError(f"unknown check entry {n!r}; entries: {', '.join(ENTRIES)}")
    out = CheckResult()
    for n in names:
        t0 = time.perf_counter()
        values = (runner or (lambda m: run_entry(m, run_task, folder)))(n)
        seconds = time.perf_counter() - t0
        if write:
            folder.mkdir(parents=True, exist_ok=True)
            entry = ENTRIES[n]
            data = {"entry": n, "command": f"relocate cases --check --write-reference "
                    f"--entry {n}", "run": entry["run"], "printed": entry["printed"],
                    "relocate_version": relocate.__version__, "seconds": round(seconds, 1),
                    "tolerances": entry["keys"], "values": values}
            (folder / f"{n}.json").write_text(json.dumps(data, indent=2) + "\n")
            mismatches = []
        else:
            mismatches = check_values(n, values, load_reference(n, folder))
        out[n] = {"mismatches": mismatches, "values": values, "seconds": seconds}
        if log:
            log(f"{n}: " + ("written" if write else "ok" if not mismatches
                            else f"{len(mismatches)} mismatch(es)") + f" ({seconds:.0f} s)")
    return out
