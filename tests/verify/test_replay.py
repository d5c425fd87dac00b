"""The replay (relocate.verify.replay, relocate verify) and the comparison of the
project's model with the engine: the PID acts only on a deviation from the references,
and the two independent models agree in the small-motion limit, their gap growing with
the square of the amplitude (the geometric nonlinearity the project's model neglects)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from relocate.cli import main
from relocate.systems import resolve
from relocate.verify.engine import EngineModel, start_configuration
from relocate.verify.feedforward import Feedforward
from relocate.verify.fidelity import model_response
from relocate.verify.replay import replay

sys.path.insert(0, str(Path(__file__).parent))
from test_engine import _feedforward, _pulses  # noqa: E402


@pytest.fixture(scope="module")
def serial_start():
    spec = resolve("serial-paper")
    return spec, start_configuration(spec)


def _write_csv(path, ff, names):
    cols = {"t": ff.t, "T1": ff.u[:, 0], "T2": ff.u[:, 1]}
    for k, n in enumerate(names):
        cols[n] = ff.q[:, k]
    for k, n in enumerate(names):
        cols[f"{n}_dot"] = ff.qd[:, k]
    cols["x_d"], cols["y_d"] = ff.r_d[:, 0], ff.r_d[:, 1]
    with open(path, "w") as fh:
        fh.write(",".join(cols) + "\n")
        for row in zip(*cols.values(), strict=True):
            fh.write(",".join(f"{v:.17g}" for v in row) + "\n")


def test_pid_on_the_engines_own_motion_changes_nothing(serial_start, tmp_path):
    # references = the engine's own open-loop joint motion: every PID term sees a zero
    # error, so the end-effector must not move off the open-loop one. Measured: 3.2e-9 m
    # (5 Hz), 3.7e-9 m (20 Hz) on 1.33 mm errors; a wrong sign, time shift or offset of
    # any term gives 1e-4-1e-2 m (a zero initial spring offset gave 2e-2 m)
    spec, q0 = serial_start
    base = _feedforward(spec, q0, [1.0, 0.15], 0.5)
    run = EngineModel(spec, q0).simulate(0.5, lambda t: _pulses([t], [1.0, 0.15])[0])
    q = np.stack([np.interp(base.t, run.t, run.q_r[:, k]) for k in range(2)], 1)
    qd = np.stack([np.interp(base.t, run.t, run.qd_r[:, k]) for k in range(2)], 1)
    r = np.stack([np.interp(base.t, run.t, run.r_ee[:, k]) for k in range(2)], 1)
    # the desired path: a straight line near the motion, so that e has a scale
    r_d = r[0] + np.outer(np.linspace(0, 1, base.t.size), r[-1] - r[0])
    ff = Feedforward(base.t, base.u, ["T1", "T2"], q, qd, r_d, None, None, "self")
    csv = tmp_path / "self.csv"
    _write_csv(csv, ff, ["alpha", "beta"])
    out = tmp_path / "v.json"
    assert main(["verify", "serial-paper", "--feedforward", str(csv), "--bandwidth", "20",
                 "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["engine"] == "exudyn" and res["elements"] == 8 and res["step"] == 1e-4
    ol, pid = res["open_loop"]["max_e_abs_m"], res["pid"]["max_e_abs_m"]
    assert ol > 1e-3
    assert abs(pid - ol) < 1e-7
    assert res["pid"]["gains"]["kp"][0][0] > 0


def test_models_agree_in_the_small_motion_limit(serial_start):
    # engine against the project's arm x 6 model (frequencies within 0.003 % of the
    # engine) under smooth torque pulses scaled by k: measured largest end-effector
    # distance / travel 2.1e-4 (k = 0.03), 7.2e-4 (0.1), 2.3e-3 (0.3), 1.0e-2 (1); the
    # distance grows as k^2.0-2.2 (ratio 11.4 from k = 0.03 to 0.1, 11.1 for k^2): a
    # geometric nonlinearity (foreshortening, centrifugal stiffening), not a linear
    # modelling difference, which would scale like the travel (ratio 3.3)
    spec, q0 = serial_start
    sp = spec.with_options(reduction="arm", modes=6)
    d, rel = [], []
    for k in (0.03, 0.1):
        ff = _feedforward(spec, q0, [1.0 * k, 0.15 * k], 0.6)
        e = replay(spec, ff)
        m = model_response(sp, ff)
        assert e["status"] == "ok" and m["status"] == "ok"
        r_e = np.stack([e["series"]["x"], e["series"]["y"]], 1)
        r_m = m["r"][: len(r_e)]
        travel = np.linalg.norm(r_e - r_e[0], axis=1).max()
        d.append(np.linalg.norm(r_e - r_m, axis=1).max())
        rel.append(d[-1] / travel)
    assert rel[0] < 5e-4
    assert 8.0 < d[1] / d[0] < 15.0


def test_a_csv_of_another_system_is_refused(serial_start, tmp_path, capsys):
    # car forces for the serial arm, and a serial CSV whose path starts elsewhere
    spec, q0 = serial_start
    ff = _feedforward(spec, q0, [0.1, 0.01], 0.01)
    bad = tmp_path / "cars.csv"
    _write_csv(bad, ff, ["alpha", "beta"])
    bad.write_text(bad.read_text().replace("T1,T2", "F1,F2", 1))
    assert main(["verify", "serial-paper", "--feedforward", str(bad)]) == 2
    far = tmp_path / "far.csv"
    ff.r_d[:] = [1.0, 1.0]
    _write_csv(far, ff, ["alpha", "beta"])
    assert main(["verify", "serial-paper", "--feedforward", str(far), "--no-feedback"]) == 2
    assert "desired path's start" in capsys.readouterr().err
