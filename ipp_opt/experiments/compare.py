"""Paired comparisons between formulations, across one or more sweep folders.

A claim that one formulation plans better than another needs differences paired by
seed (the same field, the same start), with confidence bands.  This module reads the
trial files of any number of sweeps (of the same scenario), keeps the seeds that
every compared formulation finished, and reports per time of the common grid the mean
difference ``formulation - baseline`` of a metric and its 95 % t-interval, the mean
ratio, and the share of fields where the formulation is better.

``ipp-opt compare DIR [DIR ...] --baseline NAME`` prints the table (see
docs/experiments.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ipp_opt.experiments.stats import BAND_RESAMPLES, curves, sup_t_band, t_interval, time_grid
from ipp_opt.experiments.trials import read_settings, read_trials

LOWER_IS_BETTER = {"entropy_bits": True}  # other metrics (rates, F-scores): higher is better


@dataclass(frozen=True, eq=False)
class PairedCurves:
    """``grid`` (K,) s; ``seeds`` the common seeds; ``values[name]`` (n, K) of the
    metric on those seeds, in the same order."""

    metric: str
    grid: np.ndarray
    seeds: tuple[int, ...]
    values: dict


def paired_curves(dirs, names=None, metric: str = "entropy_bits") -> PairedCurves:
    """The ``metric`` of ``names`` (default: every formulation found) on the seeds all
    of them finished, from the sweep folders ``dirs``.  The sweeps must share one
    scenario (checked by its digest)."""
    records: dict[str, dict[int, dict]] = {}
    digest, scenario = None, None
    for d in dirs:
        spec = read_settings(d)
        if digest is None:
            digest, scenario = spec.scenario_sha256, spec.scenario
        elif spec.scenario_sha256 != digest:
            raise ValueError(f"{d}: its scenario differs from the first sweep's; cannot pair")
        for (f, s), rec in read_trials(d, spec).items():
            if rec.get("status") == "ok":
                records.setdefault(f, {})[s] = rec
    if digest is None:
        raise ValueError("compare needs at least one sweep folder")
    names = list(records) if names is None else list(names)
    missing = [n for n in names if n not in records]
    if missing:
        raise ValueError(
            f"no finished trials of {', '.join(missing)} in {', '.join(map(str, dirs))}"
        )
    seeds = sorted(set.intersection(*(set(records[n]) for n in names)))
    if not seeds:
        raise ValueError(f"no seed is finished by all of {', '.join(names)}")
    grid = time_grid(scenario.budget_s, scenario.camera.period_s)
    values = {n: curves([records[n][s] for s in seeds], grid)[metric] for n in names}
    return PairedCurves(metric, grid, tuple(seeds), values)


def paired_table(pc: PairedCurves, baseline: str, times) -> list[dict]:
    """One row per (formulation, time), the baseline itself left out: the means of the
    formulation and of ``baseline``, the mean difference with its 95 % t-interval, the
    mean ratio with its interval, and the share of fields where the formulation is
    better (lower entropy; higher otherwise).  ``times`` (s) must lie in [0, budget]
    (each is reported at the nearest grid time)."""
    if baseline not in pc.values:
        raise ValueError(f"baseline {baseline!r} is not among {', '.join(pc.values)}")
    budget = float(pc.grid[-1])
    for t in times:
        if not 0.0 <= float(t) <= budget:
            raise ValueError(f"times: {float(t):g} s lies outside the mission, [0, {budget:g}] s")
    lower = LOWER_IS_BETTER.get(pc.metric, False)
    idx = [int(np.argmin(np.abs(pc.grid - t))) for t in times]
    base = pc.values[baseline][:, idx]
    rows = []
    for name, v in pc.values.items():
        if name == baseline:
            continue
        x = v[:, idx]
        d = x - base
        mean, lo, hi, n = t_interval(d)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.where(base != 0, x / np.where(base != 0, base, 1.0), np.nan)
        rmean, rlo, rhi, _ = t_interval(r)
        better = np.mean(d < 0, axis=0) if lower else np.mean(d > 0, axis=0)
        for k, t in enumerate(pc.grid[idx]):
            rows.append(
                {
                    "formulation": name,
                    "t": float(t),
                    "mean": float(np.mean(x[:, k])),
                    "baseline_mean": float(np.mean(base[:, k])),
                    "diff": float(mean[k]),
                    "diff_low": float(lo[k]),
                    "diff_high": float(hi[k]),
                    "ratio": float(rmean[k]),
                    "ratio_low": float(rlo[k]),
                    "ratio_high": float(rhi[k]),
                    "better": float(better[k]),
                    "n": int(n[k]),
                }
            )
    return rows


def paired_markdown(pc: PairedCurves, baseline: str, times) -> str:
    """A markdown table of :func:`paired_table`."""
    rows = paired_table(pc, baseline, times)
    head = (
        f"{pc.metric}, paired by seed against {baseline} over {len(pc.seeds)} fields "
        "(difference and ratio with 95 % t-intervals; better = share of fields)\n\n"
        "| formulation | t (s) | mean | baseline mean | − baseline [95 % CI] "
        "| ÷ baseline [95 % CI] | better |\n"
        "|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['formulation']} | {r['t']:.0f} | {r['mean']:.4g} | {r['baseline_mean']:.4g} | "
            f"{r['diff']:+.4g} [{r['diff_low']:+.4g}, {r['diff_high']:+.4g}] | "
            f"{r['ratio']:.3f} [{r['ratio_low']:.3f}, {r['ratio_high']:.3f}] | "
            f"{r['better']:.0%} |"
        )
    return "\n".join(lines) + "\n"


BANDS = ("pointwise", "simultaneous")


def never_worse(
    pc: PairedCurves,
    candidate: str,
    reference: str,
    t_from: float = 0.0,
    band: str = "pointwise",
    rng: np.random.Generator | None = None,
) -> bool:
    """Whether ``candidate`` is never significantly worse than ``reference`` at the
    grid times from ``t_from``: at each, the 95 % band of the paired difference does
    not lie wholly on the losing side (above 0 for entropy, below 0 otherwise).

    ``band="pointwise"``: a t-interval at each time (about 50 tests at 95 % over a
    300 s mission, so a chance flag somewhere is likely even with no difference);
    ``"simultaneous"``: the sup-t band over those times
    (:func:`~ipp_opt.experiments.stats.sup_t_band`, bootstrap draws from ``rng``,
    default ``default_rng(0)``), which flags some time by chance about 5 % of the
    time (with many fields; fewer than 2 are never flagged)."""
    return not worse_times(pc, candidate, reference, t_from, band, rng).size


def worse_times(
    pc: PairedCurves,
    candidate: str,
    reference: str,
    t_from: float = 0.0,
    band: str = "pointwise",
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """The grid times from ``t_from`` (s) at which ``candidate`` is significantly worse
    than ``reference``: the band (see :func:`never_worse`) lies wholly on the losing
    side."""
    t, d = _difference(pc, candidate, reference, t_from, band)
    return t[_losing(d, pc.metric, band, np.random.default_rng(0) if rng is None else rng)]


def flag_chance(
    pc: PairedCurves,
    candidate: str,
    reference: str,
    t_from: float = 0.0,
    band: str = "pointwise",
    flips: int = 400,
    rng: np.random.Generator | None = None,
) -> float:
    """How often :func:`worse_times` would flag some time from ``t_from`` if the two
    formulations were equally good: the share of ``flips`` random sign flips of the
    fields' paired difference curves (the paired randomisation null, which keeps the
    fields' spread, their exact zeros and the correlation over time) on which the band
    lies wholly on the losing side somewhere.  About 0.025 for one time; with many
    times far more pointwise, about 0.025 simultaneously.  Draws from ``rng`` (default
    ``default_rng(0)``)."""
    _, d = _difference(pc, candidate, reference, t_from, band)
    rng = np.random.default_rng(0) if rng is None else rng
    signs = (rng.choice([-1.0, 1.0], size=(d.shape[0], 1)) for _ in range(flips))
    hits = sum(bool(_losing(d * f, pc.metric, band, rng, 400).any()) for f in signs)
    return hits / flips


def _difference(pc: PairedCurves, candidate: str, reference: str, t_from: float, band: str):
    """``(times, d)``: the grid times from ``t_from`` and the paired differences there,
    (fields, times); ``band`` is checked."""
    if band not in BANDS:
        raise ValueError(f"band must be one of {BANDS}, got {band!r}")
    sel = pc.grid >= t_from
    return pc.grid[sel], pc.values[candidate][:, sel] - pc.values[reference][:, sel]


def _losing(d, metric: str, band: str, rng, resamples: int = BAND_RESAMPLES) -> np.ndarray:
    """(times,) bool: where the 95 % band of the mean of ``d`` lies wholly on the losing
    side (above 0 for entropy, below 0 for the other metrics)."""
    if band == "simultaneous":
        if d.shape[0] < 2:  # no spread to band: no flag, as the t-interval's NaN
            return np.zeros(d.shape[1], dtype=bool)
        _, lo, hi, _ = sup_t_band(d, rng, resamples=resamples)
    else:
        _, lo, hi, _ = t_interval(d)
    return lo > 0.0 if LOWER_IS_BETTER.get(metric, False) else hi < 0.0


def never_worse_markdown(pc: PairedCurves, baseline: str, t_from: float) -> str:
    """A markdown table: for each formulation, the times from ``t_from`` at which it is
    significantly worse than ``baseline``, with pointwise and with simultaneous 95 %
    bands ("none" when it never is)."""
    if baseline not in pc.values:
        raise ValueError(f"baseline {baseline!r} is not among {', '.join(pc.values)}")
    step = float(np.median(np.diff(pc.grid))) if pc.grid.size > 1 else 0.0
    lines = [
        f"times (s) from {t_from:g} s at which each is worse than {baseline} ({pc.metric}, "
        f"{len(pc.seeds)} fields, 95 % bands; chance: how often the pointwise intervals "
        "would flag some time if the two were equally good, from 400 sign flips)\n",
        "| formulation | pointwise | simultaneous | chance of a pointwise flag |",
        "|---|---|---|---|",
    ]
    for name in pc.values:
        if name == baseline:
            continue
        cells = [_spans(worse_times(pc, name, baseline, t_from, b), step) for b in BANDS]
        chance = flag_chance(pc, name, baseline, t_from)
        lines.append(f"| {name} | {cells[0]} | {cells[1]} | {chance:.0%} |")
    return "\n".join(lines) + "\n"


def _spans(times: np.ndarray, step: float) -> str:
    """``"110–115, 200"`` for grid times, runs of consecutive ones joined; ``"none"``."""
    if not times.size:
        return "none"
    runs, start = [], 0
    for i in range(1, times.size + 1):
        if i == times.size or times[i] - times[i - 1] > 1.5 * step:
            a, b = times[start], times[i - 1]
            runs.append(f"{a:g}" if a == b else f"{a:g}–{b:g}")
            start = i
    return ", ".join(runs)
