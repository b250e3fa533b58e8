"""capfit.compare: area averages over photo footprints and the map measures."""
import numpy as np
import pytest
import xarray as xr

from capfit.compare import area_average, compare, measurement_matrix, measures, sample_points

H = 0.25  # element size, mm


def grid_result(field, nr=16, nz=12, h=H, status="converged"):
    """A structured quad mesh on [0, nr h] x [0, nz h] with element values field(rc, zc)."""
    xs, ys = np.arange(nr + 1) * h, np.arange(nz + 1) * h
    R, Z = np.meshgrid(xs, ys, indexing="ij")
    node = lambda i, j: i * (nz + 1) + j
    conn = np.array([[node(i, j), node(i + 1, j), node(i + 1, j + 1), node(i, j + 1)]
                     for i in range(nr) for j in range(nz)])
    rc = R.ravel()[conn].mean(axis=1)
    zc = Z.ravel()[conn].mean(axis=1)
    return xr.Dataset({"density": ("element", field(rc, zc)), "density_pl": ("element", field(rc, zc)),
                       "node_r": ("node", R.ravel()), "node_z": ("node", Z.ravel()),
                       "connectivity": (("element", "corner"), conn)},
                      coords={"r": ("element", rc), "z": ("element", zc)}, attrs={"status": status})


linear = lambda r, z: 6.0 + 0.2 * r - 0.1 * z


def test_sample_points_are_subcell_midpoints():
    p = sample_points([1.0], [2.0], [0.5], [0.65], 2)
    assert np.allclose(sorted(p[0, :, 0]), [0.875, 0.875, 1.125, 1.125])
    assert np.allclose(sorted(p[0, :, 1]), [1.8375, 1.8375, 2.1625, 2.1625])


def test_interpolated_average_of_linear_field_is_exact():
    res = grid_result(linear)
    r, z = np.array([1.3, 2.71, 0.9]), np.array([1.1, 0.77, 2.2])
    w, h = np.array([0.5, 0.5, 0.3]), np.array([0.65, 0.65, 0.4])
    got = area_average(res, r, z, w, h, method="interpolate", n_sub=7)
    assert np.allclose(got, linear(r, z), rtol=0, atol=1e-12)


def test_mesh_average_over_whole_elements_is_exact():
    res = grid_result(linear)
    # rectangle r in [1, 1.5] (2 elements), z in [0.5, 1.25] (3 elements); 6 x 6 samples = 3 x 2 per element
    got = area_average(res, [1.25], [0.875], [0.5], [0.75], n_sub=6)
    assert got[0] == pytest.approx(linear(1.25, 0.875), abs=1e-12)


def test_mesh_average_error_within_piecewise_constant_bound():
    res = grid_result(linear)
    r, z = np.array([1.37, 2.05]), np.array([1.11, 2.3])
    got = area_average(res, r, z, [0.5, 0.5], [0.65, 0.65], n_sub=20)
    # a piecewise-constant sample differs from the linear field by at most |grad|_1 h / 2
    assert np.all(np.abs(got - linear(r, z)) <= (0.2 + 0.1) * H / 2)


def test_photo_outside_section_is_named():
    res = grid_result(linear)
    with pytest.raises(ValueError, match=r"photo 1 at r=4\.1"):
        area_average(res, [1.0, 4.1], [1.0, 1.0], [0.5, 0.5], [0.65, 0.65])


def test_measures_by_hand():
    m = measures([1.0, 2.0, 3.0], [1.0, 2.0, 4.0])
    assert m["ssr"] == pytest.approx(1.0)
    assert m["rmse"] == pytest.approx(np.sqrt(1 / 3))
    assert m["bias"] == pytest.approx(-1 / 3)
    assert m["r"] == pytest.approx(9 / np.sqrt(84))
    assert m["n"] == 3


def test_flat_map_r_is_flagged_not_nan():
    m = measures([6.4, 6.4, 6.4], [6.1, 6.5, 6.9])
    assert m["r"] is None
    assert "simulated" in m["r_undefined"]
    assert m["ssr"] == pytest.approx(0.09 + 0.01 + 0.25)


def map_dataset(r, z, by_spec, excluded):
    by_spec = np.asarray(by_spec, float)
    n = len(r)
    return xr.Dataset({"density": ("photo", np.nanmean(by_spec, axis=0)),
                       "density_by_specimen": (("specimen", "photo"), by_spec),
                       "density_fit": ("photo", np.nanmean(by_spec, axis=0)),
                       "excluded": ("photo", np.asarray(excluded, bool))},
                      coords={"r": ("photo", r), "z": ("photo", z), "width": ("photo", np.full(n, 0.5)),
                              "height": ("photo", np.full(n, 0.65))})


def test_measurement_matrix_keeps_specimens_and_drops_excluded_photos():
    by_spec = np.array([[6.1, 6.2, 6.3, 6.4], [6.0, np.nan, 6.5, 6.6]])
    mp = map_dataset(np.arange(4.0), np.ones(4), by_spec, [False, True, False, False])
    m = measurement_matrix(mp)
    np.testing.assert_array_equal(m, by_spec[:, [0, 2, 3]])
    with pytest.raises(ValueError, match="density_by_specimen"):
        measurement_matrix(mp.drop_vars("density_by_specimen"))


def test_compare_uses_non_excluded_photos_and_specimens():
    res = grid_result(linear)
    r = np.array([1.0, 1.5, 2.0, 2.5])
    z = np.array([1.0, 1.2, 1.4, 1.6])
    truth = linear(r, z)
    by_spec = np.array([truth + 0.1, truth - 0.1 + np.array([0, 0.05, 0, 0]), truth + [np.nan, 0, 0, 0.2]])
    mp = map_dataset(r, z, by_spec, [False, False, True, False])
    out = compare(res, mp, method="interpolate")
    use = [0, 1, 3]
    mean = np.nanmean(by_spec, axis=0)[use]
    d = truth[use] - mean
    assert out["photo"] == use
    assert np.allclose(out["sim"], truth[use], atol=1e-12)
    assert out["ssr"] == pytest.approx(d @ d)
    assert out["bias"] == pytest.approx(d.mean())
    # specimen 3 lacks photo 0: measured over photos 1 and 3 only
    d3 = truth[[1, 3]] - by_spec[2, [1, 3]]
    assert out["by_specimen"]["n"] == [3, 3, 2]
    assert out["by_specimen"]["ssr"][2] == pytest.approx(d3 @ d3)
    assert out["by_specimen"]["bias"][0] == pytest.approx(-0.1)


def test_failed_result_is_reported_not_compared():
    res = grid_result(linear, status="failed")
    res.attrs["message"] = "Newton did not converge"
    mp = map_dataset(np.array([1.0, 1.5]), np.array([1.0, 1.0]), [[6.0, 6.1]], [False, False])
    assert compare(res, mp) == {"status": "failed", "reason": "FE status 'failed': Newton did not converge"}


def test_mesh_method_on_a_sheared_mesh():
    # shear r' = r + 0.4 z (non-rectangular quads); each element carries its own index as value
    res = grid_result(lambda r, z: np.zeros_like(r), nr=8, nz=6)
    res["node_r"] = res["node_r"] + 0.4 * res["node_z"]
    conn = res["connectivity"].values
    nr, nz = res["node_r"].values, res["node_z"].values
    res["density"] = ("element", np.arange(len(conn), dtype=float))
    res = res.assign_coords(r=("element", nr[conn].mean(1)), z=("element", nz[conn].mean(1)))
    # a tiny photo at each element centroid sees only that element
    got = area_average(res, res["r"].values, res["z"].values, np.full(len(conn), 1e-3), np.full(len(conn), 1e-3),
                       n_sub=3)
    assert np.array_equal(got, np.arange(len(conn)))


def test_point_location_matches_a_brute_force_search_on_a_distorted_mesh():
    """The bucketed locator against testing every triangle: a randomly distorted mesh of mixed
    element sizes, with points inside, outside and exactly on nodes and shared edges (where the
    lower triangle index, i.e. the lower element, wins)."""
    from capfit.compare import _locate_in_quads

    rng = np.random.default_rng(3)
    res = grid_result(lambda r, z: np.zeros_like(r), nr=14, nz=9)
    nr = res["node_r"].values * (1 + 0.5 * res["node_r"].values / 3.5) + rng.uniform(-0.06, 0.06, res.sizes["node"])
    nz = res["node_z"].values + rng.uniform(-0.06, 0.06, res.sizes["node"])
    res["node_r"], res["node_z"] = ("node", nr), ("node", nz)
    conn = res["connectivity"].values
    nodes = np.c_[nr, nz]
    pts = np.concatenate([np.c_[rng.uniform(-0.5, 6.5, 4000), rng.uniform(-0.5, 2.75, 4000)], nodes,
                          0.5 * (nodes[conn[:, 0]] + nodes[conn[:, 1]]), 0.5 * (nodes[conn[:, 0]] + nodes[conn[:, 2]])])
    tri = np.concatenate([conn[:, [0, 1, 2]], conn[:, [0, 2, 3]]])
    owner = np.concatenate([np.arange(len(conn))] * 2)
    a, b, c = nodes[tri[:, 0]], nodes[tri[:, 1]], nodes[tri[:, 2]]
    sign = np.sign((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))

    def edge(u, v, q):
        return sign * ((v[:, 0] - u[:, 0]) * (q[1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (q[0] - u[:, 0]))

    expected = []
    for q in pts:
        hit = np.flatnonzero((edge(a, b, q) >= -1e-13) & (edge(b, c, q) >= -1e-13) & (edge(c, a, q) >= -1e-13))
        expected.append(owner[hit[0]] if hit.size else -1)
    got = _locate_in_quads(res, pts)
    assert np.array_equal(got, expected)
    assert (got == -1).sum() > 100 and (got >= 0).sum() > 1000     # both kinds of point were tried


def test_compare_against_the_polynomial_fit():
    res = grid_result(linear)
    r, z = np.array([1.0, 1.5, 2.0]), np.array([1.0, 1.2, 1.4])
    mp = map_dataset(r, z, [linear(r, z) + 0.1], [False] * 3)
    mp["density_fit"] = ("photo", linear(r, z) - 0.2)
    out = compare(res, mp, method="interpolate", measured="density_fit")
    assert out["bias"] == pytest.approx(0.2) and out["ssr"] == pytest.approx(3 * 0.04)
    with pytest.raises(ValueError, match="lacks 'nope'"):
        compare(res, mp, measured="nope")
