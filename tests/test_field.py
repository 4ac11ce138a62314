"""Field geometry and ground-truth generators (issue 2, item 3)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from scipy.spatial import cKDTree

from ipp_opt import FieldSpec, MaskField, PoissonWeeds, Scenario, ThomasClusters

P_MIN = 1e-3  # smallest acceptable p-value of a goodness-of-fit test with a fixed seed


# --------------------------------------------------------------------------- FieldSpec


def test_field_shape_and_centres():
    f = FieldSpec(20.0, 10.0, 0.5)  # 40 columns east, 20 rows north
    assert f.shape == (20, 40)
    assert f.n_cells == 800
    xs, ys = f.cell_centres()
    assert xs.shape == (40,) and ys.shape == (20,)
    assert xs[0] == 0.25 and xs[-1] == 19.75
    assert ys[0] == 0.25 and ys[-1] == 9.75
    np.testing.assert_array_equal(f.centre, [10.0, 5.0])


def test_cells_of_points():
    f = FieldSpec()  # 0.5 m cells
    iy, ix = f.cells_of([[0.0, 0.0], [0.49, 0.51], [10.2, 3.7], [50.0, 50.0], [49.999, 0.0]])
    np.testing.assert_array_equal(ix, [0, 0, 20, 99, 99])  # far edge -> last column
    np.testing.assert_array_equal(iy, [0, 1, 7, 99, 0])
    with pytest.raises(ValueError, match="outside the field"):
        f.cells_of([[50.1, 3.0]])
    with pytest.raises(ValueError, match="outside the field"):
        f.cells_of([[3.0, -1e-9]])


# --------------------------------------------------------------------------- Poisson weeds


def expected_distinct_cells(n_weeds: int, n_cells: int) -> float:
    """Expected number of occupied cells when n_weeds fall uniformly in n_cells."""
    return n_cells * (1.0 - (1.0 - 1.0 / n_cells) ** n_weeds)


def test_poisson_is_deterministic_per_seed():
    f, w = FieldSpec(), PoissonWeeds()
    a = w.sample(f, np.random.default_rng(123))
    b = w.sample(f, np.random.default_rng(123))
    c = w.sample(f, np.random.default_rng(124))
    assert a.shape == (100, 100) and a.dtype == bool
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_poisson_cell_count_at_most_120_and_close_to_it():
    f, w = FieldSpec(), PoissonWeeds()
    counts = np.array([w.sample(f, np.random.default_rng(s)).sum() for s in range(60)])
    assert counts.max() <= 120
    assert counts.min() >= 112  # P(>= 8 collisions) with ~0.71 expected pairs is ~1e-7
    # the mean matches the occupancy formula: 10,000 (1 - (1 - 1e-4)^120) = 119.29
    mean_tol = 0.5  # about 5 standard errors (per-field sd ~0.85, 60 fields)
    assert abs(counts.mean() - expected_distinct_cells(120, 10_000)) < mean_tol


def test_poisson_mask_is_the_cells_of_the_positions():
    f, w = FieldSpec(), PoissonWeeds()
    xy = w.positions(f, np.random.default_rng(5))
    mask = w.sample(f, np.random.default_rng(5))
    assert xy.shape == (120, 2)
    assert np.all(xy >= 0) and np.all(xy[:, 0] < 50) and np.all(xy[:, 1] < 50)
    ix = np.floor(xy[:, 0] / 0.5).astype(int)  # independent cell lookup
    iy = np.floor(xy[:, 1] / 0.5).astype(int)
    expected = np.zeros((100, 100), bool)
    expected[iy, ix] = True
    np.testing.assert_array_equal(mask, expected)


def test_poisson_positions_are_uniform():
    f = FieldSpec(40.0, 20.0, 0.5)  # non-square: x and y scaled by their own extents
    xy = PoissonWeeds(count=20_000).positions(f, np.random.default_rng(2024))
    assert stats.kstest(xy[:, 0] / 40.0, "uniform").pvalue > P_MIN
    assert stats.kstest(xy[:, 1] / 20.0, "uniform").pvalue > P_MIN
    # 2-D: chi-square over an 8 x 8 grid of blocks
    counts, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=8, range=[[0, 40], [0, 20]])
    assert stats.chisquare(counts.ravel()).pvalue > P_MIN


def test_poisson_empty_field():
    mask = PoissonWeeds(count=0).sample(FieldSpec(), np.random.default_rng(0))
    assert mask.shape == (100, 100) and not mask.any()


# --------------------------------------------------------------------------- Thomas clusters


def mean_nn_distance(xy: np.ndarray) -> float:
    d, _ = cKDTree(xy).query(xy, k=2)
    return float(d[:, 1].mean())


def test_thomas_is_deterministic_and_inside_the_field():
    f, w = FieldSpec(), ThomasClusters()
    a = w.positions(f, np.random.default_rng(9))
    b = w.positions(f, np.random.default_rng(9))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (120, 2)
    assert np.all(a >= 0) and np.all(a <= 50)
    assert np.all((a > 0) & (a < 50))  # redrawn, not clipped onto the boundary
    mask = w.sample(f, np.random.default_rng(9))
    assert 0 < mask.sum() <= 120


def test_thomas_stays_inside_even_with_a_huge_spread():
    f = FieldSpec(10.0, 10.0, 0.5)
    xy = ThomasClusters(count=500, n_clusters=2, spread=1e4).positions(f, np.random.default_rng(3))
    assert xy.shape == (500, 2)
    assert np.all(xy >= 0) and np.all(xy <= 10)


def test_thomas_is_more_clustered_than_poisson():
    f = FieldSpec()
    ratios, cells = [], []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        poisson = PoissonWeeds().positions(f, rng)
        thomas = ThomasClusters().positions(f, rng)
        ratios.append(mean_nn_distance(thomas) / mean_nn_distance(poisson))
        cells.append((ThomasClusters().sample(f, np.random.default_rng(seed)).sum(),
                      PoissonWeeds().sample(f, np.random.default_rng(seed)).sum()))
    # Poisson: mean nearest-neighbour distance ~ 0.5 / sqrt(120 / 2500) = 2.3 m; six
    # clusters of ~20 weeds with 2.5 m spread: ~1 m
    assert max(ratios) < 0.7, ratios
    # clustered weeds share cells more often
    assert np.mean([t for t, _ in cells]) < np.mean([p for _, p in cells])


# --------------------------------------------------------------------------- user masks


def test_mask_field_from_array():
    m = np.zeros((100, 100), bool)
    m[3, 7] = True
    mf = MaskField(m)
    out = mf.sample(FieldSpec())
    np.testing.assert_array_equal(out, m)
    out[0, 0] = True  # a copy: the field's mask is untouched
    assert not mf.sample(FieldSpec())[0, 0]
    m[0, 1] = True  # MaskField copied its input
    assert not mf.mask[0, 1]
    assert MaskField(m.astype(np.uint8)).mask.dtype == bool


def test_mask_field_in_a_scenario():
    m = np.zeros((100, 100), bool)
    m[10:20, 30:35] = True
    truth = Scenario(weeds=MaskField(m)).sample_truth(np.random.default_rng(0))
    np.testing.assert_array_equal(truth, m)


@pytest.mark.parametrize("dtype", [bool, np.int64, np.float64])
def test_mask_field_from_npy(tmp_path, dtype):
    m = np.zeros((6, 4), bool)
    m[0, 0] = m[5, 3] = m[2, 1] = True
    path = tmp_path / "mask.npy"
    np.save(path, m.astype(dtype))
    loaded = MaskField.load(path)
    # .npy arrays keep the library's convention: row 0 is the southernmost row
    np.testing.assert_array_equal(loaded.sample(FieldSpec(2.0, 3.0, 0.5)), m)


def test_mask_field_from_png_orientation(tmp_path):
    from PIL import Image

    field = FieldSpec(2.0, 3.0, 0.5)  # (ny, nx) = (6, 4): image 4 px wide, 6 px tall
    pixels = np.zeros((6, 4), np.uint8)  # pixels[row, col], row 0 = image top = north
    pixels[0, 0] = 255  # north-west corner
    pixels[5, 3] = 255  # south-east corner
    pixels[1, 2] = 200  # brighter than half: weed
    pixels[4, 1] = 100  # darker than half: not weed
    path = tmp_path / "mask.png"
    Image.fromarray(pixels, mode="L").save(path)
    mask = MaskField.load(path).sample(field)
    expected = np.zeros((6, 4), bool)
    expected[5, 0] = True  # image top row = north = last array row
    expected[0, 3] = True
    expected[4, 2] = True
    np.testing.assert_array_equal(mask, expected)
    # the north-west cell's centre is (0.25, 2.75) m
    iy, ix = field.cells_of([[0.25, 2.75]])
    assert mask[iy[0], ix[0]]


def test_mask_field_from_rgb_png(tmp_path):
    from PIL import Image

    rgb = np.zeros((2, 3, 3), np.uint8)
    rgb[0, 2] = (255, 255, 255)
    path = tmp_path / "mask.png"
    Image.fromarray(rgb, mode="RGB").save(path)
    expected = np.zeros((2, 3), bool)
    expected[1, 2] = True
    np.testing.assert_array_equal(MaskField.load(path).mask, expected)


def test_mask_field_wrong_shape():
    mf = MaskField(np.zeros((3, 5), bool))
    with pytest.raises(ValueError, match=r"mask shape \(3, 5\).*\(100, 100\)"):
        mf.sample(FieldSpec())


@pytest.mark.parametrize(
    "values", [np.array([[0, 2], [1, 0]]), np.array([[0.0, 0.5]]), np.array([[0.0, np.nan]]),
               np.array([["a", "b"]])],
)
def test_mask_field_non_boolean(values):
    with pytest.raises(ValueError, match="booleans or 0/1"):
        MaskField(values)


def test_mask_field_non_boolean_npy(tmp_path):
    path = tmp_path / "bad.npy"
    np.save(path, np.array([[0.0, 0.3], [1.0, 0.0]]))
    with pytest.raises(ValueError, match=r"booleans or 0/1.*0\.3"):
        MaskField.load(path)


def test_mask_field_bad_dimensions_and_files(tmp_path):
    with pytest.raises(ValueError, match="2-D"):
        MaskField(np.zeros(5, bool))
    with pytest.raises(FileNotFoundError):
        MaskField.load(tmp_path / "missing.png")
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    with pytest.raises(ValueError, match="not a readable image"):
        MaskField.load(junk)
