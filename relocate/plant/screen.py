"""A cheap failure screen for the stable inversion of a tree's output (issue 27).

The stable inversion of an output y = q_r + Gamma q_e fails for a physical reason when
the decoupling matrix H M^-1 B (Eq. (4)) turns singular along the bounded solution of the
internal dynamics (relocate.inversion.stable): its continuation in trajectory amplitude
then stalls, after many boundary value problems (10-70 s on the default model, against
3-5 s for an output that inverts at once). The bounded solution's stiff part follows the
quasi-static motion q_e,qs(t) = -A21^-1 b(t), the BVP's starting guess
(relocate.inversion.bvp.quasi_static_motion). The screen evaluates det(H M^-1 B) along
that path, one batched call on the inversion's 1 ms mesh, and calls the output singular
when the determinant changes sign relative to the rest configuration: no BVP is solved.

It is a screen, not a proof: the quasi-static path is not the bounded solution. A trial it
lets through is inverted in full, so a failure it misses costs time, never another answer;
an output it rejected that would invert would change the answer, and the tests check that
it rejects none on the families they run. (On the default model's S2* search, of its 12
trials, it rejected 5, all failing, and let one failure through: Gamma_21 +0.875 %, where
the continuation reached 98 % of the path.) It applies
to a tree without gravity (q_e = 0 at rest; with gravity the rest is the static
deflection) and to the stable method only; elsewhere it gives no verdict (None) and the
full inversion decides. The nearest-invertible search (relocate.plant.nearest) uses it for
its trials; tests/test_nearest.py compares its verdicts with the full inversions' on the
families the tests run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..inversion.bvp import quasi_static_motion
from ..inversion.equilibrium import has_gravity
from ..inversion.linearization import zero_dynamics_matrix
from ..inversion.normal_form import (
    SingularDecouplingError,
    coordinates_from_output,
    decoupling_matrix,
    inverse_model,
)
from ..inversion.stable import GRID_DT

__all__ = ["ScreenVerdict", "quasi_static_screen", "screens"]


@dataclass(frozen=True)
class ScreenVerdict:
    """The screen's verdict on one output: ``singular`` (det(H M^-1 B) changes sign along
    the quasi-static path), the first time ``t_singular`` (s) where it has, the smallest
    reciprocal condition number sigma_min/sigma_max met (``rcond_min``) and the one at
    rest (``rcond_rest``)."""

    singular: bool
    t_singular: float | None
    rcond_min: float
    rcond_rest: float

    @property
    def message(self) -> str:
        """One line for the search's trial record."""
        return (f"screened: along the quasi-static path the decoupling matrix H M^-1 B "
                f"(Eq. (4)) turns singular at t = {self.t_singular:.4g} s (det changes "
                f"sign; sigma_min/sigma_max {self.rcond_min:.2g}, {self.rcond_rest:.2g} at "
                "rest): no BVP solved")


def screens(plant, method: str) -> bool:
    """Whether the screen gives verdicts for ``plant`` and ``method``: the stable
    inversion of a tree without gravity."""
    return (method == "stable" and getattr(plant, "kind", None) == "tree"
            and not has_gravity(plant.system))


def quasi_static_screen(system, Gamma, trajectory, mesh_dt: float = GRID_DT
                        ) -> ScreenVerdict | None:
    """The screen's verdict on the output Gamma (m, f_e) along ``trajectory`` (at rest at
    both ends), on the ``mesh_dt`` mesh of the stable inversion's first solve; None when
    the quasi-static motion cannot be formed (then the full inversion decides)."""
    G = np.asarray(Gamma, float)
    T = float(trajectory.horizon)
    mesh = np.linspace(0.0, T, int(round(T / mesh_dt)) + 1)
    y, yd, ydd = trajectory(mesh)
    zero = np.zeros((mesh.size, system.n_e))
    try:
        b, *_ = inverse_model(system, G, y, yd, ydd, zero, zero, check="mask")
        A0 = zero_dynamics_matrix(system, G, y[0])
    except (SingularDecouplingError, np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(b)):
        return None
    x, _, _ = quasi_static_motion(b, A0, mesh)
    qe = x[:, : system.n_e]
    q, _ = coordinates_from_output(G, y, yd, qe, np.zeros_like(qe))
    D = decoupling_matrix(system, G, np.concatenate([q, _rest(G, y[:1])]))  # rest last
    det = np.linalg.det(D)
    s = np.linalg.svd(D, compute_uv=False)
    rcond = s[:, -1] / s[:, 0]
    crossed = np.nonzero(det[:-1] * det[-1] <= 0.0)[0]
    return ScreenVerdict(bool(crossed.size), float(mesh[crossed[0]]) if crossed.size else None,
                         float(rcond[:-1].min()), float(rcond[-1]))


def _rest(G, y0):
    """The rest configuration at the path's start (q_e = 0)."""
    q, _ = coordinates_from_output(G, y0, np.zeros_like(y0), np.zeros((1, G.shape[1])),
                                   np.zeros((1, G.shape[1])))
    return q
