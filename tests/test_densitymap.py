"""Density map: polynomial fit, order check, cross-validation, matching, averaging, exclusion, outliers."""
from __future__ import annotations

import numpy as np
import pytest

from capfit.measure import densitymap as dm
from capfit.measure import densitymap_poly as poly
from capfit.measure.manifest import Plan


def _grid(n_r, n_z, r0=7.35, dr=0.65, z0=7.75, dz=0.5):
    rr, zz = np.meshgrid(r0 + dr * (np.arange(n_r) + 0.5), z0 + dz * (np.arange(n_z) + 0.5))
    return rr.ravel(), zz.ravel()


def test_order4_polynomial_recovered_exactly():
    r, z = _grid(7, 9)
    # a 4th-order field in raw mm coordinates (all 15 terms present)
    rng = np.random.default_rng(3)
    e = poly.exponents(4)
    a = rng.uniform(-1, 1, len(e)) * 10.0 ** -e.sum(axis=1)
    values = 6.5 + sum(c * (r - 9.0) ** i * (z - 11.0) ** j for c, (i, j) in zip(a, e))
    f = poly.fit(r, z, values, order=4)
    assert len(f.coefficients) == 15
    np.testing.assert_allclose(f(r, z), values, rtol=0, atol=1e-10)
    rq, zq = np.array([7.9, 10.3]), np.array([8.1, 12.2])
    exact = 6.5 + sum(c * (rq - 9.0) ** i * (zq - 11.0) ** j for c, (i, j) in zip(a, e))
    np.testing.assert_allclose(f(rq, zq), exact, rtol=0, atol=1e-10)
    assert f.r2 == pytest.approx(1.0, abs=1e-12)
    assert f.rmse < 1e-10


def test_plane_fit_r2_by_hand():
    # corners of a square with values 0, 0, 0, 1: the plane 0.25 + 0.25 X + 0.25 Z leaves
    # residuals +-0.25, so SSres = 0.25, SStot = 3 * 0.25^2 + 0.75^2 = 0.75, R2 = 2/3
    r = np.array([1.0, 3.0, 1.0, 3.0])
    z = np.array([5.0, 5.0, 9.0, 9.0])
    f = poly.fit(r, z, np.array([0.0, 0.0, 0.0, 1.0]), order=1)
    np.testing.assert_allclose(f.coefficients, [0.25, 0.25, 0.25], atol=1e-14)
    assert f.r2 == pytest.approx(2.0 / 3.0, abs=1e-14)
    assert f.rmse == pytest.approx(0.25, abs=1e-14)
    assert f.centre == (2.0, 7.0) and f.scale == (1.0, 2.0)


def test_order_check_names_the_supported_order():
    # the ring wall: 5 columns of 0.65 mm photos, one excluded at each vertical edge -> 3 columns
    r, z = _grid(3, 13)
    with pytest.raises(poly.OrderError, match=r"3 along r, 13 along z .* support order 2 at most"):
        poly.fit(r, z, np.ones_like(r), order=4)
    assert poly.supported_order(r, z, 0.05) == 2
    r1, z1 = _grid(1, 5)
    with pytest.raises(poly.OrderError, match="support order 0 at most"):
        poly.fit(r1, z1, np.ones_like(r1), order=1)


def test_leave_one_out_matches_explicit_refits():
    r, z = _grid(6, 7)
    rng = np.random.default_rng(5)
    values = 6.6 + 0.05 * (z - 11) - 0.02 * (r - 9) ** 2 + 0.01 * rng.standard_normal(len(r))
    table = poly.compare_orders(r, z, values, orders=(2, 3, 4, 5, 6))
    assert [t["supported"] for t in table] == [True, True, True, True, False]
    assert np.isnan(table[-1]["cv_rmse"])
    for row in table[:4]:
        loo = []
        for i in range(len(r)):
            keep = np.arange(len(r)) != i
            # explicit refit on raw (unscaled) monomials: a different route to the same predictions
            e = poly.exponents(row["order"])
            A = np.stack([r[keep] ** a * z[keep] ** b for a, b in e], axis=1)
            coef = np.linalg.lstsq(A, values[keep], rcond=None)[0]
            loo.append(values[i] - sum(c * r[i] ** a * z[i] ** b for c, (a, b) in zip(coef, e)))
        assert row["cv_rmse"] == pytest.approx(np.sqrt(np.mean(np.square(loo))), rel=1e-6)


def test_match_and_average_across_specimens():
    # two specimens on the same 2x2 positions, B registered 0.01 mm off (within tolerance), B lacks one photo
    r = np.array([1.0, 2.0, 1.0, 2.0, 1.01, 2.01, 0.99])
    z = np.array([5.0, 5.0, 4.0, 4.0, 5.0, 5.0, 4.0])
    spec = np.array(["A", "A", "A", "A", "B", "B", "B"])
    val = np.array([6.0, 6.2, 6.4, 6.6, 6.1, 6.3, 6.5])
    pos, pr, pz = dm.match_positions(r, z, spec, tol=0.05)
    # order: top row (z = 5) first, then by r
    np.testing.assert_allclose(pz, [5.0, 5.0, 4.0, 4.0])
    np.testing.assert_allclose(pr, [1.005, 2.005, 0.995, 2.0])
    table = dm.by_specimen(val, spec, pos, ["A", "B"], len(pr))
    np.testing.assert_allclose(table, [[6.0, 6.2, 6.4, 6.6], [6.1, 6.3, 6.5, np.nan]])
    np.testing.assert_allclose(np.nanmean(table, axis=0), [6.05, 6.25, 6.45, 6.6])


def test_match_refuses_two_photos_of_one_specimen_in_one_position():
    r = np.array([1.0, 1.04, 1.08])
    z = np.array([5.0, 5.0, 5.0])
    with pytest.raises(ValueError, match="specimen 'A'"):
        dm.match_positions(r, z, np.array(["A", "B", "A"]), tol=0.05)


def test_outlier_flagging_by_hand():
    # positions 0-3 read 6.50/6.51/6.52; position 4 has 7.00 for specimen C.  Departures from the
    # position median: 0.01 (x 9, leaving out each median's own 0) and 0.49 -> robust SD
    # 1.4826 * 0.01; 3.5 SD = 0.052: only the 7.00 is flagged, and its neighbours are not
    table = np.array([[6.50] * 5, [6.51] * 5, [6.52] * 4 + [7.00]])
    expected = np.zeros_like(table, bool)
    expected[2, 4] = True
    np.testing.assert_array_equal(dm.flag_outliers(table, k=3.5), expected)
    # with two specimens at a position it is not possible to tell which one is wrong
    two = table.copy()
    two[0, 4] = np.nan
    assert not dm.flag_outliers(two, k=3.5)[:, 4].any()


def test_edge_exclusion_skips_the_symmetry_line():
    # 5 columns x 6 rows of the ring's upper-left quadrant: r in [7.35, 11.2], z in [7.75, 15.5],
    # z_min a symmetry line; exclude 1 column at each vertical edge and 2 rows at the top only
    r, z = _grid(5, 6, z0=12.5)
    plan = Plan(7.85, edges={"r": (7.35, 11.2), "z": (7.75, 15.5)}, symmetry=("z_min",),
                exclude_columns=1, exclude_rows=2)
    ex = dm.edge_exclusion(r, z, plan).reshape(6, 5)  # rows by increasing z
    expected = np.zeros((6, 5), bool)
    expected[:, [0, 4]] = True
    expected[4:, :] = True
    np.testing.assert_array_equal(ex, expected)
    whole = Plan(7.85, edges={"r": (7.35, 11.2), "z": (7.75, 15.5)}, exclude_columns=1, exclude_rows=2)
    expected[:2, :] = True
    np.testing.assert_array_equal(dm.edge_exclusion(r, z, whole).reshape(6, 5), expected)


def test_edge_exclusion_only_where_the_photos_reach_the_edge():
    """With the photos' sizes: a grid tiled from r_min that stops two photo widths short of r_max has
    no edge column there (its outermost column was dropped as one); tiled to r_max, it has."""
    plan = Plan(7.85, edges={"r": (7.35, 11.2), "z": (7.75, 15.5)}, exclude_columns=1, exclude_rows=0)
    r, z = _grid(4, 3, dr=0.55)                     # r 7.35 .. 9.55: 1.65 mm short of the die wall
    size = (np.full(r.size, 0.55), np.full(r.size, 0.5))
    ex = dm.edge_exclusion(r, z, plan, size).reshape(3, 4)
    np.testing.assert_array_equal(ex, np.tile([True, False, False, False], (3, 1)))
    assert dm.edge_exclusion(r, z, plan).reshape(3, 4)[:, 3].all()      # by rank alone it went
    r, z = _grid(7, 3, dr=0.55)                     # to 11.2 - 0.0: the die wall's column goes
    size = (np.full(r.size, 0.55), np.full(r.size, 0.5))
    np.testing.assert_array_equal(dm.edge_exclusion(r, z, plan, size).reshape(3, 7),
                                  np.tile([True] + [False] * 5 + [True], (3, 1)))
    r, z = _grid(6, 3, dr=0.55)                     # 0.55 mm short: a photo's room, so none there
    size = (np.full(r.size, 0.55), np.full(r.size, 0.5))
    assert not dm.edge_exclusion(r, z, plan, size).reshape(3, 6)[:, 5].any()


def test_grid_indices_rows_from_the_top():
    r, z = _grid(2, 3)
    row, col = dm.grid_indices(r, z, 0.05)
    np.testing.assert_array_equal(row, [2, 2, 1, 1, 0, 0])
    np.testing.assert_array_equal(col, [0, 1, 0, 1, 0, 1])
