"""``relocate compare`` and the ``compare`` job (relocate.baselines.compare): the methods'
names, a small comparison through the job runner's task with its artifacts, and the
dashboard's methods view of it."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from relocate.baselines.compare import METHODS, ROW_KEYS, check_methods
from relocate.baselines.report import format_table, standing
from relocate.cli import main
from relocate.jobs import JobRequest, JobStatus, JobStore
from relocate.tasks import run_task, validate_request


def test_compare_refuses_an_unknown_method_listing_the_known_ones(capsys):
    with pytest.raises(ValueError, match="unknown method 'lqr'; methods: " +
                       ", ".join(METHODS)):
        check_methods(["rigid", "lqr"])
    assert main(["compare", "serial", "--methods", "rigid", "lqr"]) == 2
    err = capsys.readouterr().err
    assert "unknown method 'lqr'" in err and "rigid, zv, zvd, ei, relocation, exact, ocp" in err
    assert main(["compare", "serial", "--methods", "ocp", "--ocp-warm-dt", "-1"]) == 2
    assert "--ocp-warm-dt not negative" in capsys.readouterr().err


def test_the_job_request_knows_the_methods():
    req = JobRequest.model_validate({"kind": "compare", "system": "serial",
                                     "compare": {"methods": ["rigid", "ocp"]}})
    assert req.compare.methods == ["rigid", "ocp"] and not req.compare.engine
    with pytest.raises(ValidationError) as exc:
        JobRequest.model_validate({"kind": "compare", "compare": {"methods": ["lqr"]}})
    assert exc.value.errors()[0]["loc"][:3] == ("compare", "methods", 0)
    with pytest.raises(ValidationError, match="each method once"):
        JobRequest.model_validate({"kind": "compare", "compare": {"methods": ["zv", "zv"]}})
    with pytest.raises(ValueError, match="Gamma has shape"):
        validate_request({"kind": "compare", "system": "serial",
                          "compare": {"methods": ["relocation"],
                                      "relocation": {"gamma": [[1.0]]}}})


def test_standing_of_relocation_against_the_ocp():
    rows = [{"method": "relocation", "status": "ok", "engine_open_loop_m": 1.5e-3,
             "max_e_abs_m": 1.5e-3, "inversion_seconds": 1.0, "compute_seconds": 30.0},
            {"method": "ocp", "status": "ok", "engine_open_loop_m": 5e-6,
             "max_e_abs_m": 1e-7, "compute_seconds": 40.0}]
    s = standing(rows)
    assert s["error"] == "engine_open_loop_m"
    assert s["error_ratio"] == pytest.approx(300.0) and s["time_fraction"] == 0.025
    rows[0]["engine_open_loop_m"] = None  # no engine: the project's simulation
    assert standing(rows)["error_ratio"] == pytest.approx(15000.0)


@pytest.fixture(scope="module")
def compare_job(tmp_path_factory):
    """A compare job run by the task the runner calls, in a store's job folder."""
    store = JobStore(tmp_path_factory.mktemp("jobs") / "jobs.db")
    request = JobRequest.model_validate({"kind": "compare", "system": "serial",
                                         "compare": {"methods": ["rigid", "zv"]}})
    data = request.model_dump(mode="json")
    validate_request(data)
    info = store.submit(data, kind="compare")
    store.claim_next()
    steps = []
    result = run_task(data, store.folder(info.id), progress=steps.append)
    store.finish(info.id, JobStatus.succeeded, result)
    return store, info.id, result, steps


def test_a_compare_job_writes_every_methods_feedforward_and_the_figure(compare_job):
    from relocate.plant import make_plant
    from relocate.verify.feedforward import read_feedforward

    store, job_id, result, steps = compare_job
    folder = store.folder(job_id)
    assert [s["iteration"] for s in steps] == [1, 2] and steps[0]["iterations"] == 2
    assert result["artifacts"] == ["rigid.csv", "zv.csv", "compare.png"]
    assert (folder / "compare.png").stat().st_size > 1000
    rows = {r["method"]: r for r in result["rows"]}
    for r in rows.values():
        assert set(ROW_KEYS) <= set(r) and r["status"] == "ok"
    # S1 (the README's 124.6 mm); ZV cuts it (docs/compare.md: 26.55 mm, the same to the
    # printed digits in every run) and adds its duration
    assert rows["rigid"]["max_e_abs_m"] == pytest.approx(0.1246, abs=5e-5)
    assert rows["zv"]["max_e_abs_m"] == pytest.approx(0.02655, abs=5e-6)
    assert rows["zv"]["time_added_s"] == pytest.approx(rows["zv"]["shaper"]["times_s"][-1])
    assert rows["zv"]["time_added_s"] > 0.3
    # the CSV has the columns of relocate invert --csv and the engine's reader takes it
    plant = make_plant("serial")
    inv = plant.invert("rigid", "classical")
    header = (folder / "rigid.csv").read_text().splitlines()[0].split(",")
    assert header == list(plant.columns(inv, plant.simulate(inv)))
    ff = read_feedforward(folder / "zv.csv", plant.spec)
    assert ff.t[-1] == pytest.approx(plant.trajectory.horizon + rows["zv"]["time_added_s"],
                                     abs=1e-3)
    text = format_table(result["rows"])
    assert text.splitlines()[0].startswith("method") and "zv" in text


def test_the_dashboard_shows_the_methods_side_by_side(compare_job):
    from fastapi.testclient import TestClient

    from api.app import create_app
    from api.settings import Settings
    from api.ui import PUBLIC_PATHS

    store, job_id, result, _ = compare_job
    app = create_app(Settings(db=store.path, token="t0k", workers=0),
                     task=lambda *a, **k: None, validate=lambda request: None)
    assert "/ui/static/methods.js" in PUBLIC_PATHS
    auth = {"Authorization": "Bearer t0k"}
    with TestClient(app) as c:
        assert c.get(f"/ui/api/jobs/{job_id}/methods").status_code == 401
        v = c.get(f"/ui/api/jobs/{job_id}/methods", headers=auth).json()
        assert [r["method"] for r in v["rows"]] == ["rigid", "zv"]
        assert set(v["series"]) == {"rigid", "zv"}
        s = v["series"]["rigid"]
        assert max(s["e_abs"]) == pytest.approx(result["rows"][0]["max_e_abs_m"], rel=1e-9)
        assert c.get("/ui/static/methods.js").status_code == 200
        assert 'methods.js' in c.get("/ui").text


def test_compare_refuses_what_does_not_apply_to_a_machine_saying_why():
    """On the pose task (examples/three_link_pose.yaml) the OCP, whose cost is the
    end-effector point's distance, is refused with the reason in its row; so it is under
    gravity (examples/vertical_two_link.yaml: no unloaded rest); the shapers refuse a
    curved path (examples/two_link_arc.yaml). The other methods of such a comparison
    still run (tests/test_shaping.py shapes a joint task and the pose task's line)."""
    from pathlib import Path

    from relocate.baselines.compare import CompareOptions, run_method
    from relocate.baselines.ocp import ocp_refusal
    from relocate.plant import make_plant

    ex = Path(__file__).resolve().parents[1] / "examples"
    pose = make_plant(str(ex / "three_link_pose.yaml"))
    run = run_method(pose, "ocp", CompareOptions(methods=("ocp",)))
    assert run.row["status"] == "refused" and "orientation" in run.row["message"]
    assert run.row["max_e_abs_m"] is None and run.simulation is None
    assert "gravity" in ocp_refusal(make_plant(str(ex / "vertical_two_link.yaml")))
    assert ocp_refusal(make_plant(str(ex / "single_link.yaml"))) is None
    assert ocp_refusal(make_plant("parallel")) is None
    arc = make_plant(str(ex / "two_link_arc.yaml"))
    row = run_method(arc, "zv", CompareOptions(methods=("zv",), shaper_modes=1)).row
    assert row["status"] == "refused" and "straight-line path" in row["message"]
    assert "refused" in format_table([row])


def test_the_example_machines_rows_of_rigid_and_zv():
    """docs/compare.md's tables of the example machines (the project's simulation with
    the PID): examples/two_link.yaml, rigid computed torque 12.08 mm, ZV 8.484 mm adding
    0.246 s; examples/parallel_two_car.yaml, ZV adds 0.173 s and ZVD 0.346 s."""
    from pathlib import Path

    from relocate.baselines.compare import CompareOptions, run_method
    from relocate.baselines.shaping import design_modes, make_shaper
    from relocate.plant import make_plant

    ex = Path(__file__).resolve().parents[1] / "examples"
    plant = make_plant(str(ex / "two_link.yaml"))
    opts, ctx = CompareOptions(methods=("rigid", "zv")), {}
    rows = {m: run_method(plant, m, opts, ctx).row for m in ("rigid", "zv")}
    assert rows["rigid"]["max_e_abs_m"] == pytest.approx(12.08e-3, abs=5e-6)
    assert rows["zv"]["max_e_abs_m"] == pytest.approx(8.484e-3, abs=5e-7)
    assert rows["zv"]["time_added_s"] == pytest.approx(0.246, abs=5e-4)
    design = design_modes(make_plant(str(ex / "parallel_two_car.yaml")), 2)["design"]
    assert make_shaper("zv", design).duration == pytest.approx(0.173, abs=5e-4)
    assert make_shaper("zvd", design).duration == pytest.approx(0.346, abs=5e-4)
