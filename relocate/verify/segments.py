"""A body of a ManipulatorSpec as the engine sees it: segments, each a run of touching
rigid parts (one rigid body) or one elastic part (a chain of cable elements)."""

from __future__ import annotations

__all__ = ["Segment", "segments", "rigid_group"]


class Segment:
    """A run of parts of one body: ``kind`` ``rigid`` (``parts``) or ``elastic``
    (``part``) from ``start`` to ``end`` (m); the engine fills in its Exudyn items."""

    def __init__(self, kind, start, end):
        self.kind, self.start, self.end = kind, start, end
        self.parts = []       # rigid: the rigid parts
        self.part = None      # elastic: the elastic part
        self.node = None      # rigid: node index
        self.obj = None       # rigid: object index
        self.centre = None    # rigid: (xc, yc) in the body frame
        self.nodes = []       # elastic: node indices
        self.elements = []    # elastic: object indices
        self.le = None        # elastic: element length


def segments(body) -> list[Segment]:
    """The segments of a BodySpec along its axis: touching rigid parts merge, every
    elastic part is its own segment.

    Parameters
    ----------
    body : BodySpec

    Returns
    -------
    list of Segment, ordered along the axis
    """
    segs = []
    for p in sorted(body.parts, key=lambda p: p.start):
        if p.kind == "rigid" and segs and segs[-1].kind == "rigid":
            segs[-1].end = max(segs[-1].end, p.end)
            segs[-1].parts.append(p)
        elif p.kind == "rigid":
            s = Segment("rigid", p.start, p.end)
            s.parts = [p]
            segs.append(s)
        else:
            s = Segment("elastic", p.start, p.end)
            s.part = p
            segs.append(s)
    return segs


def rigid_group(parts):
    """Total mass (kg), centre (xc, yc) in the body frame (m) and inertia about it
    (kg m^2, parallel-axis theorem) of rigid parts; a massless group is centred.

    Parameters
    ----------
    parts : list of RigidPartSpec

    Returns
    -------
    (mass, (xc, yc), inertia)
    """
    def centre(p):
        return p.centre if p.centre is not None else 0.5 * (p.start + p.end)

    m = sum(p.mass for p in parts)
    if m > 0:
        xc = sum(p.mass * centre(p) for p in parts) / m
        yc = sum(p.mass * p.centre_y for p in parts) / m
    else:
        xc, yc = 0.5 * (parts[0].start + parts[-1].end), 0.0
    J = sum(p.inertia + p.mass * ((centre(p) - xc) ** 2 + (p.centre_y - yc) ** 2)
            for p in parts)
    return m, (xc, yc), J
