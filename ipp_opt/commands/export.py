"""``ipp-opt export``: a mission's path for flight and GIS tools.

Reads a mission folder written by ``ipp-opt mission`` (``trajectory.npz`` when present,
else ``trajectory.csv``; ``summary.json``, or the mission's scenario file given with
``--scenario`` when the folder has none) and writes one file: a QGroundControl plan
(``--format qgc``), GeoJSON (``--format geojson``) or a geodetic CSV (``--format csv``).
"""

from __future__ import annotations

import math
from pathlib import Path

FORMATS = ("qgc", "geojson", "csv")

SWEEP_FILES = ("sweep.json", "summary.csv", "summary.md", "entropy_cdf.csv", "trials")
"""What ``ipp-opt sweep`` writes in its folder (``trials/`` with everything below it)."""

HEADING_HELP = (
    "compass bearing of the field's +y axis in degrees, clockwise from true north "
    "(default 0: x east, y north; 90 turns the field clockwise so that y points east "
    "and x south), about the origin"
)


def _number(name: str, text: str | None, positive: bool = False) -> float | None:
    """Parse a finite number given on the command line (one-line errors)."""
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{name} must be a number, got {text!r}") from None
    if not math.isfinite(value) or (positive and value <= 0):
        kind = "positive and finite" if positive else "finite"
        raise ValueError(f"{name} must be {kind}, got {text!r}")
    return value


def check_out(out_text: str, mission_dir: Path) -> Path:
    """The ``--out`` file, refused if it names a folder or a file that belongs to a
    mission folder (``MISSION_DIR`` itself, or any folder holding ``summary.json``: the
    files ``ipp-opt mission`` writes) or a sweep folder (one holding ``sweep.json``:
    :data:`SWEEP_FILES`, ``trials/...``); a new name in such a folder is fine."""
    from ipp_opt._files import check_output_path
    from ipp_opt.commands.mission import RESULT_FILES

    out = check_output_path(out_text, "--out")
    target, home = out.resolve(), mission_dir.resolve()
    for folder in target.parents:
        head = target.relative_to(folder).parts[0]
        if head in RESULT_FILES and (folder == home or (folder / "summary.json").is_file()):
            kind = "mission folder"
        elif head in SWEEP_FILES and (folder / "sweep.json").is_file():
            kind = "sweep folder"
        else:
            continue
        raise ValueError(
            f"--out {out_text!r} would overwrite {head!r} of the {kind} {str(folder)!r} "
            "(an input of the mission or the sweep); choose a new file name"
        )
    return out


ORIGIN_MATCH_M = 0.01
"""``--origin`` agrees with a scenario's ``[geo]`` origin when the two lie within this
distance (m, horizontally and in altitude) and their headings agree to 1e-6 degrees."""


def resolve_origin(given, heading: float | None, recorded):
    """The export's :class:`FieldFrame`: the scenario's ``[geo]`` origin (``recorded``),
    or ``--origin`` (``given``) when the scenario has none; both, and they differ:
    ``ValueError`` (a plan placed where the mission was not planned is refused)."""
    if recorded is None:
        if given is None:
            raise ValueError(
                "--origin is required: the mission's scenario has no [geo] origin (give "
                "--origin LAT,LON[,ALT_AMSL], or plan on a scenario made with "
                "`ipp-opt scenario --field`)"
            )
        return given
    if heading is not None and abs(heading - recorded.heading_deg) > 1e-6:
        raise ValueError(
            f"--heading {heading:g} differs from the heading_deg {recorded.heading_deg:g} of "
            "the mission scenario's [geo] origin; leave --heading out"
        )
    if given is not None:
        import pymap3d

        e, n, u = pymap3d.geodetic2enu(
            given.latitude, given.longitude, given.altitude_amsl,
            recorded.latitude, recorded.longitude, recorded.altitude_amsl,
        )  # fmt: skip
        if math.hypot(e, n) > ORIGIN_MATCH_M or abs(u) > ORIGIN_MATCH_M:
            shown = [recorded.latitude, recorded.longitude, recorded.altitude_amsl]
            raise ValueError(
                f"--origin {given.latitude:g},{given.longitude:g},{given.altitude_amsl:g} "
                f"differs from the [geo] origin {shown} of the mission's scenario (by "
                f"{math.hypot(e, n):.3g} m); leave --origin out to use the scenario's"
            )
    return recorded


def _kept(clearance, radius: float) -> str:
    """The output line's note of the clearance every leg was checked to keep."""
    margins = sorted({clearance.boundary_m, *clearance.zone_m})
    text = "/".join(f"{m:g}" for m in margins)
    turn = f", turns cut within {radius:g} m included" if radius > 0 else ""
    return f"; every leg keeps the clearance ({text} m{turn})"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export",
        help="export a mission's path as a QGroundControl plan, GeoJSON or geodetic CSV",
        description=__doc__.split("\n\n")[1].replace("``", "")
        + " The field frame (x east, y north, z up, metres from the field's south-west "
        "corner on the ground) is placed at --origin and turned by --heading. "
        "See docs/export.md.",
    )
    p.add_argument("mission", metavar="MISSION_DIR", help="folder written by `ipp-opt mission`")
    p.add_argument(
        "--format", default="qgc", help=f"output format: {', '.join(FORMATS)} (default qgc)"
    )
    p.add_argument(
        "--origin",
        default=None,
        metavar="LAT,LON[,ALT_AMSL]",
        help="WGS 84 latitude and longitude (degrees) of the field origin (its south-west "
        "corner) and its ground altitude above mean sea level (m, default 0); the origin "
        "is the plan's home, altitudes are relative to it (e.g. --origin -33.87,151.21,40). "
        "Default: the [geo] origin of the mission's scenario; required without one, and "
        "refused when it differs from it",
    )
    p.add_argument(
        "--heading",
        default=None,
        metavar="DEG",
        help=HEADING_HELP + "; default: the scenario's [geo] heading_deg, else 0",
    )
    p.add_argument(
        "--tolerance",
        default="1",
        metavar="M",
        help="qgc, geojson: largest distance (m) between the straight lines between "
        "points and the polynomial path (default 1)",
    )
    p.add_argument(
        "--acceptance-radius",
        default="0",
        metavar="M",
        help="qgc: the autopilot's acceptance radius (m): every turn's corner cut within it "
        "keeps the field's clearance too (default 0: the legs as drawn keep it)",
    )
    p.add_argument(
        "--yaw",
        default=None,
        metavar="DEG",
        help="csv: fixed yaw, degrees clockwise from true north (default: along the "
        "direction of travel)",
    )
    p.add_argument("--rate", default="10", metavar="HZ", help="csv: samples per second (10)")
    p.add_argument(
        "--scenario",
        default=None,
        metavar="FILE|NAME",
        help="the mission's scenario TOML (or a suite scenario's NAME): needed when "
        "MISSION_DIR has no summary.json (it records the field's boundary, no-fly zones and "
        "camera); otherwise it must "
        "match the record",
    )
    p.add_argument(
        "--camera-period",
        default=None,
        metavar="S",
        help="seconds between images (default: the mission's scenario's camera)",
    )
    p.add_argument(
        "--firmware",
        default="px4",
        help="qgc: firmwareType of the plan: px4, ardupilot or generic (default px4)",
    )
    p.add_argument(
        "--takeoff",
        action="store_true",
        help="qgc: start with a takeoff to the first altitude (vehicle on the ground; "
        "ArduPilot needs it)",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE",
        help="output file; never one of a mission folder's or a sweep folder's own files",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from ipp_opt.commands.mission import check_rows
    from ipp_opt.export import (
        FieldFrame,
        geo_csv,
        geojson,
        qgc_plan,
        read_mission,
        write_geo_csv,
        write_geojson,
        write_qgc_plan,
    )
    from ipp_opt.export.qgc import FIRMWARE_TYPES

    if args.format not in FORMATS:
        raise ValueError(f"--format must be one of {', '.join(FORMATS)}, got {args.format!r}")
    if args.firmware not in FIRMWARE_TYPES:
        raise ValueError(
            f"--firmware must be one of {', '.join(FIRMWARE_TYPES)}, got {args.firmware!r}"
        )
    heading = _number("--heading", args.heading)
    given = None
    if args.origin is not None:
        given = FieldFrame.parse(args.origin, heading_deg=heading or 0.0)
    tolerance = _number("--tolerance", args.tolerance, positive=True)
    radius = _number("--acceptance-radius", args.acceptance_radius)
    if radius < 0:
        raise ValueError(f"--acceptance-radius must be >= 0, got {args.acceptance_radius!r}")
    rate = _number("--rate", args.rate, positive=True)
    yaw = _number("--yaw", args.yaw)
    period = _number("--camera-period", args.camera_period, positive=True)
    folder = Path(args.mission)
    if not folder.is_dir():
        raise ValueError(f"MISSION_DIR {args.mission!r} is not a folder")
    if Path(args.out).is_dir():
        raise ValueError(f"--out {args.out!r} is a folder, expected a file name")
    out = check_out(args.out, folder)
    scenario = None
    if args.scenario is not None:
        from ipp_opt import scenario_io, suite

        scenario = scenario_io.load(suite.resolve(args.scenario))

    mission = read_mission(folder, camera_period_s=period, scenario=scenario)
    frame = resolve_origin(given, heading, mission.geo)
    traj, images = mission.trajectory, mission.images
    if args.format == "csv":  # the same row cap as `ipp-opt mission --rate`
        check_rows(traj.duration, rate, "the mission's duration")
    source = mission.sources[-1].name if mission.sources else "?"
    if args.format == "qgc":
        plan = qgc_plan(
            traj,
            images,
            frame,
            tolerance,
            knots=mission.exact,
            firmware=args.firmware,
            takeoff=args.takeoff,
            boundary=mission.fence,
            no_fly=mission.zones,
            clearance=mission.clearance,
            acceptance_radius=radius,
        )
        cmds = [item["command"] for item in plan["mission"]["items"]]
        detail = (
            f"{len(cmds)} items: {cmds.count(16)} waypoints, {cmds.count(178)} speed "
            f"changes, {cmds.count(2000)} image triggers"
        )
        if plan["geoFence"]["polygons"]:
            detail += f"; geofence: boundary and {len(mission.zones)} no-fly zone(s)"
        detail += _kept(mission.clearance, radius)
        write = lambda: write_qgc_plan(out, plan)  # noqa: E731
    elif args.format == "geojson":
        doc = geojson(
            traj,
            images,
            frame,
            mission.boundary,
            tolerance,
            knots=mission.exact,
            no_fly=mission.zones,
            clearance=mission.clearance,
        )
        line = doc["features"][0]["geometry"]
        if line["type"] == "LineString":
            detail = f"path of {len(line['coordinates'])} points"
        else:  # cut at the antimeridian
            n = sum(len(part) for part in line["coordinates"])
            detail = f"path of {n} points in {len(line['coordinates'])} parts (cut at ±180°)"
        detail += f", {len(images)} images, field boundary"
        if mission.zones:
            detail += f", {len(mission.zones)} no-fly zone(s)"
        detail += _kept(mission.clearance, 0.0)
        write = lambda: write_geojson(out, doc)  # noqa: E731
    else:
        columns, table = geo_csv(traj, frame, rate, yaw)
        detail = f"{table.shape[0]} rows at {rate:g} Hz"
        write = lambda: write_geo_csv(out, columns, table)  # noqa: E731
    out.parent.mkdir(parents=True, exist_ok=True)  # only once the document is made
    write()
    print(f"wrote {out} ({args.format}, from {source}): {detail}")
    return 0
