"""Tests of ipp_opt.geometry against independent oracles.

Oracles written here, not taken from the module: even-odd ray casting (PNPOLY), distance
to the boundary by dense sampling of the edges, dense sampling along segments and lines,
an 8-connected grid graph for shortest routes, and dense time sampling of trajectories.
"""

import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import ConvexHull

from ipp_opt.geometry import (
    Polygon,
    horizontal_chords,
    path_excursion,
    rectangle,
    route,
    separating_halfplane,
)
from ipp_opt.trajectory import ClosedFormMinSnap, Trajectory

PROPERTY = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
seeds = st.integers(0, 2**32 - 1)

L_SHAPE = [[0, 0], [100, 0], [100, 40], [40, 40], [40, 100], [0, 100]]


# ---------------------------------------------------------------------- oracles


def ray_inside(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Even-odd ray casting (PNPOLY), vectorised over points, loop over edges."""
    pts = np.atleast_2d(pts)
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), dtype=bool)
    n = len(poly)
    for i in range(n):
        xi, yi = poly[i]
        xj, yj = poly[i - 1]
        if yi == yj:
            continue
        hit = ((yi > y) != (yj > y)) & (x < (xj - xi) * (y - yi) / (yj - yi) + xi)
        inside ^= hit
    return inside


def edge_samples(poly: np.ndarray, per_edge: int = 2000) -> np.ndarray:
    s = np.linspace(0.0, 1.0, per_edge)
    nxt = np.roll(poly, -1, axis=0)
    return (poly[:, None, :] + s[None, :, None] * (nxt - poly)[:, None, :]).reshape(-1, 2)


def sampled_distance(poly: np.ndarray, pts: np.ndarray, per_edge: int = 2000):
    """Distance to the boundary by dense edge sampling, and its resolution bound."""
    samp = edge_samples(poly, per_edge)
    pts = np.atleast_2d(pts)
    d = np.empty(len(pts))
    for lo in range(0, len(pts), 200):
        q = pts[lo : lo + 200]
        d[lo : lo + 200] = np.sqrt(((q[:, None, :] - samp[None]) ** 2).sum(-1)).min(axis=1)
    edge_len = np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).max()
    return d, edge_len / (per_edge - 1) / 2


def shoelace(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# ---------------------------------------------------------------------- random polygons


def star_polygon(rng, centre=(50.0, 50.0), rmin=10.0, rmax=40.0, n=None):
    """A random star-shaped simple polygon (distinct angles, radii in [rmin, rmax])."""
    n = int(rng.integers(3, 13)) if n is None else n
    ang = (np.arange(n) + rng.uniform(0.1, 0.9, n)) * (2 * np.pi / n) + rng.uniform(0, 2 * np.pi)
    r = rng.uniform(rmin, rmax, n)
    return np.c_[centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)]


def l_shape(rng):
    """A random rotated and shifted L-shape (non-convex, one reflex vertex)."""
    w, h = rng.uniform(30, 80, 2)
    cw, ch = rng.uniform(0.2, 0.8, 2) * (w, h)
    pts = np.array([[0, 0], [w, 0], [w, h - ch], [w - cw, h - ch], [w - cw, h], [0, h]])
    th = rng.uniform(0, 2 * np.pi)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    return (pts - [w / 2, h / 2]) @ rot.T + [50, 50]


def random_polygon(seed):
    rng = np.random.default_rng(seed)
    return (l_shape(rng) if rng.random() < 0.3 else star_polygon(rng)), rng


# ---------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "verts, words",
    [
        ([[0, 0], [1, 1], [1, 0], [0, 1]], "self-intersecting"),  # bowtie
        ([[0, 0], [4, 0], [4, 4], [2, -1], [0, 4]], "self-intersecting"),
        ([[0, 0], [2, 0], [1, 0], [1, 1]], "not simple"),  # folds back
        ([[0, 0], [1, 1]], "at least 3"),
        ([[0, 0], [1, 1], [0, 0], [1, 1]], "zero area"),
        ([[0, 0], [1, np.nan], [2, 0]], "finite"),
        ([[0, 0], [1, np.inf], [2, 0]], "finite"),
        ([[0, 0], [1, 1], [2, 2]], "zero area"),  # collinear
        ([[0, 0], [1, 0], [2, 0], [3, 0]], "zero area"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "shape"),
        ("abc", "vertices"),
    ],
)
def test_bad_polygons_name_the_polygon(verts, words):
    with pytest.raises(ValueError, match=r"field\.no_fly\[1\]") as err:
        Polygon(verts, name="field.no_fly[1]")
    assert words in str(err.value)


def test_polygon_normalises_input():
    cw_closed = [[0, 0], [0, 1], [0, 1], [1, 1], [1, 0], [0, 0]]
    p = Polygon(cw_closed)
    assert p.n_vertices == 4
    assert shoelace(p.vertices) > 0  # counter-clockwise
    assert p.area == pytest.approx(1.0)
    assert p.bounds == (0.0, 0.0, 1.0, 1.0)
    assert p.is_convex
    assert not Polygon(L_SHAPE).is_convex
    with pytest.raises(ValueError):
        p.vertices[0, 0] = 5.0  # read-only
    src = np.array(L_SHAPE, dtype=float)
    q = Polygon(src)
    src[0, 0] = -7.0
    assert q.vertices.min() == 0.0  # a copy


def test_rectangle_and_argument_errors():
    r = rectangle(30, 20)
    assert r.name == "field.boundary"
    np.testing.assert_array_equal(r.vertices, [[0, 0], [30, 0], [30, 20], [0, 20]])
    for bad in (0, -1, float("nan"), "3", True):
        with pytest.raises(ValueError, match="size_x"):
            rectangle(bad, 1)
    with pytest.raises(ValueError, match="xy"):
        r.contains([[1, 2, 3]])
    with pytest.raises(ValueError, match="xy"):
        r.signed_distance([[1, np.nan]])
    with pytest.raises(ValueError, match="margin"):
        r.segment_inside([1, 1], [2, 2], margin=-1)
    with pytest.raises(ValueError, match="margin"):
        route([1, 1], [2, 2], r, [], margin=float("nan"))
    with pytest.raises(ValueError, match="zones"):
        route([1, 1], [2, 2], r, [L_SHAPE])
    with pytest.raises(ValueError, match="y"):
        horizontal_chords(r, float("inf"))
    with pytest.raises(ValueError, match="piece"):
        separating_halfplane([0, 0], [1, 0], L_SHAPE)
    traj = Trajectory(np.zeros((1, 2, 3)), [1.0])
    with pytest.raises(ValueError, match="keep"):
        path_excursion(traj, r, "in")
    with pytest.raises(ValueError, match="tol_m"):
        path_excursion(traj, r, "inside", tol_m=0)


# ---------------------------------------------------------------------- points


@PROPERTY
@given(seeds)
def test_contains_and_signed_distance_match_oracles(seed):
    verts, rng = random_polygon(seed)
    poly = Polygon(verts)
    pts = rng.uniform(0, 100, (300, 2))
    dist, res = sampled_distance(verts, pts, 1000)
    sd = poly.signed_distance(pts)
    inside = ray_inside(verts, pts)
    clear = dist > res + 1e-9  # the ray-casting oracle is reliable off the boundary
    np.testing.assert_array_equal(poly.contains(pts)[clear], inside[clear])
    assert np.all(np.abs(sd) <= dist + 1e-9)
    assert np.all(np.abs(sd) >= dist - res - 1e-9)
    assert np.all((sd < 0)[clear] == inside[clear])
    # the boundary belongs to the closed set
    on = edge_samples(verts, 7)
    assert poly.contains(on).all()
    assert np.abs(poly.signed_distance(on)).max() <= 1e-9
    assert poly.contains(on[0]).shape == (1,)


# ---------------------------------------------------------------------- segments


@PROPERTY
@given(seeds, st.sampled_from([0.0, 1.5]))
def test_segment_tests_match_dense_sampling(seed, margin):
    verts, rng = random_polygon(seed)
    poly = Polygon(verts)
    s = np.linspace(0, 1, 401)
    for _ in range(5):
        a, b = rng.uniform(0, 100, (2, 2))
        if rng.random() < 0.3:  # often both ends inside, so that "inside" is exercised
            tri = poly.triangles()[rng.integers(len(poly.triangles()))]
            a, b = (rng.dirichlet([1, 1, 1]) @ tri for _ in range(2))
        pts = a + s[:, None] * (b - a)
        dist, res = sampled_distance(verts, pts, 500)
        seg_res = np.linalg.norm(b - a) / 400 / 2
        inside = ray_inside(verts, pts)
        slack = res + seg_res + 1e-6
        got_in = poly.segment_inside(a, b, margin)
        got_out = poly.segment_outside(a, b, margin)
        if got_in:
            assert np.all(inside | (dist <= slack)) and dist.min() >= margin - slack
        if got_out:
            assert np.all(~inside | (dist <= slack)) and dist.min() >= margin - slack
        clearance = dist.min() - margin
        if clearance > slack + 1e-3:  # clearly clear on the samples: must be accepted
            assert got_in == bool(inside.all())
            assert got_out == bool((~inside).all())
        assert not (got_in and got_out and margin > 0)


def test_segment_along_and_through_the_boundary():
    L = Polygon(L_SHAPE)
    assert L.segment_inside([0, 0], [100, 0])  # along an edge
    assert L.segment_outside([0, 0], [100, 0])
    assert L.segment_inside([100, 40], [40, 40])
    assert L.segment_inside([50, 20], [40, 40])  # ends at the reflex vertex
    assert L.segment_inside([20, 60], [60, 20])  # through the reflex vertex, inside
    assert L.segment_inside([30, 50], [50, 30])  # touches the reflex vertex only
    assert not L.segment_inside([30, 50], [50, 45])  # cuts the notch
    assert not L.segment_inside([30, 70], [70, 30])
    assert L.segment_outside([50, 50], [100, 100])
    assert L.segment_outside([40, 100], [100, 40])  # touches the notch's corner only
    assert not L.segment_outside([-1, 50], [1, 50])
    assert L.segment_inside([1, 1], [1, 1])  # a point
    assert not L.segment_inside([10, 10], [20, 20], margin=11)
    assert L.segment_inside([10, 10], [20, 20], margin=10)  # exactly at the margin
    assert L.segment_outside([40, 101], [101, 40], margin=0.7)
    assert not L.segment_outside([40, 101], [101, 40], margin=0.8)


# ---------------------------------------------------------------------- chords


@PROPERTY
@given(seeds)
def test_horizontal_chords_match_dense_sampling(seed):
    verts, rng = random_polygon(seed)
    poly = Polygon(verts)
    xmin, ymin, xmax, ymax = poly.bounds
    for y in [*rng.uniform(ymin - 1, ymax + 1, 4), verts[0, 1], ymin, ymax]:
        chords = horizontal_chords(poly, y)
        assert chords.ndim == 2 and chords.shape[1] == 2
        if len(chords):
            assert np.all(chords[:, 1] > chords[:, 0])
            assert np.all(chords[1:, 0] > chords[:-1, 1])  # sorted and disjoint
        xs = np.linspace(xmin - 1, xmax + 1, 20001)
        pts = np.c_[xs, np.full_like(xs, y)]
        truth = ray_inside(verts, pts)
        in_chord = np.zeros(len(xs), dtype=bool)
        for x0, x1 in chords:
            in_chord |= (xs >= x0) & (xs <= x1)
        # the oracle is ambiguous only on the boundary: within 1e-6 of an edge crossing
        # x, or on a horizontal edge at height y
        ex = np.array([x for x0, x1 in chords for x in (x0, x1)] + [np.inf])
        clear = np.min(np.abs(xs[:, None] - ex[None]), axis=1) > 1e-6
        flat = (verts[:, 1] == y) & (np.roll(verts, -1, axis=0)[:, 1] == y)
        clear &= not flat.any()
        np.testing.assert_array_equal(in_chord[clear], truth[clear])
        ends = np.c_[chords.ravel(), np.full(chords.size, y)]
        assert poly.contains(ends).all()  # chord ends are on the boundary


def test_chords_of_the_l_shape():
    L = Polygon(L_SHAPE)
    np.testing.assert_allclose(horizontal_chords(L, 20), [[0, 100]])
    np.testing.assert_allclose(horizontal_chords(L, 40), [[0, 100]])  # along the edge
    np.testing.assert_allclose(horizontal_chords(L, 70), [[0, 40]])
    assert horizontal_chords(L, 100.5).shape == (0, 2)
    u = Polygon([[0, 0], [30, 0], [30, 30], [20, 30], [20, 10], [10, 10], [10, 30], [0, 30]])
    np.testing.assert_allclose(horizontal_chords(u, 20), [[0, 10], [20, 30]])
    np.testing.assert_allclose(horizontal_chords(u, 5), [[0, 30]])


# ---------------------------------------------------------------------- triangles, offsets


@PROPERTY
@given(seeds)
def test_triangulation_covers_the_polygon(seed):
    verts, _ = random_polygon(seed)
    poly = Polygon(verts)
    tris = poly.triangles()
    assert tris.shape == (len(verts) - 2, 3, 2)
    areas = np.array([shoelace(t) for t in tris])
    assert np.all(areas >= -1e-9)
    assert areas.sum() == pytest.approx(shoelace(poly.vertices), rel=1e-9)
    assert poly.contains(tris.mean(axis=1)).all()
    for t in tris:
        for i in range(3):
            assert poly.segment_inside(t[i], t[i - 1])


def test_triangulation_with_collinear_vertices():
    p = Polygon([[0, 0], [1, 0], [2, 0], [2, 2], [1, 2], [1, 1], [0, 1]])
    tris = p.triangles()
    assert tris.shape == (5, 3, 2)
    assert sum(shoelace(t) for t in tris) == pytest.approx(p.area)


@PROPERTY
@given(seeds, st.floats(-3.0, 3.0))
def test_offset_vertices_are_at_the_margin_from_both_edge_lines(seed, margin):
    verts, _ = random_polygon(seed)
    poly = Polygon(verts)
    off = poly.offset_vertices(margin)
    v = poly.vertices
    for i in range(len(v)):
        for a, b in ((v[i - 1], v[i]), (v[i], v[(i + 1) % len(v)])):
            e = (b - a) / np.linalg.norm(b - a)
            outward = np.array([e[1], -e[0]])
            assert (off[i] - a) @ outward == pytest.approx(margin, abs=1e-9)


# ---------------------------------------------------------------------- routes


def path_length(path):
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def assert_clear(path, region, zones, margin):
    for p, q in zip(path[:-1], path[1:], strict=True):
        if region is not None:
            assert region.segment_inside(p, q, margin)
        for z in zones:
            assert z.segment_outside(p, q, margin)
        # and on dense samples, with the independent oracles
        pts = p + np.linspace(0, 1, 200)[:, None] * (q - p)
        if region is not None:
            assert np.all(ray_inside(region.vertices, pts) | (region.signed_distance(pts) > -1e-6))
        for z in zones:
            assert not np.any(ray_inside(z.vertices, pts) & (z.signed_distance(pts) < -1e-6))


def test_route_on_the_l_shape_bends_at_the_inner_corner():
    L = Polygon(L_SHAPE)
    a, b = np.array([90.0, 20.0]), np.array([20.0, 90.0])
    path = route(a, b, L, [])
    assert path.shape == (3, 2)
    np.testing.assert_array_equal(path[0], a)
    np.testing.assert_array_equal(path[-1], b)
    np.testing.assert_allclose(path[1], [40, 40], atol=1e-5)
    assert_clear(path, L, [], 0.0)
    exact = np.linalg.norm(a - [40, 40]) + np.linalg.norm(b - [40, 40])
    assert path_length(path) == pytest.approx(exact, abs=1e-5)
    with_margin = route(a, b, L, [], margin=5.0)
    np.testing.assert_allclose(with_margin[1], [40 - 5.05, 40 - 5.05], atol=1e-5)
    assert_clear(with_margin, L, [], 5.0)


def test_route_straight_and_impossible():
    field = rectangle(100, 100)
    zone = Polygon([[40, 40], [60, 40], [60, 60], [40, 60]], name="field.no_fly[0]")
    straight = route([10, 10], [90, 20], field, [zone])
    np.testing.assert_array_equal(straight, [[10, 10], [90, 20]])
    assert route([10, 10], [50, 50], field, [zone]) is None  # b in the zone
    assert route([10, 10], [50, 39], field, [zone], margin=2) is None  # b too close
    assert route([-1, 10], [50, 20], field, [zone]) is None  # a outside the region
    wall = Polygon([[50, -10], [51, -10], [51, 110], [50, 110]])
    assert route([10, 10], [90, 10], field, [wall]) is None  # no connection
    around = route([10, 50], [90, 50], field, [zone], margin=1.0)
    assert len(around) == 4 and path_length(around) > 80
    assert_clear(around, field, [zone], 1.0)
    assert route([10, 50], [90, 50], None, [zone]) is not None  # unbounded region


def grid_route_length(region, zones, a, b, h=1.0):
    """Shortest 8-connected grid path (plus straight links from a and b to nearby grid
    nodes), every edge checked on dense samples with the ray-casting oracle."""
    xmin, ymin, xmax, ymax = region.bounds
    xs = np.arange(math.floor(xmin), math.ceil(xmax) + h, h)
    ys = np.arange(math.floor(ymin), math.ceil(ymax) + h, h)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    nodes = np.c_[gx.ravel(), gy.ravel()]
    nodes = np.vstack([a, b, nodes])
    n = len(nodes)

    def free(pts):
        ok = ray_inside(region.vertices, pts)
        for z in zones:
            ok &= ~ray_inside(z.vertices, pts)
        return ok

    # candidate edges: grid neighbours, and a, b to grid nodes within 2h
    nx, ny = len(xs), len(ys)
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pairs = []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        ok = (ii + di < nx) & (jj + dj >= 0) & (jj + dj < ny)
        src = 2 + ii[ok] * ny + jj[ok]
        dst = 2 + (ii[ok] + di) * ny + (jj[ok] + dj)
        pairs.append(np.c_[src, dst])
    for k in (0, 1):
        near = np.nonzero(np.linalg.norm(nodes[2:] - nodes[k], axis=1) <= 2 * h)[0] + 2
        pairs.append(np.c_[np.full(len(near), k), near])
    pairs = np.vstack(pairs)
    s = np.linspace(0, 1, 9)
    p, q = nodes[pairs[:, 0]], nodes[pairs[:, 1]]
    samples = (p[:, None, :] + s[None, :, None] * (q - p)[:, None, :]).reshape(-1, 2)
    ok = free(samples).reshape(len(pairs), len(s)).all(axis=1)
    pairs = pairs[ok]
    w = np.linalg.norm(nodes[pairs[:, 0]] - nodes[pairs[:, 1]], axis=1)
    g = coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
    return float(dijkstra(g, directed=False, indices=0)[1])


@settings(PROPERTY, max_examples=10)
@given(seeds)
@example(seed=409393722)  # a gap the 1 m grid cannot pass (CI, session 4)
def test_route_is_clear_and_near_a_grid_graph_shortest_path(seed):
    rng = np.random.default_rng(seed)
    region = Polygon(l_shape(rng) if rng.random() < 0.5 else star_polygon(rng, rmin=30, rmax=48))
    zones = []
    for _ in range(int(rng.integers(2, 6))):
        c = rng.uniform(25, 75, 2)
        zones.append(
            Polygon(star_polygon(rng, centre=c, rmin=4, rmax=14, n=int(rng.integers(3, 8))))
        )
    tri = region.triangles()
    ends = []
    for _ in range(200):
        t = tri[rng.choice(len(tri), p=np.abs([shoelace(x) for x in tri]) / region.area)]
        x = rng.dirichlet([1, 1, 1]) @ t
        if region.signed_distance(x)[0] < -0.5 and all(
            z.signed_distance(x)[0] > 0.5 for z in zones
        ):
            ends.append(x)
        if len(ends) == 30:
            break
    if len(ends) < 2:
        return
    ends = np.array(ends)
    far = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    i, j = np.unravel_index(np.argmax(far), far.shape)
    a, b = ends[i], ends[j]
    path = route(a, b, region, zones)
    grid = grid_route_length(region, zones, a, b)
    if path is None:
        assert not np.isfinite(grid)
        return
    assert path.shape[0] >= 2 and path.shape[1] == 2
    np.testing.assert_array_equal(path[0], a)
    np.testing.assert_array_equal(path[-1], b)
    assert_clear(path, region, zones, 0.0)
    length = path_length(path)
    assert length >= np.linalg.norm(b - a) - 1e-9
    if np.isfinite(grid):
        assert length <= grid + 0.5  # shortest: never beaten by a feasible grid path
        # an 8-connected path is at most 8.3 % longer where the grid can follow the
        # route; a gap narrower than the 1 m grid's steps needs a finer grid to pass
        if length < grid / 1.09 - 3.0:
            grid = grid_route_length(region, zones, a, b, h=0.25)
        assert length >= grid / 1.09 - 3.0
    margin_path = route(a, b, region, zones, margin=0.5)
    if margin_path is not None:
        assert_clear(margin_path, region, zones, 0.5)
        assert path_length(margin_path) >= length - 1e-6


def test_route_speed_about_100_vertices():
    rng = np.random.default_rng(3)
    region = Polygon(star_polygon(rng, (200, 200), 150, 200, 40))
    zones = [
        Polygon(star_polygon(rng, (200 + 90 * np.cos(t), 200 + 90 * np.sin(t)), 10, 25, 10))
        for t in np.linspace(0, 2 * np.pi, 6, endpoint=False)
    ]
    a, b = np.array([200.0, 200.0]), np.array([330.0, 200.0])
    route(a, b, region, zones)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        path = route(a, b, region, zones, margin=1.0)
        best = min(best, time.perf_counter() - t0)
    assert path is not None
    assert_clear(path, region, zones, 1.0)
    assert best < 0.2  # ~15 ms on a quiet machine; generous for loaded CI


# ---------------------------------------------------------------------- separation


@PROPERTY
@given(seeds)
def test_separating_halfplane_on_dense_samples(seed):
    rng = np.random.default_rng(seed)
    cloud = rng.normal(0, rng.uniform(1, 5), (12, 2)) + rng.uniform(-5, 5, 2)
    piece = cloud[ConvexHull(cloud).vertices]
    for _ in range(6):
        p, q = rng.uniform(-15, 15, (2, 2))
        res = separating_halfplane(p, q, piece)
        seg = p + np.linspace(0, 1, 2001)[:, None] * (q - p)
        boundary = edge_samples(piece, 500)
        fill = rng.dirichlet(np.ones(len(piece)), 500) @ piece
        hit = ray_inside(piece, seg)
        gap = np.sqrt(((seg[::10, None, :] - boundary[None]) ** 2).sum(-1)).min()
        if res is None:
            assert hit.any() or gap < 0.05
            continue
        n, c = res
        assert np.linalg.norm(n) == pytest.approx(1.0)
        assert not hit.any()
        assert np.all(seg @ n <= c + 1e-9)
        assert np.all(np.vstack([boundary, fill, piece]) @ n >= c - 1e-9)
        # max margin: the line is midway and the gap along n is the sets' distance
        lo, hi = (seg @ n).max(), (piece @ n).min()
        assert c - lo == pytest.approx(hi - c, abs=1e-9)
        assert hi - lo == pytest.approx(gap, abs=0.05)
        assert hi - lo <= gap + 1e-9


def test_separating_halfplane_cases():
    square = np.array([[2, -1], [4, -1], [4, 1], [2, 1]], dtype=float)
    n, c = separating_halfplane([0, -5], [0, 5], square)
    np.testing.assert_allclose(n, [1, 0], atol=1e-12)
    assert c == pytest.approx(1.0)
    assert separating_halfplane([3, 0], [3.5, 0], square) is None  # inside
    assert separating_halfplane([0, 0], [5, 0], square) is None  # through
    assert separating_halfplane([0, 1], [2, 1], square) is None  # touching
    n, c = separating_halfplane([0, 3], [1, 2], square)  # closest to the corner (2, 1)
    np.testing.assert_allclose(n, np.array([1, -1]) / np.sqrt(2), atol=1e-12)
    n, c = separating_halfplane([0, 0], [0, 1], [[3, 0]])  # a point
    np.testing.assert_allclose(n, [1, 0])
    assert c == pytest.approx(1.5)


# ---------------------------------------------------------------------- path excursion


def dense_depth(traj, poly, keep, n=20_000):
    """Oracle: depth on uniform time samples (knots included) and its resolution."""
    t = np.union1d(np.linspace(0, traj.duration, n), traj.knot_times)
    xy = traj(t)[:, :2]
    sgn = 1.0 if keep == "inside" else -1.0
    depth = sgn * poly.signed_distance(xy)
    k = int(np.argmax(depth))
    vmax = float(traj.max_speed().max())
    return float(depth[k]), float(t[k]), vmax * traj.duration / (n - 1) / 2


def random_trajectory(rng):
    k = int(rng.integers(3, 12))
    w = np.c_[rng.uniform(0, 100, (k, 2)), rng.uniform(10, 40, k)]
    times = rng.uniform(2.0, 8.0, k - 1)
    return ClosedFormMinSnap().solve(w, times).trajectory


@settings(PROPERTY, max_examples=40)
@given(seeds, st.sampled_from(["inside", "outside"]), st.sampled_from([1e-3, 1e-2]))
def test_path_excursion_matches_dense_sampling(seed, keep, tol):
    verts, rng = random_polygon(seed)
    if keep == "inside":
        verts = 50 + (verts - 50) * rng.uniform(1.0, 1.8)  # mostly inside, some crossings
    poly = Polygon(verts)
    if rng.random() < 0.3:  # random coefficients too (degree 3 to 9)
        s, cdeg = int(rng.integers(1, 8)), int(rng.integers(4, 11))
        coeffs = rng.normal(0, 30, (s, cdeg, 3)) / np.arange(1, cdeg + 1)[None, :, None]
        coeffs[0, 0, :2] += 50
        for k in range(1, s):  # continuous: each piece starts where the last one ends
            coeffs[k, 0] = coeffs[k - 1].sum(axis=0)
        traj = Trajectory(coeffs, rng.uniform(1, 5, s))
    else:
        traj = random_trajectory(rng)
    depth, t = path_excursion(traj, poly, keep, tol_m=tol)
    oracle, t_oracle, res = dense_depth(traj, poly, keep)
    if oracle > 1e-6:
        assert depth > 0
        assert oracle - tol - 1e-9 <= depth <= oracle + res + 1e-9
    if depth == 0:
        assert math.isnan(t)
        assert oracle <= 1e-9
    else:
        sgn = 1.0 if keep == "inside" else -1.0
        at_t = sgn * poly.signed_distance(traj(t)[:2])[0]
        assert at_t == pytest.approx(depth, abs=1e-9)  # the depth is reached at t
        assert 0 <= t <= traj.duration


def line_traj(p0, p1, duration=10.0, z=30.0):
    c = np.zeros((1, 2, 3))
    c[0, 0] = [*p0, z]
    c[0, 1] = [p1[0] - p0[0], p1[1] - p0[1], 0.0]
    return Trajectory(c, [duration])


def test_thin_sliver_between_coarse_samples_is_detected():
    # a 1 mm wide no-fly sliver; a 1 m grid of samples along the path never lands in it
    sliver = Polygon([[50.2, 0], [50.201, 0], [50.201, 100], [50.2, 100]], name="sliver")
    traj = line_traj([0.0, 50.0], [100.0, 50.0])
    coarse = traj(np.linspace(0, 10, 101))[:, :2]
    assert not sliver.contains(coarse).any()
    depth, t = path_excursion(traj, sliver, "outside", tol_m=1e-5)
    assert depth == pytest.approx(5e-4, abs=1e-5)
    assert traj(t)[0] == pytest.approx(50.2005, abs=1e-4)
    # a field with a 1 mm notch cut into it: the path leaves it for 1 mm
    field = Polygon(
        [
            [0, 0],
            [100, 0],
            [100, 100],
            [50.201, 100],
            [50.201, 40],
            [50.2, 40],
            [50.2, 100],
            [0, 100],
        ]
    )
    depth, _ = path_excursion(traj, field, "inside", tol_m=1e-5)
    assert depth == pytest.approx(5e-4, abs=1e-5)
    assert path_excursion(traj, rectangle(100, 100), "inside") == (
        0.0,
        pytest.approx(math.nan, nan_ok=True),
    )


def test_touching_the_boundary_is_not_an_excursion():
    field = rectangle(100, 100)
    # y = 50 + 200 τ - 200 τ²: apex touching y = 100 at τ = 0.5 (a double root)
    c = np.zeros((1, 3, 3))
    c[0, :, 0] = [0, 100, 0]
    c[0, :, 1] = [50, 200, -200]
    c[0, 0, 2] = 30
    touch = Trajectory(c, [10.0])
    depth, t = path_excursion(touch, field, "inside")
    assert depth == 0.0 and math.isnan(t)
    zone = Polygon([[0, 100], [100, 100], [100, 120], [0, 120]])
    assert path_excursion(touch, zone, "outside")[0] == 0.0
    # along an edge, inside and outside views both see no excursion
    along = line_traj([0.0, 0.0], [100.0, 0.0])
    assert path_excursion(along, field, "inside")[0] == 0.0
    assert path_excursion(along, field, "outside")[0] == 0.0
    # a slightly higher apex crosses by exactly 1 cm
    c2 = c.copy()
    c2[0, 0, 1] += 0.01
    depth, t = path_excursion(Trajectory(c2, [10.0]), field, "inside", tol_m=1e-6)
    assert depth == pytest.approx(0.01, abs=1e-6)
    assert t == pytest.approx(5.0, abs=1e-3)


def test_path_excursion_is_fast_when_nothing_crosses():
    rng = np.random.default_rng(7)
    w = np.c_[rng.uniform(10, 90, (21, 2)), np.full(21, 30.0)]
    traj = ClosedFormMinSnap().solve(w, np.full(20, 6.0)).trajectory
    field = Polygon(star_polygon(rng, rmin=75, rmax=80, n=12))  # 12 edges, near the path
    assert dense_depth(traj, field, "inside")[0] < -1.0
    zone = Polygon([[-50, -50], [-40, -50], [-40, -40], [-50, -40]])
    assert path_excursion(traj, field, "inside") == (0.0, pytest.approx(math.nan, nan_ok=True))
    best = math.inf
    for _ in range(20):
        t0 = time.perf_counter()
        path_excursion(traj, field, "inside")
        path_excursion(traj, zone, "outside")
        best = min(best, time.perf_counter() - t0)
    assert best < 0.05  # ~1 ms each on a quiet machine; generous for loaded CI
