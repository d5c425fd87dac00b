"""What both verification simulations share: the end-effector error split along the
desired path (paper Sec. 4: e_ip, e_op, e_abs)."""

from __future__ import annotations

import numpy as np

__all__ = ["path_errors"]


def path_errors(r_d, r, direction):
    """Split e = r_d - r (T, 2) into the component along the unit vector ``direction``
    (e_ip), the one orthogonal to it (e_op, positive to the left of the path) and
    e_abs = |e|."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    nrm = np.array([-d[1], d[0]])
    e = np.asarray(r_d) - np.asarray(r)
    return e @ d, e @ nrm, np.linalg.norm(e, axis=1)
