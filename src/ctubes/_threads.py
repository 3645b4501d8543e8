"""Keep BLAS single-threaded while the solver runs, through threadpoolctl.

scipy's L-BFGS-B calls BLAS on tiny vectors between two XLA evaluations; a
multi-threaded OpenBLAS then fights XLA's threads for the cores and each
iteration costs milliseconds instead of microseconds (measured: 300 iterations
of Fig. 9 design (3) take 2.5 s instead of 0.56 s).
"""

from __future__ import annotations

import contextlib

from threadpoolctl import threadpool_limits

__all__ = ["single_threaded_blas"]


@contextlib.contextmanager
def single_threaded_blas():
    """Context in which every loaded BLAS uses one thread; the previous counts are restored after."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield
