"""Trial files and sweep settings: what a sweep folder holds, read and written.

``sweep.json`` (:class:`SweepSpec`, :func:`read_settings`) and the trial files
``trials/<formulation>/seed-<seed>.json`` (:func:`trial_record`, :func:`write_trial`,
:func:`read_trial`, :func:`read_trials`), the parsing of seed and formulation lists with
their bounds, and the package versions a sweep records. Running sweeps is
:mod:`ipp_opt.experiments.sweep`; summarising them is :mod:`ipp_opt.experiments.stats`;
both read the files through this module, which imports neither.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from ipp_opt._files import atomic_write_text

TRIAL_SCHEMA = "ipp-opt.trial/1"  # bump when a trial file's layout changes


SWEEP_SCHEMA = "ipp-opt.sweep/1"  # bump when sweep.json's layout changes


DEFAULT_TRIALS = 260  # the seed paper's number of simulated fields per configuration


# the seed paper's study: three objectives with local CMA-ES, three optimisers with the
# time-varying objective (time-varying-local is in both), and the lawnmower
DEFAULT_FORMULATIONS = (
    "information-local",
    "classification-local",
    "time-varying-none",
    "time-varying-local",
    "time-varying-global",
    "lawnmower",
)


VERSION_PACKAGES = ("ipp-opt", "numpy", "scipy", "cma", "toppra", "osqp", "casadi")


# bounds checked before anything is allocated or run: a typo such as --seeds 0-99999999
# would otherwise build a list of 10^8 trials and run for years
MAX_SEEDS = 100_000  # seeds of one sweep (the seed paper: 260)


MAX_TRIALS = 100_000  # formulations x seeds (about 5 CPU-days at the local CMA-ES's ~4 s)


MAX_SEED = 2**63 - 1  # as ipp-opt mission's --seed: SeedSequence entropy, 64-bit portable


TRIALS_DIR = "trials"


def parse_seeds(text: str) -> tuple[int, ...]:
    """Seeds from ``"0-259"``, ``"3"`` or ``"0,2,5-9"`` (ranges inclusive); at most
    :data:`MAX_SEEDS` of them, each at most :data:`MAX_SEED` (checked before any list is
    built)."""
    parts: list[tuple[int, int, str]] = []
    count = 0
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(
                f"--seeds must be like 0-259 or 0,3,5-9 (non-negative integers), got {text!r}"
            ) from None
        if a < 0 or b < a:
            raise ValueError(f"--seeds range {part!r} must satisfy 0 <= first <= last")
        if b > MAX_SEED:
            raise ValueError(f"--seeds {part!r}: seeds must lie in [0, 2^63 - 1]")
        count += b - a + 1
        if count > MAX_SEEDS:
            raise ValueError(
                f"--seeds {text!r} lists more than {MAX_SEEDS:,} seeds, the limit of one sweep"
            )
        parts.append((a, b, part))
    seeds = [s for a, b, _ in parts for s in range(a, b + 1)]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds lists a seed twice: {text!r}")
    return tuple(seeds)


def parse_formulations(text: str | Sequence[str]) -> tuple[str, ...]:
    """Formulation names from ``"a,b,c"`` (or a sequence), checked against the registry."""
    import formulations

    names = [n.strip() for n in text.split(",")] if isinstance(text, str) else list(text)
    if not names or any(not n for n in names):
        raise ValueError(f"--formulations must be comma-separated names, got {text!r}")
    if len(set(names)) != len(names):
        raise ValueError(f"--formulations lists a name twice: {text!r}")
    known = formulations.names()
    for n in names:
        if n not in known:
            raise ValueError(f"unknown formulation {n!r}; choose from: {', '.join(known)}")
    return tuple(names)


LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")
"""A formulation's name as a sweep label (a folder under ``trials/``)."""


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs: ``scenario_toml`` (a :class:`Scenario` as TOML text, see
    :mod:`ipp_opt.scenario_io`), formulation labels and seeds.

    ``formulation_toml``: per label, the formulation's resolved TOML text
    (:func:`ipp_opt.formulation_io.dumps`), which the workers read, or ``None`` for a
    registered formulation that is not a table of registered parts (the workers then look
    its name up, after importing the sweep's plugins); empty for a sweep recorded before
    formulations were tables (the names are looked up)."""

    scenario_toml: str
    formulations: tuple[str, ...]
    seeds: tuple[int, ...]
    formulation_toml: tuple[str | None, ...] = ()

    @classmethod
    def create(cls, scenario, formulations: Sequence, seeds: Sequence[int]) -> SweepSpec:
        """``formulations``: names (checked against the registry) or formulation objects
        (e.g. read from files), each labelled by its ``name``."""
        labels, tomls = resolve_formulations(formulations)
        if len(seeds) > MAX_SEEDS:
            raise ValueError(f"seeds: {len(seeds):,} seeds, more than the limit {MAX_SEEDS:,}")
        seeds = tuple(int(s) for s in seeds)
        if not seeds:
            raise ValueError("a sweep needs at least one seed")
        if any(not 0 <= s <= MAX_SEED for s in seeds) or len(set(seeds)) != len(seeds):
            raise ValueError(
                f"seeds must be distinct integers in [0, 2^63 - 1], got {_seed_text(seeds)}"
            )
        check_trial_count(len(labels), len(seeds))
        from ipp_opt import scenario_io

        return cls(scenario_io.dumps(scenario, inline_mask=True), labels, seeds, tomls)

    @property
    def scenario(self):
        from ipp_opt.scenario_io import loads

        return loads(self.scenario_toml, source="sweep scenario")

    @property
    def scenario_sha256(self) -> str:
        return hashlib.sha256(self.scenario_toml.encode()).hexdigest()

    def trials(self) -> list[tuple[str, int]]:
        """``(formulation, seed)`` pairs, seed-major (early results cover every formulation)."""
        return [(f, s) for s in self.seeds for f in self.formulations]

    def toml_of(self, label: str) -> str | None:
        """The resolved TOML text recorded for ``label`` (None: looked up by name)."""
        if not self.formulation_toml:
            return None
        return self.formulation_toml[self.formulations.index(label)]

    def shipped(self, label: str) -> str:
        """What a worker is given for ``label``: its TOML text, else its name."""
        text = self.toml_of(label)
        return label if text is None else text

    def formulation(self, label: str):
        """A fresh formulation object for ``label``, as the workers build it."""
        return build_formulation(self.shipped(label))

    def parts(self) -> dict[str, dict] | None:
        """``{label: {"toml": text or None, "sha256": its digest or None}}``, as
        ``sweep.json`` records them (None for a sweep recorded without them)."""
        if not self.formulation_toml:
            return None
        return {
            f: {"toml": t, "sha256": None if t is None else _sha256(t)}
            for f, t in zip(self.formulations, self.formulation_toml, strict=True)
        }


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def resolve_formulations(items: Sequence) -> tuple[tuple[str, ...], tuple[str | None, ...]]:
    """``(labels, resolved TOML texts)`` of names or formulation objects: names are
    checked against the registry (:func:`parse_formulations`), labels must be distinct
    folder names (:data:`LABEL`), and each formulation is written as its resolved table
    (``None`` for a registered one whose parts are not all registered kinds)."""
    import formulations
    from ipp_opt import formulation_io

    items = list(parse_formulations(items) if isinstance(items, str) else items)
    if not items:
        raise ValueError("a sweep needs at least one formulation")
    names = [x for x in items if isinstance(x, str)]
    if names:
        parse_formulations(names)
    labels, tomls = [], []
    for x in items:
        if isinstance(x, str):
            obj, label = formulations.get(x), x
        else:
            obj, label = x, getattr(x, "name", None)
            if not isinstance(label, str):
                raise ValueError(f"a formulation needs a name (its label), got {x!r}")
        if not LABEL.fullmatch(label):
            raise ValueError(
                f"formulation name {label!r} cannot label a sweep's trials: letters, digits "
                "and . _ + - only, starting with a letter or digit"
            )
        if label in labels:
            raise ValueError(f"formulation {label!r} is listed twice")
        try:
            text = formulation_io.dumps(obj)
        except ValueError:
            if not isinstance(x, str):
                raise
            text = None  # a registered formulation of unregistered parts: sent by name
        labels.append(label)
        tomls.append(text)
    return tuple(labels), tuple(tomls)


def build_formulation(shipped: str):
    """The formulation a worker flies: from its TOML text, or by name."""
    import formulations
    from ipp_opt import formulation_io

    if "\n" in shipped:
        return formulation_io.loads(shipped, source="sweep formulation")
    return formulations.get(shipped)


def check_trial_count(n_formulations: int, n_seeds: int) -> None:
    """Refuse more than :data:`MAX_TRIALS` trials (formulations x seeds)."""
    total = n_formulations * n_seeds
    if total > MAX_TRIALS:
        raise ValueError(
            f"{n_formulations} formulations x {n_seeds:,} seeds = {total:,} trials, more than "
            f"the limit {MAX_TRIALS:,} of one sweep; split the study into several --out folders"
        )


def versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for name in VERSION_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def recorded_versions(settings: dict) -> dict[str, str]:
    """The package versions of a sweep's latest run: the last ``resumed_with`` entry of
    ``sweep.json``, else its ``versions``."""
    resumed = settings.get("resumed_with") or []
    return dict(resumed[-1]["versions"] if resumed else settings.get("versions") or {})


def version_changes(recorded: dict, installed: dict) -> list[tuple[str, str, str]]:
    """``(package, recorded, installed)`` for each recorded package whose version differs."""
    return [
        (k, v, installed.get(k, "not installed"))
        for k, v in recorded.items()
        if installed.get(k, "not installed") != v
    ]


def read_schema_json(out, name: str, schema: str, what: str) -> dict:
    """``out/name`` as a dict whose ``schema`` is ``schema``; ``what`` names the folder in
    the message when the file is missing (e.g. ``"sweep folder"``)."""
    path = Path(out) / name
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{Path(out)} is not a {what} (no {name})") from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path} cannot be read: {exc}") from None
    if not isinstance(data, dict) or data.get("schema") != schema:
        raise ValueError(f"{path} is not an {schema} file")
    return data


def read_settings_json(out) -> dict:
    """``out/sweep.json`` as a dict (schema checked)."""
    return read_schema_json(out, "sweep.json", SWEEP_SCHEMA, "sweep folder")


def read_settings(out) -> SweepSpec:
    """The :class:`SweepSpec` stored in ``out/sweep.json``."""
    data = read_settings_json(out)
    try:
        labels = tuple(data["formulations"])
        parts = data.get("formulation_parts")
        tomls = () if parts is None else tuple(parts[f]["toml"] for f in labels)
        return SweepSpec(data["scenario"], labels, tuple(data["seeds"]), tomls)
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{Path(out) / 'sweep.json'} lacks its settings ({exc})") from None


def _seed_text(seeds) -> str:
    seeds = list(seeds)
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds))


def trial_path(out, formulation: str, seed: int) -> Path:
    return Path(out) / "trials" / formulation / f"seed-{int(seed)}.json"


def _canonical(payload: dict) -> bytes:
    return json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()


def trial_record(formulation, seed, scenario_toml, result=None, scenario=None, error=None) -> dict:
    """The trial file's object.

    Keys: ``schema``, ``formulation``, ``seed``, ``scenario_sha256``, ``status``
    (``"ok"``/``"failed"``), ``error`` (one line, or null), ``traceback``; for ok
    trials ``summary`` (the ``summary.json`` object, scenario included), ``metrics``
    (column name -> list, the ``metrics.csv`` columns; one row per image and one at
    the end of the flight, t in s) and ``images`` ((K, 4) ``[t, x, y, z]``, s and m).
    """
    from ipp_opt.experiments.results import METRICS_COLUMNS, summary

    rec = {
        "schema": TRIAL_SCHEMA,
        "formulation": formulation,
        "seed": int(seed),
        "scenario_sha256": hashlib.sha256(scenario_toml.encode()).hexdigest(),
    }
    if error is not None:
        lines = str(error).strip().splitlines() or [""]
        rec.update(
            status="failed",
            error=f"{type(error).__name__}: {lines[0]}",
            traceback="".join(traceback.format_exception(error)),
        )
        return rec
    cols = result.series()
    rec.update(
        status="ok",
        error=None,
        traceback=None,
        summary=summary(result, scenario=scenario),
        metrics={c: [float(v) for v in cols[c]] for c in METRICS_COLUMNS},
        images=[[float(v) for v in row] for row in result.images],
    )
    return rec


def write_trial(out, record: dict) -> Path:
    """Write ``record`` (with its checksum) atomically to its trial path."""
    path = trial_path(out, record["formulation"], record["seed"])
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {k: v for k, v in record.items() if k != "checksum"}
    full = {**body, "checksum": hashlib.sha256(_canonical(body)).hexdigest()}
    atomic_write_text(path, json.dumps(full) + "\n")
    return path


def read_trial(out, formulation: str, seed: int, scenario_sha256: str) -> dict | None:
    """The trial's record if its file is complete and belongs to this sweep, else None
    (missing, truncated, corrupt, wrong checksum, schema, trial or scenario)."""
    path = trial_path(out, formulation, seed)
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("schema") != TRIAL_SCHEMA:
        return None
    body = {k: v for k, v in rec.items() if k != "checksum"}
    if rec.get("checksum") != hashlib.sha256(_canonical(body)).hexdigest():
        return None
    if (
        rec.get("formulation") != formulation
        or rec.get("seed") != seed
        or rec.get("scenario_sha256") != scenario_sha256
        or rec.get("status") not in ("ok", "failed")
    ):
        return None
    return rec


def read_trials(out, spec: SweepSpec | None = None) -> dict[tuple[str, int], dict]:
    """Every valid trial record of the sweep in ``out``, keyed by (formulation, seed)."""
    spec = read_settings(out) if spec is None else spec
    digest = spec.scenario_sha256
    found = {}
    for f, s in spec.trials():
        rec = read_trial(out, f, s, digest)
        if rec is not None:
            found[(f, s)] = rec
    return found
