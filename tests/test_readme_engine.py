"""The README's engine verification numbers, recomputed and compared with what it prints
(tests/readme_tables.py): the verification table (the project's prediction and the
independent engine's replay of S1, S3, S2-0.97 on the default model and on
``serial-paper``, P1 and P4), the PID bandwidth table and the engine fidelity tables
(``relocate fidelity serial|parallel --engine exudyn``). A file of its own beside
tests/test_readme_numbers.py, so that the two run on different workers.

Tolerances: as in tests/test_readme_numbers.py, the printed precision. The engine at the
README's settings (8 ANCF elements per elastic part, 1e-4 s steps) is converged well
below it: S3's open-loop error on serial-paper moves by 2e-5 relative from 4 to 8 to 16
elements and by 1.5e-6 with a 5e-5 s step (README); a run repeats to the bit.
"""

from __future__ import annotations

import pytest
from readme_tables import (
    assert_printed,
    assert_printed_mm,
    nearest_row_gammas,
    numbers,
    table_after,
)

from relocate.outputs import geometric_gamma

#: the kinematics of the README's verification table on every system: the feedforwards
#: were designed on the linear model (``--kinematics linear`` for the presets whose
#: default is quadratic)
KINEMATICS = "linear"


@pytest.fixture(scope="module")
def s3_gammas(s3_case):
    """Case S3's swarm optimum (100 x 50, seed 1) on the default reduction with linear
    kinematics and on the paper's model, as in ``relocate cases serial --kinematics
    linear`` and ``relocate cases serial-paper`` (conftest: once per run)."""
    return {"serial": s3_case("serial", "linear")["Gamma"],
            "serial-paper": s3_case("serial-paper")["Gamma"]}


# ------------------------------------------------------------------ engine verification
#: the rows of the README's verification table: (system, output, method); "S3" takes
#: the Gamma of the case fixtures' swarm optimum, "S2-0.97" 0.97 x the geometric Gamma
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
    """Case S2*'s output on ``system`` as the README's nearest-invertible table prints it
    (the entry family's move, to its bisection digits; pinned there by
    tests/test_nearest.py and tests/test_readme_numbers.py)."""
    from relocate.plant import make_plant

    reduction = {"serial": "arm 3 (linear)", "serial-paper": "bare 2 (paper)"}[system]
    row = next(r for r in table_after("#### S2: the nearest invertible output")
               if r["reduction"] == reduction and r["family"] == "entry")
    G = geometric_gamma(make_plant(system, kinematics=KINEMATICS).system)
    return nearest_row_gammas(G, row)[0]


@pytest.fixture(scope="module")
def verified(s3_gammas, tmp_path_factory):
    """The README's verification table's jobs (``kind: verify`` at the README's engine
    settings, 8 ANCF elements per elastic part and 1e-4 s steps), run on demand and kept:
    row -> (result, job folder)."""
    from relocate.plant import make_plant
    from relocate.tasks import run_task

    done = {}

    def run(row):
        if row not in done:
            system, output, method = VERIFY_ROWS[row]
            if output == "S3":
                output = {"gamma": s3_gammas[system]}
            elif output == "S2*":
                output = {"gamma": _s2_star_gamma(system).tolist()}
            elif output == "S2-0.97":
                output = {"gamma": (0.97 * geometric_gamma(
                    make_plant(system, kinematics=KINEMATICS).system)).tolist()}
            work = tmp_path_factory.mktemp("verify")
            done[row] = run_task({"kind": "verify", "system": system, "output": output,
                                  "method": method, "kinematics": KINEMATICS},
                                 work), work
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
    printed = next(r for r in table_after("### Verification in an independent engine")
                   if r["case"] == row)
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
                                        ("S3", "S3 (`arm` x 3, linear), with PID")])
def test_engine_pid_bandwidth_table(verified, row, label):
    """The README's bandwidth table: the engine with the joint PID at 2, 5, 10, 20 Hz
    under S3's feedforward (the 5 Hz column is the verification table's)."""
    from relocate.systems import resolve
    from relocate.verify.feedforward import read_feedforward
    from relocate.verify.replay import default_gains, replay

    result, work = verified(row)
    printed = next(r for r in table_after("How the PID's bandwidth matters")
                   if r["bandwidth"] == label)
    system = VERIFY_ROWS[row][0]
    spec = resolve(system, kinematics=KINEMATICS)
    ff = read_feedforward(work / "inversion.csv", spec)
    for hz in (2.0, 5.0, 10.0, 20.0):
        col = next(c for c in printed if c.startswith(f"{hz:g} Hz"))
        if hz == 5.0:
            value = result["engine_pid_m"]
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


def test_engine_fidelity_tables_of_the_serial_machine(verified):
    """``relocate fidelity serial --engine exudyn --feedforward S1=.. S3=.. S3-arm3=..``
    (S1 and S3 on serial-paper, S3 on the default model): the frequency table and the
    open-loop response table, and the smallest setting within 1 % (the default's)."""
    from relocate.verify.fidelity import run_engine_fidelity

    ffs = [(label, verified(row)[1] / "inversion.csv") for label, row in
           (("S1", "S1 on `serial-paper`"), ("S3", "S3 on `serial-paper`"),
            ("S3-arm3", "S3"))]
    result = run_engine_fidelity("serial", ffs)
    assert result["smallest_within_1pct"] == {"reduction": "arm", "modes": 3}
    _check_engine_frequency_table(result, "**The reductions against the engine**")
    printed = table_after("Open-loop response to each CSV's torques")
    responses = result["engine"]["responses"]
    rows = {(r["reduction"], r["modes"]): r for r in result["rows"]}
    columns = (("S1", "S1", "S1: distance"), ("S3", "S3", "S3: distance"),
               ("S3-arm3", "arm-3 optimum", "its distance"))
    for row in printed:
        name = row["model"].split()
        for label, col, dcol in columns:
            if name[0] == "engine":
                assert_printed(responses[label]["max_e_abs_m"], numbers(row[col])[0],
                               scale=1e3, what=f"engine {label}")
                continue
            r = rows[(name[0], int(name[1]))]["responses"][label]
            assert r["status"] == "ok"
            mm, pct = numbers(row[dcol])
            assert_printed(r["max_e_abs_m"], numbers(row[col])[0], scale=1e3,
                           what=f"{name} {label}")
            assert_printed(r["max_diff_m"], mm, scale=1e3, what=f"{name} {label} distance")
            assert_printed(r["rel_diff"], pct, scale=100, what=f"{name} {label} distance %")


def test_engine_fidelity_table_of_the_parallel_machine(verified):
    """``relocate fidelity parallel --engine exudyn --modes 3 6 --feedforward P1=p1.csv``:
    the closed loop's frequencies at P1's start, every setting against the engine."""
    from relocate.verify.fidelity import run_engine_fidelity

    result = run_engine_fidelity("parallel", [("P1", verified("P1")[1] / "inversion.csv")],
                                 modes=(3, 6))
    _check_engine_frequency_table(result, "The parallel machine (`relocate fidelity parallel")


def test_second_order_kinematics_gap_table(verified):
    """Issue 14 B's table: S1's and S3's torques (the default model's CSVs of the
    verification table) drive the engine and the project's model open loop, on `arm` x 3
    and `bare` x 2 with linear and quadratic kinematics; every cell at its printed
    precision, and the issue's goals (S1 <= 3 mm, an optimum <= 0.15 mm) on the default
    reduction, where the linear model misses them (16.3 and 0.72 mm measured)."""
    from relocate.systems import resolve
    from relocate.verify.engine import start_configuration
    from relocate.verify.feedforward import read_feedforward
    from relocate.verify.fidelity import engine_fidelity

    spec = resolve("serial", kinematics="linear")
    ffs = [(label, read_feedforward(verified(label)[1] / "inversion.csv", spec))
           for label in ("S1", "S3")]
    out = engine_fidelity(spec, start_configuration(spec), ffs, [("arm", 3), ("bare", 2)],
                          kinematics=("linear", "quadratic"))
    names = {("arm", "linear"): "`arm` x 3 (default), linear",
             ("arm", "quadratic"): "`arm` x 3 (default), quadratic",
             ("bare", "linear"): "`bare` x 2 (paper's modes), linear",
             ("bare", "quadratic"): "`bare` x 2 (paper's modes), quadratic"}
    table = {r["model"]: r for r in table_after("#### Second-order deformation kinematics")}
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
