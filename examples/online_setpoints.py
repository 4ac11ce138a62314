"""The online planner in a flight loop: setpoints at a fixed rate for an autopilot, and a
simulated camera + classifier feeding ``observe()``.

Each replan's trajectory is streamed as position, velocity and acceleration setpoints at
``--rate`` Hz (default 20), in one of the forms a flight stack consumes:

* ``mavlink``: the fields of MAVLink's ``SET_POSITION_TARGET_LOCAL_NED`` (frame
  ``MAV_FRAME_LOCAL_NED`` = 1, ``type_mask`` 3072: position, velocity and acceleration
  used, yaw and yaw rate ignored), in NED: ``x = north = y_field``, ``y = east =
  x_field``, ``z = down = -z_field``;
* ``px4``: ROS 2 ``px4_msgs/msg/TrajectorySetpoint`` (NED too, microsecond timestamp;
  ``jerk``, ``yaw`` and ``yawspeed`` are ``null`` here, NaN in the message: not
  controlled);
* ``enu``: the field frame as the planner has it (x east, y north, z up; for ROS 2
  ``trajectory_msgs/MultiDOFJointTrajectory`` points, which are ENU by ROS convention).

The planner's field frame has its origin at the field's south-west corner; a real
stack adds its own offset from the autopilot's local origin (home) to these positions.
No ROS or autopilot is needed: the setpoints are printed as JSON lines (``--out FILE``
writes them to a file instead).  The simulated camera takes an image every camera period
at the pose the setpoints reach and classifies each cell of its footprint as weed or
not (the scenario's classifier curves on a random field), handed to the planner as a
:class:`~ipp_opt.planning.online.ClassifiedImage`.

    .venv/bin/python examples/online_setpoints.py --budget 30 --format mavlink | head
    .venv/bin/python examples/online_setpoints.py --format px4 --out setpoints.jsonl
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys

import numpy as np

import formulations
from ipp_opt import Scenario
from ipp_opt.planning.online import ClassifiedImage, OnlinePlanner
from ipp_opt.trajectory import BoundaryState

MAV_FRAME_LOCAL_NED = 1
TYPE_MASK_PVA = 1024 | 2048  # ignore yaw and yaw rate; use position, velocity, acceleration
FORMATS = ("mavlink", "px4", "enu")


def enu_to_ned(v) -> list[float]:
    """(3,) field-frame ENU vector -> NED ``[north, east, down]``."""
    x, y, z = (float(c) for c in v)
    return [y, x, -z]


def setpoint(form: str, t: float, p, v, a) -> dict:
    """One setpoint at mission time ``t`` (s) from position ``p`` (m), velocity ``v``
    (m/s) and acceleration ``a`` (m/s²) in the field frame."""
    if form == "enu":
        return {"t": t, "position": list(map(float, p)), "velocity": list(map(float, v)),
                "acceleration": list(map(float, a))}  # fmt: skip
    pn, vn, an = enu_to_ned(p), enu_to_ned(v), enu_to_ned(a)
    if form == "px4":
        return {"timestamp": int(round(t * 1e6)), "position": pn, "velocity": vn,
                "acceleration": an, "jerk": [None] * 3, "yaw": None,
                "yawspeed": None}  # fmt: skip
    return {
        "time_boot_ms": int(round(t * 1e3)),
        "coordinate_frame": MAV_FRAME_LOCAL_NED,
        "type_mask": TYPE_MASK_PVA,
        "x": pn[0], "y": pn[1], "z": pn[2],
        "vx": vn[0], "vy": vn[1], "vz": vn[2],
        "afx": an[0], "afy": an[1], "afz": an[2],
        "yaw": 0.0, "yaw_rate": 0.0,
    }  # fmt: skip


class Camera:
    """A simulated camera and classifier: weed / non-weed labels of the footprint's cells,
    right with the scenario classifier's probabilities at the image's altitude."""

    def __init__(self, scenario, rng: np.random.Generator):
        self.scenario, self.rng = scenario, rng
        self.truth = scenario.sample_truth(rng)
        self.period = scenario.camera.period_s
        self.taken = 0

    def due(self, t: float) -> bool:
        return self.taken * self.period <= t + 1e-9

    def image(self, pose) -> ClassifiedImage:
        sensor = self.scenario.sensor
        (iy0, iy1, ix0, ix1), h = sensor.window(pose)
        tp, fp = sensor.classifier.likelihoods(h)
        weed = self.truth[iy0:iy1, ix0:ix1]
        labels = self.rng.random(weed.shape) < np.where(weed, tp, fp)
        self.taken += 1
        return ClassifiedImage(np.asarray(pose, float), labels=labels)


def fly(scenario, formulation, seed: int, rate_hz: float, form: str, emit) -> dict:
    """The flight loop: plan, stream the step's setpoints (taking the images due on the
    way), replan from the state reached, until the planner says the mission is over."""
    planner = OnlinePlanner(scenario, formulation, seed)
    camera = Camera(scenario, np.random.default_rng([seed, 7]))
    s = scenario.start
    state, t, n = BoundaryState(s.position, s.velocity, s.acceleration), 0.0, 0
    planner.observe(camera.image(state.position))
    while True:
        step = planner.plan(state, t)  # the trajectory to fly now, checked
        traj, steps = step.trajectory, max(1, math.ceil(step.execute_s * rate_hz - 1e-9))
        for i in range(steps + 1 if step.final else steps):
            local = min(i / rate_hz, step.execute_s)
            p, v, a = (traj(local, order) for order in range(3))
            emit(setpoint(form, t + local, p, v, a))
            n += 1
        while camera.due(t + step.execute_s) and camera.taken * camera.period <= scenario.budget_s:
            shot = camera.taken * camera.period - t  # the image at its exact time
            planner.observe(camera.image(traj(min(max(shot, 0.0), step.execute_s))))
        t += step.execute_s
        state = step.end_state()
        if step.final:
            break
    entropy = planner.belief.entropy()
    return {"replans": planner.replans, "images": planner.images, "setpoints": n,
            "flown_s": t, "entropy_bits": entropy}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--formulation", default="information-none")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget", type=float, default=60.0, help="flight-time budget, s")
    ap.add_argument("--rate", type=float, default=20.0, help="setpoint rate, Hz")
    ap.add_argument("--format", choices=FORMATS, default="mavlink")
    ap.add_argument("--out", help="write the setpoints here (JSON lines) instead of stdout")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.rate) and 0 < args.rate <= 1000):
        ap.error(f"--rate must lie in (0, 1000] Hz, got {args.rate:g}")
    scenario = dataclasses.replace(Scenario(), budget_s=args.budget)
    with contextlib.ExitStack() as stack:
        fh = stack.enter_context(open(args.out, "w")) if args.out else sys.stdout

        def emit(sp):
            fh.write(json.dumps(sp, allow_nan=False) + "\n")

        done = fly(scenario, formulations.get(args.formulation), args.seed, args.rate,
                   args.format, emit)  # fmt: skip
    print(json.dumps(done), file=sys.stderr)
    return 0


if __name__ == "__main__":
    with contextlib.suppress(BrokenPipeError):  # `| head` closes stdout early
        sys.exit(main())
