"""coverage_area (exact union of disks) against closed forms, shapely and a grid; convex_hull_area.

Tolerances
----------
* Closed forms: 1e-12 relative (the method is exact up to rounding).
* shapely: ``Point.buffer(r, quad_segs=Q)`` is a regular polygon with ``m = 4 Q`` vertices *on*
  the circle, i.e. inscribed. Its union is a subset of the union of disks; scaling each polygon
  by ``1 / cos(pi / m)`` about its centre gives the circumscribed polygon, whose union is a
  superset. So ``A(inscribed) <= A <= A(circumscribed)`` holds exactly (no empirical
  tolerance); the bracket is ``(1/cos²(π/m) - 1) ≈ 9.4e-6`` relative wide at ``Q = 256``.
  Only floating-point slack of ``1e-9 N π r²`` is added.
* Grid of spacing ``h``: a cell whose centre is within ``r - h/√2`` of some disk centre lies
  inside the union; a cell meeting the union has its centre within ``r + h/√2`` of some disk
  centre. Counting both kinds brackets the area exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles.env_coverage import union_area
from scipy.spatial import ConvexHull, cKDTree
from shapely import affinity
from shapely.geometry import Point
from shapely.ops import unary_union

from swarm_env.tasks.coverage import convex_hull_area, coverage_area

QUAD_SEGS = 256
M = 4 * QUAD_SEGS


def lens_area(d: float, r: float) -> float:
    """Area of the intersection of two radius-r disks at distance d."""
    if d >= 2 * r:
        return 0.0
    return 2 * r * r * math.acos(d / (2 * r)) - 0.5 * d * math.sqrt(4 * r * r - d * d)


def shapely_bracket(pts: np.ndarray, r: float) -> tuple[float, float]:
    inner = [Point(p).buffer(r, quad_segs=QUAD_SEGS) for p in pts]
    k = 1.0 / math.cos(math.pi / M)
    outer = [
        affinity.scale(poly, k, k, origin=tuple(p)) for poly, p in zip(inner, pts, strict=True)
    ]
    return unary_union(inner).area, unary_union(outer).area


def grid_bracket(pts: np.ndarray, r: float, cells: int) -> tuple[float, float]:
    lo = pts.min(axis=0) - r
    hi = pts.max(axis=0) + r
    side = float((hi - lo).max())
    h = side / cells
    xs = lo[0] + (np.arange(cells) + 0.5) * h
    ys = lo[1] + (np.arange(cells) + 0.5) * h
    gx, gy = np.meshgrid(xs, ys)
    dmin, _ = cKDTree(pts).query(np.column_stack([gx.ravel(), gy.ravel()]))
    half_diag = h / math.sqrt(2)
    inside = np.count_nonzero(dmin <= r - half_diag)
    touching = np.count_nonzero(dmin <= r + half_diag)
    return inside * h * h, touching * h * h


def configurations() -> list[tuple[str, np.ndarray, float]]:
    rng = np.random.default_rng(12345)
    out: list[tuple[str, np.ndarray, float]] = []
    out.append(("cluster", rng.normal(0, 1.0, (25, 2)), 0.6))
    out.append(("sparse", rng.uniform(-20, 20, (30, 2)), 0.5))
    far = np.array([[0, 0], [10, 0], [0, 10], [-10, -10]], dtype=float)
    out.append(("disjoint", far, 1.0))
    out.append(("identical", np.repeat([[1.5, -2.0]], 7, axis=0), 0.8))
    base = rng.uniform(-2, 2, (10, 2))
    nested = np.concatenate([base, base + 1e-9, base[:4]])  # near-coincident and exact copies
    out.append(("nested", nested, 0.7))
    ring_t = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = 3.0 * np.column_stack([np.cos(ring_t), np.sin(ring_t)])
    out.append(("ring_with_hole", ring, 0.9))  # union has a hole in the middle
    chain = np.column_stack([np.arange(6) * 2.0, np.zeros(6)])
    out.append(("tangent_chain", chain, 1.0))
    grid = np.array([[i, j] for i in range(5) for j in range(5)], dtype=float)
    out.append(("lattice", grid, 0.5 * math.sqrt(2)))  # four circles through each cell centre
    offset = rng.normal(0, 1.0, (20, 2)) + 1e6  # far from the origin: cancellation
    out.append(("far_offset", offset, 0.6))
    big = rng.uniform(0, 15, (200, 2))  # k-d tree path
    out.append(("large", big, 0.75))
    return out


CONFIGS = configurations()


@pytest.mark.parametrize("r", [0.3, 1.0, 2.5])
def test_single_disk(r: float) -> None:
    area = coverage_area([[0.3, -0.7]], r)
    assert area == pytest.approx(math.pi * r * r, rel=1e-12)


@pytest.mark.parametrize("d", [0.0, 1e-7, 0.2, 1.0, 1.7, 1.999999, 2.0, 2.5])
def test_two_disks_match_lens_formula(d: float) -> None:
    r = 1.0
    expected = 2 * math.pi - lens_area(d, r)
    pts = np.array([[0.0, 0.0], [d * 0.6, d * 0.8]])
    assert coverage_area(pts, r) == pytest.approx(expected, rel=1e-12)


def test_empty_and_identical() -> None:
    assert coverage_area(np.zeros((0, 2)), 1.0) == 0.0
    area = coverage_area(np.ones((9, 2)), 0.5)
    assert area == pytest.approx(math.pi * 0.25, rel=1e-12)


def test_three_collinear_overlapping_disks() -> None:
    # Disks at 0, 1, 2 on a line, r = 1. Disks 0 and 2 are tangent, so their intersection
    # (and the triple one) has zero area: inclusion-exclusion leaves the two lenses.
    r = 1.0
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    expected = 3 * math.pi - 2 * lens_area(1.0, r)
    assert coverage_area(pts, r) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(("name", "pts", "r"), CONFIGS, ids=[c[0] for c in CONFIGS])
def test_against_shapely_bracket(name: str, pts: np.ndarray, r: float) -> None:
    a = coverage_area(pts, r)
    centred = pts - pts.mean(axis=0)  # shapely in far-offset coordinates loses digits
    lo, hi = shapely_bracket(centred, r)
    slack = 1e-9 * len(pts) * math.pi * r * r
    assert lo - slack <= a <= hi + slack, (name, lo, a, hi)


@pytest.mark.parametrize(
    ("name", "pts", "r"),
    [c for c in CONFIGS if c[0] in {"cluster", "ring_with_hole", "nested", "lattice"}],
    ids=lambda v: v if isinstance(v, str) else "",
)
def test_against_grid_bracket(name: str, pts: np.ndarray, r: float) -> None:
    a = coverage_area(pts, r)
    lo, hi = grid_bracket(pts, r, cells=700)
    assert lo <= a <= hi, (name, lo, a, hi)


def test_kernel_matches_the_oracle_on_random_swarms() -> None:
    # Same formulas, different summation order and pair search: agreement to rounding, 1e-12
    # relative (the old twin test's tolerance).
    rng = np.random.default_rng(11)
    for k in range(150):
        n = int(rng.integers(2, 120))
        pts = rng.normal(0, rng.uniform(0.5, 5), (n, 2))
        if k % 3 == 0:  # coincident groups
            pts[rng.integers(0, n, n // 2)] = pts[rng.integers(0, n)]
        r = float(rng.uniform(0.1, 2.0))
        assert coverage_area(pts, r) == pytest.approx(union_area(pts, r), rel=1e-12)


@pytest.mark.parametrize("name", ["cluster", "nested", "ring_with_hole", "lattice", "large"])
def test_kernel_matches_the_oracle_on_the_configurations(name: str) -> None:
    _, pts, r = next(c for c in CONFIGS if c[0] == name)
    assert coverage_area(pts, r) == pytest.approx(union_area(pts, r), rel=1e-12)


def test_swarm_wider_than_the_cell_grid() -> None:
    # More than 1e9 disk diameters across: the cells widen instead of overflowing their keys.
    # Two far clusters add up to the sum of their separate areas.
    rng = np.random.default_rng(3)
    a = rng.normal(0.0, 1.0, (12, 2))
    b = rng.normal(0.0, 1.0, (9, 2))
    far = np.vstack([a - [3e9, 0.0], b + [3e9, 1e9]])
    want = coverage_area(a, 0.7) + coverage_area(b, 0.7)
    assert coverage_area(far, 0.7) == pytest.approx(want, rel=1e-6)


points_2d = st.lists(
    st.tuples(
        st.floats(-5, 5, allow_nan=False, allow_infinity=False),
        st.floats(-5, 5, allow_nan=False, allow_infinity=False),
    ),
    min_size=1,
    max_size=25,
)


@settings(max_examples=60, deadline=None)
@given(points_2d, st.floats(0.1, 3.0), st.floats(0, 2 * math.pi), st.integers(0, 2**32 - 1))
def test_rigid_motion_and_permutation_invariance(
    pts: list[tuple[float, float]], r: float, angle: float, seed: int
) -> None:
    p = np.array(pts)
    a = coverage_area(p, r)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    perm = np.random.default_rng(seed).permutation(len(p))
    b = coverage_area(p[perm] @ rot.T + np.array([3.0, -7.0]), r)
    # Coincident points may separate by rounding under rotation; that changes the area by
    # at most the lens deficit of two disks ~1e-15 apart.
    assert b == pytest.approx(a, rel=1e-9, abs=1e-9)
    assert math.pi * r * r * (1 - 1e-12) <= a <= len(p) * math.pi * r * r * (1 + 1e-12)


@settings(max_examples=60, deadline=None)
@given(points_2d, st.floats(-5, 5), st.floats(-5, 5), st.floats(0.1, 3.0))
def test_adding_a_disk_adds_between_zero_and_one_disk(
    pts: list[tuple[float, float]], x: float, y: float, r: float
) -> None:
    p = np.array(pts)
    a = coverage_area(p, r)
    b = coverage_area(np.vstack([p, [[x, y]]]), r)
    tol = 1e-9 * len(p) * math.pi * r * r
    assert a - tol <= b <= a + math.pi * r * r + tol


@pytest.mark.parametrize(
    ("positions", "r", "match"),
    [
        (np.zeros((3, 3)), 1.0, r"\(N, 2\)"),
        (np.zeros(4), 1.0, r"\(N, 2\)"),
        ([[0.0, np.nan]], 1.0, "finite"),
        ([[0.0, 0.0]], 0.0, "positive"),
        ([[0.0, 0.0]], -1.0, "positive"),
        ([[0.0, 0.0]], float("inf"), "positive"),
        ([[0.0, 0.0]], "a", "positive"),
    ],
)
def test_bad_input_raises(positions: object, r: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        coverage_area(positions, r)  # type: ignore[arg-type]


# ------------------------------------------------------------------ convex hull


def test_hull_against_scipy_random() -> None:
    rng = np.random.default_rng(3)
    for n in (3, 4, 10, 100, 1000):
        pts = rng.normal(0, 2, (n, 2)) + rng.uniform(-50, 50, 2)
        assert convex_hull_area(pts) == pytest.approx(ConvexHull(pts).volume, rel=1e-12)


def test_hull_known_shapes() -> None:
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2], [1, 1], [0.5, 1.5]], dtype=float)
    assert convex_hull_area(square) == pytest.approx(4.0, rel=1e-12)
    thin = np.array([[0, 0], [1, 0], [0.5, 1e-6]])
    assert convex_hull_area(thin) == pytest.approx(0.5e-6, rel=1e-6)


@pytest.mark.parametrize(
    "pts",
    [
        np.zeros((0, 2)),
        np.array([[1.0, 2.0]]),
        np.array([[0.0, 0.0], [1.0, 1.0]]),
        np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.5, 3.5]]),  # collinear
        np.array([[1.0, 1.0]] * 5),  # coincident
        np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]),  # two distinct points
    ],
)
def test_hull_degenerate_is_zero(pts: np.ndarray) -> None:
    assert convex_hull_area(pts) == 0.0


def test_hull_bad_input() -> None:
    with pytest.raises(ValueError, match="finite"):
        convex_hull_area([[0.0, 0.0], [1.0, np.inf], [0.0, 1.0]])
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        convex_hull_area(np.zeros((4, 3)))
