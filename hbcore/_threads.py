"""Layer: foundation.  Keep BLAS single-threaded inside the HB drivers.

HB Jacobians are small dense matrices (n ~ 10² – 10³).  A multi-threaded BLAS spends more on
waking and synchronising its threads than on the factorisation at that size, and on a loaded
machine the spinning threads make an LU of a 161x161 matrix 5-50x slower than one thread
(measured here).  Parallelism belongs one level up: rows of a map run in separate processes.
``threadpoolctl`` (a dependency) does the switching; the controller is created once, so the
limit costs about 2 µs per driver call.
"""

import contextlib

try:
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - threadpoolctl is a declared dependency
    ThreadpoolController = None

_controller = None


def single_threaded_blas():
    """Context manager limiting BLAS to one thread (a no-op without threadpoolctl)."""
    global _controller
    if ThreadpoolController is None:
        return contextlib.nullcontext()
    if _controller is None:
        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")
