"""Building the segment-timing NLP's symbolic model: the envelope Cholesky against the
dense one it replaced, in the same process (printed figures, not a timed test).

:class:`~ipp_opt.trajectory.time_allocation.MinSnapModel` solves the closed form's
reduced system symbolically. Its matrix is assembled into a dense ``SX.zeros`` matrix,
so the solve that reads the sparsity from the matrix visits every entry, ``O(n³)``
CasADi operations in Python; the one given the assembled pattern visits the band's
envelope, ``O(n b²)``. Both give the same expressions (same instruction count,
bit-identical values: ``tests/test_time_allocation.py``). The models are built once per
segment count and thread (:func:`~ipp_opt.trajectory.time_allocation.compiled_model`),
so this is what a mission pays the first time it meets a segment count: long routed
paths around no-fly zones have 15–25 segments.

Run: ``.venv/bin/python benchmarks/bench_model_build.py [segment counts, e.g. 7,16,22]``
"""

from __future__ import annotations

import platform
import sys
import time

import casadi as ca
import numpy as np

from ipp_opt.trajectory import time_allocation as ta
from ipp_opt.trajectory.problem import Structure, hermite_hessian


def build(n_segments: int, pattern: bool) -> tuple[float, int]:
    """(seconds, instructions) of the symbolic reduced solve for ``n_segments``."""
    st = Structure(n_segments, 4, 10, "rest")
    times = ca.SX.sym("t", n_segments)
    h = [times[0]] + [0.5 * (times[j - 1] + times[j]) for j in range(1, n_segments)]
    h.append(times[n_segments - 1])
    big, _, nonzero = ta._reduced_hessian(st, times, h, hermite_hessian(10, 4), 4)
    nf = st.n_free
    rhs = ca.SX.sym("b", nf, 3)
    t0 = time.perf_counter()
    x = ta._banded_cholesky_solve(big[:nf, :nf], rhs, nonzero[:nf, :nf] if pattern else None)
    seconds = time.perf_counter() - t0
    return seconds, ca.Function("x", [times, ca.vec(rhs)], [x]).n_instructions()


def main(counts) -> None:
    print(f"python {platform.python_version()}, casadi {ca.__version__}, numpy {np.__version__}")
    print("| segments | dense (s) | envelope (s) | ratio | instructions (both) |")
    print("|---:|---:|---:|---:|---:|")
    for s in counts:
        dense, n_dense = build(s, pattern=False)
        env, n_env = build(s, pattern=True)
        same = "" if n_dense == n_env else f" (differ: {n_dense} vs {n_env})"
        print(f"| {s} | {dense:.2f} | {env:.3f} | {dense / env:.0f}× | {n_env}{same} |")


if __name__ == "__main__":
    main([int(v) for v in (sys.argv[1] if len(sys.argv) > 1 else "7,16,22").split(",")])
