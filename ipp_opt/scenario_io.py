"""Scenario files: a :class:`~ipp_opt.scenario.Scenario` as TOML and back.

The keys are the dataclass field names; every part is covered::

    budget_s = 300.0                # s
    prior = 0.5                     # P(weed) of every cell before the first image, or a
                                    # [prior] table: raster = FILE (resolution_m, origin_m,
                                    # band as for weeds), or cells (inline rows, records)

    [field]                         # FieldSpec, metres
    size_x = 50.0
    size_y = 50.0
    cell_size = 0.5
    boundary = [[0.0, 0.0], [50.0, 0.0], [50.0, 20.0], [20.0, 50.0], [0.0, 50.0]]
                                    # optional: the field's outline, [x, y] vertices in
                                    # [0, size_x] x [0, size_y] (omitted: the rectangle)
    clearance_m = 1.0               # least distance of every flown path from the
                                    # boundary and the zones (default 1 m)
    [[field.no_fly]]                # optional, any number: a no-fly zone
    polygon = [[30.0, 5.0], [40.0, 5.0], [40.0, 12.0], [30.0, 12.0]]
    clearance_m = 3.0               # optional: this zone's own clearance

    [geo]                           # optional: where the field frame lies (FieldFrame)
    origin = [47.3977, 8.5456, 488.0]   # lat, lon (degrees, WGS 84), ground alt AMSL (m)
                                    # heading_deg = 0 (optional)
    [weeds]                         # the ground-truth generator
    kind = "poisson"                # "poisson": count
    count = 120                     # "thomas": count, n_clusters, spread (m)
                                    # "mask": path (.npy or image, relative to this file)
                                    #         or rows (strings of 0/1, row 0 = south)
                                    # "raster": path (GeoTIFF, or an image with
                                    #   resolution_m and origin_m), threshold, band;
                                    #   resampled by area (ipp_opt.raster)
    [limits]                        # UAVLimits: m/s, m/s^2, m
    [camera]                        # Camera: fov_x_deg, fov_y_deg, frequency_hz
    [classifier.true_positive]      # kind = "quadratic" | "table", heights (m), values
    [classifier.false_positive]
    [thresholds]                    # non_weed, weed
    [start]                         # position (m), velocity (m/s), acceleration (m/s^2);
                                    # omitted: the field centre at max_altitude, at rest

Reading uses the standard library's :mod:`tomllib`; every value written (numbers,
strings such as mask paths, with any Unicode and the escapes TOML requires) is encoded
by ``tomli_w``, and only the layout (tables, arrays on one line, comments) is chosen
here, so whatever is written reads back the same.  Every problem — a missing file,
invalid TOML, an unknown key, a value of the wrong type, a value the dataclasses
reject — raises one
``ValueError`` whose message names the file and the dotted key
(e.g. ``limits.max_speed``).
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import tomli_w

from ipp_opt.field import FieldSpec, MaskField, PoissonWeeds, ThomasClusters
from ipp_opt.geodesy import FieldFrame
from ipp_opt.raster import RasterPrior, RasterWeeds
from ipp_opt.scenario import Scenario, StartState, Thresholds, UAVLimits
from ipp_opt.sensor import Camera, Classifier, QuadraticCurve, TableCurve

__all__ = ["MaskFile", "dumps", "load", "loads", "same"]

# the flat parts: table name -> dataclass; their keys are the dataclass's fields
_PARTS = {  # [field] has its own reader and writer (polygons)
    "limits": UAVLimits,
    "camera": Camera,
    "thresholds": Thresholds,
}
_WEED_KINDS = {"poisson": PoissonWeeds, "thomas": ThomasClusters}
_CURVE_KINDS = {"quadratic": QuadraticCurve, "table": TableCurve}
_START_KEYS = ("position", "velocity", "acceleration")
_FIELD_KEYS = ("size_x", "size_y", "cell_size", "boundary", "no_fly", "clearance_m")
_TOP_KEYS = ("budget_s", "prior", "field", "geo", "weeds", "limits", "camera", "classifier",
             "thresholds", "start")  # fmt: skip
_GEO_KEYS = ("origin", "heading_deg")
_RASTER_KEYS = ("path", "resolution_m", "origin_m", "band")  # [weeds] kind = "raster", [prior]


@dataclasses.dataclass(frozen=True, eq=False)
class MaskFile(MaskField):
    """A :class:`~ipp_opt.field.MaskField` that remembers the file it was read
    from (absolute ``path``), so it is written back as that path."""

    path: str = ""

    @classmethod
    def read(cls, path) -> MaskFile:
        path = Path(path).resolve()
        return cls(MaskField.load(path).mask, str(path))


# ----------------------------------------------------------------------------- reading


def load(path) -> Scenario:
    """The scenario in the TOML file ``path`` (mask paths relative to its folder)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ValueError(f"scenario file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"scenario file {str(path)!r} cannot be read: {exc}") from None
    return loads(text, base_dir=path.parent, source=str(path))


def loads(text: str, base_dir=".", source: str = "<scenario>") -> Scenario:
    """The scenario in the TOML ``text``; ``base_dir`` resolves relative mask paths."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: not valid TOML: {exc}") from None
    try:
        return _scenario(data, Path(base_dir))
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def _check_keys(table: dict, allowed, where: str) -> None:
    for key in table:
        if key not in allowed:
            name = f"{where}.{key}" if where else key
            raise ValueError(f"unknown key {name}; expected one of: {', '.join(allowed)}")


def _table(data: dict, key: str, where: str = "") -> dict:
    name = f"{where}.{key}" if where else key
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be a table, got {_show(value)}")
    return value


def _show(value) -> str:
    return f"{value!r} ({type(value).__name__})"


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number, got {_show(value)}")
    return float(value)


def _integer(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an integer, got {_show(value)}")
    return value


def _numbers(name: str, value, length: int | None = None) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise ValueError(f"{name} must be an array of numbers, got {_show(value)}")
    out = tuple(_number(f"{name}[{i}]", v) for i, v in enumerate(value))
    if length is not None and len(out) != length:
        raise ValueError(f"{name} must have {length} numbers, got {len(out)}")
    return out


def _string(name: str, value) -> str:
    if not isinstance(value, str):
        raise ValueError(f"{name} must be a string, got {_show(value)}")
    return value


def _nested(name: str, value):
    """Nested arrays of numbers (e.g. a polygon's vertices) as nested tuples of floats."""
    if isinstance(value, list):
        return tuple(_nested(f"{name}[{i}]", v) for i, v in enumerate(value))
    return _number(name, value)


def _convert(name: str, annotation: str, value):
    """A TOML value for a dataclass field annotated ``annotation`` (a string)."""
    annotation = annotation.replace(" | None", "").replace("None | ", "").strip()
    if annotation == "float":
        return _number(name, value)
    if annotation == "int":
        return _integer(name, value)
    if annotation == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be true or false, got {_show(value)}")
        return value
    if annotation == "str":
        return _string(name, value)
    if annotation.startswith("tuple") or "ndarray" in annotation:
        if not isinstance(value, list):
            raise ValueError(f"{name} must be an array, got {_show(value)}")
        return _nested(name, value)
    raise ValueError(f"{name}: fields of type {annotation} cannot be read from TOML")


def _flat(cls, table: dict, where: str):
    fields = {f.name: f for f in dataclasses.fields(cls)}
    _check_keys(table, fields, where)
    kwargs = {k: _convert(f"{where}.{k}", fields[k].type, v) for k, v in table.items()}
    return cls(**kwargs)


def _polygon(name: str, value) -> tuple:
    """A TOML array of ``[x, y]`` points as a tuple of float pairs."""
    if not isinstance(value, list) or not value:
        raise ValueError(f"{name} must be an array of [x, y] points, got {_show(value)}")
    return tuple(_numbers(f"{name}[{i}]", p, 2) for i, p in enumerate(value))


def _field(table: dict) -> FieldSpec:
    _check_keys(table, _FIELD_KEYS, "field")
    kwargs = {k: _number(f"field.{k}", table[k]) for k in _FIELD_KEYS[:3] if k in table}
    if "clearance_m" in table:
        kwargs["clearance_m"] = _number("field.clearance_m", table["clearance_m"])
    if "boundary" in table:
        kwargs["boundary"] = _polygon("field.boundary", table["boundary"])
    if "no_fly" in table:
        zones = table["no_fly"]
        if not isinstance(zones, list) or not all(isinstance(z, dict) for z in zones):
            raise ValueError(
                "field.no_fly must be an array of tables ([[field.no_fly]] with "
                f"polygon = [[x, y], ...]), got {_show(zones)}"
            )
        polygons, margins = [], []
        for i, zone in enumerate(zones):
            _check_keys(zone, ("polygon", "clearance_m"), f"field.no_fly[{i}]")
            if "polygon" not in zone:
                raise ValueError(f"field.no_fly[{i}].polygon is required")
            polygons.append(_polygon(f"field.no_fly[{i}].polygon", zone["polygon"]))
            m = zone.get("clearance_m")
            margins.append(None if m is None else _number(f"field.no_fly[{i}].clearance_m", m))
        kwargs["no_fly"] = tuple(polygons)
        if any(m is not None for m in margins):
            kwargs["no_fly_clearance_m"] = tuple(margins)
    return FieldSpec(**kwargs)


def _geo(table: dict) -> FieldFrame:
    _check_keys(table, _GEO_KEYS, "geo")
    if "origin" not in table:
        raise ValueError("geo.origin = [lat, lon, alt] is required when [geo] is given")
    origin = _numbers("geo.origin", table["origin"])
    if len(origin) not in (2, 3):
        raise ValueError(
            f"geo.origin must be [lat, lon] or [lat, lon, alt] (degrees, degrees, metres "
            f"AMSL), got {len(origin)} numbers"
        )
    heading = _number("geo.heading_deg", table.get("heading_deg", 0.0))
    try:
        return FieldFrame(*origin, heading_deg=heading)
    except ValueError as exc:
        raise ValueError(f"geo.{exc}") from None


def _raster_args(table: dict, where: str, base_dir: Path) -> dict:
    """The keyword arguments of ``RasterWeeds.read`` / ``RasterPrior.read`` but the field."""
    key = "path" if where == "weeds" else "raster"
    if key not in table:
        raise ValueError(f"{where}.{key} (the raster file) is required")
    p = Path(_string(f"{where}.{key}", table[key]))
    kwargs = {"path": p if p.is_absolute() else base_dir / p}
    if "resolution_m" in table:
        kwargs["resolution_m"] = _number(f"{where}.resolution_m", table["resolution_m"])
    if "origin_m" in table:
        kwargs["origin_m"] = _numbers(f"{where}.origin_m", table["origin_m"], 2)
    if "band" in table:
        kwargs["band"] = _integer(f"{where}.band", table["band"])
    return kwargs


def _read_raster(cls, where: str, kwargs: dict, field: FieldSpec, geo):
    key = "path" if where == "weeds" else "raster"
    try:
        return cls.read(field=field, frame=geo, **kwargs)
    except FileNotFoundError as exc:
        raise ValueError(f"{where}.{key}: {exc.args[0]}") from None
    except ValueError as exc:
        raise ValueError(f"{where}.{key}: {exc}") from None


def _prior(value, base_dir: Path, field: FieldSpec, geo):
    """``prior = 0.3``, or a ``[prior]`` table: ``raster`` (a file) or ``cells`` (inline
    rows of probabilities, row 0 = south, as records write them)."""
    if not isinstance(value, dict):
        return _number("prior", value)
    if "cells" in value:
        _check_keys(value, ("cells",), "prior")
        cells = _nested("prior.cells", value["cells"])
        try:
            prior = RasterPrior(np.array(cells, dtype=float))
            prior.check_field(field)
        except ValueError as exc:
            raise ValueError(f"prior.cells: {exc}") from None
        return prior
    _check_keys(value, ("raster", *_RASTER_KEYS[1:]), "prior")
    return _read_raster(RasterPrior, "prior", _raster_args(value, "prior", base_dir), field, geo)


def _weeds(table: dict, base_dir: Path, field: FieldSpec, geo=None):
    kind = _string("weeds.kind", table.get("kind", "poisson"))
    rest = {k: v for k, v in table.items() if k != "kind"}
    if kind == "raster":
        _check_keys(rest, ("kind", *_RASTER_KEYS, "threshold"), "weeds")
        kwargs = _raster_args(rest, "weeds", base_dir)
        if "threshold" in rest:
            kwargs["threshold"] = _number("weeds.threshold", rest["threshold"])
        return _read_raster(RasterWeeds, "weeds", kwargs, field, geo)
    if kind in _WEED_KINDS:
        cls = _WEED_KINDS[kind]
        fields = {f.name: f for f in dataclasses.fields(cls)}
        _check_keys(rest, ("kind", *fields), "weeds")
        return cls(**{k: _convert(f"weeds.{k}", fields[k].type, v) for k, v in rest.items()})
    if kind == "mask":
        _check_keys(rest, ("kind", "path", "rows"), "weeds")
        if ("path" in rest) == ("rows" in rest):
            raise ValueError("weeds of kind 'mask' need exactly one of weeds.path, weeds.rows")
        if "path" in rest:
            p = Path(_string("weeds.path", rest["path"]))
            p = p if p.is_absolute() else base_dir / p
            try:
                return MaskFile.read(p)
            except FileNotFoundError:
                raise ValueError(f"weeds.path: mask file {str(p)!r} does not exist") from None
            except ValueError as exc:
                raise ValueError(f"weeds.path: {exc}") from None
        rows = rest["rows"]
        if not isinstance(rows, list) or not rows:
            raise ValueError(f"weeds.rows must be a non-empty array of strings, got {_show(rows)}")
        for i, r in enumerate(rows):
            if not isinstance(r, str) or set(r) - {"0", "1"} or len(r) != len(rows[0]):
                raise ValueError(
                    f"weeds.rows[{i}] must be a string of 0/1 as long as weeds.rows[0], "
                    f"got {_show(r)}"
                )
        return MaskField(np.array([[c == "1" for c in r] for r in rows], dtype=bool))
    raise ValueError(
        f"weeds.kind must be one of: {', '.join([*_WEED_KINDS, 'mask', 'raster'])}, "
        f"got {kind!r}"
    )


def _curve(table: dict, where: str):
    kind = _string(f"{where}.kind", table.get("kind", "quadratic"))
    if kind not in _CURVE_KINDS:
        raise ValueError(f"{where}.kind must be one of: {', '.join(_CURVE_KINDS)}, got {kind!r}")
    _check_keys(table, ("kind", "heights", "values"), where)
    kwargs = {k: _numbers(f"{where}.{k}", table[k]) for k in ("heights", "values") if k in table}
    if kind == "table" and len(kwargs) < 2:
        raise ValueError(f"{where} of kind 'table' needs both heights and values")
    try:
        return _CURVE_KINDS[kind](**kwargs)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _classifier(table: dict) -> Classifier:
    _check_keys(table, ("true_positive", "false_positive"), "classifier")
    kwargs = {
        k: _curve(_table(table, k, "classifier"), f"classifier.{k}")
        for k in ("true_positive", "false_positive")
        if k in table
    }
    return Classifier(**kwargs)


def _start(table: dict) -> StartState:
    _check_keys(table, _START_KEYS, "start")
    if "position" not in table:
        raise ValueError("start.position is required when [start] is given")
    return StartState(**{k: np.array(_numbers(f"start.{k}", v, 3)) for k, v in table.items()})


def _scenario(data: dict, base_dir: Path) -> Scenario:
    _check_keys(data, _TOP_KEYS, "")
    kwargs = {}
    if "budget_s" in data:
        kwargs["budget_s"] = _number("budget_s", data["budget_s"])
    field = _field(_table(data, "field")) if "field" in data else FieldSpec()
    kwargs["field"] = field
    geo = _geo(_table(data, "geo")) if "geo" in data else None
    if geo is not None:
        kwargs["geo"] = geo
    if "prior" in data:
        kwargs["prior"] = _prior(data["prior"], base_dir, field, geo)
    for key, cls in _PARTS.items():
        if key in data:
            kwargs[key] = _flat(cls, _table(data, key), key)
    if "weeds" in data:
        kwargs["weeds"] = _weeds(_table(data, "weeds"), base_dir, field, geo)
    if "classifier" in data:
        kwargs["classifier"] = _classifier(_table(data, "classifier"))
    if "start" in data:
        kwargs["start"] = _start(_table(data, "start"))
    return Scenario(**kwargs)


# ----------------------------------------------------------------------------- writing


def _scalar(v) -> str:
    """One TOML value, encoded by ``tomli_w`` (a float's shortest round-tripping form;
    a string with every escape TOML needs)."""
    if isinstance(v, bool | np.bool_):
        v = bool(v)
    elif isinstance(v, int | np.integer):
        v = int(v)
    elif isinstance(v, float | np.floating):
        v = float(v)
    elif isinstance(v, str):
        try:
            v.encode("utf-8")
        except UnicodeEncodeError:  # e.g. a path's undecodable bytes (surrogate escapes)
            raise ValueError(f"cannot write {v!r} to TOML: it is not valid Unicode") from None
    else:
        raise ValueError(f"cannot write {v!r} ({type(v).__name__}) to TOML")
    return tomli_w.dumps({"v": v})[len("v = ") : -1]


def _value(v) -> str:
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return _scalar(v)


def _lines(table: dict) -> list[str]:
    # TOML has no null: an unset optional field is left out (it reads back as its default)
    return [f"{k} = {_value(v)}" for k, v in table.items() if v is not None]


def _relative(path: str, relative_to) -> str:
    p = Path(path)
    if relative_to is not None:
        try:
            p = p.relative_to(Path(relative_to).resolve())
        except ValueError:
            pass
    return str(p)


def _raster_table(part, key: str, relative_to) -> dict:
    """A raster's source: ``key`` (its path), and its placement when it is a plain image."""
    table = {key: _relative(part.path, relative_to), "resolution_m": part.resolution_m}
    if part.origin_m is not None:
        table["origin_m"] = list(part.origin_m)
    if part.band != 1:
        table["band"] = part.band
    return table


def _weeds_table(weeds, inline_mask: bool, relative_to: Path | None) -> dict:
    for kind, cls in _WEED_KINDS.items():
        if type(weeds) is cls:
            return {"kind": kind, **dataclasses.asdict(weeds)}
    if isinstance(weeds, RasterWeeds) and weeds.path and not inline_mask:
        table = {"kind": "raster", **_raster_table(weeds, "path", relative_to)}
        return {**table, "threshold": weeds.threshold}
    if isinstance(weeds, MaskField):
        if isinstance(weeds, MaskFile) and weeds.path and not inline_mask:
            return {"kind": "mask", "path": _relative(weeds.path, relative_to)}
        rows = ["".join("1" if c else "0" for c in row) for row in weeds.mask]
        return {"kind": "mask", "rows": rows}
    raise ValueError(
        f"weeds of type {type(weeds).__name__} cannot be written to TOML; "
        f"supported: PoissonWeeds, ThomasClusters, MaskField"
    )


def _curve_table(curve, where: str) -> dict:
    for kind, cls in _CURVE_KINDS.items():
        if type(curve) is cls:
            return {"kind": kind, "heights": list(curve.heights), "values": list(curve.values)}
    raise ValueError(
        f"{where} of type {type(curve).__name__} cannot be written to TOML; "
        f"supported: QuadraticCurve, TableCurve"
    )


def dumps(scenario: Scenario, inline_mask: bool = False, relative_to=None) -> str:
    """The TOML text of ``scenario`` (every part, ``[start]`` explicit).

    ``inline_mask``: write a mask's cells as ``rows`` even when it came from a file
    (self-contained records); otherwise a file-backed mask is written as its
    ``path``, relative to ``relative_to`` when that is an ancestor folder.
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {scenario!r}")
    out = ["# ipp-opt scenario (keys: the Scenario dataclass fields; see docs/experiments.md)"]
    prior = scenario.prior
    raster_prior = isinstance(prior, RasterPrior)
    out += _lines({"budget_s": scenario.budget_s, "prior": None if raster_prior else prior})
    f = scenario.field
    out += ["", "[field]", *_lines({k: getattr(f, k) for k in _FIELD_KEYS[:4]})]
    out += _lines({"clearance_m": f.clearance_m})
    for i, zone in enumerate(f.no_fly):
        own = f.no_fly_clearance_m[i] if f.no_fly_clearance_m else None
        out += ["", "[[field.no_fly]]", *_lines({"polygon": zone, "clearance_m": own})]
    if scenario.geo is not None:
        g = scenario.geo
        geo = {"origin": [g.latitude, g.longitude, g.altitude_amsl]}
        out += ["", "[geo]", *_lines({**geo, "heading_deg": g.heading_deg or None})]
    if raster_prior and prior.path and not inline_mask:
        out += ["", "[prior]", *_lines(_raster_table(prior, "raster", relative_to))]
    elif raster_prior:
        out += ["", "[prior]  # per cell, row 0 = south", *_lines({"cells": prior.probabilities})]
    for key in ("weeds", "limits", "camera"):
        part = getattr(scenario, key)
        table = (
            _weeds_table(part, inline_mask, relative_to)
            if key == "weeds"
            else dataclasses.asdict(part)
        )
        out += ["", f"[{key}]", *_lines(table)]
    for key in ("true_positive", "false_positive"):
        table = _curve_table(getattr(scenario.classifier, key), f"classifier.{key}")
        out += ["", f"[classifier.{key}]", *_lines(table)]
    out += ["", "[thresholds]", *_lines(dataclasses.asdict(scenario.thresholds))]
    start = scenario.start
    out += [
        "",
        "# omit [start] for the field centre at limits.max_altitude, at rest",
        "[start]",
        *_lines({k: [float(x) for x in getattr(start, k)] for k in _START_KEYS}),
    ]
    return "\n".join(out) + "\n"


def same(a: Scenario, b: Scenario) -> bool:
    """Whether two scenarios agree field by field (arrays by value)."""
    for f in dataclasses.fields(Scenario):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "start":
            if any(not np.array_equal(getattr(x, k), getattr(y, k)) for k in _START_KEYS):
                return False
        elif f.name == "prior" and (isinstance(x, RasterPrior) or isinstance(y, RasterPrior)):
            if not (
                isinstance(x, RasterPrior)
                and isinstance(y, RasterPrior)
                and np.array_equal(x.probabilities, y.probabilities)
            ):
                return False
        elif isinstance(x, MaskField) or isinstance(y, MaskField):
            if not (
                isinstance(x, MaskField)
                and isinstance(y, MaskField)
                and np.array_equal(x.mask, y.mask)
            ):
                return False
        elif x != y:
            return False
    return True
