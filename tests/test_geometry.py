"""Tests of ipp_opt.geometry against independent oracles."""

import numpy as np

from ipp_opt.geometry import Polygon, rectangle, route


def test_smoke():
    r = rectangle(100, 50)
    assert r.area == 5000.0
    L = Polygon([[0, 0], [100, 0], [100, 40], [40, 40], [40, 100], [0, 100]], name="L")
    path = route([90, 20], [20, 90], L, [])
    assert path.shape == (3, 2)
    assert np.allclose(path[1], [40, 40], atol=1e-5)
