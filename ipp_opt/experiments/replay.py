"""The replay file of a mission folder, ``replay.npz``: what the planner saw and chose at
every replan, compactly (NumPy's compressed archive, no pickled objects).

Keys (K replans, N images, (ny, nx) the field's grid; ragged per-replan point lists are
stacked with ``<name>_of`` (K, 2) int64 row ranges ``[start, end)``, ``[-1, -1]`` where a
replan has none):

====================  =======================================================================
``format``            ``"ipp-opt-replay"``; ``format_version``: 1
``formulation``       the formulation's name; ``seed`` (int64), ``budget_s``, ``cell_size_m``
``t``                 (K,) s, mission time of each replan
``path``              (K,) str, the plan flown: "greedy", "optimised" (or a variant of
                      either: "-retimed", "optimised-<a>"), a safe plan's kind,
                      "coverage" (lawnmower) or "fallback" (the previous plan's rest)
``belief``            (K, ny, nx) float32 log-odds of the map *before* each replan
``belief_final``      (ny, nx) float32 log-odds at the end
``truth``             (ny, nx) bool, the simulated ground truth
``images``            (N, 4) ``[t, x, y, z]`` (s, m) of every image
``image_window``      (N, 4) int64 ``[iy0, iy1, ix0, ix1]``: the cells each image saw;
                      ``image_logodds`` (Σ,) float32 their log-odds increments, row-major
                      per window (``image_of``: each image's range); applied in order
                      to the prior they give the maps (:meth:`Replay.map_after`)
``lattice``           (L, 3) m, the candidate viewpoints (stored once while they repeat)
``greedy``            (G, 3) m, the greedy viewpoints
``optimised``         (O, 3) m, the optimiser's viewpoints where they differ from greedy's
``waypoints``         (W, 3) m, the viewpoints of the plan flown (the lawnmower's corners)
``piece_coeffs``      (S, C, 3) and ``piece_times`` (S,): the flown pieces' segments, in
                      order (``piece_of``: each replan's segments); joined they are
                      ``trajectory.npz``'s path, bit for bit
====================  =======================================================================

Size (measured): the default mission (100 × 100 cells, 300 s, 6 replans, 61 images)
0.16 MB; ``ha4-fast-long`` (200 × 200 cells, 1,200 s, 14 replans of ``time-varying-none``,
241 images) 0.37 MB.  The maps dominate: 4 bytes per cell per replan before compression.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_write_bytes
from ipp_opt.trajectory import Trajectory

REPLAY_FILE = "replay.npz"
FILE_FORMAT = "ipp-opt-replay"
FILE_VERSION = 1
RAGGED = ("lattice", "greedy", "optimised", "waypoints")


@dataclass(frozen=True, eq=False)
class Replay:
    """A mission's replay, as read from ``replay.npz`` (see the module docstring).

    ``t`` (K,), ``path`` (K,), ``belief`` (K, ny, nx) float32; ``lattice``, ``greedy``,
    ``optimised``, ``waypoints``: per replan a (n, 3) array or None; ``pieces``: per
    replan the flown :class:`~ipp_opt.trajectory.Trajectory` (local time 0 = ``t[k]``).
    """

    formulation: str
    seed: int
    budget_s: float
    cell_size_m: float
    t: np.ndarray
    path: tuple[str, ...]
    belief: np.ndarray
    belief_final: np.ndarray
    truth: np.ndarray
    images: np.ndarray
    image_window: np.ndarray
    image_logodds: tuple
    lattice: tuple
    greedy: tuple
    optimised: tuple
    waypoints: tuple
    pieces: tuple

    @property
    def n_replans(self) -> int:
        return len(self.t)

    def trajectory(self) -> Trajectory:
        """The flown path: the pieces joined."""
        return Trajectory.concatenate(self.pieces)

    def map_after(self, grid, n_images: int):
        """Apply the first ``n_images`` images' increments to ``grid`` (an
        :class:`~ipp_opt.belief.OccupancyGrid`, e.g. the scenario's prior
        ``scenario.belief()``, changed in place) and return it."""
        from ipp_opt.sensor import Measurement

        for w, inc in zip(self.image_window[:n_images], self.image_logodds, strict=False):
            grid.apply(Measurement(tuple(int(v) for v in w), inc, 1.0))
        return grid

    def first_changed(self) -> int | None:
        """The first replan where the optimiser changed the plan and its plan was flown
        (None: no such replan)."""
        for k in range(self.n_replans):
            if self.optimised[k] is not None and self.path[k].startswith("optimised"):
                return k
        return None


def _ragged(lists) -> tuple[np.ndarray, np.ndarray]:
    """Stack per-replan (n, 3) arrays (or None) into rows and (K, 2) ranges; a list equal
    to the previous one is stored once (the lattice rarely changes)."""
    rows, of, n, last = [], [], 0, None
    for a in lists:
        if a is None:
            of.append((-1, -1))
            continue
        a = np.asarray(a, float).reshape(-1, 3)
        if last is not None and a.shape == last[0].shape and np.array_equal(a, last[0]):
            of.append(last[1])
            continue
        rows.append(a)
        of.append((n, n + len(a)))
        last, n = (a, of[-1]), n + len(a)
    stacked = np.concatenate(rows) if rows else np.zeros((0, 3))
    return stacked, np.array(of, dtype=np.int64).reshape(-1, 2)


def replay_arrays(result, cell_size_m: float) -> dict:
    """The arrays of ``replay.npz`` for a :class:`~ipp_opt.planning.mission.MissionResult`
    flown with ``replay=True``."""
    traces = result.replay
    if not traces:
        raise ValueError("the mission kept no replay: run it with run_mission(..., replay=True)")
    out = {
        "format": np.array(FILE_FORMAT),
        "format_version": np.array(FILE_VERSION, dtype=np.int64),
        "formulation": np.array(result.formulation),
        "seed": np.array(result.seed, dtype=np.int64),
        "budget_s": np.array(float(result.budget_s)),
        "cell_size_m": np.array(float(cell_size_m)),
        "t": np.array([tr.t for tr in traces], float),
        "path": np.array([tr.path for tr in traces], dtype=str),
        "belief": np.stack([tr.belief for tr in traces]).astype(np.float32),
        "belief_final": np.asarray(result.logodds, np.float32),
        "truth": np.asarray(result.truth, bool),
        "images": np.asarray(result.images, float).reshape(-1, 4),
    }
    ms = result.measurements or ()
    out["image_window"] = np.array([m.window for m in ms], np.int64).reshape(-1, 4)
    flat = [np.asarray(m.logodds, np.float32).ravel() for m in ms]
    out["image_logodds"] = np.concatenate(flat) if flat else np.zeros(0, np.float32)
    ends = np.cumsum([f.size for f in flat], dtype=np.int64)
    out["image_of"] = np.stack([ends - [f.size for f in flat], ends], axis=1).reshape(-1, 2)
    for name in RAGGED:
        out[name], out[f"{name}_of"] = _ragged([getattr(tr, name) for tr in traces])
    c = max(tr.piece.n_coeffs for tr in traces)
    pad = [np.pad(tr.piece.coeffs, ((0, 0), (0, c - tr.piece.n_coeffs), (0, 0))) for tr in traces]
    out["piece_coeffs"] = np.concatenate(pad)
    out["piece_times"] = np.concatenate([tr.piece.segment_times for tr in traces])
    ends = np.cumsum([tr.piece.n_segments for tr in traces])
    out["piece_of"] = np.stack([ends - [tr.piece.n_segments for tr in traces], ends], axis=1)
    return out


def write_replay(path, result, cell_size_m: float) -> Path:
    """Write ``result``'s replay to ``path`` (compressed, atomically)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **replay_arrays(result, cell_size_m))
    return atomic_write_bytes(path, buf.getvalue())


def read_replay(path) -> Replay:
    """Read ``replay.npz`` (a mission folder's or the file); ``ValueError`` naming the
    file if it is not one this version reads."""
    path = Path(path)
    if path.is_dir():
        path = path / REPLAY_FILE
    if not path.is_file():
        raise ValueError(
            f"{path}: no replay file (missions written by ipp-opt mission keep one; "
            "older folders have none: fly the mission again)"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, AttributeError):
        raise ValueError(f"{path}: not a replay .npz file") from None
    fmt, version = arrays.get("format"), arrays.get("format_version")
    if fmt is None or str(fmt) != FILE_FORMAT or version is None:
        raise ValueError(f"{path}: not a replay file (no format {FILE_FORMAT!r})")
    if not 1 <= int(version) <= FILE_VERSION:
        raise ValueError(f"{path}: format_version {int(version)} is not one this ipp-opt reads")
    try:
        return _replay(arrays)
    except (KeyError, ValueError, IndexError) as exc:
        raise ValueError(f"{path}: malformed replay file ({exc})") from None


def _replay(a: dict) -> Replay:
    k = len(a["t"])

    def split(name):
        rows, of = a[name], a[f"{name}_of"]
        return tuple(None if s < 0 else rows[s:e] for s, e in of)

    pieces = tuple(
        Trajectory(a["piece_coeffs"][s:e], a["piece_times"][s:e]) for s, e in a["piece_of"]
    )
    if not (len(a["path"]) == len(a["belief"]) == len(pieces) == k):
        raise ValueError(f"{k} replan times but {len(a['belief'])} maps and {len(pieces)} pieces")
    return Replay(
        formulation=str(a["formulation"]),
        seed=int(a["seed"]),
        budget_s=float(a["budget_s"]),
        cell_size_m=float(a["cell_size_m"]),
        t=a["t"],
        path=tuple(str(p) for p in a["path"]),
        belief=a["belief"],
        belief_final=a["belief_final"],
        truth=a["truth"],
        images=a["images"],
        image_window=a["image_window"],
        image_logodds=tuple(
            a["image_logodds"][s:e].reshape(w[1] - w[0], w[3] - w[2])
            for (s, e), w in zip(a["image_of"], a["image_window"], strict=True)
        ),
        pieces=pieces,
        **{name: split(name) for name in RAGGED},
    )
