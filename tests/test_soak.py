"""A small soak: every named formulation on a few seeds of uniform and clustered
fields finishes, and the soak report counts what it should."""

from __future__ import annotations

import dataclasses

import pytest

import formulations
from ipp_opt import Scenario
from ipp_opt.experiments.soak import TrialOutcome, run_soak, soak_table
from ipp_opt.field import ThomasClusters
from ipp_opt.planning.flyable import BOX_TOL_M
from ipp_opt.trajectory import DYNAMICS_TOL

BUDGET_S = 40.0  # a few replans per mission keeps the soak short


@pytest.mark.parametrize(
    "names",
    [
        pytest.param(["information-none", "information-global", "lawnmower"], id="three"),
        pytest.param(None, id="every-formulation", marks=pytest.mark.slow),
    ],
)
def test_small_soak_has_no_failures_and_no_excess(names):
    names = formulations.names() if names is None else names
    base = dataclasses.replace(Scenario(), budget_s=BUDGET_S)
    scenarios = {"uniform": base, "clustered": dataclasses.replace(base, weeds=ThomasClusters())}
    out = run_soak(scenarios, names, seeds=[1])
    assert len(out) == 2 * len(names)
    for o in out:
        assert o.error is None, (o.scenario, o.formulation, o.seed, o.error)
        assert o.speed_excess <= DYNAMICS_TOL and o.accel_excess <= DYNAMICS_TOL
        assert o.box_excess_m <= BOX_TOL_M
    table = soak_table(out)
    assert table.count("\n") == 1 + 2 * len(names)


def test_a_crashing_formulation_is_recorded_not_raised(monkeypatch):
    def broken():
        raise RuntimeError("broken on purpose")

    monkeypatch.setattr(formulations, "get", lambda name: broken())
    out = run_soak({"uniform": Scenario()}, ["information-none"], seeds=[0])
    assert out[0].error.startswith("RuntimeError: broken on purpose")
    assert "| uniform | information-none | 1 | 1 |" in soak_table(out)
    assert isinstance(out[0], TrialOutcome)
