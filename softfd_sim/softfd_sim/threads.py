"""Thread budget of a simulator process: numba's element loops get the cores, BLAS gets one thread.

SuperLU's triangular solves call BLAS on small supernodes; multi-threaded
OpenBLAS gains nothing there, and its worker threads keep spinning after each
call, taking a core from the numba loops that follow. Measured on the 9k-node
mesh (2 cores): 14.6 steps/s with one BLAS thread, 11.5 with two; no
difference on the 1k-node mesh (BENCHMARKS.md). Called by the simulator's
executables (fem_sim, sim_snapshots, sim_bench), not by the library: a
process that embeds the simulator keeps its own thread settings.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits

_limits = None


def single_threaded_blas() -> None:
    """Limit BLAS to one thread for the rest of this process."""
    global _limits
    if _limits is None:
        _limits = threadpool_limits(limits=1, user_api='blas')
