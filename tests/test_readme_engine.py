"""The engine verification numbers of docs/verification.md, recomputed and compared with
what it prints (tests/readme_tables.py): the verification table (the project's
prediction and the independent engine's replay of S1, S3, S2-0.97 and S2* on the
default model and on ``serial-paper``, P1 and P4 on the default model), the PID
bandwidth table, the engine fidelity tables (``relocate fidelity serial|parallel
--engine exudyn``) and the second-order kinematics' gap table. A file of its own beside
tests/test_readme_numbers.py, so that the two run on different workers. S3's row on the
default model and its row of the bandwidth table are compared with the references of the
nightly ``relocate cases --check`` (which reruns them at full size); the same code path
runs here for S3 on ``serial-paper``.

Tolerances: as in tests/test_readme_numbers.py, the printed precision. The engine at the
documents' settings (8 ANCF elements per elastic part, 1e-4 s steps) is converged well
below it: S3's open-loop error on serial-paper moves by 2e-5 relative from 4 to 8 to 16
elements and by 1.5e-6 with a 5e-5 s step (docs/verification.md); a run repeats to the
bit.
"""

from __future__ import annotations

import pytest
from readme_tables import (
    assert_printed,
    assert_printed_mm,
    nearest_row_gammas,
    numbers,
    reference_result,
    table_after,
)

from relocate.outputs import geometric_gamma

#: the marker of the verification table (every row on its system's own model: the
#: default model of ``serial`` and ``parallel``, the paper's of ``serial-paper``)
TABLE = "<!-- engine table, default model -->"


@pytest.fixture(scope="module")
def s3_gammas():
    """Case S3's swarm optimum (100 x 50, seed 1) on the default model, on its reduction
    with linear kinematics (the gap table's feedforward) and on the paper's model, from
    the nightly check's references (entries S3-serial, S3-serial-linear, S3-serial-paper;
    tests/test_readme_numbers.py recomputes the rows at these optima)."""
    from relocate.cases.check import load_reference

    return {(system, kinematics): load_reference(
                f"S3-{system}" + (f"-{kinematics}" if kinematics else ""))["values"]["Gamma"]
            for system, kinematics in (("serial", None), ("serial", "linear"),
                                       ("serial-paper", None))}


# ------------------------------------------------------------------ engine verification
#: the rows of the verification table: (system, output, method); "S3" takes the Gamma
#: of the case fixtures' swarm optimum, "S2-0.97" 0.97 x the geometric Gamma, "S2*" the
#: nearest invertible output of the nearest-invertible table
VERIFY_ROWS = {"S1": ("serial", "rigid", "classical"),
               "S3": ("serial", "S3", "classical"),
               "S2-0.97": ("serial", "S2-0.97", "stable"),
               "S2*": ("serial", "S2*", "stable"),
               "S1 on `serial-paper`": ("serial-paper", "rigid", "classical"),
               "S3 on `serial-paper`": ("serial-paper", "S3", "classical"),
               "S2-0.97 on `serial-paper`": ("serial-paper", "S2-0.97", "stable"),
               "S2* on `serial-paper`": ("serial-paper", "S2*", "stable"),
               "P1": ("parallel", "rigid", "classical"),
               "P4": ("parallel", "exact", "stable")}


def _s2_star_gamma(system: str):
    """Case S2*'s output on ``system`` as the nearest-invertible table prints it (the
    entry family's move, to its bisection digits; pinned there by tests/test_nearest.py
    and tests/test_readme_numbers.py)."""
    from relocate.plant import make_plant

    reduction = {"serial": "arm 3 (quadratic)", "serial-paper": "bare 2 (paper)"}[system]
    row = next(r for r in table_after("# S2: the nearest invertible output")
               if r["reduction"] == reduction and r["family"] == "entry")
    G = geometric_gamma(make_plant(system).system)
    return nearest_row_gammas(G, row)[0]


#: rows whose engine replay is pinned at full size by the nightly ``relocate cases
#: --check`` (its reference's values here): S3's on the default model, P1's and P4's
#: (the parallel machine's inversions, simulations and engine runs, 2-4 min each on a
#: loaded machine); the same code path (a verify job) runs here for every serial row
REFERENCE_ROWS = {"S3": "engine-S3-serial", "P1": "engine-P1-parallel",
                  "P4": "engine-P4-parallel"}


@pytest.fixture(scope="module")
def verified(s3_gammas, tmp_path_factory):
    """The verification table's jobs (``kind: verify`` at the documents' engine settings,
    8 ANCF elements per elastic part and 1e-4 s steps, each system on its own model),
    run on demand and kept: row -> (result, job folder)."""
    from relocate.plant import make_plant
    from relocate.tasks import run_task

    done = {}

    def run(row):
        if row not in done and row in REFERENCE_ROWS:
            done[row] = reference_result(REFERENCE_ROWS[row]), None
        if row not in done:
            system, output, method = VERIFY_ROWS[row]
            if output == "S3":
                output = {"gamma": s3_gammas[(system, None)]}
            elif output == "S2*":
                output = {"gamma": _s2_star_gamma(system).tolist()}
            elif output == "S2-0.97":
                output = {"gamma": (0.97 * geometric_gamma(make_plant(system).system)).tolist()}
            work = tmp_path_factory.mktemp("verify")
            done[row] = run_task({"kind": "verify", "system": system, "output": output,
                                  "method": method}, work), work
        return done[row]
    return run


@pytest.mark.parametrize("row", list(VERIFY_ROWS))
def test_engine_verification_table(verified, row):
    """A row of the README's verification table: the project's prediction and the
    independent engine's replay, open loop and with the joint (car) PID, and the
    largest joint deviation from the CSV's references. Refining the engine moves S3's
    open-loop figure on serial-paper by 2e-5 relative (4 -> 8 -> 16 elements, README),
    below the printed digits; a run repeats to the bit."""
    result, _ = verified(row)
    printed = next(r for r in table_after(TABLE) if r["case"] == row)
    assert result["status"] == "ok", result.get("message")
    predicted = numbers(printed["project's prediction (its simulation, PID)"])[0]
    open_loop = numbers(printed["engine, open loop: max e_abs (e_ip, e_op)"])
    assert_printed_mm(result["max_e_abs_m"], predicted, what=f"{row} predicted")
    assert_printed(result["engine_open_loop_m"], open_loop[0], scale=1e3, what=f"{row} engine")
    ol = result["verify"]["open_loop"]
    assert_printed(ol["max_e_ip_m"], open_loop[1], scale=1e3, what=f"{row} engine e_ip")
    assert_printed(ol["max_e_op_m"], open_loop[2], scale=1e3, what=f"{row} engine e_op")
    assert_printed(result["engine_pid_m"], numbers(printed["engine, with PID"])[0], scale=1e3,
                   what=f"{row} engine with PID")
    # joints in mrad; cars "s1, s2 X, Y mm; alpha, beta X, Y mrad" (the names' digits first)
    deviation = numbers(printed["engine's largest joint deviation from the CSV (open loop)"])
    deviation = [d for d in deviation if d not in ("1", "2")] if row[0] == "P" else deviation
    for v, text in zip(ol["max_joint_deviation"], deviation, strict=True):
        assert_printed(v, text, scale=1e3, what=f"{row} joint deviation")


@pytest.mark.parametrize("row, label", [("S3 on `serial-paper`", "S3 on `serial-paper`, with PID"),
                                        ("S3", "S3 (default model), with PID")])
def test_engine_pid_bandwidth_table(verified, row, label):
    """The README's bandwidth table: the engine with the joint PID at 2, 5, 10, 20 Hz
    under S3's feedforward (the 5 Hz column is the verification table's). The default
    model's row is pinned at full size by the nightly ``relocate cases --check`` (entries
    engine-S3-serial-pid-*), whose references are compared here; serial-paper's row is
    recomputed (the same replays)."""
    from relocate.systems import resolve
    from relocate.verify.feedforward import read_feedforward
    from relocate.verify.replay import default_gains, replay

    result, work = verified(row)
    printed = next(r for r in table_after("How the PID's bandwidth matters")
                   if r["bandwidth"] == label)
    spec = resolve(VERIFY_ROWS[row][0])
    ff = None if work is None else read_feedforward(work / "inversion.csv", spec)
    for hz in (2.0, 5.0, 10.0, 20.0):
        col = next(c for c in printed if c.startswith(f"{hz:g} Hz"))
        if hz == 5.0:
            value = result["engine_pid_m"]
        elif ff is None:
            value = reference_result(f"engine-S3-serial-pid-{hz:g}hz")["engine_pid_m"]
        else:
            value = replay(spec, ff, gains=default_gains(spec, ff.q[0], hz, None, None, None),
                           elements=8, step=1e-4)["max_e_abs_m"]
        assert_printed(value, numbers(printed[col])[0], scale=1e3, what=f"{label} at {hz:g} Hz")


def _check_engine_frequency_table(result, marker):
    """The README's frequency table after ``marker`` against engine_fidelity's result:
    the engine's frequencies and each setting's frequencies, errors and verdict."""
    printed = table_after(marker)
    eng = result["engine"]
    head = printed[0]
    assert head["reduction"] == "engine"
    for col, key in (("locked f (Hz)", "locked_hz"), ("free f (Hz)", "free_hz")):
        for v, text in zip(eng[key], numbers(head[col]), strict=True):
            assert_printed(v, text, what=f"engine {col}")
    rows = {(r["reduction"], r["modes"]): r for r in result["rows"]}
    assert len(printed) - 1 == len(rows)
    for row in printed[1:]:
        red = row["reduction"].split()[0]
        r = rows[(red, None if red == "full" else int(row["shape functions per part"]))]
        for col, key in (("locked f (Hz)", "locked_hz"), ("free f (Hz)", "free_hz")):
            for v, text in zip(r[key], numbers(row[col]), strict=True):
                assert_printed(v, text, what=f"{red} {r['modes']} {col}")
        for col, key in (("locked err vs engine (%)", "locked_rel_err"),
                         ("free err vs engine (%)", "free_rel_err")):
            for v, text in zip(r[key], numbers(row[col]), strict=True):
                assert_printed(100 * v, text, what=f"{red} {r['modes']} {col}")
        # max err (%) is printed to 2 significant digits
        assert_printed(100 * r["max_rel_err"], row["max err (%)"], rel=0.05,
                       what=f"{red} {r['modes']} max err")
        assert (row["within 1 %"] == "yes") == r["within_1pct"]


def test_engine_frequency_table_of_the_serial_machine():
    """``relocate fidelity serial --engine exudyn``: every reduction's locked- and
    free-joint frequencies against the engine's, and the smallest setting within 1 %
    (the default's)."""
    from relocate.verify.fidelity import run_engine_fidelity

    result = run_engine_fidelity("serial")
    assert result["smallest_within_1pct"] == {"reduction": "arm", "modes": 3}
    _check_engine_frequency_table(result, "**The reductions against the engine**")


def test_engine_fidelity_table_of_the_parallel_machine(tmp_path):
    """``relocate fidelity parallel --engine exudyn --modes 3 6 --feedforward P1=p1.csv``:
    the closed loop's frequencies at P1's start, every setting against the engine (P1's
    feedforward from its inversion, ``relocate invert parallel --output rigid``)."""
    from relocate.tasks import run_task
    from relocate.verify.fidelity import run_engine_fidelity

    run_task({"kind": "invert", "system": "parallel", "output": "rigid",
              "method": "classical"}, tmp_path)
    result = run_engine_fidelity("parallel", [("P1", tmp_path / "inversion.csv")],
                                 modes=(3, 6))
    _check_engine_frequency_table(result, "The parallel machine (`relocate fidelity parallel")


def test_second_order_kinematics_gap_table(s3_gammas, tmp_path):
    """The second-order kinematics' table: S1's and S3's torques, designed on the
    default reduction with linear kinematics (``relocate invert serial --kinematics
    linear``), drive the engine and the project's model open loop, on `arm` x 3 and
    `bare` x 2 with linear and quadratic kinematics; every cell at its printed
    precision, and the goals (S1 <= 3 mm, an optimum <= 0.15 mm) on the default
    reduction, where the linear model misses them (16.3 and 0.72 mm measured)."""
    from relocate.systems import resolve
    from relocate.tasks import run_task
    from relocate.verify.engine import start_configuration
    from relocate.verify.feedforward import read_feedforward
    from relocate.verify.fidelity import engine_fidelity

    spec = resolve("serial", kinematics="linear")
    ffs = []
    for label, output in (("S1", "rigid"), ("S3", {"gamma": s3_gammas[("serial", "linear")]})):
        work = tmp_path / label
        work.mkdir()
        run_task({"kind": "invert", "system": "serial", "kinematics": "linear",
                  "output": output, "method": "classical"}, work)
        ffs.append((label, read_feedforward(work / "inversion.csv", spec)))
    out = engine_fidelity(spec, start_configuration(spec), ffs, [("arm", 3), ("bare", 2)],
                          kinematics=("linear", "quadratic"))
    names = {("arm", "linear"): "`arm` x 3 (default), linear",
             ("arm", "quadratic"): "`arm` x 3 (default), quadratic",
             ("bare", "linear"): "`bare` x 2 (paper's modes), linear",
             ("bare", "quadratic"): "`bare` x 2 (paper's modes), quadratic"}
    table = {r["model"]: r for r in table_after("# Second-order deformation kinematics")}
    assert set(table) == {"engine", *names.values()}
    gaps = {}
    for label in ("S1", "S3"):
        assert_printed(out["engine"]["responses"][label]["max_e_abs_m"],
                       numbers(table["engine"][f"{label}: max e_abs"])[0], scale=1e3,
                       what=f"engine {label}")
        for r in out["rows"]:
            row = table[names[(r["reduction"], r["kinematics"])]]
            resp = r["responses"][label]
            assert_printed(resp["max_e_abs_m"], numbers(row[f"{label}: max e_abs"])[0],
                           scale=1e3, what=f"{row['model']} {label}")
            assert_printed(resp["max_diff_m"],
                           numbers(row[f"{label}: distance from the engine"])[0],
                           scale=1e3, what=f"{row['model']} {label} distance")
            gaps[(r["reduction"], r["kinematics"], label)] = resp["max_diff_m"]
    assert gaps[("arm", "quadratic", "S1")] <= 3e-3 < gaps[("arm", "linear", "S1")]
    assert gaps[("arm", "quadratic", "S3")] <= 0.15e-3 < gaps[("arm", "linear", "S3")]
    lin, quad = (r for r in out["rows"] if r["reduction"] == "arm")
    assert lin["locked_hz"] == pytest.approx(quad["locked_hz"], rel=1e-12)
