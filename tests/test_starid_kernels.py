"""The compiled star-ID loops against plain numpy references: hash keys, pattern search, projection and matching,
the weighted Wahba core, and the quaternion of a matrix."""

from __future__ import annotations

from itertools import combinations_with_replacement
from math import comb

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from opnav.attitude import (AttitudeError, attitude_from_radec_roll, matrix_to_quaternion, wahba_qmethod,
                            wahba_svd)
from opnav.camera import BrownConrady, PinholeCamera
from opnav.catalog import load_catalog
from opnav.frames import radec_deg_to_unit
from opnav.starid import StarIdOptions, prepare_centroids
from opnav.starid.database import RATIO_SCALE, DatabaseOptions, build_database, key_count, pattern_geometry, ratio_keys
from opnav.starid.frame_kernels import trial_vectors
from opnav.starid.kernels import pattern_rotation, search_levels
from opnav.starid.lost_in_space import level_bounds, quads_of
from starid_sim import project_catalog

EPOCH = 2015.0
MAG = 7.5
CAMERA = PinholeCamera.from_fov(800, 800, 5.0)


@pytest.fixture(scope="module")
def patch(tmp_path_factory):
    """Hipparcos to Hp 7.5 within 10° of (RA 80°, Dec −20°) and its pattern database for 4–6.25° cameras."""
    hipparcos = load_catalog("hipparcos", cache_dir=tmp_path_factory.mktemp("catalogs"))
    catalog = hipparcos.cone(radec_deg_to_unit(80.0, -20.0), np.radians(10.0), EPOCH, mag_limit=MAG)
    return catalog, build_database(catalog, DatabaseOptions(4.0, 6.25, MAG))


def test_database_scales_cover_the_range():
    options = DatabaseOptions(9.0, 27.0, 7.0)
    scales = options.scales_deg
    assert scales[0] == 9.0 and scales[-1] == pytest.approx(27.0)
    assert max(b / a for a, b in zip(scales, scales[1:])) <= options.max_scale_ratio


def test_ratio_keys_are_a_dense_bijection_of_sorted_bins():
    bins = 7
    tuples = np.array(list(combinations_with_replacement(range(bins), 5)))  # every non-decreasing 5-tuple
    keys = ratio_keys(tuples, bins)
    assert len(tuples) == key_count(bins) == comb(bins + 4, 5)
    assert np.array_equal(np.sort(keys), np.arange(key_count(bins)))


def _reference_search(vectors, sigma_rad, quads, span, database, options, log_lo, log_hi):
    """Every (quad, pattern) within the tolerances, by brute force over the whole database (numpy)."""
    order, ratios, largest = pattern_geometry(vectors[quads])
    sigma_edge = np.sqrt(2.0) * sigma_rad[quads].max(axis=1)
    usable = (largest <= span) & (largest > 20.0 * sigma_edge)
    k = options.pattern_n_sigma
    tol = np.minimum(k * sigma_edge[:, None] * np.sqrt(1 + ratios**2) / largest[:, None] + 1e-4,
                     0.5 / database.options.ratio_bins)
    log_tol = k * sigma_edge / largest
    db_log = database.log_edges.astype(float)
    db_ratios = database.ratios / RATIO_SCALE
    hits = []
    for q in np.flatnonzero(usable):
        offset = db_log - np.log(largest[q])
        close = ((offset >= log_lo - log_tol[q]) & (offset <= log_hi + log_tol[q])
                 & np.all(np.abs(db_ratios - ratios[q]) <= tol[q], axis=1))
        hits += [(q, p) for p in np.flatnonzero(close)]
    return int(usable.sum()), hits


def _search(prepared, database, quads, bounds, level, max_levels, window, max_hits, expected_before=0.0):
    """opnav.starid.kernels.search_levels at the nominal plate scale (no systematic σ), as the solver calls it."""
    tables = database.search_tables
    rows = np.arange(len(prepared))
    return search_levels(prepared.vectors_uvw, prepared.sigma_rad, rows, 1.0, 0.0, database.pattern_span_rad * 1.06,
                         StarIdOptions().pattern_n_sigma, window[0], window[1], 0.0, quads, bounds, level, max_levels,
                         expected_before, tables.key_start, tables.key_occupied, tables.rank_terms, tables.log_edges,
                         tables.ratios, tables.patterns, tables.star_vectors, tables.cdf_start, tables.cdf_step,
                         tables.cdf, max_hits)


def _frame(catalog, seed, n=12):
    """The ``n`` brightest stars of a random pointing near (80°, −20°), 0.2 px noise: (prepared, truth, indices)."""
    rng = np.random.default_rng(seed)
    truth = attitude_from_radec_roll(80.0 + rng.uniform(-3, 3), -20.0 + rng.uniform(-3, 3), rng.uniform(0, 360))
    index, x, y = project_catalog(catalog, CAMERA, truth, EPOCH)
    order = np.argsort(catalog.mag[index])[:n]
    x, y = x[order] + rng.normal(0, 0.2, len(order)), y[order] + rng.normal(0, 0.2, len(order))
    return prepare_centroids(x, y, CAMERA, StarIdOptions(), sigma_px=np.full(len(x), 0.2)), truth, index[order]


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("window", [(0.0, 0.0), (-0.05, 0.05)])
def test_search_finds_exactly_the_patterns_within_tolerance(patch, seed, window):
    """The hash lookup finds what a brute-force scan finds, for a known plate scale and for a ±5 % window."""
    catalog, database = patch
    prepared, truth, stars_index = _frame(catalog, seed)
    options = StarIdOptions()
    quads = quads_of(len(prepared))  # read-only, as the solver passes it (one compiled signature)
    everything = np.array([0, len(quads)], dtype=np.int64)  # one level holding every quad
    # the directions and σ the search forms (nominal scale, no systematic σ) and the span it looks up
    vectors, sigma = trial_vectors(prepared.vectors_uvw, prepared.sigma_rad, np.arange(len(prepared)), 1.0, 0.0)
    span = database.pattern_span_rad * 1.06 + 4 * sigma.max()

    matrices, scales, dets, stars, directions, looked_up, n_hits, taken, expected, next_level, capped = _search(
        prepared, database, quads, everything, 0, 1, window, 10_000)
    ref_looked_up, ref_hits = _reference_search(vectors, sigma, quads, span, database, options, *window)
    assert looked_up == ref_looked_up > 0
    assert n_hits == taken == len(ref_hits) > 0
    assert expected > 0.0 and next_level == 1 and not capped
    # the true attitude and plate scale are among the candidates, with the right star pairs
    errors = [Rotation.from_matrix(m @ truth.T).magnitude() for m in matrices]
    best = int(np.argmin(errors))
    assert errors[best] < np.radians(30.0 / 3600.0) and scales[best] == pytest.approx(1.0, abs=2e-3)
    assert np.array_equal(database.star_catalog_index[stars[best]], stars_index[dets[best]])
    assert np.allclose([np.linalg.det(m) for m in matrices], 1.0)
    assert np.array_equal(directions, database.search_tables.star_vectors[stars])
    # a cap on the hits taken is respected
    limited = _search(prepared, database, quads, everything, 0, 1, window, 1)
    assert limited[6] == n_hits and limited[7] == 1 and len(limited[0]) <= 1


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_search_through_levels_is_the_search_level_by_level(patch, seed):
    """Searching several levels in one call (opnav.starid.kernels.search_levels) returns what calling it once per
    level returns at the first level with candidates: the same candidates, counts summed and the expected chance
    hits accumulated level by level (bitwise), the next level; with its cap reached it searches nothing."""
    catalog, database = patch
    prepared, _, _ = _frame(catalog, seed, n=16)
    quads, bounds = quads_of(len(prepared)), level_bounds(len(prepared))
    window = (-0.01, 0.01)
    fused = _search(prepared, database, quads, bounds, 0, len(bounds), window, 400, 0.25)
    level, looked_up, hits, taken, expected = 0, 0, 0, 0, 0.25
    while True:
        one = _search(prepared, database, quads, bounds, level, 1, window, 400 - taken, expected)
        looked_up, hits, taken, expected, level = looked_up + one[5], hits + one[6], taken + one[7], one[8], one[9]
        if len(one[0]) or level == len(bounds) - 1:
            break
    assert len(fused[0]) > 0
    for a, b in zip(fused[:5], one[:5]):
        assert np.array_equal(a, b)
    assert fused[5:10] == (looked_up, hits, taken, expected, level) and not fused[10]
    # a search whose cap is already reached searches nothing and says so
    spent = _search(prepared, database, quads, bounds, 0, len(bounds), window, 0, 0.25)
    assert spent[10] and spent[5:10] == (0, 0, 0, 0.25, 0) and len(spent[0]) == 0


def test_pattern_rotation_is_wahbas_optimum_and_refuses_a_mirror():
    rng = np.random.default_rng(2)
    truth = Rotation.random(random_state=rng).as_matrix()
    reference = np.array([[1.0, 0.01, 0.02], [1.0, -0.03, 0.01], [1.0, 0.02, -0.02], [1.0, -0.01, -0.03]])
    reference /= np.linalg.norm(reference, axis=1, keepdims=True)
    body = reference @ truth.T + rng.normal(0, 1e-5, (4, 3))
    out = np.empty((3, 3))
    assert pattern_rotation(body, reference, out)
    assert np.allclose(out, wahba_svd(body, reference).matrix, atol=1e-10)
    mirrored = body * np.array([1.0, -1.0, 1.0])  # one image axis flipped
    assert not pattern_rotation(mirrored @ np.eye(3), reference, out) or \
        np.abs(mirrored - reference @ out.T).max() > 1e-3


def test_wahba_core_agrees_with_the_q_method_and_reports_bad_input():
    rng = np.random.default_rng(7)
    truth = Rotation.random(random_state=rng).as_matrix()
    reference = rng.normal(size=(9, 3))
    reference /= np.linalg.norm(reference, axis=1, keepdims=True)
    sigmas = rng.uniform(1e-5, 5e-5, 9)
    body = reference @ truth.T + rng.normal(size=(9, 3)) * sigmas[:, None]
    svd, qm = wahba_svd(body, reference, sigmas), wahba_qmethod(body, reference, sigmas)
    assert np.allclose(svd.matrix, qm.matrix, atol=1e-12)
    assert np.allclose(svd.residuals_rad, qm.residuals_rad, atol=1e-12)
    assert svd.chi2 == pytest.approx(qm.chi2, rel=1e-9)
    assert svd.chi2 == pytest.approx(float(np.sum((svd.residuals_rad / sigmas) ** 2)), rel=1e-12)
    information = sum((np.eye(3) - np.outer(b, b)) / s**2 for b, s in zip(body / np.linalg.norm(body, axis=1)[:, None],
                                                                          sigmas))
    assert np.allclose(svd.covariance_rad2, np.linalg.inv(information), rtol=1e-9)
    bad = body.copy()
    bad[3, 1] = np.nan
    with pytest.raises(AttitudeError, match="NaN"):
        wahba_svd(bad, reference, sigmas)
    with pytest.raises(AttitudeError, match="positive"):
        wahba_svd(body, reference, np.r_[sigmas[:-1], 0.0])
    with pytest.raises(AttitudeError, match="collinear"):
        wahba_svd(np.tile(body[:1], (3, 1)), np.tile(reference[:1], (3, 1)))


def test_matrix_to_quaternion_matches_scipy_in_every_branch():
    rng = np.random.default_rng(11)
    rotations = list(Rotation.random(200, random_state=rng))
    # near-180° turns about each axis exercise Shepperd's x, y and z branches
    rotations += [Rotation.from_rotvec(np.pi * 0.999 * axis) for axis in np.eye(3)]
    for rotation in rotations:
        q = matrix_to_quaternion(rotation.as_matrix())
        expected = rotation.as_quat(scalar_first=True)
        expected = expected if expected[0] >= 0 else -expected
        assert q[0] >= 0 and np.allclose(q, expected, atol=1e-12)


def test_band_cone_holds_every_star_of_the_cone():
    """The declination-band cone lookup (opnav.starid.frame_kernels.band_cone) against a brute-force scan: every
    star within the radius is returned, ascending, near the poles, across RA 0/360 and for wide cones."""
    from opnav.catalog import StarCatalog
    from opnav.starid.frame_kernels import band_cone
    from opnav.starid.resources import sky_index

    rng = np.random.default_rng(4)
    n = 4000
    ra, dec = rng.uniform(0.0, 360.0, n), np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, n)))
    catalog = StarCatalog("test", np.array([f"S{i}" for i in range(n)], dtype=object), ra, dec, np.zeros(n),
                          np.zeros(n), rng.uniform(1.0, 7.0, n), np.full(n, 2000.0))
    index = sky_index(catalog)
    units = radec_deg_to_unit(ra, dec)
    centres = [radec_deg_to_unit(*radec) for radec in ((0.2, 10.0), (359.9, -30.0), (40.0, 89.5), (200.0, -88.0))]
    centres += list(rng.normal(size=(40, 3)))
    for k, centre in enumerate(centres):
        centre = np.asarray(centre, float) / np.linalg.norm(centre)
        radius = (0.02, 0.1, 0.5)[k % 3]
        got = band_cone(index.band_start, index.ra_rad, index.star, index.band_width_rad, centre, radius)
        exact = np.flatnonzero(units @ centre >= np.cos(radius))
        assert np.all(np.diff(got) > 0)
        assert np.isin(exact, got).all()


def test_blended_stars_are_those_a_neighbour_can_pull():
    """opnav.starid.resources.blended_stars: a star is blended when a catalog neighbour within blend_radius_px can
    pull its centroid by more than blend_pull_px (separation × F_n / (F + F_n)); far or much fainter neighbours do
    not count, and the test can be turned off."""
    from opnav.catalog import StarCatalog
    from opnav.starid.resources import blended_stars

    camera = PinholeCamera.from_fov(1000, 1000, 10.0)
    pixel_deg = np.degrees(camera.pixel_scale_rad)
    # (RA offset in px, magnitude): an equal pair 2 px apart, a bright star with a 5-mag-fainter neighbour 3 px
    # away (pull on the bright one 0.03 px, on the faint one 2.97 px), an equal pair 10 px apart, a lone star
    offsets = [(0.0, 5.0), (2.0, 5.0), (100.0, 4.0), (103.0, 9.0), (200.0, 5.0), (210.0, 5.0), (400.0, 5.0)]
    n = len(offsets)
    ra = np.array([dx * pixel_deg for dx, _ in offsets])
    catalog = StarCatalog("pairs", np.array([f"S{i}" for i in range(n)], dtype=object), ra, np.zeros(n),
                          np.zeros(n), np.zeros(n), np.array([m for _, m in offsets]), np.full(n, 2000.0))
    flags = blended_stars(catalog, catalog, camera, StarIdOptions())
    assert flags.tolist() == [True, True, False, True, False, False, False]
    assert not blended_stars(catalog, catalog, camera, StarIdOptions(blend_radius_px=0.0)).any()
