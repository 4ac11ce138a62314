"""One BLAS thread in every BLAS the planner uses, whatever the environment.

The planner's linear algebra is many small solves, where more threads only cost time and
change the order of floating-point sums. numpy's and scipy's OpenBLAS are limited with
threadpoolctl. CasADi's wheels link IPOPT and MUMPS (the segment-timing NLP) to an
OpenBLAS of their own, ``libcasadi-tp-openblas``, which threadpoolctl does not recognise
and which reads ``OPENBLAS_NUM_THREADS`` only when it loads. So a process that had not
exported ``OPENBLAS_NUM_THREADS=1`` before starting (``ipp-opt mission``, ``sweep
--jobs 1``, a script) ran MUMPS on every core, and its timing NLP answered in other last
bits than a sweep worker's (whose environment sets the variable): the same trial gave two
records. :func:`limited` sets that library's thread count too, and restores it.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
from pathlib import Path

__all__ = ["BLAS_THREADS", "casadi_blas", "limited"]

BLAS_THREADS = 1  # the planner's matrices are small: more threads only add overhead
CASADI_BLAS = "libcasadi-tp-openblas"  # the stem of CasADi's bundled OpenBLAS

_LIBRARY: list = []  # [handle or None], once resolved


def casadi_blas():
    """CasADi's bundled OpenBLAS as a ``ctypes.CDLL``, loaded with its IPOPT plugin (as
    the timing NLP would load it), or ``None`` where the wheel has none or it does not
    export ``openblas_set_num_threads`` (then IPOPT uses another BLAS, out of reach)."""
    if not _LIBRARY:
        _LIBRARY.append(_find())
    return _LIBRARY[0]


def _find():
    try:
        import casadi

        casadi.load_nlpsol("ipopt")  # loads the plugin's libraries, its BLAS among them
    except Exception:  # noqa: BLE001 - no IPOPT plugin: no bundled BLAS to limit
        return None
    mode = getattr(os, "RTLD_NOLOAD", 0)  # the copy already loaded, never a second one
    for path in sorted(Path(casadi.__file__).parent.glob(CASADI_BLAS + "*")):
        try:
            lib = ctypes.CDLL(str(path), mode=mode)
        except OSError:
            continue
        if hasattr(lib, "openblas_set_num_threads") and hasattr(lib, "openblas_get_num_threads"):
            lib.openblas_get_num_threads.restype = ctypes.c_int
            lib.openblas_set_num_threads.argtypes = [ctypes.c_int]
            return lib
    return None


@contextlib.contextmanager
def limited(threads: int = BLAS_THREADS):
    """Run the block with ``threads`` BLAS/OpenMP threads in numpy's, scipy's and
    CasADi's BLAS (threadpoolctl for the first two), restoring each on exit."""
    from threadpoolctl import threadpool_limits

    lib = casadi_blas()
    before = None if lib is None else int(lib.openblas_get_num_threads())
    if lib is not None and before != threads:
        lib.openblas_set_num_threads(int(threads))
    try:
        with threadpool_limits(limits=threads):
            yield
    finally:
        if lib is not None and before != threads:
            lib.openblas_set_num_threads(before)
