"""The weighted end-effector output of paper Eq. (57) and the linearly combined output of
Eq. (34) for manipulators with a kinematic loop.

``WeightedOutput`` is y = R + A(theta) ([x, 0] + [0, sum_i c_i q_ei]) on one body (the
long arm of the parallel machine): w = 1 the exact end-effector point, w = 0 the rigid
output, in the model's tangent frame or the paper's secant frame through the loop joint.
On a model with second-order deformation kinematics (relocate.model.quadratic) it has
the axial term -1/2 q_e^T Q_w q_e of the same order (WeightedOutput, "Second order").
``parallel_gamma`` is the Gamma of Eq. (34) that linearizes the angle of that output, and
``LinearServoOutput`` is Eq. (34) written as a servo-constraint (Eq. (35b)). Everything
is batched over a leading axis of states.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.body import E2
from ..model.constraints import points_and_frames
from ..model.system import FlexibleMultibodySystem, MarkedPoint

__all__ = ["OutputKinematics", "WeightedOutput", "LinearServoOutput", "parallel_gamma"]


@dataclass
class OutputKinematics:
    """Output ``y`` (B, m), Jacobian ``H`` (B, m, f), velocity ``v`` = H qd and local
    acceleration ``a`` (B, m), so that y_dd = H qdd + a (Eq. (3))."""

    y: np.ndarray
    H: np.ndarray
    v: np.ndarray
    a: np.ndarray


@dataclass(frozen=True)
class WeightedOutput:
    """The weighted end-effector output of Eq. (57) on body ``body``:

        y = R + A(theta) ([x, 0] + [0, sum_i c_i q_ei]),

    with R, theta the body's frame (the model's tangent frame), ``x`` the station of the
    point (m) and the coefficients c over the body's elastic coordinates ``e_slice``.

    The coefficients come from the weights w in one of two frames of reference:

    ``tangent``
        c_i = w_i Phi_i, Phi_i the transverse value of the i-th shape function at the
        point in the model's tangent frame: Eq. (57) literally. w = 0 is the rigid output
        of the tangent frame (the direction of the arm at its joint), w = 1 the exact
        point.
    ``secant``
        the paper's frame for the long arm (Sec. 7): the secant through the joint (x = 0)
        and the station ``x_s`` (the loop joint). To first order in q_e the secant turns
        by v_s q_e / x_s (v_s the transverse shape values at x_s) and the shape values
        relative to it are Phi^s = Phi - (x / x_s) v_s, so Eq. (57) in the secant frame is
        c = (x / x_s) v_s + w Phi^s. w = 0 is the paper's rigid output (the arm's chord
        through the loop joint, to first order in q_e), w = 1 again exactly the point.

    ``weights`` is (n,), or (B, n) with one weight vector per row of a batch of states
    (for evaluating a swarm of outputs at once).

    Second order. On a QuadraticSystem (``at_point`` stores the point's foreshortening
    matrix ``Q`` = Q_x(x) of relocate.model.quadratic; ``None`` on the linear model,
    whose output is the formula above unchanged) the output gets the axial term

        y = R + A(theta) ([x - 1/2 q_e^T Q_w q_e, 0] + [0, sum_i c_i q_ei]),

    the second-order term of the point that Eq. (57) represents: the point at station x
    of an arm whose deflection relative to the frame of the weights is the weighted one,
    sum_i w_i Phi^s_i q_ei (Phi^s = Phi in the tangent frame). Relative to that frame the
    point is foreshortened by the weighted deflection's own slopes, -1/2 (w q)^T Q^s
    (w q) with Q^s(x) = int_0^x (psi - v_s / x_s)(psi - v_s / x_s)^T = Q - (Phi v_s^T +
    v_s Phi^T) / x_s + x v_s v_s^T / x_s^2 (``w q`` the elementwise product; psi the
    slopes, int_0^x psi = Phi); in the secant frame, turned by beta = v_s q_e / x_s
    (exact to second order: the loop joint's own shortening enters beta at third order),
    the point [x + a, b] of the secant frame is [x + a - beta b - x beta^2 / 2, b + x
    beta] in the tangent frame to second order. So, with W = diag(w),

        tangent: Q_w = W Q W,
        secant:  Q_w = W Q^s W + (v_s (W Phi^s)^T + (W Phi^s) v_s^T) / x_s
                       + x v_s v_s^T / x_s^2.

    Why this choice: w = 1 gives Q_w = Q in both frames, so the output is the model's
    exact end-effector (QuadraticSystem.point: its transverse displacement is linear,
    the axial one -1/2 q_e^T Q q_e). w = 0 stays the rigid output as the paper defines
    it, [s1, 0] + A(alpha) [l_long, 0]: the point at distance x on the frame's line (on
    the tangent Q_w = 0, the linear formula; on the secant Q_w = x v_s v_s^T / x_s^2, the
    cosine of the chord's rotation, which puts the point at distance x along the chord
    to second order; the linear model's chord output, its first-order form, stands at x
    (1 + beta^2 / 2)). A term merely scaled by w (w Q) would vanish at w = 0 but leave
    the secant's rigid output off the chord's length at second order, and it is the
    foreshortening of no point: the foreshortening belongs to the deflection the output
    represents, which Eq. (57) scales mode by mode by w. So every weight scales its
    mode's deflection and the term is that deflection's foreshortening, one smooth
    family in w. The zero-dynamics linearization about rest is unchanged: the term and
    its gradient vanish at q_e = 0 (tests/test_quadratic_outputs.py).
    """

    body: int
    x: float
    phi: np.ndarray
    weights: np.ndarray
    e_slice: slice
    frame: str = "tangent"
    x_s: float | None = None
    v_s: np.ndarray | None = None
    Q: np.ndarray | None = None

    @classmethod
    def at_point(cls, system, weights=0.0, name: str = "end_effector", frame: str = "tangent",
                 x_s: float | None = None) -> WeightedOutput:
        """The output of Eq. (57) for the marked point ``name`` of ``system`` with weights
        (a scalar or one per elastic coordinate of the point's body) in ``frame``
        (``tangent`` or ``secant`` through the station ``x_s`` of the same body)."""
        tree = getattr(system, "tree", system)
        mp = tree.points[name]
        body = tree.bodies[mp.body]
        S0, _ = body.shape_at(0.0)
        if S0.size and np.abs(S0).max() > 1e-12:
            raise ValueError("Eq. (57) needs the frame origin at x = 0 of the body (a frame "
                             "clamped there); this body's shape functions move x = 0")
        S, _ = body.shape_at(mp.x, mp.y)
        n = body.n_modes
        w = np.asarray(weights, float)
        w = np.broadcast_to(w, w.shape[:-1] + (n,) if w.ndim else (n,)).copy()
        v_s = None
        if frame == "secant":
            if x_s is None or not 0.0 < x_s <= body.length:
                raise ValueError(f"secant frame: give the station x_s in (0, {body.length}]")
            v_s = body.shape_at(x_s)[0][1].copy()
        elif frame != "tangent":
            raise ValueError(f"frame {frame!r}: use 'tangent' or 'secant'")
        Q = None
        if hasattr(tree, "quadratic_term"):
            if mp.y != 0.0:
                raise ValueError("the second-order term of Eq. (57) is implemented for a "
                                 "point on the body's axis (y = 0)")
            Q = tree.quadratic_term(mp)[0].copy()
        return cls(mp.body, float(mp.x), S[1].copy(), w, tree.e_slices[mp.body], frame,
                   None if x_s is None else float(x_s), v_s, Q)

    def with_weights(self, weights) -> WeightedOutput:
        """The same output with other weights ((n,), a scalar, or (B, n))."""
        w = np.asarray(weights, float)
        w = np.broadcast_to(w, w.shape[:-1] + self.phi.shape if w.ndim else
                            self.phi.shape).copy()
        return WeightedOutput(self.body, self.x, self.phi, w, self.e_slice, self.frame,
                              self.x_s, self.v_s, self.Q)

    def coefficients(self, weights=None) -> np.ndarray:
        """c (..., n) of the weights (default: this output's), batched over leading axes."""
        w = self.weights if weights is None else np.asarray(weights, float)
        if self.frame == "tangent":
            return w * self.phi
        base = (self.x / self.x_s) * self.v_s
        return base + w * (self.phi - base)

    def second_order(self, weights=None) -> np.ndarray | None:
        """Q_w (n, n), or (B, n, n) for a batch of weights, of the axial term
        -1/2 q_e^T Q_w q_e (class docstring); ``None`` on the linear model."""
        if self.Q is None:
            return None
        w = self.weights if weights is None else np.asarray(weights, float)
        W = w[..., :, None] * w[..., None, :]
        if self.frame == "tangent":
            return W * self.Q
        v, p, xs = self.v_s, self.phi, self.x_s
        ps = p - (self.x / xs) * v
        Qs = self.Q - (np.outer(p, v) + np.outer(v, p)) / xs + (self.x / xs**2) * np.outer(v, v)
        wp = w * ps
        cross = (v[:, None] * wp[..., None, :] + wp[..., :, None] * v[None, :]) / xs
        return W * Qs + cross + (self.x / xs**2) * np.outer(v, v)

    def local(self, q_e, weights=None):
        """The output point in the body's frame: axial x - 1/2 q_e^T Q_w q_e and transverse
        c q_e, each (B,), at elastic coordinates q_e (B, n) of the body."""
        q_e = np.atleast_2d(q_e)
        d = np.sum(q_e * self.coefficients(weights), axis=-1)
        Qw = self.second_order(weights)
        if Qw is None:
            return np.full_like(d, self.x), d
        Qw = np.broadcast_to(Qw, q_e.shape[:1] + Qw.shape[-2:])
        return self.x - 0.5 * np.einsum("ba,bac,bc->b", q_e, Qw, q_e), d

    @property
    def m(self) -> int:
        return 2

    @property
    def origin(self) -> MarkedPoint:
        """The frame origin of the body (x = 0, where the tangent frame is clamped)."""
        return MarkedPoint(self.body, 0.0)

    def evaluate(self, tree: FlexibleMultibodySystem, q, qd, _pre=None) -> OutputKinematics:
        """y, H, H qd and the local acceleration a (batched (B, f) states)."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        if _pre is None:
            (o,), frames = points_and_frames(tree, q, qd, [self.origin])
        else:
            o, frames = _pre
        fr = frames[self.body]
        th, w, Jth = fr.th, fr.w, fr.Jth
        c = self.coefficients()
        d = np.sum(q[:, self.e_slice] * c, axis=-1)
        dd = np.sum(qd[:, self.e_slice] * c, axis=-1)
        A = np.stack([np.stack([np.cos(th), -np.sin(th)], -1),
                      np.stack([np.sin(th), np.cos(th)], -1)], -2)
        v = np.stack([np.full_like(d, self.x), d], axis=-1)
        Av = np.einsum("bij,bj->bi", A, v)
        AEv = Av @ E2.T
        y = o.r + Av
        H = o.H + AEv[:, :, None] * Jth[:, None, :]
        H[:, :, self.e_slice] += A[:, :, 1][:, :, None] * np.atleast_2d(c)[:, None, :]
        # theta is linear in q for planar trees, so its local acceleration vanishes
        a = o.a - (w**2)[:, None] * Av + 2.0 * (w * dd)[:, None] * (A[:, :, 1] @ E2.T)
        if self.Q is not None:
            y, H, a = self._second_order(q, qd, A, Jth, w, y, H, a)
        return OutputKinematics(y, H, np.einsum("bif,bf->bi", H, qd), a)

    def _second_order(self, q, qd, A, Jth, w, y, H, a):
        """Adds the axial term -1/2 q_e^T Q_w q_e (class docstring) along the body's axis
        A e1 to y, its gradient to H (the frame angle's column and the elastic ones) and
        its velocity terms to the local acceleration: d2 = -1/2 q^T Q_w q,
        d2_dot = -(Q_w q) qd, d2_dd = -(Q_w q) qdd - qd^T Q_w qd."""
        qe, qed = q[:, self.e_slice], qd[:, self.e_slice]
        Qw = np.broadcast_to(self.second_order(), qe.shape[:1] + self.phi.shape * 2)
        Qq = np.einsum("bac,bc->ba", Qw, qe)
        d2 = -0.5 * np.sum(Qq * qe, axis=-1)
        d2d = -np.sum(Qq * qed, axis=-1)
        d2dd = -np.einsum("ba,bac,bc->b", qed, Qw, qed)
        e1 = A[:, :, 0]
        Ee1 = e1 @ E2.T
        y = y + d2[:, None] * e1
        H = H + (d2[:, None] * Ee1)[:, :, None] * Jth[:, None, :]
        H[:, :, self.e_slice] -= e1[:, :, None] * Qq[:, None, :]
        a = (a - (w**2 * d2)[:, None] * e1 + 2.0 * (w * d2d)[:, None] * Ee1
             + d2dd[:, None] * e1)
        return y, H, a


def parallel_gamma(system, weights=1.0, frame: str = "secant") -> np.ndarray:
    """Gamma (2, n_e) of the linearly combined output Eq. (34), y1 = s1,
    y2 = alpha + Gamma_2 q_e, in the minimal coordinates q_i = [s1, alpha, q_e].

    Parameters
    ----------
    system : the ConstrainedSystem of the parallel manipulator
    weights : the weights w of Eq. (57) whose angle Gamma linearizes (scalar or (n_w,));
        1 (default) is the geometric Gamma of the end-effector
    frame : frame of the weights (``secant``, the paper's, or ``tangent``)

    Returns
    -------
    Gamma : (2, n_e); row 0 (y1 = s1) is zero, row 1 is c(w) / l_long over the long arm's
    elastic coordinates (c the coefficients of Eq. (57), WeightedOutput.coefficients)
    and zero over the short arm's. For w = 1 this is Phi / l_long = v_s / x_s +
    Phi^s / l_long: the chord rotation v_s / x_s of the secant plus the end-effector's
    deflection relative to it (see the module docstring).
    """
    lp = system.loops[0]
    out = WeightedOutput.at_point(system, weights, frame=frame, x_s=lp.b.x)
    c = out.coefficients()
    if c.ndim != 1:
        raise ValueError("parallel_gamma takes one weight vector")
    tree = system.tree
    G = np.zeros((2, tree.n_e))
    cols = np.arange(tree.f)[out.e_slice] - tree.n_r
    G[1, cols] = c / out.x
    return G


@dataclass(frozen=True)
class LinearServoOutput:
    """The linearly combined output of Eq. (34) as servo-constraint h = y(q) - y_d of
    Eq. (35b): y1 = s1, y2 = alpha + Gamma_2 q_e (Gamma (2, n_e) over the tree's elastic
    coordinates; a general Gamma adds Gamma_1 q_e to y1).

    Duck interface of relocate.inversion.servo.WeightedOutput for
    ServoConstraintInversion: ``m``, ``origin``, ``weights`` (here Gamma) and
    ``evaluate``. The output is linear in q: H is constant and the local acceleration
    vanishes.
    """

    gamma: np.ndarray
    rigid: tuple = (0, 2)
    n_r: int = 4

    @property
    def m(self) -> int:
        return 2

    @property
    def weights(self) -> np.ndarray:
        return self.gamma

    @property
    def origin(self) -> MarkedPoint:
        return MarkedPoint(0, 0.0)

    def jacobian(self, f: int) -> np.ndarray:
        """H (2, f) of y = H q."""
        H = np.zeros((2, f))
        H[0, self.rigid[0]] = 1.0
        H[1, self.rigid[1]] = 1.0
        H[:, self.n_r:] = self.gamma
        return H

    def evaluate(self, tree, q, qd, _pre=None) -> OutputKinematics:
        """y, H, H qd and a = 0 at batched states (B, f)."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        H = self.jacobian(q.shape[1])
        Hb = np.broadcast_to(H, (q.shape[0],) + H.shape).copy()
        return OutputKinematics(q @ H.T, Hb, qd @ H.T, np.zeros((q.shape[0], 2)))
