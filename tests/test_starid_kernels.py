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
from opnav.starid.database import DatabaseOptions, build_database, key_count, pattern_geometry, ratio_keys
from opnav.starid.kernels import match_refined, search_patterns
from opnav.starid.lost_in_space import quads_of
from opnav.starid.verify import camera_parameters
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


def test_ratio_keys_are_a_dense_bijection_of_sorted_bins():
    bins = 7
    tuples = np.array(list(combinations_with_replacement(range(bins), 5)))  # every non-decreasing 5-tuple
    keys = ratio_keys(tuples, bins)
    assert len(tuples) == key_count(bins) == comb(bins + 4, 5)
    assert np.array_equal(np.sort(keys), np.arange(key_count(bins)))


def _reference_search(vectors, sigma_rad, quads, span, database, options):
    """Every (quad, pattern) within the tolerances, by brute force over the whole database (numpy)."""
    order, ratios, largest = pattern_geometry(vectors[quads])
    sigma_edge = np.sqrt(2.0) * sigma_rad[quads].max(axis=1)
    usable = (largest <= span) & (largest > 20.0 * sigma_edge)
    k = options.pattern_n_sigma
    tol = np.minimum(k * sigma_edge[:, None] * np.sqrt(1 + ratios**2) / largest[:, None] + 1e-4,
                     0.5 / database.options.ratio_bins)
    log_tol = k * sigma_edge / largest + options.fov_tolerance_frac
    db_log = np.log(database.largest_edge_rad.astype(float))
    hits = []
    for q in np.flatnonzero(usable):
        close = (np.abs(db_log - np.log(largest[q])) <= log_tol[q]) & \
            np.all(np.abs(database.ratios - ratios[q]) <= tol[q], axis=1)
        hits += [(q, p) for p in np.flatnonzero(close)]
    return int(usable.sum()), hits


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_search_finds_exactly_the_patterns_within_tolerance(patch, seed):
    catalog, database = patch
    rng = np.random.default_rng(seed)
    truth = attitude_from_radec_roll(80.0 + rng.uniform(-3, 3), -20.0 + rng.uniform(-3, 3), rng.uniform(0, 360))
    index, x, y = project_catalog(catalog, CAMERA, truth, EPOCH)
    order = np.argsort(catalog.mag[index])[:12]
    x, y = x[order] + rng.normal(0, 0.2, len(order)), y[order] + rng.normal(0, 0.2, len(order))
    options = StarIdOptions()
    prepared = prepare_centroids(x, y, CAMERA, options, sigma_px=np.full(len(x), 0.2))
    quads = quads_of(len(prepared))  # read-only, as the solver passes it (one compiled signature)
    span = database.pattern_span_rad * (1 + options.fov_tolerance_frac) + 4 * prepared.sigma_rad.max()
    tables = database.search_tables
    matrices, looked_up, n_hits, taken, expected = search_patterns(
        prepared.vectors_uvw, prepared.sigma_rad, quads, span, options.pattern_n_sigma, options.fov_tolerance_frac,
        tables.key_start, tables.rank_terms, tables.log_edges, database.ratios, database.patterns,
        database.star_vectors, tables.cdf_start, tables.cdf_step, tables.cdf, 10_000)
    ref_looked_up, ref_hits = _reference_search(prepared.vectors_uvw, prepared.sigma_rad, quads, span, database,
                                                options)
    assert looked_up == ref_looked_up > 0
    assert n_hits == taken == len(ref_hits) > 0
    assert expected > 0.0
    # the true attitude is among the candidates, and every candidate is a proper rotation
    errors = [Rotation.from_matrix(m @ truth.T).magnitude() for m in matrices]
    assert min(errors) < np.radians(30.0 / 3600.0)
    assert np.allclose([np.linalg.det(m) for m in matrices], 1.0)
    # a cap on the hits taken is respected
    capped = search_patterns(prepared.vectors_uvw, prepared.sigma_rad, quads, span, options.pattern_n_sigma,
                             options.fov_tolerance_frac, tables.key_start, tables.rank_terms, tables.log_edges,
                             database.ratios, database.patterns, database.star_vectors, tables.cdf_start,
                             tables.cdf_step, tables.cdf, 1)
    assert capped[2] == n_hits and capped[3] == 1 and len(capped[0]) <= 1


def _reference_pairs(xs, ys, det_x, det_y, radius):
    """Greedy one-to-one pairs, closest first, in plain Python."""
    pairs = sorted((np.hypot(a - c, b - d), s, k) for s, (a, b) in enumerate(zip(xs, ys))
                   for k, (c, d) in enumerate(zip(det_x, det_y)) if np.hypot(a - c, b - d) < radius)
    used_s, used_d, out = set(), set(), []
    for _, s, k in pairs:
        if s not in used_s and k not in used_d:
            used_s.add(s)
            used_d.add(k)
            out.append((s, k))
    return out


def test_compiled_projection_and_matching_follow_the_camera_model():
    """A camera with distortion, an off-centre principal point and unequal focal lengths: the compiled
    projection must put stars where PinholeCamera.uvw_to_pixel does (a sign or axis slip would not)."""
    camera = PinholeCamera(width_px=1000, height_px=700, focal_x_px=9000.0, focal_y_px=8900.0, center_x_px=480.0,
                           center_y_px=362.0, distortion=BrownConrady(k1=0.4, k2=-0.1, p1=2e-3, p2=-1e-3))
    rng = np.random.default_rng(4)
    matrix = attitude_from_radec_roll(33.0, 47.0, 71.0)
    # star directions spread over the field (and a few outside it)
    sx, sy = rng.uniform(-0.07, 0.07, 60), rng.uniform(-0.05, 0.05, 60)
    camera_dirs = np.column_stack([np.ones(60), sx, sy])
    camera_dirs /= np.linalg.norm(camera_dirs, axis=1, keepdims=True)
    directions = camera_dirs @ matrix  # ICRF
    x, y = camera.uvw_to_pixel(camera_dirs)
    inside = camera.in_frame(x, y)
    visible = np.flatnonzero(inside)
    det = visible[rng.permutation(len(visible))[: len(visible) - 3]]  # three stars not detected
    det_x = x[det] + rng.normal(0, 0.1, len(det))
    det_y = y[det] + rng.normal(0, 0.1, len(det))
    det_x, det_y = np.r_[det_x, 500.0], np.r_[det_y, 350.0]  # and one false detection
    det_vectors = camera.pixel_to_uvw(det_x, det_y)
    star_pos, det_pos, n_inside = match_refined(directions, matrix, camera_parameters(camera), det_x, det_y,
                                                det_vectors, np.full(len(det_x), 1e-5), 1.0, 3)
    assert n_inside == inside.sum()
    assert sorted(zip(star_pos.tolist(), det_pos.tolist())) == sorted(
        _reference_pairs(np.where(inside, x, np.inf), y, det_x, det_y, 1.0))
    assert np.array_equal(star_pos, det[det_pos])  # each detection paired with the star it came from
    # a candidate attitude 20 px off is refined onto the right pairs (the second match)
    off = Rotation.from_rotvec([0.0, 0.0, 20.0 / 9000.0]).as_matrix() @ matrix
    star_off, det_off, _ = match_refined(directions, off, camera_parameters(camera), det_x, det_y, det_vectors,
                                         np.full(len(det_x), 1e-5), 25.0, 3)
    assert np.array_equal(star_off, det[det_off]) and len(star_off) >= len(det) - 2
    none = match_refined(directions, matrix, camera_parameters(camera), det_x[:2], det_y[:2], det_vectors[:2],
                         np.full(2, 1e-5), 1.0, 3)
    assert len(none[0]) == 0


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
