"""Statistics of a sweep, from its trial files alone.

Every trial's metrics are resampled on a common time grid — every camera period from
0 to the budget (and the budget itself) — as step functions: the map changes only
when an image is taken, so the value at ``t`` is that of the last row at or before
``t`` (and a mission that ended early holds its last value).  Per formulation and
grid time, for each metric: the mean and a 95 % t-interval over the trials.  With a
lawnmower in the sweep, each other formulation's metrics are also divided by the
lawnmower's on the same field (paired by seed) and the per-field ratios summarised
the same way (metric names ``<metric>_ratio_lawnmower``; pairs whose lawnmower value
is 0 are left out, so ``n`` says how many pairs remain).

Files: ``summary.csv`` (exactly ``formulation,t,metric,mean,ci_low,ci_high,n``),
``entropy_cdf.csv`` (``formulation,t,entropy_bits,cdf``: the seed paper's CDF of
entropy over a time histogram, the fraction of trials whose entropy at ``t`` is at
most the level) and ``summary.md`` (tables at three times, replan wall times,
failures, the trials used per formulation, version mixes and the planner's status
counts).  :func:`trial_problems` names the trials left out because their file is
missing or corrupt.
"""

from __future__ import annotations

import math
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_write_text

METRICS = ("entropy_bits", "classification_rate", "precision", "recall", "f1", "f2")
SUMMARY_COLUMNS = ("formulation", "t", "metric", "mean", "ci_low", "ci_high", "n")
CONFIDENCE = 0.95  # the seed paper's shaded bands are 95 % confidence bounds
REFERENCE = "lawnmower"  # ratios are taken to this formulation, paired by seed
RATIO_SUFFIX = "_ratio_lawnmower"
REPORT_TIMES_S = (100.0, 200.0, 300.0)  # the times of summary.md's tables (seed's budget)
CDF_LEVELS = 101  # entropy levels of the CDF table: 1 % steps of the range, ~1 MB a study
GRID_EPS_S = 1e-6  # s: a row this close after a grid time counts as at it (float rounding)
_LOW_CARDINALITY = 6  # status values with at most this many distinct values are counted


def time_grid(budget_s: float, period_s: float) -> np.ndarray:
    """(K,) seconds: 0, one camera period, ... up to the budget, and the budget."""
    n = int(math.floor(budget_s / period_s + GRID_EPS_S))
    t = np.arange(n + 1) * period_s
    if budget_s - t[-1] > GRID_EPS_S:
        t = np.append(t, budget_s)
    return t


def resample(t_rows, values, grid) -> np.ndarray:
    """(K,) step-function values on ``grid`` ((K,) s) of rows at ``t_rows`` ((R,) s,
    ascending, first at 0): the last row at or before each grid time."""
    t_rows = np.asarray(t_rows, float)
    idx = np.searchsorted(t_rows, np.asarray(grid, float) + GRID_EPS_S, side="right") - 1
    return np.asarray(values, float)[np.clip(idx, 0, len(t_rows) - 1)]


def t_interval(samples: np.ndarray, axis: int = 0):
    """``(mean, low, high, n)`` of a ``CONFIDENCE`` Student-t interval along ``axis``;
    NaN samples are left out, and the interval is NaN where n < 2."""
    from scipy import stats

    x = np.asarray(samples, float)
    n = np.sum(np.isfinite(x), axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns give NaN, as meant
        mean = np.nanmean(x, axis=axis) if x.size else np.full(n.shape, np.nan)
        sd = np.nanstd(x, axis=axis, ddof=1) if x.size else np.full(n.shape, np.nan)
        half = stats.t.ppf(0.5 + CONFIDENCE / 2, np.maximum(n - 1, 1)) * sd / np.sqrt(n)
    half = np.where(n >= 2, half, np.nan)
    return mean, mean - half, mean + half, n


BAND_RESAMPLES = 4000  # bootstrap resamples of a simultaneous band


def sup_t_band(
    samples: np.ndarray,
    rng: np.random.Generator,
    confidence: float = CONFIDENCE,
    resamples: int = BAND_RESAMPLES,
):
    """A *simultaneous* ``confidence`` band for the column means of ``samples`` (n, K):
    ``(mean, low, high, crit)`` such that all K means lie within their intervals at
    once with probability ``confidence`` (the sup-t band: ``mean ± crit · se``, where
    ``crit`` is the ``confidence`` quantile of ``max_k |m*_k - m_k| / se_k`` over
    bootstrap resamples of the rows, drawn from ``rng``).  A pointwise 95 % interval
    at each of many times flags some time by chance far more often than 5 %; this band
    does so about 5 % of the time (with many rows: the bootstrap is a large-sample
    method; ``crit`` is never below the pointwise t quantile).  Columns without spread
    (se = 0, e.g. t = 0, where every mission starts from the same map) have zero width
    and do not count in the maximum.  ``samples`` must be finite and have n >= 2
    rows."""
    x = np.asarray(samples, float)
    if x.ndim != 2 or x.shape[0] < 2 or not np.all(np.isfinite(x)):
        raise ValueError(f"samples must be a finite (n >= 2, K) array, got shape {x.shape}")
    n = x.shape[0]
    mean = x.mean(axis=0)
    se = x.std(axis=0, ddof=1) / math.sqrt(n)
    live = se > 0.0
    if not live.any():
        return mean, mean.copy(), mean.copy(), 0.0
    xl, ml, sl = x[:, live], mean[live], se[live]
    sup = np.empty(resamples)
    chunk = max(1, 2_000_000 // (n * xl.shape[1]))  # bound the memory of a batch
    for a in range(0, resamples, chunk):
        b = min(a + chunk, resamples)
        boot = xl[rng.integers(0, n, size=(b - a, n))].mean(axis=1)  # (b - a, K live)
        sup[a:b] = np.max(np.abs(boot - ml) / sl, axis=1)
    # never narrower than the pointwise t-interval: with few rows the bootstrap's
    # quantile falls below Student's and the band would flag too often
    from scipy import stats

    crit = max(float(np.quantile(sup, confidence)), float(stats.t.ppf(0.5 + confidence / 2, n - 1)))
    return mean, mean - crit * se, mean + crit * se, crit


def curves(records: list[dict], grid: np.ndarray) -> dict[str, np.ndarray]:
    """metric -> (trials, K) resampled values of ``records`` (ok trials) on ``grid``."""
    out = {m: np.empty((len(records), len(grid))) for m in METRICS}
    for i, rec in enumerate(records):
        cols = rec["metrics"]
        for m in METRICS:
            out[m][i] = resample(cols["t"], cols[m], grid)
    return out


def _ok_by_formulation(spec, trials):
    return {
        f: [trials[(f, s)] for s in spec.seeds if trials.get((f, s), {}).get("status") == "ok"]
        for f in spec.formulations
    }


def summary_rows(spec, trials) -> tuple[np.ndarray, list[tuple]]:
    """``(grid, rows)``: the time grid and the ``summary.csv`` rows (SUMMARY_COLUMNS)."""
    scenario = spec.scenario
    grid = time_grid(scenario.budget_s, scenario.camera.period_s)
    ok = _ok_by_formulation(spec, trials)
    per = {f: curves(recs, grid) for f, recs in ok.items()}
    seeds_of = {f: [r["seed"] for r in recs] for f, recs in ok.items()}
    rows = []
    for f in spec.formulations:
        blocks = [(m, per[f][m]) for m in METRICS]
        if REFERENCE in per and f != REFERENCE:
            common = sorted(set(seeds_of[f]) & set(seeds_of[REFERENCE]))
            ia = [seeds_of[f].index(s) for s in common]
            ib = [seeds_of[REFERENCE].index(s) for s in common]
            for m in METRICS:
                a, b = per[f][m][ia], per[REFERENCE][m][ib]
                with np.errstate(invalid="ignore", divide="ignore"):
                    ratio = np.where(b != 0, a / np.where(b != 0, b, 1.0), np.nan)
                blocks.append((m + RATIO_SUFFIX, ratio))
        for m, x in blocks:
            mean, lo, hi, n = t_interval(x)
            for k, t in enumerate(grid):
                rows.append((f, float(t), m, mean[k], lo[k], hi[k], int(n[k])))
    return grid, rows


def _num(v) -> str:
    v = float(v)
    return "nan" if math.isnan(v) else f"{v:.10g}"


def entropy_cdf(spec, trials, levels: int = CDF_LEVELS) -> list[tuple]:
    """``(formulation, t, entropy_bits, cdf)`` rows: for each grid time and each of
    ``levels`` entropy levels (shared by all formulations, evenly from the lowest to
    the highest entropy any trial had on the grid), the fraction of the formulation's
    trials at or below the level."""
    scenario = spec.scenario
    grid = time_grid(scenario.budget_s, scenario.camera.period_s)
    ent = {
        f: curves(recs, grid)["entropy_bits"]  # (trials, K)
        for f, recs in _ok_by_formulation(spec, trials).items()
        if recs
    }
    if not ent:
        return []
    lo = min(float(e.min()) for e in ent.values())
    hi = max(float(e.max()) for e in ent.values())
    e_levels = np.linspace(lo, hi, levels)
    rows = []
    for f, e in ent.items():
        cdf = (e[:, :, None] <= e_levels[None, None, :]).mean(axis=0)  # (K, L)
        for k, t in enumerate(grid):
            for j, level in enumerate(e_levels):
                rows.append((f, float(t), float(level), float(cdf[k, j])))
    return rows


def read_summary_csv(path) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """``summary.csv`` as (formulation, metric) -> columns ``t, mean, ci_low, ci_high, n``."""
    import csv

    out: dict = {}
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != SUMMARY_COLUMNS:
            raise ValueError(f"{path} does not have the columns {','.join(SUMMARY_COLUMNS)}")
        for row in reader:
            d = out.setdefault((row["formulation"], row["metric"]), {})
            for c in ("t", "mean", "ci_low", "ci_high", "n"):
                d.setdefault(c, []).append(float(row[c]))
    return {k: {c: np.array(v) for c, v in d.items()} for k, d in out.items()}


# ------------------------------------------------------------------------ summary.md


def _report_times(budget_s: float) -> list[float]:
    if budget_s >= REPORT_TIMES_S[-1] - GRID_EPS_S:
        return list(REPORT_TIMES_S)
    return [budget_s / 3, 2 * budget_s / 3, budget_s]


def _cell(mean, lo, hi, fmt) -> str:
    if math.isnan(mean):
        return "–"
    if math.isnan(lo):
        return format(mean, fmt)
    return f"{mean:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"


def _status_counts(records) -> Counter:
    values: dict[str, list] = {}
    for rec in records:
        for rp in rec["summary"]["replans"]:
            for k, v in rp["status"].items():
                values.setdefault(k, []).append(v)
    counts: Counter = Counter()
    for k, vs in values.items():
        distinct = {repr(v) for v in vs}
        if len(distinct) <= _LOW_CARDINALITY and all(
            v is None or isinstance(v, bool | str) for v in vs
        ):
            counts.update(f"{k}={v}" for v in vs)
        else:
            counts[k] += len(vs)
    return counts


def trial_problems(out, spec, trials) -> tuple[list, list]:
    """``(corrupt, missing)``: the (formulation, seed) trials of ``spec`` without a valid
    record in ``trials``, split by whether ``out`` holds a file for them (corrupt,
    truncated, or another sweep's) or none (not run yet, or deleted)."""
    from ipp_opt.experiments.trials import trial_path

    corrupt, missing = [], []
    for f, s in spec.trials():
        if (f, s) not in trials:
            (corrupt if trial_path(out, f, s).exists() else missing).append((f, s))
    return corrupt, missing


PROBLEM_NAMES = 3  # trials named in a line about missing or corrupt ones


def problems_text(corrupt, missing, names: int = PROBLEM_NAMES) -> str:
    """One line: ``"2 trials corrupt (lawnmower seed 1, ...) and 1 missing (...)"``, or ""."""

    def part(what, keys):
        shown = ", ".join(f"{f} seed {s}" for f, s in keys[:names])
        return f"{len(keys)} {what} ({shown}{', ...' if len(keys) > names else ''})"

    parts = [part(w, k) for w, k in (("corrupt", corrupt), ("missing", missing)) if k]
    if not parts:
        return ""
    n = len(corrupt) + len(missing)
    return f"{n} trial{'s' if n > 1 else ''} left out: " + " and ".join(parts)


def summary_markdown(spec, trials, rows, problems=None, resumed=()) -> str:
    """summary.md's text.  ``problems``: :func:`trial_problems`' ``(corrupt, missing)``
    (default: every trial without a record counts as missing); ``resumed``: the
    ``resumed_with`` entries of sweep.json (runs with other package versions)."""
    scenario = spec.scenario
    times = _report_times(scenario.budget_s)
    index = {(f, m, t): (mean, lo, hi, n) for f, t, m, mean, lo, hi, n in rows}
    grid = sorted({r[1] for r in rows})
    ok = _ok_by_formulation(spec, trials)
    lines = [
        "# Sweep summary",
        "",
        f"{len(spec.formulations)} formulations x {len(spec.seeds)} seeds, budget "
        f"{scenario.budget_s:g} s; mean and {CONFIDENCE:.0%} t-interval over the trials "
        f"(ratios: per field, to the {REFERENCE} on the same seed). Rebuilt from the trial "
        "files by `ipp-opt sweep --summarise`.",
        "",
        "## Trials used",
        "",
        "n: the ok trials in the statistics (failed, corrupt and missing ones are left out).",
        "",
        "| formulation | seeds | n (used) | failed | corrupt | missing |",
        "|---|---|---|---|---|---|",
    ]
    if problems is None:
        problems = ([], [(f, s) for f, s in spec.trials() if (f, s) not in trials])
    corrupt, missing = problems
    for f in spec.formulations:
        n_fail = sum(1 for s in spec.seeds if trials.get((f, s), {}).get("status") == "failed")
        n_bad = sum(1 for g, _ in corrupt if g == f)
        n_missing = sum(1 for g, _ in missing if g == f)
        lines.append(
            f"| {f} | {len(spec.seeds)} | {len(ok[f])} | {n_fail} | {n_bad} | {n_missing} |"
        )
    note = problems_text(corrupt, missing)
    if note:
        lines += ["", f"{note}; rerun the sweep to compute them."]
    for entry in resumed:
        changed = ", ".join(
            f"{k} {v['recorded']} → {v['installed']}" for k, v in entry["changed"].items()
        )
        lines += [
            "",
            f"**Mixed versions**: resumed after {entry['trials_done_before']} of "
            f"{entry['trials_total']} trials with {changed} (`--allow-version-change`; "
            "see sweep.json's `resumed_with`).",
        ]
    cols = [
        ("entropy_bits", "entropy [bits]", ".0f"),
        ("entropy_bits" + RATIO_SUFFIX, f"entropy / {REFERENCE}", ".3f"),
        ("classification_rate", "classification rate", ".3f"),
        ("f1", "F1", ".3f"),
        ("f2", "F2", ".3f"),
    ]
    for t_req in times:
        t = max([g for g in grid if g <= t_req + GRID_EPS_S], default=t_req)
        lines += ["", f"## At t = {t:g} s", ""]
        lines.append("| formulation | n | " + " | ".join(c[1] for c in cols) + " |")
        lines.append("|---|---|" + "---|" * len(cols))
        for f in spec.formulations:
            n = index.get((f, "entropy_bits", t), (0, 0, 0, 0))[3]
            cells = []
            for m, _, fmt in cols:
                v = index.get((f, m, t))
                cells.append("–" if v is None else _cell(v[0], v[1], v[2], fmt))
            lines.append(f"| {f} | {n} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Replans and failures",
        "",
        "Wall times are this run's timing (not part of summary.csv).",
        "",
        "| formulation | trials ok | failed | replans | replan wall s: mean | median | "
        "max | mission wall s: mean |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for f in spec.formulations:
        recs = ok[f]
        n_fail = sum(1 for s in spec.seeds if trials.get((f, s), {}).get("status") == "failed")
        walls = np.array([rp["wall_s"] for r in recs for rp in r["summary"]["replans"]], float)
        mission = np.array([r["summary"]["wall_s"] for r in recs], float)
        stat = ["–"] * 4
        if walls.size:
            stat[:3] = (f"{walls.mean():.3g}", f"{np.median(walls):.3g}", f"{walls.max():.3g}")
        if mission.size:
            stat[3] = f"{mission.mean():.3g}"
        lines.append(f"| {f} | {len(recs)} | {n_fail} | {walls.size} | " + " | ".join(stat) + " |")
    lines += [
        "",
        "## Planner statuses (counts over all replans)",
        "",
        "Keys of the replan records' `status`: values counted where few and short, "
        "presence otherwise (e.g. `fallback`, `rejected_*`).",
        "",
    ]
    for f in spec.formulations:
        counts = _status_counts(ok[f])
        text = ", ".join(f"`{k}` {v}" for k, v in sorted(counts.items())) or "–"
        lines.append(f"- **{f}**: {text}")
    failures = [
        (f, s, trials[(f, s)]["error"])
        for f, s in spec.trials()
        if trials.get((f, s), {}).get("status") == "failed"
    ]
    if failures:
        lines += ["", "## Failed trials", ""]
        lines += [f"- {f} seed {s}: {err}" for f, s, err in failures]
    return "\n".join(lines) + "\n"


def summarise(out) -> Path:
    """Rebuild ``summary.csv``, ``entropy_cdf.csv`` and ``summary.md`` in the sweep
    folder ``out`` from its ``sweep.json`` and trial files; returns summary.csv's path
    (:func:`summarise_report` also says which trials were left out).  Takes no lock:
    ``ipp-opt sweep --summarise`` and ``run_sweep`` hold the folder's."""
    return summarise_report(out)[0]


def summarise_report(out) -> tuple[Path, list, list]:
    """:func:`summarise`, returning ``(summary.csv's path, corrupt, missing)`` (the
    trials left out, see :func:`trial_problems`)."""
    from ipp_opt.experiments.trials import read_settings, read_settings_json, read_trials

    out = Path(out)
    spec = read_settings(out)
    trials = read_trials(out, spec)
    problems = trial_problems(out, spec, trials)
    resumed = read_settings_json(out).get("resumed_with") or []
    _, rows = summary_rows(spec, trials)
    text = [",".join(SUMMARY_COLUMNS)]
    text += [
        f"{f},{_num(t)},{m},{_num(mean)},{_num(lo)},{_num(hi)},{n}"
        for f, t, m, mean, lo, hi, n in rows
    ]
    path = atomic_write_text(out / "summary.csv", "\n".join(text) + "\n")
    cdf = ["formulation,t,entropy_bits,cdf"]
    cdf += [f"{f},{_num(t)},{_num(e)},{_num(c)}" for f, t, e, c in entropy_cdf(spec, trials)]
    atomic_write_text(out / "entropy_cdf.csv", "\n".join(cdf) + "\n")
    atomic_write_text(out / "summary.md", summary_markdown(spec, trials, rows, problems, resumed))
    return path, *problems
