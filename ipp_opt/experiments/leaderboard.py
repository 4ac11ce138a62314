"""The leaderboard of a suite study (or of one sweep): per scenario and formulation,
how close each formulation comes to the best, paired by seed.

Per scenario (a sweep folder; budget B), on the seeds every formulation finished:

- ``ratio`` at B/3, 2B/3 and B: the mean entropy over the lawnmower's mean entropy at
  that time (NaN without a ``lawnmower`` in the sweep);
- ``diff`` at the same three times: the mean paired difference of entropy (bits) to the
  scenario's *best* formulation (the lowest mean entropy at B), with a 95 % band
  simultaneous over the three times (:func:`~ipp_opt.experiments.stats.sup_t_band`,
  bootstrap drawn from a fixed seed, so the numbers are reproducible); 0 for the best;
- ``f1`` at B (mean), ``replan_median_s`` (the median ``wall_s`` over every replan of
  those trials) and ``rank`` (1 = lowest mean entropy at B; ties share the mean rank);

and over the suite each formulation's mean rank (over the scenarios it was run on).
:func:`write` puts ``leaderboard.md``, ``leaderboard.csv`` and ``leaderboard.png`` in a
folder; ``ipp-opt leaderboard DIR`` runs it (docs/suite.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_write_text, split_named

__all__ = [
    "CHECK_COLUMNS", "COLUMNS", "FRACTIONS", "check_rows", "fields_needed", "mean_ranks",
    "scenario_rows", "study_folders", "verdict", "write",
]  # fmt: skip

REFERENCE = "lawnmower"
FRACTIONS = (1 / 3, 2 / 3, 1.0)  # of the budget
TAGS = ("B/3", "2B/3", "B")
BAND_SEED = 0  # the bootstrap of the simultaneous bands: fixed, so reruns agree
COLUMNS = (
    "scenario", "formulation", "n", "entropy_B",
    "ratio_B3", "ratio_2B3", "ratio_B",
    "diff_B3", "diff_B3_low", "diff_B3_high",
    "diff_2B3", "diff_2B3_low", "diff_2B3_high",
    "diff_B", "diff_B_low", "diff_B_high",
    "f1_B", "replan_median_s", "rank",
)  # fmt: skip
_KEYS = ("B3", "2B3", "B")
TOLERANCE_PCT = 2.0  # the check's default: within 2 % of the best at every time
GREEDY = "information-none-nlp"  # the check's default F1 reference
CHECK_COLUMNS = (
    "scenario", "candidate", "n",
    "best_B3", "pct_B3", "pct_B3_high",
    "best_2B3", "pct_2B3", "pct_2B3_high",
    "best_B", "pct_B", "pct_B_high",
    "greedy", "f1_diff", "f1_diff_high", "within", "fields_needed",
)  # fmt: skip


def study_folders(paths) -> dict[str, list[Path]]:
    """``{scenario name: [sweep folders]}`` of one or several folders, in the order given.

    Each of ``paths`` is a suite study folder (its ``suite.json``'s scenarios, named as
    there), a sweep folder, or ``"NAME=FOLDER"`` (a sweep folder whose scenario is NAME;
    a path that exists is always taken as a path). The folders of one name are one
    scenario whose formulations are those of all of them, so formulations flown in
    separate sweeps are ranked and paired together. A folder without a name joins the
    named scenario it flies (its digest), else the other nameless folders of its scenario,
    named after the first of them. ``ValueError`` for a folder that is neither, a suite
    study without a sweep for one of its scenarios, a name that is not a label, a folder
    given twice, one name given to two different scenarios, a nameless folder that flies
    the scenario of two names, and a formulation in two folders of one scenario."""
    from ipp_opt.experiments.trials import read_settings

    named = _entries([paths] if isinstance(paths, str | Path) else paths)
    digests = {path: read_settings(path).scenario_sha256 for _, path, _ in named}
    groups: dict[str, list[Path]] = {}
    for name, path, given in sorted(named, key=lambda x: not x[2]):  # the named ones first
        if not given:
            same = [n for n, fs in groups.items() if digests[fs[0]] == digests[path]]
            if len(same) > 1:
                raise ValueError(
                    f"{path} flies the scenario of {', '.join(same)}; say which with NAME=FOLDER"
                )
            name = same[0] if same else name
        if name in groups and digests[groups[name][0]] != digests[path]:
            raise ValueError(
                f"the name {name!r} is given to two different scenarios ({groups[name][0]} and "
                f"{path}); name them apart with NAME=FOLDER"
            )
        groups.setdefault(name, []).append(path)
    first = {path: i for i, (_, path, _) in enumerate(named)}
    out = dict(sorted(groups.items(), key=lambda kv: min(first[p] for p in kv[1])))
    for folders in out.values():
        _specs(folders)  # a formulation in two folders of one scenario is refused here
    return out


def _entries(paths) -> list[tuple[str, Path, bool]]:
    """``(name, sweep folder, name given?)`` of every sweep folder in ``paths``."""
    from ipp_opt.experiments.sweep import SUITE_FILE, read_suite
    from ipp_opt.experiments.trials import LABEL

    named: list[tuple[str, Path, bool]] = []
    for item in paths:
        name, path = split_named(item)
        given = name is not None
        if given:
            if not LABEL.fullmatch(name):
                raise ValueError(
                    f"{item!r}: the name {name!r} must be letters, digits and . _ + - "
                    "(starting with a letter or digit)"
                )
        if not path.is_dir():
            raise ValueError(f"{item!r} is not a folder" if not given else
                             f"{item!r}: {path} is not a folder")  # fmt: skip
        if (path / SUITE_FILE).is_file():
            if given:
                raise ValueError(f"{item!r}: a suite study's scenarios have their names already")
            folders = [(e["name"], path / e["name"]) for e in read_suite(path)["scenarios"]]
            absent = [n for n, p in folders if not (p / "sweep.json").is_file()]
            if absent:
                raise ValueError(
                    f"{path}: the suite study has no sweep yet for {', '.join(absent)}"
                )
            named += [(n, p, True) for n, p in folders]
        elif (path / "sweep.json").is_file():
            named.append((name or path.resolve().name, path, given))
        else:
            raise ValueError(
                f"{path} is neither a suite study folder (suite.json) nor a sweep folder "
                "(sweep.json)"
            )
    seen: dict[Path, Path] = {}
    for _, path, _ in named:
        if path.resolve() in seen:
            raise ValueError(f"{path} is given twice (also as {seen[path.resolve()]})")
        seen[path.resolve()] = path
    return named


def _finished(folders, only=None) -> tuple[dict, list[str]]:
    """The trial records of the sweep folder(s) ``folders`` (one scenario) and the
    formulations with a finished trial (of ``only``, if given), in the sweeps' order;
    ``ValueError`` for a formulation in two of them."""
    from ipp_opt.experiments.trials import read_trials

    trials, order = {}, []
    for folder, spec in _specs(folders):
        trials.update(read_trials(folder, spec))
        order += spec.formulations
    ok = {f for (f, _), r in trials.items() if r["status"] == "ok"}
    return trials, [f for f in order if f in ok and (only is None or f in only)]


def _specs(folders) -> list[tuple]:
    """``(folder, SweepSpec)`` of each sweep folder; ``ValueError`` for a formulation in
    two of them."""
    from ipp_opt.experiments.trials import read_settings

    out, home = [], {}
    for folder in _folders(folders):
        spec = read_settings(folder)
        for f in spec.formulations:
            if f in home:
                raise ValueError(
                    f"formulation {f!r} is in both {home[f]} and {folder}; keep one of them"
                )
            home[f] = folder
        out.append((folder, spec))
    return out


def _folders(folder) -> list:
    return [folder] if isinstance(folder, str | Path) else list(folder)


def _label(folder) -> str:
    return Path(_folders(folder)[0]).resolve().name


def _checked_times(pc) -> list[int]:
    """Indices of B/3, 2B/3 and B on the paired curves' time grid (B its last time)."""
    budget = float(pc.grid[-1])
    return [int(np.argmin(np.abs(pc.grid - fr * budget))) for fr in FRACTIONS]


def scenario_rows(folder, scenario: str = "", only=None) -> list[dict]:
    """The leaderboard rows (:data:`COLUMNS`) of the sweep folder ``folder`` (or a list of
    sweep folders of one scenario), in rank order; ``only``: the formulations to rank
    (default: every one with a finished trial)."""
    from scipy.stats import rankdata

    from ipp_opt.experiments.compare import paired_curves
    from ipp_opt.experiments.stats import sup_t_band

    trials, names = _finished(folder, only)
    if not names:
        raise ValueError(f"{_label(folder)}: no finished trials")
    pc = paired_curves(_folders(folder), names, "entropy_bits")
    f1 = paired_curves(_folders(folder), names, "f1")
    idx = _checked_times(pc)
    ent = {f: pc.values[f][:, idx] for f in names}  # (n, 3)
    mean_b = np.array([ent[f][:, -1].mean() for f in names])
    best = names[int(np.argmin(mean_b))]
    ranks = rankdata(mean_b, method="average")
    ref = ent[REFERENCE].mean(axis=0) if REFERENCE in ent else np.full(3, np.nan)
    rows = []
    for i, f in enumerate(names):
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = ent[f].mean(axis=0) / ref
        d = ent[f] - ent[best]
        if f == best:
            mean, lo, hi = np.zeros(3), np.zeros(3), np.zeros(3)
        elif d.shape[0] >= 2:
            mean, lo, hi, _ = sup_t_band(d, np.random.default_rng(BAND_SEED))
        else:
            mean, lo, hi = d.mean(axis=0), np.full(3, np.nan), np.full(3, np.nan)
        walls = [
            rp["wall_s"]
            for s in pc.seeds
            for rp in trials[(f, s)]["summary"]["replans"]
            if rp.get("wall_s") is not None
        ]
        row = {
            "scenario": scenario or _label(folder),
            "formulation": f,
            "n": len(pc.seeds),
            "entropy_B": float(mean_b[i]),
            "f1_B": float(f1.values[f][:, -1].mean()),
            "replan_median_s": float(np.median(walls)) if walls else math.nan,
            "rank": float(ranks[i]),
        }
        for k, key in enumerate(_KEYS):
            row[f"ratio_{key}"] = float(ratio[k])
            row[f"diff_{key}"] = float(mean[k])
            row[f"diff_{key}_low"] = float(lo[k])
            row[f"diff_{key}_high"] = float(hi[k])
        rows.append(row)
    rows.sort(key=lambda r: (r["rank"], r["formulation"]))
    return rows


def check_rows(folder, candidate: str, scenario: str = "", tolerance: float = TOLERANCE_PCT,
               greedy: str = GREEDY, only=None) -> dict:  # fmt: skip
    """Is ``candidate`` within ``tolerance`` % of the best at B/3, 2B/3 and B, with F1 at B
    no worse than ``greedy``'s, on the sweep folder ``folder`` (or a list of sweep folders
    of one scenario)?

    At each time the best is the other formulation with the lowest mean entropy there
    (lawnmower included). ``pct_*``: the mean paired difference of entropy to it, in % of
    its mean; ``pct_*_high``: the upper end of a 95 % band simultaneous over the three
    times (:func:`~ipp_opt.experiments.stats.sup_t_band`, fixed seed). ``f1_diff``: the
    mean paired difference of F1 at B to ``greedy``'s, ``f1_diff_high`` the upper end of
    its 95 % t-interval (NaN without ``greedy``). ``within``: every ``pct_*_high <=
    tolerance`` and ``f1_diff_high >= 0`` (F1 not shown worse). ``fields_needed``: about
    how many fields the entropy bands would need to pass at the means and spreads
    measured (:func:`fields_needed`; ``n`` when they pass, ``inf`` when a mean is above
    ``tolerance``). ``only``: the formulations compared (default: all). Needs n >= 2
    seeds."""
    from scipy import stats as sps

    from ipp_opt.experiments.compare import paired_curves
    from ipp_opt.experiments.stats import sup_t_band

    _, names = _finished(folder, only)
    if candidate not in names:
        raise ValueError(f"{_label(folder)}: no finished trials of the candidate {candidate!r}")
    others = [f for f in names if f != candidate]
    if not others:
        raise ValueError(f"{_label(folder)}: nothing to check {candidate!r} against")
    pc = paired_curves(_folders(folder), names, "entropy_bits")
    if len(pc.seeds) < 2:
        raise ValueError(
            f"{_label(folder)}: the check needs at least 2 seeds every formulation finished"
        )
    idx = _checked_times(pc)
    cand = pc.values[candidate][:, idx]
    best = [min(others, key=lambda f, k=k: pc.values[f][:, i].mean()) for k, i in enumerate(idx)]
    ref = np.column_stack([pc.values[b][:, i] for b, i in zip(best, idx, strict=True)])
    with np.errstate(invalid="ignore", divide="ignore"):
        pct = 100.0 * (cand - ref) / ref.mean(axis=0)
    pct = np.where(np.isfinite(pct), pct, 0.0)
    mean, _, high, crit = sup_t_band(pct, np.random.default_rng(BAND_SEED))
    row = {"scenario": scenario or _label(folder), "candidate": candidate,
           "n": len(pc.seeds), "greedy": greedy if greedy in names else ""}  # fmt: skip
    for k, key in enumerate(_KEYS):
        row[f"best_{key}"] = best[k]
        row[f"pct_{key}"], row[f"pct_{key}_high"] = float(mean[k]), float(high[k])
    row["f1_diff"] = row["f1_diff_high"] = math.nan
    if row["greedy"] and greedy != candidate:
        f1 = paired_curves(_folders(folder), [candidate, greedy], "f1")
        d = f1.values[candidate][:, -1] - f1.values[greedy][:, -1]
        half = sps.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / math.sqrt(d.size)
        row["f1_diff"], row["f1_diff_high"] = float(d.mean()), float(d.mean() + half)
    f1_ok = math.isnan(row["f1_diff_high"]) or row["f1_diff_high"] >= 0.0
    row["within"] = bool(all(row[f"pct_{k}_high"] <= tolerance for k in _KEYS) and f1_ok)
    row["fields_needed"] = fields_needed(mean, pct.std(axis=0, ddof=1), crit, len(pc.seeds),
                                         tolerance)  # fmt: skip
    return row


def fields_needed(mean, sd, crit: float, n: int, tolerance: float = TOLERANCE_PCT) -> float:
    """How many fields the entropy part of the check needs at these means and spreads:
    the least n' with ``mean + crit · sd / sqrt(n') <= tolerance`` at every time (``n``
    when the band already passes; ``inf`` when a mean itself is above ``tolerance``, so
    no number of fields would pass). ``mean``, ``sd``: (K,) paired % differences' means and
    standard deviations; ``crit``: the band's critical value at ``n`` (it shrinks a little
    with more fields, so the figure errs high). An estimate, as good as the mean and the
    spread measured at ``n``."""
    mean, sd = np.asarray(mean, float), np.asarray(sd, float)
    if np.all(mean + crit * sd / math.sqrt(n) <= tolerance):
        return float(n)
    if np.any(mean >= tolerance):
        return math.inf
    return float(max(n, math.ceil(np.max((crit * sd / (tolerance - mean)) ** 2))))


def mean_ranks(rows: list[dict]) -> list[tuple[str, float, int]]:
    """``(formulation, mean rank, scenarios)`` over the suite, best first."""
    by: dict[str, list[float]] = {}
    for r in rows:
        by.setdefault(r["formulation"], []).append(r["rank"])
    out = [(f, float(np.mean(v)), len(v)) for f, v in by.items()]
    return sorted(out, key=lambda x: (x[1], x[0]))


def _num(v) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.6g}"


def _csv(rows) -> str:
    lines = [",".join(COLUMNS)]
    lines += [",".join(str(r[c]) if c in ("scenario", "formulation") else _num(r[c])
                       for c in COLUMNS) for r in rows]  # fmt: skip
    return "\n".join(lines) + "\n"


def _f(v, fmt) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def _markdown(rows, folders) -> str:
    text = [
        "# Leaderboard",
        "",
        f"{len(folders)} scenario(s). Per scenario, on the seeds every formulation finished: "
        "the entropy ratio to the lawnmower at B/3, 2B/3 and B (B the scenario's budget); "
        "the mean paired difference of entropy (bits) to the scenario's best formulation "
        "(lowest mean entropy at B) with a 95 % band simultaneous over the three times; F1 at "
        "B; the median replan wall time; the rank by mean entropy at B.",
        "",
        "## Mean rank over the suite",
        "",
        "| formulation | mean rank | scenarios |",
        "|---|---:|---:|",
    ]
    text += [f"| {f} | {m:.2f} | {k} |" for f, m, k in mean_ranks(rows)]
    for name in folders:
        sub = [r for r in rows if r["scenario"] == name]
        text += [
            "",
            f"## {name} (n = {sub[0]['n'] if sub else 0} seeds)",
            "",
            "| rank | formulation | ratio B/3 | ratio 2B/3 | ratio B | Δ best B/3 | Δ best 2B/3 "
            "| Δ best B | F1 at B | replan median s |",
            "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for r in sub:
            diffs = [
                f"{_f(r[f'diff_{k}'], '.1f')} [{_f(r[f'diff_{k}_low'], '.1f')}, "
                f"{_f(r[f'diff_{k}_high'], '.1f')}]"
                for k in _KEYS
            ]
            text.append(
                f"| {r['rank']:g} | {r['formulation']} | "
                + " | ".join(_f(r[f"ratio_{k}"], ".3f") for k in _KEYS)
                + " | "
                + " | ".join(diffs)
                + f" | {_f(r['f1_B'], '.3f')} | {_f(r['replan_median_s'], '.3g')} |"
            )
    return "\n".join(text) + "\n"


def _check_markdown(checks, tolerance) -> list[str]:
    name = checks[0]["candidate"]
    held = sum(c["within"] for c in checks)
    text = [
        "",
        f"## Check: {name} within {tolerance:g} % of the best",
        "",
        f"Within on {held} of {len(checks)} scenario(s). Per time, the best other formulation "
        f"and {name}'s mean paired difference to it in % of its mean entropy [upper end of a "
        "95 % band simultaneous over the three times]; F1 at B minus the greedy "
        "reference's [upper end of its 95 % interval]; *fields to pass*: where the entropy "
        "bands miss, about how many fields they would need at these means and spreads "
        f"(*never*: a mean is above {tolerance:g} %); *within*: every upper end at most "
        f"{tolerance:g} % and F1 not shown worse.",
        "",
        "| scenario | n | B/3 | 2B/3 | B | F1 − greedy's | fields to pass | within |",
        "|---|---:|---|---|---|---|---:|---|",
    ]
    for c in checks:
        cells = [
            f"{c[f'pct_{k}']:+.1f} % [{c[f'pct_{k}_high']:+.1f}] vs {c[f'best_{k}']}" for k in _KEYS
        ]
        f1 = (
            f"{c['f1_diff']:+.3f} [{c['f1_diff_high']:+.3f}] vs {c['greedy']}"
            if c["greedy"] and not math.isnan(c["f1_diff"])
            else "–"
        )
        text.append(
            f"| {c['scenario']} | {c['n']} | "
            + " | ".join(cells)
            + f" | {f1} | {_needed_text(c)} | {'yes' if c['within'] else '**no**'} |"
        )
    return text


def plot(rows, folders, path) -> None:
    """``leaderboard.png``: the entropy ratio to the lawnmower at B, scenario x
    formulation, and the mean ranks."""
    from matplotlib.figure import Figure

    order = [f for f, _, _ in mean_ranks(rows)]
    names = list(folders)
    grid = np.full((len(names), len(order)), np.nan)
    for r in rows:
        grid[names.index(r["scenario"]), order.index(r["formulation"])] = r["ratio_B"]
    fig = Figure(figsize=(8 + 0.9 * len(order), 2.5 + 0.45 * len(names)))
    a, b = fig.subplots(1, 2, gridspec_kw={"width_ratios": [max(len(order), 1), 3]})
    im = a.imshow(grid, cmap="viridis_r", aspect="auto")
    a.set_xticks(range(len(order)), order, rotation=45, ha="right")
    a.set_yticks(range(len(names)), names)
    for i in range(len(names)):
        for j in range(len(order)):
            if np.isfinite(grid[i, j]):
                a.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=7,
                       color="w")  # fmt: skip
    a.set_title("entropy at B / lawnmower's")
    fig.colorbar(im, ax=a)
    ranks = mean_ranks(rows)
    b.barh([f for f, _, _ in ranks][::-1], [m for _, m, _ in ranks][::-1])
    b.set_xlabel("mean rank (1 = best)")
    fig.tight_layout()
    tmp = Path(path).with_name(f".{Path(path).name}.tmp")
    fig.savefig(tmp, dpi=120, format="png")
    tmp.replace(path)


def _needed_text(check: dict) -> str:
    """The check row's ``fields_needed`` as printed: ``–`` (the bands pass), ``never``
    or ``≈ N``."""
    need = check["fields_needed"]
    if need <= check["n"]:
        return "–"
    return "never" if math.isinf(need) else f"≈ {int(need)}"


def verdict(check: dict, tolerance: float = TOLERANCE_PCT) -> str:
    """One line of a :func:`check_rows` row: within or not, the three upper ends, and
    where the bands miss, the fields they would need."""
    highs = ", ".join(
        f"{t} {check[f'pct_{k}_high']:+.1f} %" for t, k in zip(TAGS, _KEYS, strict=True)
    )
    word = "within" if check["within"] else "NOT within"
    line = (f"{check['scenario']}: {check['candidate']} {word} {tolerance:g} % of the best "
            f"(upper ends {highs})")  # fmt: skip
    need = check["fields_needed"]
    if need > check["n"]:
        line += (f"; a mean is above {tolerance:g} %, so more fields would not pass"
                 if math.isinf(need) else
                 f"; at these means and spreads about {int(need)} fields would pass")  # fmt: skip
    return line


def write(study, out=None, check: str | None = None, tolerance: float = TOLERANCE_PCT,
          greedy: str = GREEDY, only=None) -> tuple[tuple[Path, ...], list[dict]]:  # fmt: skip
    """Write ``leaderboard.md``, ``.csv`` and ``.png`` of the study folder ``study`` (or a
    list of suite study and sweep folders, :func:`study_folders`) into ``out`` (default:
    ``study``; needed with several folders); with ``check`` (a formulation's label) also
    ``check.csv`` and a check section in the Markdown (:func:`check_rows` per scenario);
    ``only``: the formulations to rank (default: all; each must have finished trials
    somewhere). Returns the paths written and the check rows (empty without ``check``)."""
    if not (isinstance(tolerance, (int, float)) and 0.0 <= tolerance < math.inf):
        raise ValueError(f"tolerance must be a finite percentage >= 0, got {tolerance!r}")
    several = not isinstance(study, str | Path)
    if several and len(study) == 1:
        study, several = study[0], False
    if several and out is None:
        raise ValueError(f"out (--out) is needed when reading {len(study)} folders")
    folders = study_folders(study)
    rows, checks = [], []
    for name, folder in folders.items():
        try:
            rows += scenario_rows(folder, name, only)
            if check is not None:
                checks.append(check_rows(folder, check, name, tolerance, greedy, only))
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
    absent = [f for f in only or () if f not in {r["formulation"] for r in rows}]
    if absent:
        raise ValueError(f"formulations: {', '.join(absent)} finished no trial in these folders")
    out = split_named(study)[1] if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    md, csv, png = (out / f"leaderboard.{x}" for x in ("md", "csv", "png"))
    atomic_write_text(csv, _csv(rows))
    text = _markdown(rows, folders)
    paths: tuple[Path, ...] = (md, csv, png)
    if checks:
        text += "\n".join(_check_markdown(checks, tolerance)) + "\n"
        lines = [",".join(CHECK_COLUMNS)]
        lines += [",".join(str(c[k]) if isinstance(c[k], str | bool) else _num(c[k])
                           for k in CHECK_COLUMNS) for c in checks]  # fmt: skip
        atomic_write_text(out / "check.csv", "\n".join(lines) + "\n")
        paths += (out / "check.csv",)
    atomic_write_text(md, text)
    plot(rows, folders, png)
    return paths, checks
