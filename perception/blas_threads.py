"""One BLAS thread for the process: the perception's linear algebra is small, and idle BLAS workers spin.

The perception's matrix work is a frame's noise covariance (a few thousand patches of 49 pixels), a face's
normal equations (k <= 4 unknowns) and plane fits: far too small for a parallel BLAS to gain anything.
OpenBLAS (numpy's bundled BLAS) starts one worker per core for any larger product and, after it, keeps
those workers busy-waiting for the next call (its ``THREAD_TIMEOUT``, 2^28 cycles: about 0.1 s).  While
they wait they take a core from SGBM's bands and the SSD's windows: on a 2-core AMD EPYC (stop 20) the
depth stage, single-threaded, cost 58 ms of its own thread's CPU and 117 ms of the process's, the other
58 ms a BLAS worker spinning after ``noise_sigma``'s covariance product.

``single_threaded_blas()`` limits every BLAS library loaded in the process to one thread
(``threadpoolctl``); the perception calls it when it is built.  It is process-wide, as the BLAS's own
thread count is: the daemon owns its process.
"""

from __future__ import annotations

import logging
from typing import Any

from threadpoolctl import threadpool_limits

log = logging.getLogger(__name__)

_limits: Any = None


def single_threaded_blas() -> None:
    """Limit the process's BLAS libraries to one thread each (once; later calls do nothing)."""
    global _limits
    if _limits is not None:
        return
    _limits = threadpool_limits(limits=1, user_api="blas")
    log.debug("BLAS limited to one thread (it had %s)", _limits.get_original_num_threads().get("blas"))
