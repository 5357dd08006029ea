"""Thread budget of a simulator process: numba's element loops get the cores asked for, BLAS one thread.

numba's element loops run one parallel region per call, and a region ends
when its slowest thread does: on cores shared with other busy processes (the
demo's five nodes on two cores, an unrelated job) each region waits for a
descheduled thread, and two threads ran slower than one. ``fem_sim`` takes
a ``threads`` parameter (default 1); the headless CLIs use every core.

SuperLU's triangular solves call BLAS on small supernodes; multi-threaded
OpenBLAS gains nothing there, and its worker threads keep spinning after each
call, taking a core from the numba loops that follow. Measured on the 9k-node
mesh (2 cores): 14.6 steps/s with one BLAS thread, 11.5 with two; no
difference on the 1k-node mesh (BENCHMARKS.md). The hyper-reduced plant's
dense products (V q with V of 19338 x 30 on the quadratic mesh) took 11.7 ms
with two OpenBLAS threads in a simulator process on the two busy cores, 0.15 ms
with one (BENCHMARKS.md, session 20). Called by the simulator's
executables (fem_sim, sim_snapshots, sim_bench) and by `plant_runs.branches`,
whose process only runs simulators, not by the library: a process that embeds
the simulator keeps its own thread settings.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits

_limits = None


def single_threaded_blas() -> None:
    """Limit BLAS to one thread for the rest of this process: numpy's and scipy's (each wheel bundles its
    own OpenBLAS), loaded here first, since a limit reaches only the libraries loaded when it is set."""
    global _limits
    if _limits is None:
        import numpy  # noqa: F401
        import scipy.linalg  # noqa: F401
        _limits = threadpool_limits(limits=1, user_api='blas')


def element_threads(n: int) -> int:
    """Run numba's element loops on ``n`` threads (0: every core) in this process; returns the count."""
    import numba
    if not (isinstance(n, int) and n >= 0):
        raise ValueError(f'threads must be an integer >= 0 (0: every core), got {n!r}')
    count = numba.config.NUMBA_NUM_THREADS if n == 0 else min(n, numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(count)
    return count
