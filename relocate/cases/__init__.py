"""The reference cases of the paper as data (REFERENCE.md, paper Sec. 4 and 7): each case
is a row of output and method (and approach, for a machine with loops), run on any plant
of its machine type by relocate.cases.runner.

Serial manipulator (a tree of bodies): S1 collocated output Gamma = 0, classical; S2 the
geometric Gamma of Eq. (13)-(16), stable (no bounded inverse on this model: the
continuation stalls); S2* the nearest invertible output to it, found by the program
(relocate.plant.nearest: the scale of Gamma and single entries moved by a few per cent),
stable, the stand-in for S2 (REFERENCE.md section 3); S2-0.97 0.97 x geometric, stable
(the earlier, hand-picked stand-in); S3 Gamma from the swarm within +/-20 %, classical.
Parallel manipulator (a loop): P1 rigid output w = 0, servo, classical; P2 weights from
the swarm in [-1, 1], servo, classical; P3 Eq. (34) with the geometric Gamma, coordinate
transformation, stable; P4 the exact end-effector w = 1, servo, stable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Case", "CASES", "register_case", "get_case", "cases_for", "S3_OPTIONS",
           "P2_SWARM"]

#: Swarm of case S3 (paper Sec. 4: 100 particles; bounds +/- 20 % around Eq. (22)).
S3_OPTIONS = {"particles": 100, "iterations": 50, "seed": 1}

#: Particle swarm of case P2 (relocate.relocation.swarm, its default coefficients): the
#: paper's 100 particles, 50 iterations, seed 1. Step 2 of the weights criterion runs in
#: compiled code (relocate.inversion.servo_compiled); measured with the preset
#: (benchmarks/bench_objective.py --weights-swarm): 69 s on 1 worker (CPU 66 s), best
#: f = 1.0061 mm; 2 threads gave the same result in the same time on this shared
#: 2-core machine, so 1 worker.
P2_SWARM = {"particles": 100, "iterations": 50, "seed": 1, "workers": 1}


@dataclass(frozen=True)
class Case:
    """A reference case: the ``output`` (``rigid``, ``geometric``, ``exact`` or
    ``optimized``: the swarm's best over ``parameters`` with ``swarm`` options) scaled
    by ``scale`` in its elastic part, inverted by ``method`` (``classical`` or
    ``stable``) and ``approach`` (``servo`` or ``transform`` on a machine with loops;
    None: the plant's default for the output) on a plant of kind ``machine`` (``tree``
    or ``loops``). ``path_scale`` shortens the test path to that fraction (same start and
    timing). ``nearest`` replaces the output by the nearest invertible one when it has no
    inverse by ``method`` (relocate.plant.nearest.nearest_invertible with its defaults).
    ``label`` names the output in tables, ``title`` the case, ``paper`` the paper's
    result."""

    name: str
    machine: str
    output: str
    method: str
    approach: str | None = None
    scale: float = 1.0
    parameters: str | None = None
    swarm: dict = field(default_factory=dict)
    path_scale: float = 1.0
    nearest: bool = False
    label: str = ""
    title: str = ""
    paper: str = ""

    def __post_init__(self):
        if self.machine not in ("tree", "loops"):
            raise ValueError(f"case {self.name!r}: machine must be 'tree' or 'loops'")
        if self.method not in ("classical", "stable"):
            raise ValueError(f"case {self.name!r}: method must be 'classical' or 'stable', "
                             f"not {self.method!r}")
        if self.output not in ("rigid", "geometric", "exact", "optimized"):
            raise ValueError(f"case {self.name!r}: output must be rigid, geometric, exact or "
                             f"optimized, not {self.output!r}")


#: the registered cases, in table order
CASES: dict[str, Case] = {}


def register_case(case: Case, replace: bool = False) -> Case:
    """Add a case to the registry (``relocate cases`` runs every case of the system's
    machine type); ``replace`` allows replacing one of the same name."""
    if case.name in CASES and not replace:
        raise ValueError(f"case {case.name!r} is already registered (replace=True to "
                         "override)")
    CASES[case.name] = case
    return case


def get_case(name: str) -> Case:
    """The registered case ``name`` (KeyError listing the known ones)."""
    try:
        return CASES[name]
    except KeyError:
        raise KeyError(f"unknown case {name!r}; cases: {', '.join(CASES)}") from None


def cases_for(machine: str) -> list[str]:
    """The names of the registered cases of a machine type (``tree`` or ``loops``)."""
    return [n for n, c in CASES.items() if c.machine == machine]


for _case in (
    Case("S1", "tree", "rigid", "classical", label="collocated (Gamma = 0)",
         title="collocated output y = q_r, classical inversion",
         paper="minimum phase; several cm"),
    Case("S2", "tree", "geometric", "stable", label="geometric Gamma, Eq. (13)-(16)",
         title="linearly combined output from geometry, stable inversion (BVP)",
         paper="non-minimum phase; < 0.1 mm"),
    Case("S2*", "tree", "geometric", "stable", nearest=True,
         label="nearest invertible to the geometric Gamma",
         title="the output nearest to the geometric Gamma whose bounded inverse exists along "
         "the whole path, searched by the program along the scale of Gamma and moves of "
         "single entries (relocate.plant.nearest), stable inversion",
         paper="the paper varied Gamma_21, Gamma_22 slightly; < 0.1 mm"),
    Case("S2-0.97", "tree", "geometric", "stable", scale=0.97,
         label="0.97 x geometric Gamma",
         title="the geometric Gamma scaled by 0.97 (hand-picked; S2* is the stand-in found "
         "by the program): non-minimum phase with the same "
         "eigenvalue splitting at both ends, and an inverse model that exists along the "
         "whole path (for the geometric Gamma itself the decoupling matrix turns singular "
         "along the bounded solution), stable inversion", paper="(not in the paper)"),
    Case("S3", "tree", "optimized", "classical", parameters="gamma", swarm=S3_OPTIONS,
         label="Gamma from PSO, +/-20 % (100 particles)",
         title="optimized linearly combined output (minimum phase), classical inversion",
         paper="minimum phase; about 0.28 mm"),
    Case("P1", "loops", "rigid", "classical", "servo", label="rigid",
         title="rigid output w = 0, servo-constraints, forward integration of Eq. (54)",
         paper="about 12 mm"),
    Case("P2", "loops", "optimized", "classical", "servo", parameters="weights",
         swarm=P2_SWARM, label="optimized",
         title="weights w from the particle swarm in [-1, 1], servo-constraints, forward "
         "integration", paper="minimum phase; about 0.6 mm"),
    Case("P3", "loops", "geometric", "stable", "transform", label="geometric",
         title="Eq. (34) with the geometric Gamma, coordinate transformation, stable "
         "inversion (BVP)", paper="about 0.03 mm"),
    Case("P4", "loops", "exact", "stable", "servo", label="exact",
         title="exact end-effector w = 1, servo-constraints, stable inversion of the "
         "projected dynamics", paper="about 0.003 mm (solver tolerance)"),
):
    register_case(_case)
del _case

from .runner import (  # noqa: E402  (the runner reads the registry above)
    TABLE_KEYS,
    CaseRun,
    format_table,
    run_case,
    run_cases,
    scaled_path,
    solve_case,
)

__all__ += ["TABLE_KEYS", "CaseRun", "format_table", "run_case", "run_cases", "scaled_path",
            "solve_case"]
