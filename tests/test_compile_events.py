"""``relocate compile --json``'s per-kernel record (relocate.commands.compile._KernelTimes):
numba's compile events summed per outermost compile, the signatures counted per
dispatcher; a dispatcher loaded from the cache fires no event."""

import numba
from numba.core import event

from relocate.commands.compile import _KernelTimes


def test_the_recorder_sums_outermost_compiles_and_counts_signatures():
    @numba.njit
    def inner(x):
        return x + 1

    @numba.njit
    def outer(x):
        return inner(x) * 2

    class Recorder(_KernelTimes, event.Listener):
        pass

    rec = Recorder()
    event.register("numba:compile", rec)
    try:
        assert outer(1) == 4 and outer(1.5) == 5.0  # two signatures of each
        assert outer(2) == 6  # compiled already: no event
    finally:
        event.unregister("numba:compile", rec)
    name = f"{__name__}.test_the_recorder_sums_outermost_compiles_and_counts_signatures"
    outer_name, inner_name = f"{name}.<locals>.outer", f"{name}.<locals>.inner"
    assert rec.signatures == {outer_name: 2, inner_name: 2}
    assert list(rec.seconds) == [outer_name]  # inner's compiles are inside outer's
    assert rec.seconds[outer_name] > 0 and rec.starts == []
