"""Named formulations: the seed paper's configurations as factories.

A formulation is a frozen dataclass composed of objects
(:class:`ipp_opt.planning.planner.Formulation` or
:class:`ipp_opt.planning.coverage.Lawnmower`); names live only here and in the
CLI.  ``<objective>-<optimiser>`` with objective in {information,
classification, time-varying} and optimiser in {none, local, global}, the
information and time-varying ones with local or global CMA-ES also with the rollout
acceptance rule (``-rollout``; see :mod:`ipp_opt.planning.acceptance`; ``HoldOut`` is
a part, not a name), ``<objective>-global-refined`` (CMA-ES then
gradient refinement on a smooth surrogate, :mod:`ipp_opt.planning.refine`),
``<name>-nlp`` for the greedy, global and global-rollout information and time-varying
names (the flown plans and the evaluator timed by the segment-timing NLP,
:class:`~ipp_opt.planning.flyable.NLPTiming`), ``<objective>-global-safe-nlp`` (the
optimised plan flown only when a paired test on its rollout value says it beats greedy's),
``<objective>-<local|global>-trust-nlp`` (CMA-ES within 2 m of the greedy plan, a
trust region, with a quarter of the evaluations), ``<objective>-<local|global>-dominant-nlp``
(the same, the optimised plan flown only when its rollout curve of entropy reduction, the
mission's metric, dominates greedy's: ``Rollout(continuation="plans", dominance=True,
value=Information())``; ``-dominant-safe-nlp`` asks it at 95 % over 4 draws;
``-dominant-every-nlp`` also tries plans 1/2 and 1/4 of the way from greedy's and checks
the curves after every image, ``Rollout(..., shrink=(0.5, 0.25), checks="every-image")``),
``<objective>-lattice-nlp`` (CMA-ES over sequences of lattice points,
:class:`~ipp_opt.planning.lattice.LatticeDecoder`), plus ``lawnmower``.  Register your own
with :func:`register`.

>>> import dataclasses, formulations
>>> from ipp_opt.planning.objectives import Classification
>>> f = dataclasses.replace(formulations.get("information-global"), objective=Classification())
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from ipp_opt.planning.acceptance import ReplanDraws, Rollout
from ipp_opt.planning.cmaes import CMAES
from ipp_opt.planning.coverage import Lawnmower
from ipp_opt.planning.flyable import NLPTiming
from ipp_opt.planning.objectives import Classification, Information, TimeVarying
from ipp_opt.planning.planner import Formulation
from ipp_opt.planning.refine import SurrogateRefinement

OBJECTIVES = {
    "information": (Information, "entropy reduction per second (seed Eq. 3)"),
    "classification": (Classification, "reduction of unclassified cells per second (seed Eq. 4)"),
    "time-varying": (TimeVarying, "classification with probability t/B, else information"),
}
OPTIMISERS = {
    "none": (lambda: None, "greedy lattice viewpoints only"),
    "local": (lambda: CMAES(scope="local"), "CMA-ES on the intermediate viewpoints"),
    "global": (lambda: CMAES(scope="global"), "CMA-ES on all viewpoints"),
}

ACCEPTANCE = {
    "rollout": (Rollout, "plan chosen by total value within the budget (greedy rollout)"),
}

_REGISTRY: dict[str, tuple[Callable[[], object], str]] = {}


def register(name: str, factory: Callable[[], object], description: str) -> None:
    """Add a named formulation; ``factory()`` must return an object with
    ``name`` and ``plan(...)`` (see docs/formulations.md)."""
    if name in _REGISTRY:
        raise ValueError(f"formulation {name!r} is already registered")
    _REGISTRY[name] = (factory, description)


def _adaptive(obj: str, opt: str, acc: str | None = None) -> Callable[[], Formulation]:
    def make() -> Formulation:
        return Formulation(
            name=f"{obj}-{opt}" + (f"-{acc}" if acc else ""),
            objective=OBJECTIVES[obj][0](),
            optimiser=OPTIMISERS[opt][0](),
            acceptance=ACCEPTANCE[acc][0]() if acc else ReplanDraws(),
        )

    return make


for _obj, (_, _obj_doc) in OBJECTIVES.items():
    for _opt, (_, _opt_doc) in OPTIMISERS.items():
        register(f"{_obj}-{_opt}", _adaptive(_obj, _opt), f"{_obj_doc}; {_opt_doc}")
for _obj in ("information", "time-varying"):
    _obj_doc = OBJECTIVES[_obj][1]
    for _opt in ("local", "global"):
        for _acc, (_, _acc_doc) in ACCEPTANCE.items():
            register(
                f"{_obj}-{_opt}-{_acc}",
                _adaptive(_obj, _opt, _acc),
                f"{_obj_doc}; {OPTIMISERS[_opt][1]}; {_acc_doc}",
            )


def _variant(base: str, name: str, doc: str, **parts) -> None:
    """Register ``name``: the formulation ``base`` with ``parts`` replaced, described as
    ``base``'s description followed by ``doc``."""
    register(
        name,
        lambda: dataclasses.replace(_REGISTRY[base][0](), name=name, **parts),
        f"{_REGISTRY[base][1]}; {doc}",
    )


NLP_DOC = "segment times chosen by the timing NLP (IPOPT)"
TRUST = {"radius": 2.0, "sigma": (1.0, 1.0, 1.0), "popsize": 8, "iterations": 20}
for _obj in ("information", "time-varying"):
    _variant(
        f"{_obj}-global",
        f"{_obj}-global-refined",
        "then IPOPT on a smooth CasADi surrogate of the information gain (information "
        "replans only)",
        refine=SurrogateRefinement(),
    )
for _base in (
    "information-none",
    "information-global",
    "information-global-rollout",
    "time-varying-none",
    "time-varying-global",
    "time-varying-global-rollout",
):
    _variant(_base, f"{_base}-nlp", NLP_DOC, timing=NLPTiming())
for _obj in ("information", "time-varying"):
    _variant(
        f"{_obj}-global",
        f"{_obj}-global-safe-nlp",
        "the optimised plan flown only if its rollout value beats greedy's at 95 % (paired t "
        f"over 4 draws); {NLP_DOC}",
        acceptance=Rollout(draws=4, confidence=0.95),
        timing=NLPTiming(),
    )
    _variant(
        f"{_obj}-global",
        f"{_obj}-lattice-nlp",
        "over sequences of lattice points (global viewpoints snapped to the lattice, "
        f"intermediates on the route between them); {NLP_DOC}",
        optimiser=CMAES(scope="global", lattice=True, sigma=(10.0, 10.0, 6.0)),
        timing=NLPTiming(),
    )
    for _opt in ("local", "global"):
        _trust = f"{_obj}-{_opt}-trust-nlp"
        _variant(
            f"{_obj}-{_opt}",
            _trust,
            f"within 2 m of the greedy plan (trust region); {NLP_DOC}",
            optimiser=CMAES(scope=_opt, **TRUST),
            timing=NLPTiming(),
        )
        _variant(
            _trust,
            f"{_obj}-{_opt}-dominant-nlp",
            "the optimised plan flown only if its entropy-reduction curve to the end of the "
            "budget, with greedy plans after it, is never below the greedy plan's",
            acceptance=Rollout(continuation="plans", dominance=True, value=Information()),
        )
        _variant(
            f"{_obj}-{_opt}-dominant-nlp",
            f"{_obj}-{_opt}-dominant-every-nlp",
            "with the plans 1/2 and 1/4 of the way from greedy's as further candidates, the "
            "first that dominates flown; the curves compared after every image to the end of "
            "the budget",
            acceptance=Rollout(
                continuation="plans",
                dominance=True,
                value=Information(),
                shrink=(0.5, 0.25),
                checks="every-image",
            ),
        )
        _variant(
            _trust,
            f"{_obj}-{_opt}-dominant-safe-nlp",
            "the optimised plan flown only if its entropy-reduction curve is above greedy's at "
            "every check time at 95 % (paired t over 4 draws)",
            acceptance=Rollout(
                continuation="plans", dominance=True, draws=4, confidence=0.95, value=Information()
            ),
        )
register(
    "lawnmower",
    Lawnmower,
    "boustrophedon coverage at 8.66 m, lanes one footprint apart, finishing within B",
)


def names() -> list[str]:
    """Registered names, in registration order."""
    return list(_REGISTRY)


def describe(name: str) -> str:
    return _get(name)[1]


def get(name: str):
    """A fresh formulation object for ``name``."""
    return _get(name)[0]()


def _get(name: str):
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"unknown formulation {name!r}; choose one of: {', '.join(_REGISTRY)}"
        ) from None
