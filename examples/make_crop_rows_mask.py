"""Make the suite's structured weed map ``ipp_opt/suite/crop_rows_mask.npy``.

A deterministic (fixed-seed) stand-in for a real weed map of an 80 x 80 m field at
0.5 m cells (160 x 160 cells, row 0 = south): crop rows running north-south every
1.5 m (every third column of cells), weeds mostly *between* the rows and a few *along*
them, a sparse background, and a handful of dense elliptical patches stretched along
the row direction (as tillage and harvesting drag them).  Run from the repository root::

    python examples/make_crop_rows_mask.py

and commit the ``.npy`` it writes; the suite's ``crop-rows-mask`` scenario reads it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SEED = 20
N = 160  # cells per side (80 m at 0.5 m)
ROW_EVERY = 3  # a crop row every 3 cells = 1.5 m
BACKGROUND = 0.004  # P(weed) of an inter-row cell outside the patches
IN_ROW_FACTOR = 0.25  # cells on a crop row are this much less likely to hold a weed
PATCHES = 7
PATCH_DENSITY = 0.35


def make_mask(seed: int = SEED) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:N, 0:N].astype(float)
    p = np.full((N, N), BACKGROUND)
    for _ in range(PATCHES):
        cx, cy = rng.uniform(15, N - 15, size=2)
        ax = rng.uniform(3, 8)  # across the rows (cells)
        ay = rng.uniform(8, 22)  # along the rows (cells)
        inside = ((x - cx) / ax) ** 2 + ((y - cy) / ay) ** 2 <= 1.0
        p[inside] = PATCH_DENSITY
    on_row = (np.arange(N) % ROW_EVERY == 0)[None, :].repeat(N, axis=0)
    p[on_row] *= IN_ROW_FACTOR
    return rng.random((N, N)) < p


def main() -> None:
    out = Path(__file__).resolve().parents[1] / "ipp_opt" / "suite" / "crop_rows_mask.npy"
    mask = make_mask()
    np.save(out, mask)
    print(f"wrote {out}: {mask.shape}, {int(mask.sum())} weed cells")


if __name__ == "__main__":
    main()
