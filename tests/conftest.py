"""Shared fixtures: the serial machine on the paper's model (spec and built system,
built once per session), an undamped variant and random states of the generalized
coordinates."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from relocate.systems import load_spec, preset


def random_states(system, n: int, rng: np.random.Generator, qe_scale: float = 1e-2,
                  qd_scale: float = 1.0):
    """``n`` random states ``(q, qd)`` of ``system``, each of shape (n, f).

    Joint coordinates are uniform in [-pi, pi] (revolute) and their rates of order
    ``qd_scale``; elastic coordinates of order ``qe_scale`` (mass-normalised shape
    functions: 1e-2 gives tip deflections of several cm, well beyond the working range,
    so that every nonlinear term of M(q) and k(q, qd) contributes).
    """
    q = np.empty((n, system.f))
    qd = np.empty((n, system.f))
    q[:, : system.n_r] = rng.uniform(-np.pi, np.pi, (n, system.n_r))
    q[:, system.n_r :] = qe_scale * rng.standard_normal((n, system.n_e))
    qd[:, : system.n_r] = qd_scale * rng.uniform(-2.0, 2.0, (n, system.n_r))
    qd[:, system.n_r :] = 10 * qe_scale * qd_scale * rng.standard_normal((n, system.n_e))
    return q, qd


@pytest.fixture(scope="session")
def serial_spec():
    """The serial machine on the paper's model (preset ``serial-paper``: e1 thickness
    0.9 mm, 2 bare modes per arm), on which the physics tests and the paper's Eq. (22)
    are pinned; the default preset ``serial`` differs only in its reduction."""
    return preset("serial-paper")


def once_per_run(tmp_path_factory, worker_id: str, name: str, compute):
    """``compute()`` (a JSON-able result) computed once per test run, also when
    pytest-xdist runs the session on several workers: the first worker to get here
    computes it under a file lock and leaves it as JSON in the run's shared temporary
    folder, the others read it (pytest-xdist's documented pattern; a session fixture is
    otherwise computed once per worker)."""
    import fcntl
    import json

    from relocate.report import to_jsonable

    if worker_id == "master":  # not distributed
        return json.loads(json.dumps(to_jsonable(compute())))
    root = tmp_path_factory.getbasetemp().parent
    path = root / f"{name}.json"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not path.is_file():
            path.write_text(json.dumps(to_jsonable(compute())))
        return json.loads(path.read_text())


@pytest.fixture(scope="session")
def s2_star_paper(tmp_path_factory, worker_id):
    """Case S2*'s summary on the paper's model (``serial-paper``) as ``relocate cases``
    gives it: its search's outcome (``nearest``: the families, their trials and the found
    output) from the nightly check's reference (relocate/cases/reference/
    S2*-serial-paper.json; the search, 1-2 min, is rerun and pinned by ``relocate cases
    --check``), the found output's stable inversion and simulation recomputed here, once
    per run (once_per_run), for the README's case table and the nearest-invertible
    tests."""
    from relocate.cases.check import load_reference
    from relocate.plant import make_plant

    def compute():
        nearest = {"found": None, "families": None}
        values = load_reference("S2*-serial-paper")["values"]
        nearest.update(found=values["nearest.found"], families=values["nearest.families"])
        plant = make_plant("serial-paper")
        inv = plant.invert({"gamma": nearest["found"]["value"]}, "stable")
        sim = plant.simulate(inv) if inv.ok else None
        return {"case": "S2*", **plant.summary(inv, sim), "nearest": nearest}

    return once_per_run(tmp_path_factory, worker_id, "s2_star_paper", compute)


@pytest.fixture(scope="session")
def s3_case(tmp_path_factory, worker_id):
    """``s3_case(system, kinematics=None)``: case S3's summary on ``system`` (with its
    spec's deformation kinematics, or ``kinematics``) as ``relocate cases`` gives it, with
    the swarm's optimum (100 x 50, seed 1) taken from the nightly check's reference
    (relocate/cases/reference/S3-<system>[-linear].json, pinned at full size by
    ``relocate cases --check``; the swarm at reduced size is rerun by
    tests/test_readme_numbers.py) and the inversion and the simulation recomputed here,
    once per run (once_per_run), for the case tables and the engine's verification
    table."""
    from relocate.cases import run_case
    from relocate.cases.check import load_reference

    def get(system: str, kinematics: str | None = None) -> dict:
        name = f"S3-{system}" + (f"-{kinematics}" if kinematics else "")
        gamma = load_reference(name)["values"]["Gamma"]
        return once_per_run(tmp_path_factory, worker_id,
                            f"s3_case_{system}_{kinematics or 'spec'}",
                            lambda: run_case("S3", system, kinematics=kinematics,
                                             output={"gamma": gamma}))
    return get


@pytest.fixture(scope="session")
def serial(serial_spec):
    """The built serial flexible multibody system (f = 6)."""
    return serial_spec.build()


@pytest.fixture(scope="session")
def trajectory(serial, serial_spec):
    """The serial preset's test trajectory y_d (Eq. (10) on the straight path)."""
    from relocate.kinematics import KinematicTrajectory

    return KinematicTrajectory.from_spec(serial_spec, serial)


@pytest.fixture(scope="session")
def short(trajectory):
    """The test path shortened to 5 % (1 cm), same timing and horizon."""
    from relocate.cases import scaled_path

    return scaled_path(trajectory, 0.05)


@pytest.fixture(scope="session")
def serial_dict(serial_spec):
    """The serial preset as a plain (JSON-compatible) dict, to be deep-copied and edited."""
    return serial_spec.model_dump(mode="json")


@pytest.fixture(scope="session")
def serial_undamped(serial_dict):
    """The serial preset with the material damping set to zero."""
    data = copy.deepcopy(serial_dict)
    data["material"]["damping"] = 0.0
    return load_spec(data).build()


#: A general planar tree exercising what the serial preset does not: prismatic joints
#: (ground and body-mounted), joint angle offsets, an off-axis rigid centre, a body with
#: an elastic part at its origin, three bodies, and in-plane gravity.
TREE_SPEC = {
    "name": "tree",
    "gravity": [0.0, -9.81],
    "bodies": [
        {"name": "car", "joint": {"kind": "prismatic", "at": [0.0, 0.0], "axis": 0.3},
         "parts": [{"kind": "rigid", "start": 0.0, "end": 0.1, "mass": 2.0,
                    "inertia": 1e-3}]},
        {"name": "arm", "joint": {"parent": "car", "at": 0.05, "angle": 0.4},
         "parts": [
             {"kind": "rigid", "start": 0.0, "end": 0.04, "mass": 0.2, "inertia": 1e-4},
             {"kind": "elastic", "start": 0.04, "end": 0.3, "thickness": 1e-3,
              "height": 0.03, "elements": 6},
             {"kind": "rigid", "start": 0.3, "end": 0.33, "mass": 0.1, "inertia": 1e-5,
              "centre_y": 0.01}]},
        {"name": "slider", "joint": {"kind": "prismatic", "parent": "arm", "at": 0.2,
                                     "axis": 0.7},
         "parts": [{"kind": "elastic", "start": 0.0, "end": 0.2, "thickness": 1e-3,
                    "height": 0.02, "elements": 4}]},
    ],
    "end_effector": {"body": "slider"},
}


@pytest.fixture(scope="session")
def tree_spec():
    """A deep copy of TREE_SPEC (a plain dict)."""
    return copy.deepcopy(TREE_SPEC)


@pytest.fixture(scope="session")
def tree(tree_spec):
    """The general tree system of TREE_SPEC (f = 3 + 4)."""
    return load_spec(tree_spec).build()


@pytest.fixture(params=["serial", "tree"])
def any_system(request):
    """Each test system in turn: the serial preset and the general tree."""
    return request.getfixturevalue(request.param)


@pytest.fixture(scope="session")
def make_states():
    """The random_states helper, as a fixture."""
    return random_states


@pytest.fixture
def rng():
    """A fresh seeded generator per test (deterministic, order-independent)."""
    return np.random.default_rng(20240601)


@pytest.fixture(scope="session")
def fidelity_rows():
    """``relocate fidelity serial`` as data (relocate.fidelity.fidelity_table)."""
    from relocate.fidelity import fidelity_table

    return fidelity_table("serial")



#: the test files that take longest (measured with --durations, summed per file,
#: docs/testing.md), scheduled first: pytest-xdist's ``--dist loadfile`` hands out whole
#: files in collection order, so a long file collected last would leave the other worker
#: idle at the end (longest-first scheduling); tests/test_readme_numbers.py's case tables
#: (one fixture of 700 s under load 11) lead since P2's row of the linear parallel table
#: and the engine's P1 and P4 replays moved to the nightly check
LONGEST_FIRST = ("test_readme_numbers.py", "test_parallel_cases.py", "test_robust.py",
                 "test_parallel_default.py", "test_readme_engine.py", "test_examples.py",
                 "test_api_schemathesis.py", "test_robust_weights.py", "test_nearest.py",
                 "test_readme_robust.py")


def pytest_collection_modifyitems(config, items):
    """Collect the LONGEST_FIRST files first (in that order), the rest as collected."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def pytest_configure(config):
    """Before pytest-xdist starts its workers, compile the numba kernels into numba's cache
    (``relocate compile``, one process per kernel group), so that the workers load them
    instead of each compiling every group itself (30-50 s per group and process on a
    fresh clone; a few seconds when the cache is already warm). Only in the controller of a
    distributed run; a run in one process compiles what it uses as it goes.

    The workers also get single-threaded BLAS (unless the environment says otherwise):
    with one worker per core, OpenBLAS's own threads only compete for the same cores
    (measured: the stable inversions of tests/test_nearest.py took 53 CPU-s in 29 s
    with its default threads, 26 CPU-s in 25 s with one)."""
    import os
    import subprocess
    import sys

    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")  # inherited by the workers started after this
    from relocate.commands.compile import GROUPS

    procs = [subprocess.Popen([sys.executable, "-m", "relocate.cli", "compile", group],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for group in GROUPS]
    for group, proc in zip(GROUPS, procs, strict=True):
        try:
            # generous: from an empty cache a group takes 2-10 CPU-minutes, and the groups
            # share the cores (measured 572 s for `serial` alone at load 5)
            out, _ = proc.communicate(timeout=2400)
        except subprocess.TimeoutExpired:  # the workers compile what they use themselves
            proc.kill()
            out, _ = proc.communicate()
            config.issue_config_time_warning(pytest.PytestWarning(
                f"relocate compile {group} did not end within 2400 s; the tests compile "
                "its kernels as they go"), 2)
            continue
        if proc.returncode:  # the tests that use the group will fail and say why
            config.issue_config_time_warning(pytest.PytestWarning(
                f"relocate compile {group} failed ({proc.returncode}): {out[-500:]}"), 2)
