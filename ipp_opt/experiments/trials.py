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


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs: ``scenario_toml`` (a :class:`Scenario` as TOML text, see
    :mod:`ipp_opt.scenario_io`), formulation names and seeds."""

    scenario_toml: str
    formulations: tuple[str, ...]
    seeds: tuple[int, ...]

    @classmethod
    def create(cls, scenario, formulations: Sequence[str], seeds: Sequence[int]) -> SweepSpec:
        names = parse_formulations(formulations)
        if len(seeds) > MAX_SEEDS:
            raise ValueError(f"seeds: {len(seeds):,} seeds, more than the limit {MAX_SEEDS:,}")
        seeds = tuple(int(s) for s in seeds)
        if not seeds:
            raise ValueError("a sweep needs at least one seed")
        if any(not 0 <= s <= MAX_SEED for s in seeds) or len(set(seeds)) != len(seeds):
            raise ValueError(
                f"seeds must be distinct integers in [0, 2^63 - 1], got {_seed_text(seeds)}"
            )
        check_trial_count(len(names), len(seeds))
        from ipp_opt import scenario_io

        return cls(scenario_io.dumps(scenario, inline_mask=True), names, seeds)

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


def read_settings_json(out) -> dict:
    """``out/sweep.json`` as a dict (schema checked)."""
    path = Path(out) / "sweep.json"
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{Path(out)} is not a sweep folder (no sweep.json)") from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path} cannot be read: {exc}") from None
    if not isinstance(data, dict) or data.get("schema") != SWEEP_SCHEMA:
        raise ValueError(f"{path} is not an {SWEEP_SCHEMA} file")
    return data


def read_settings(out) -> SweepSpec:
    """The :class:`SweepSpec` stored in ``out/sweep.json``."""
    data = read_settings_json(out)
    try:
        return SweepSpec(data["scenario"], tuple(data["formulations"]), tuple(data["seeds"]))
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
