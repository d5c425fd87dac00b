"""``relocate compile [GROUP ...]``: compile the numba kernels into numba's cache.

The compiled engines (the models' dynamics, the serial criterion's integrator loop, the
parallel machine's servo engine) are compiled on their first call and cached on disk
(``cache=True``; the folder is numba's, ``NUMBA_CACHE_DIR`` when set). On a fresh install
that first call costs 30-50 s per group and process. This command pays it once, by
running each group's engine on its preset at a small size: in a container image at build
time (Dockerfile), and before the test workers start (tests/conftest.py, one process per
group, so the workers load the kernels instead of each compiling them).
"""

from __future__ import annotations

import time

__all__ = ["GROUPS", "register", "run", "compile_group", "compile_timed"]

#: the kernel groups, each compiled by one call of ``compile_group``
GROUPS = ("serial", "quadratic", "loops")


def compile_group(name: str) -> float:
    """Compile the kernels of group ``name`` (GROUPS) by running them once; returns the
    seconds it took (below 1 s when numba's cache already holds them).

    - ``serial``: the linear tree dynamics, point positions and the serial criterion's
      compiled integrator loop (relocate.inversion.classical_compiled) on preset
      ``serial``;
    - ``loops``: the parallel machine's weights criterion (relocate.inversion.servo_compiled,
      also with its states recorded as the robust weights criterion asks) on preset
      ``parallel``, and any other loop machine's (relocate.inversion.loop_compiled) on
      examples/five_bar.yaml where the source checkout has it;
    - ``quadratic``: both on the quadratic kinematics (relocate.model._quadratic_kernels).
    """
    import numpy as np  # here, not at import: `relocate --help` stays light

    from ..plant import make_plant
    from ..relocation.criterion import evaluate_gammas

    if name not in GROUPS:
        raise ValueError(f"unknown kernel group {name!r}; choose from {', '.join(GROUPS)}")
    t0 = time.perf_counter()
    kinematics = "quadratic" if name == "quadratic" else "linear"
    if name in ("serial", "quadratic"):
        plant = make_plant("serial", kinematics=kinematics)
        system = plant.system
        z = np.zeros((2, system.f))
        system.dynamics(z, z)
        system.point_position(z)
        geometric = plant.objective()[0].geometric
        evaluate_gammas(system, plant.trajectory, 0.9 * geometric[None])
    if name in ("loops", "quadratic"):
        from ..inversion.servo_compiled import integrate_weights
        from ..relocation.weights import WeightsObjective

        objective = WeightsObjective(make_plant("parallel", kinematics=kinematics).spec)
        w = np.full((1, objective.dimensions), 0.5)
        objective.evaluate(w)
        integrate_weights(objective.inverse, w, grid_dt=0.01, rtol=1e-3, atol=1e-6,
                          max_steps=50, bound=1.0, record=True)
    if name == "loops":  # any other loop machine's kernels (relocate.inversion.loop_compiled)
        from pathlib import Path

        five_bar = Path(__file__).resolve().parents[2] / "examples" / "five_bar.yaml"
        if five_bar.exists():  # a source checkout: its example five-bar
            inv = make_plant(five_bar).family.base
            integrate_weights(inv, np.zeros((1, 4)), grid_dt=0.01, rtol=1e-3, atol=1e-6,
                              max_steps=50, bound=1.0)
    return time.perf_counter() - t0


class _KernelTimes:
    """numba's compile events (numba.core.event, "numba:compile": fired only when a
    dispatcher compiles, not when it loads from the cache) summed per kernel: the
    seconds of each outermost compile (the kernels it compiles on the way included) and
    the number of signatures each dispatcher compiled."""

    def __init__(self):
        self.starts = []
        self.seconds = {}
        self.signatures = {}

    def on_start(self, event):
        self.starts.append(time.perf_counter())

    def on_end(self, event):
        name = event.data["dispatcher"].py_func
        name = f"{name.__module__}.{name.__qualname__}"
        dt = time.perf_counter() - self.starts.pop()
        self.signatures[name] = self.signatures.get(name, 0) + 1
        if not self.starts:  # an outermost compile
            self.seconds[name] = self.seconds.get(name, 0.0) + dt


def compile_timed(name: str) -> dict:
    """``compile_group(name)`` with numba's compile events recorded: ``{"seconds": the
    group's, "kernels": {kernel: seconds of its outermost compiles}, "signatures":
    {kernel: signatures compiled}}`` (both empty when the cache held the group)."""
    from numba.core import event

    class Recorder(_KernelTimes, event.Listener):  # numba imported only here
        pass

    rec = Recorder()
    event.register("numba:compile", rec)
    try:
        seconds = compile_group(name)
    finally:
        event.unregister("numba:compile", rec)
    kernels = dict(sorted(rec.seconds.items(), key=lambda kv: -kv[1]))
    return {"seconds": seconds, "kernels": {k: round(v, 2) for k, v in kernels.items()},
            "signatures": rec.signatures}


def register(subparsers) -> None:
    """Add the ``compile`` sub-parser to ``subparsers``.

    Parameters
    ----------
    subparsers : the ``argparse`` sub-parsers action of the ``relocate`` parser
    """
    p = subparsers.add_parser(
        "compile", help="compile the numba kernels into numba's cache",
        description="Run the compiled engines once on the presets so that numba compiles "
        "and caches them (30-50 s per group on a fresh install; below 1 s when cached). "
        "Prints the seconds of each group.")
    p.add_argument("groups", metavar="GROUP", nargs="*", default=None,
                   help=f"kernel groups to compile: {', '.join(GROUPS)} (default all)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: the seconds per group, their total, per "
                   "group the seconds of each kernel compiled (numba's compile events: "
                   "the outermost compiles, what they compile on the way included) and "
                   "the signatures each compiled, and numba's cache folder")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``relocate compile``: compile each group, print one line per group.

    Parameters
    ----------
    args : the parsed arguments (``groups``, ``json``)

    Returns
    -------
    0
    """
    groups = args.groups or GROUPS
    unknown = sorted(set(groups) - set(GROUPS))
    if unknown:
        raise ValueError(f"unknown kernel group(s) {', '.join(unknown)}; choose from "
                         f"{', '.join(GROUPS)}")
    seconds, kernels, signatures = {}, {}, {}
    for name in groups:
        if args.json:
            rec = compile_timed(name)
            seconds[name], kernels[name], signatures[name] = (
                rec["seconds"], rec["kernels"], rec["signatures"])
        else:
            seconds[name] = compile_group(name)
            print(f"{name}: {seconds[name]:.1f} s", flush=True)
    if args.json:
        import json

        from numba.core.config import CACHE_DIR

        print(json.dumps({"seconds": seconds, "total_s": sum(seconds.values()),
                          "kernels": kernels, "signatures": signatures,
                          "numba_cache_dir": CACHE_DIR or None}, indent=2))
    return 0
