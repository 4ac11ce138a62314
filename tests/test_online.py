"""The online planner: stepping it by hand is run_mission, bit for bit; observe() accepts
the documented forms of an image and refuses everything else with one clear line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import formulations
from ipp_opt import Scenario
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.online import ClassifiedImage, OnlinePlanner, mission_streams
from ipp_opt.sensor import Measurement
from ipp_opt.trajectory import BoundaryState, Trajectory

TIME_EPS = 1e-9
SHORT = dataclasses.replace(Scenario(), budget_s=36.0)


def stepping():
    """A greedy formulation that replans after two viewpoints: several replans, fast."""
    return dataclasses.replace(formulations.get("information-none"), replan_after=2)


def fly_by_hand(scenario, formulation, seed):
    """A flight loop written against the public API only: a camera of its own at
    0, 1/f, 2/f, ... feeding observe(), each step flown as planned."""
    streams = mission_streams(seed)
    truth = scenario.sample_truth(np.random.default_rng(streams["truth"]))
    noise = np.random.default_rng(streams["noise"])
    planner = OnlinePlanner(scenario, formulation, seed)
    period, budget = scenario.camera.period_s, scenario.budget_s
    start = scenario.start
    state = BoundaryState(start.position, start.velocity, start.acceleration)
    planner.observe(scenario.sensor.observe(truth, state.position, noise))
    n, t, pieces, records, maps = 1, 0.0, [], [], []
    while True:
        maps.append(planner.belief.logodds.copy())
        step = planner.plan(state, t)  # the default next-image time: n / f - t
        piece = step.trajectory
        while n * period <= t + piece.duration + TIME_EPS and n * period <= budget + TIME_EPS:
            local = min(max(n * period - t, 0.0), piece.duration)
            pose = piece(np.array([local]))[0]
            planner.observe(scenario.sensor.observe(truth, pose, noise))
            n += 1
        pieces.append(piece)
        records.append(step.record)
        t += step.execute_s
        state = step.end_state()
        if step.final:
            return Trajectory.concatenate(pieces), records, planner.belief.logodds, maps, n


def _comparable(record):
    d = record.as_dict()
    d.pop("wall_s")
    d["status"] = {k: v for k, v in d["status"].items() if not k.endswith("_ms")}
    return d


def test_stepping_the_planner_by_hand_is_run_mission_bit_for_bit():
    f = stepping()
    traj, records, logodds, maps, n_images = fly_by_hand(SHORT, f, 4)
    result = run_mission(SHORT, f, 4, replay=True)
    assert len(records) >= 3  # several replans: the test sees the hand-over of states
    assert np.array_equal(traj.coeffs, result.trajectory.coeffs)
    assert np.array_equal(traj.segment_times, result.trajectory.segment_times)
    assert np.array_equal(logodds, result.logodds)
    assert n_images == len(result.images)
    assert [_comparable(r) for r in records] == [_comparable(r) for r in result.replans]
    # the replay's maps before each replan are the hand loop's, to float32
    assert len(result.replay) == len(maps)
    for k, (trace, before) in enumerate(zip(result.replay, maps, strict=True)):
        assert trace.belief.dtype == np.float32, k
        assert np.array_equal(trace.belief, before.astype(np.float32)), k


def test_the_flown_pieces_of_the_replay_are_the_trajectory():
    result = run_mission(SHORT, stepping(), 2, replay=True)
    joined = Trajectory.concatenate([tr.piece for tr in result.replay])
    assert np.array_equal(joined.coeffs, result.trajectory.coeffs)
    for tr in result.replay:
        assert tr.lattice is not None and tr.lattice.shape[1] == 3
        assert tr.greedy is not None and tr.greedy.shape == (stepping().horizon, 3)
        assert tr.path == "greedy" and tr.optimised is None  # no optimiser
        # each flown piece starts where the replan was made from
        assert np.allclose(tr.piece(0.0), result.trajectory(tr.t), atol=1e-9)


def test_a_mission_without_replay_keeps_none():
    result = run_mission(dataclasses.replace(SHORT, budget_s=8.0), stepping(), 0)
    assert result.replay is None


# ------------------------------------------------------------------ observe()


def planner():
    return OnlinePlanner(SHORT, stepping(), 0)


POSE = np.array([25.0, 25.0, 10.0])


def test_labels_give_the_classifier_increments_and_match_simulated_images():
    p = planner()
    sensor = SHORT.sensor
    window, h = sensor.window(POSE)
    iy0, iy1, ix0, ix1 = window
    rng = np.random.default_rng(1)
    labels = rng.random((iy1 - iy0, ix1 - ix0)) < 0.3
    m = p.observe(ClassifiedImage(POSE, labels=labels))
    tp, fp = (float(v) for v in sensor.classifier.likelihoods(h))
    want = np.where(labels, np.log(tp / fp), np.log((1 - tp) / (1 - fp)))  # seed Eq. 2
    np.testing.assert_allclose(m.logodds, want, rtol=1e-12)
    assert np.array_equal(p.belief.logodds[iy0:iy1, ix0:ix1], np.clip(want, -20, 20))
    assert p.images == 1
    # a simulated image (Sensor.observe) is the same measurement as its labels
    truth = np.zeros(SHORT.field.shape, bool)
    sim = sensor.observe(truth, POSE, np.random.default_rng(5))
    z = np.random.default_rng(5).random(labels.shape) < fp
    assert np.array_equal(sensor.from_labels(POSE, z).logodds, sim.logodds)
    # field-shaped labels: only the footprint counts; 0/1 integers are labels too
    full = np.zeros(SHORT.field.shape, int)
    full[iy0:iy1, ix0:ix1] = labels
    full[0, 0] = 1  # outside the footprint: ignored
    m2 = OnlinePlanner(SHORT, stepping(), 0).observe(ClassifiedImage(POSE, labels=full))
    assert np.array_equal(m2.logodds, m.logodds)


def test_probabilities_gain_their_logit_capped_at_the_clamp():
    p = planner()
    window, _ = SHORT.sensor.window(POSE)
    shape = (window[1] - window[0], window[3] - window[2])
    probs = np.full(shape, 0.8)
    probs[0, 0], probs[0, 1], probs[1, 0] = 0.0, 1.0, 0.5
    m = p.observe(ClassifiedImage(POSE, probabilities=probs))
    assert m.logodds[0, 0] == -p.belief.clamp and m.logodds[0, 1] == p.belief.clamp
    assert m.logodds[1, 0] == 0.0
    assert m.logodds[1, 1] == pytest.approx(np.log(4.0), rel=1e-12)


def test_a_measurement_is_applied_as_it_is():
    p = planner()
    m = Measurement((2, 4, 3, 6), np.full((2, 3), 1.5), 10.0)
    assert p.observe(m) is m
    assert np.all(p.belief.logodds[2:4, 3:6] == 1.5)
    assert p.belief.logodds.sum() == 6 * 1.5


@pytest.mark.parametrize(
    ("image", "words"),
    [
        (Measurement((2, 4, 3, 6), np.ones((3, 3)), 10.0), "measurement.logodds must be"),
        (Measurement((2, 4, 3, 6), np.full((2, 3), np.nan), 10.0), "must be finite"),
        (Measurement((0, 101, 0, 2), np.ones((101, 2)), 10.0), "measurement.window must be"),
        (Measurement((-1, 1, 0, 2), np.ones((2, 2)), 10.0), "measurement.window must be"),
        (Measurement((0, 1, 0, 1), np.ones((1, 1)), 0.0), "measurement.altitude must be > 0"),
        (ClassifiedImage(POSE), "exactly one of labels, probabilities"),
        (ClassifiedImage(POSE, labels=np.ones((3, 3), bool)), "image.labels must have"),
        (ClassifiedImage(POSE, labels=np.full((24, 24), 2)), "labels must be bool or 0/1"),
        (ClassifiedImage(POSE, probabilities=np.full((24, 24), 1.5)), "in [0, 1]"),
        (ClassifiedImage(POSE, probabilities=np.full((24, 24), np.nan)), "in [0, 1]"),
        (ClassifiedImage(np.array([1.0, 2.0]), labels=np.ones((1, 1))), "pose must be"),
        (ClassifiedImage(np.array([1.0, 2.0, -1.0]), labels=np.ones((1, 1))), "altitude"),
        ("an image", "observe takes a Measurement or a ClassifiedImage"),
    ],
)
def test_bad_images_are_refused_with_one_line_and_the_map_is_unchanged(image, words):
    p = planner()
    before = p.belief.logodds.copy()
    with pytest.raises(ValueError, match=None) as err:
        p.observe(image)
    assert words in str(err.value) and "\n" not in str(err.value)
    assert np.array_equal(p.belief.logodds, before) and p.images == 0


def test_plan_refuses_bad_times_and_states_and_a_finished_mission():
    scenario = dataclasses.replace(SHORT, budget_s=6.0)
    p = OnlinePlanner(scenario, stepping(), 0)
    start = scenario.start.position
    with pytest.raises(ValueError, match="state must be"):
        p.plan(([1.0, 2.0],), 0.0)
    with pytest.raises(ValueError, match="budget"):
        p.plan((start, np.zeros(3), np.zeros(3)), 6.0)
    with pytest.raises(ValueError, match="first_image_s"):
        p.plan((start, np.zeros(3), np.zeros(3)), 0.0, first_image_s=float("nan"))
    step = p.plan((start, np.zeros(3), np.zeros(3)), 0.0, first_image_s=5.0)
    assert step.execute_s == step.trajectory.duration <= 6.0
    if not step.final:
        with pytest.raises(ValueError, match="last replan"):
            p.plan(step.end_state(), -1.0)
        step = p.plan(step.end_state(), step.execute_s)
    with pytest.raises(ValueError, match="the mission is over"):
        p.plan(step.end_state(), 5.9)


def test_seeds_and_constraints_are_checked_as_run_mission_checks_them():
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        OnlinePlanner(SHORT, stepping(), -1)
    with pytest.raises(ValueError, match="constraints must be constraint objects"):
        OnlinePlanner(SHORT, stepping(), 0, constraints=["fast"])


# ------------------------------------------------------------------ the setpoint example


def _example():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "online_setpoints.py"
    spec = importlib.util.spec_from_file_location("online_setpoints", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_setpoint_example_streams_limited_setpoints_in_ned(tmp_path):
    import json

    example = _example()
    rate, budget = 20.0, 12.0
    rows = {}
    for form in ("enu", "mavlink"):
        out = tmp_path / f"{form}.jsonl"
        argv = ["--budget", str(budget), "--rate", str(rate), "--format", form, "--out", str(out)]
        assert example.main(argv) == 0
        rows[form] = [json.loads(line) for line in out.read_text().splitlines()]
    enu, mav = rows["enu"], rows["mavlink"]
    assert len(enu) == len(mav) == int(budget * rate) + 1  # 0, 1/20, ..., 12 s
    t = np.array([r["t"] for r in enu])
    np.testing.assert_allclose(np.diff(t), 1 / rate, atol=1e-9)
    assert [r["time_boot_ms"] for r in mav] == [round(1000 * x) for x in t]
    p = np.array([r["position"] for r in enu])
    v = np.array([r["velocity"] for r in enu])
    a = np.array([r["acceleration"] for r in enu])
    ned = np.array([[r["x"], r["y"], r["z"]] for r in mav])
    assert np.array_equal(ned, np.column_stack([p[:, 1], p[:, 0], -p[:, 2]]))  # ENU -> NED
    assert {r["type_mask"] for r in mav} == {3072} and {r["coordinate_frame"] for r in mav} == {1}
    lim = SHORT.limits
    assert np.linalg.norm(v, axis=1).max() <= lim.max_speed * (1 + 1e-6)
    assert np.linalg.norm(a, axis=1).max() <= lim.max_accel * (1 + 1e-6)
    assert np.allclose(p[0], SHORT.start.position)
    # the setpoints are a smooth stream: velocity integrates to the positions
    np.testing.assert_allclose(np.diff(p, axis=0), (v[1:] + v[:-1]) / 2 / rate, atol=2e-3)


def test_the_flight_loop_of_docs_online_runs():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "online.md").read_text()
    (block,) = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    env = {"BUDGET_S": 12.0}
    exec(compile(block, "docs/online.md", "exec"), env)
    planner, t = env["planner"], env["t"]
    assert t == pytest.approx(12.0, abs=1e-9) and planner.replans >= 1
    assert planner.images == 3  # t = 0, 5, 10 s
    assert planner.belief.entropy() < planner.belief.n_map_cells  # the images counted


class _FailsOnSecondReplan:
    """Wraps a formulation; its second replan finds no flyable plan."""

    def __init__(self, inner):
        self.inner, self.name, self.calls = inner, inner.name, 0

    def plan(self, *args, **kwargs):
        from ipp_opt.planning.flyable import PlanningError

        self.calls += 1
        if self.calls == 2:
            raise PlanningError("no feasible plan (test)")
        return self.inner.plan(*args, **kwargs)


def test_a_failed_replan_steps_on_with_the_previous_plans_rest():
    f = _FailsOnSecondReplan(stepping())
    p = OnlinePlanner(SHORT, f, 3)
    start = SHORT.start
    first = p.plan(BoundaryState(start.position), 0.0, SHORT.camera.period_s)
    second = p.plan(first.end_state(), first.execute_s, 1.0)
    assert second.fallback and not first.fallback
    assert "fallback" in second.record.status and second.record.evaluations == 0
    # the rest of the first plan, from where its first piece ended, to its end at rest
    rest = first.plan.trajectory.between(first.execute_s, first.plan.trajectory.duration)
    budget_left = SHORT.budget_s - second.t
    assert second.execute_s == pytest.approx(min(rest.duration, budget_left), abs=1e-9)
    ts = np.linspace(0.0, second.execute_s, 200)
    np.testing.assert_allclose(second.trajectory(ts), rest(ts), atol=1e-9)
    assert second.final == (rest.duration > budget_left)
    result = run_mission(SHORT, _FailsOnSecondReplan(stepping()), 3, replay=True)
    trace = result.replay[1]
    assert trace.path == "fallback" and trace.greedy is None and trace.lattice is None
    joined = Trajectory.concatenate([tr.piece for tr in result.replay])
    assert np.array_equal(joined.coeffs, result.trajectory.coeffs)
