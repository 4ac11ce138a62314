"""CMA-ES over viewpoints (seed Alg. 1 line 10), with pycma's ask/tell loop.

``scope="global"`` moves every viewpoint; ``scope="local"`` only the
intermediate ones (the greedy global points stay).  Determinism without
touching numpy's global generator: pycma draws its normal samples through the
``randn`` option, which we bind to the mission's ``numpy.random.Generator``
(pycma reseeds the global RNG only when ``randn`` is its default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ipp_opt.planning.parts import OptimisationProblem, OptimiserResult

SCOPES = ("local", "global")
AXES = {"xyz": np.array([True, True, True]), "xy": np.array([True, True, False])}
BOUND_INSET = 1e-6  # x0 is moved this far (relative to the box) inside the bounds


@dataclass(frozen=True)
class CMAES:
    """CMA-ES settings.

    Parameters
    ----------
    scope : "local" | "global"
    sigma : (3,) metres — initial step size per axis (x, y, z).
    axes : which coordinates move: ``"xyz"`` (default) or ``"xy"`` (the greedy
        altitudes are kept; CMA-ES moves the viewpoints horizontally only).
    popsize : population per iteration.
    iterations : maximum iterations.
    lattice : when True, every candidate is *decoded* before it is scored: each global
        viewpoint moves to its nearest lattice point and the intermediate ones to
        evenly spaced points on the route between them, so CMA-ES searches sequences of
        lattice points (the greedy plan's kind of path) jointly instead of one point
        at a time.  Needs ``scope="global"`` (the intermediates are not free).
        Identical decoded candidates are scored once.
    radius : optional trust region (m): each free coordinate stays within this distance
        of its start value (the greedy plan's), as well as inside the box; ``None``
        (default) searches the whole box.
    """

    scope: str = "global"
    sigma: tuple[float, float, float] = (3.0, 3.0, 4.0)
    popsize: int = 12
    iterations: int = 45
    axes: str = "xyz"
    lattice: bool = False
    radius: float | None = None

    def __post_init__(self):
        if self.scope not in SCOPES:
            raise ValueError(f"cmaes.scope must be one of {SCOPES}, got {self.scope!r}")
        if self.axes not in AXES:
            raise ValueError(f"cmaes.axes must be one of {tuple(AXES)}, got {self.axes!r}")
        if self.lattice and self.scope != "global":
            raise ValueError(f"cmaes.lattice=True needs cmaes.scope='global', got {self.scope!r}")
        if self.radius is not None and not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(
                f"cmaes.radius must be None or a positive number (m), got {self.radius!r}"
            )
        sigma = tuple(float(s) for s in self.sigma)
        if len(sigma) != 3 or not all(np.isfinite(s) and s > 0 for s in sigma):
            raise ValueError(f"cmaes.sigma must be 3 positive numbers (m), got {self.sigma!r}")
        object.__setattr__(self, "sigma", sigma)
        for name in ("popsize", "iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < (2 if name == "popsize" else 1):
                raise ValueError(
                    f"cmaes.{name} must be an integer >= {2 if name == 'popsize' else 1}, got {v!r}"
                )

    def free_mask(self, is_global: np.ndarray) -> np.ndarray:
        """(H,) bool: which viewpoints this scope optimises."""
        is_global = np.asarray(is_global, dtype=bool)
        return np.ones_like(is_global) if self.scope == "global" else ~is_global

    def minimise(self, problem: OptimisationProblem) -> OptimiserResult:
        """Minimise ``problem.cost((H, 3) viewpoints)`` over the ``problem.free`` rows of
        ``problem.x0`` (an :class:`~ipp_opt.planning.parts.OptimisationProblem`).

        ``problem.lower``/``upper``: (3,) box of every viewpoint (m).  ``problem.decode``:
        optional map of a sampled (H, 3) candidate to the one scored and returned (e.g.
        snapped to the lattice); each distinct decoded candidate is scored once.  The
        returned point is never worse than ``x0``: if CMA-ES finds nothing better, ``x0``
        is kept.  Randomness: ``problem.rng`` only (the replan's ``"optimiser"``
        stream).
        """
        cost, x0, rng = problem.cost, problem.x0, problem.rng
        lower, upper, decode = problem.lower, problem.upper, problem.decode
        # (H, 3) coordinates that move: the free rows, on this optimiser's axes
        free = problem.free[:, None] & AXES[self.axes][None, :]
        f0 = float(cost(x0))
        if int(free.sum()) == 0:
            return OptimiserResult(x0, f0, 1, 0, "nothing to optimise", False)
        lo, hi, start = self._box(x0, free, lower, upper)
        scorer = _Scorer(cost, x0, free, decode)
        import cma  # lazily: pycma imports scipy.stats and matplotlib.pyplot (~1 s)

        es = cma.CMAEvolutionStrategy(start, 1.0, self._options(x0, free, lo, hi, rng))
        best_x, best_f, evals = x0, f0, 1
        while not es.stop():
            zs = es.ask()
            fs = []
            for z in zs:
                f, new = scorer.score(scorer.full(z))
                fs.append(f)
                evals += new
            es.tell(zs, fs)
            i = int(np.argmin(fs))
            if fs[i] < best_f:
                best_f, best_x = fs[i], scorer.full(zs[i])
        status = ",".join(f"{k}" for k in es.stop()) or "stopped"
        return OptimiserResult(best_x, best_f, evals, int(es.countiter), status, best_f < f0)

    def _box(self, x0, free, lower, upper):
        """``(lo, hi, start)`` of the free coordinates: the box (within the trust region
        around ``x0``, if any) and the start moved just inside it."""
        lower = np.broadcast_to(np.asarray(lower, float), x0.shape)
        upper = np.broadcast_to(np.asarray(upper, float), x0.shape)
        lo, hi = lower[free], upper[free]
        if self.radius is not None:  # the trust region around the start
            lo = np.maximum(lo, np.minimum(x0[free], hi) - self.radius)
            hi = np.minimum(hi, np.maximum(x0[free], lo) + self.radius)
        inset = BOUND_INSET * (hi - lo)
        return lo, hi, np.clip(x0[free], lo + inset, hi - inset)

    def _options(self, x0, free, lo, hi, rng) -> dict:
        """pycma's options: the box, the step sizes, the budget, and ``randn`` bound to
        the optimiser's generator ``rng`` (``problem.rng``)."""
        stds = np.broadcast_to(np.asarray(self.sigma), x0.shape)[free]
        return {
            "bounds": [lo.tolist(), hi.tolist()],
            "CMA_stds": stds.tolist(),
            "popsize": int(self.popsize),
            "maxiter": int(self.iterations),
            "randn": lambda lam, n: rng.standard_normal((int(lam), int(n))),
            "seed": np.nan,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "tolfun": 1e-11,
            "tolflatfitness": 3,
        }


class _Scorer:
    """Candidates of :meth:`CMAES.minimise`: the free coordinates ``z`` put into ``x0``
    and decoded (:meth:`full`), and their cost, each distinct one computed once
    (:meth:`score`)."""

    def __init__(self, cost, x0, free, decode) -> None:
        self.cost, self.x0, self.free, self.decode = cost, x0, free, decode
        self.seen: dict[bytes, float] = {}

    def full(self, z):
        x = self.x0.copy()
        x[self.free] = np.asarray(z)
        return x if self.decode is None else self.decode(x)

    def score(self, x) -> tuple[float, bool]:
        """(cost, whether it was computed now) of a decoded candidate."""
        key = x.tobytes()
        if key in self.seen:
            return self.seen[key], False
        f = float(self.cost(x))
        f = f if np.isfinite(f) else 1e12
        self.seen[key] = f
        return f, True
