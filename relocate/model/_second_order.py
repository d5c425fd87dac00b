"""The second-order term of a material point's displacement (relocate.model.quadratic),
shared by the frame recursion of relocate.model.system."""

from __future__ import annotations

import numpy as np

__all__ = ["second_order_terms"]


def second_order_terms(Q, S, qe, qed):
    """For p = p0 + S q_e - 1/2 [q_e^T Q_0 q_e, q_e^T Q_1 q_e] over a batch:

    Parameters
    ----------
    Q : (2, n, n) symmetric second-order terms
    S : (2, n) linear shape matrix
    qe, qed : (B, n) elastic coordinates and rates

    Returns
    -------
    ``dp`` (B, 2) the second-order displacement, ``P`` (B, 2, n) = d p / d q_e and
    ``pdd`` (B, 2) = (d P / dt) qd_e = -[qd_e^T Q_0 qd_e, qd_e^T Q_1 qd_e].
    """
    Qq = np.einsum("iab,Bb->Bia", Q, qe)
    dp = -0.5 * np.einsum("Bia,Ba->Bi", Qq, qe)
    pdd = -np.einsum("iab,Ba,Bb->Bi", Q, qed, qed)
    return dp, S[None] - Qq, pdd
