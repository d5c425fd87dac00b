"""Verification simulations on the project's full model (paper Sec. 4): the feedforward
u_d of an inverse model plus a PID, on a tree of bodies (``tree``: the joint PID) and on a
machine with kinematic loops (``loops``: the DAE of Eq. (25), the car PID)."""

from .common import path_errors

__all__ = ["path_errors"]
