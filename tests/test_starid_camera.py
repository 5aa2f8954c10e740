"""Star ID with an inexact or unknown field of view and unknown lens distortion: the camera refit (sky patches)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from opnav.attitude import attitude_from_radec_roll
from opnav.camera import BrownConrady, PinholeCamera
from opnav.catalog import load_catalog
from opnav.errors import NoSolutionError
from opnav.frames import radec_deg_to_unit
from opnav.starid import attitude_table, identify_stars
from opnav.starid.camera_fit import verify_model  # noqa: F401  (compiled: imported for the kernel test below)
from opnav.starid.camera_spec import starid_camera_from_dict
from opnav.starid.verify import camera_parameters, edge_fov_x_deg
from starid_sim import centroid_list

EPOCH = "2015-03-05T00:00:00"
MAG = 7.5
RA, DEC = 83.0, -5.0  # Orion: stars across a 10° field


def corner_k1(camera: PinholeCamera, corner_px: float) -> float:
    """k1 whose radial displacement at the image corner is ``corner_px`` pixels."""
    rc = math.hypot(camera.width_px / 2 / camera.focal_x_px, camera.height_px / 2 / camera.focal_y_px)
    return corner_px / (camera.focal_x_px * rc**3)


@pytest.fixture(scope="module")
def sky(tmp_path_factory):
    hipparcos = load_catalog("hipparcos", cache_dir=tmp_path_factory.mktemp("catalogs"))
    catalog = hipparcos.cone(radec_deg_to_unit(RA, DEC), np.radians(22.0), EPOCH, mag_limit=MAG)
    return catalog, tmp_path_factory.mktemp("starid")


def _solve(sky, detections, camera, **options):
    catalog, db_dir = sky
    return identify_stars(detections, camera, star_catalog=catalog, database_dir=db_dir, epoch_utc=EPOCH,
                          mag_limit=MAG, **options)


def _check(attitude, truth, stars, detections, truth_index, catalog):
    """The attitude within 5σ of the truth; every star the one its detection came from (or, for a pair closer
    than a pixel, such as the Trapezium's θ¹ Ori A and C, its unresolvable neighbour)."""
    error = Rotation.from_matrix(attitude.matrix @ truth.T).as_rotvec()
    assert np.all(np.abs(error) < 5.0 * np.sqrt(np.diag(attitude.covariance)))
    expected = dict(zip(detections["det_id"], truth_index))
    position = {s: i for i, s in enumerate(catalog.star_id)}
    directions = catalog.directions_icrf(EPOCH)
    pixel = attitude.camera.camera.pixel_scale_rad
    for det_id, star_id in zip(stars["det_id"], stars["star_id"]):
        assert expected[det_id] >= 0, f"detection {det_id} is a false object, identified as {star_id}"
        separation = np.arccos(min(1.0, directions[expected[det_id]] @ directions[position[star_id]]))
        assert separation < pixel, (det_id, star_id, catalog.star_id[expected[det_id]])


@pytest.mark.parametrize("factor", [0.95, 1.05])
def test_field_of_view_five_percent_off_with_its_tolerance(sky, factor):
    catalog, _ = sky
    true = PinholeCamera.from_fov(1024, 768, 10.0, np.degrees(2 * np.arctan(0.75 * np.tan(np.radians(5.0)))))
    told = PinholeCamera(1024, 768, true.focal_x_px / factor, true.focal_y_px / factor)
    rng = np.random.default_rng(int(factor * 100))
    truth = attitude_from_radec_roll(RA + rng.uniform(-3, 3), DEC + rng.uniform(-3, 3), rng.uniform(0, 360))
    detections, truth_index = centroid_list(catalog, true, truth, EPOCH, rng, noise_px=0.15, n_false=3)
    with pytest.raises(NoSolutionError):
        _solve(sky, detections, told, fov_tolerance_frac=0.01)  # 5 % off is outside a 1 % tolerance
    stars, attitude = _solve(sky, detections, told, fov_tolerance_frac=0.06)
    _check(attitude, truth, stars, detections, truth_index, catalog)
    solved = attitude.camera
    assert solved.fov_x_deg == pytest.approx(10.0, rel=0.005)
    assert abs(solved.fov_x_deg - 10.0) < 4 * solved.fov_x_sigma_deg + 1e-4


def test_unknown_field_of_view_searched_over_3_to_30_degrees(sky):
    """A camera that gives only its size and a 3–30° range (the camera-file form, opnav.starid.camera_spec)."""
    catalog, _ = sky
    true = PinholeCamera.from_fov(800, 800, 6.3)
    camera, options = starid_camera_from_dict({"width_px": 800, "height_px": 800, "fov_search_deg": [3, 30]})
    assert options == {"fov_search_deg": (3.0, 30.0)} and camera.fov_x_deg == pytest.approx(math.sqrt(90.0))
    rng = np.random.default_rng(7)
    truth = attitude_from_radec_roll(RA + 1.0, DEC - 2.0, 40.0)
    detections, truth_index = centroid_list(catalog, true, truth, EPOCH, rng, noise_px=0.15, n_false=2)
    stars, attitude = _solve(sky, detections, camera, **options)
    _check(attitude, truth, stars, detections, truth_index, catalog)
    assert attitude.camera.fov_x_deg == pytest.approx(6.3, rel=0.005)
    table = attitude_table(attitude)
    assert table["fov_x_deg"].iloc[0] == pytest.approx(attitude.camera.fov_x_deg)
    assert table["focal_sigma_px"].iloc[0] > 0
    # random points searched over the same range: no solution
    for seed in range(5):
        r = np.random.default_rng(100 + seed)
        n = int(r.integers(8, 30))
        noise = pd.DataFrame({"x_px": r.uniform(0, 800, n), "y_px": r.uniform(0, 800, n),
                              "flux": r.uniform(1, 100, n), "sigma_x_px": 0.2, "sigma_y_px": 0.2})
        with pytest.raises(NoSolutionError):
            _solve(sky, noise, camera, **options)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_radial_distortion_is_fitted_from_the_stars(sky, seed):
    """k1 giving 2 px at the corner of a 1024² frame, unknown to the solver: it solves, the fitted k1 is within
    3σ of the truth and the residuals after the refit are at most 1.2× the centroid σ."""
    catalog, _ = sky
    nominal = PinholeCamera.from_fov(1024, 1024, 12.0)
    k1 = corner_k1(nominal, 2.0)
    true = PinholeCamera(1024, 1024, nominal.focal_x_px, nominal.focal_y_px, distortion=BrownConrady(k1=k1))
    rng = np.random.default_rng(seed)
    truth = attitude_from_radec_roll(RA + rng.uniform(-2, 2), DEC + rng.uniform(-2, 2), rng.uniform(0, 360))
    sigma = 0.08
    detections, truth_index = centroid_list(catalog, true, truth, EPOCH, rng, noise_px=sigma)
    stars, attitude = _solve(sky, detections, nominal, centroid_sigma_floor_px=0.0)
    _check(attitude, truth, stars, detections, truth_index, catalog)
    solved = attitude.camera
    assert len(stars) >= 25
    assert abs(solved.k1 - k1) < 3.0 * solved.k1_sigma, (solved.k1, k1, solved.k1_sigma)
    assert solved.k1_sigma < 0.5 * k1  # the stars determine it, not the prior
    assert solved.residual_rms_px <= 1.2 * sigma
    # without the refit the same stars leave a corner-sized residual
    _, rigid = _solve(sky, detections, nominal, fit_distortion="none", centroid_sigma_floor_px=0.0)
    assert rigid.camera.residual_rms_px > solved.residual_rms_px


def test_compiled_projection_follows_the_camera_model():
    """The verification's compiled projection (opnav.starid.camera_fit) puts stars where
    PinholeCamera.uvw_to_pixel does, with distortion, unequal focal lengths and an off-centre principal point
    (a sign or axis slip would not)."""
    from opnav.starid.camera_fit import N_PARAMS, P_A1, P_A2, P_SCALE, _project
    from opnav.starid.verify import corner_radius2

    camera = PinholeCamera(width_px=1000, height_px=700, focal_x_px=9000.0, focal_y_px=8900.0, center_x_px=480.0,
                           center_y_px=362.0, distortion=BrownConrady(k1=0.4, k2=-0.1, p1=2e-3, p2=-1e-3))
    rc2 = corner_radius2(camera)
    theta = np.zeros(N_PARAMS)
    theta[P_A1], theta[P_A2] = 0.4 * rc2, -0.1 * rc2**2
    matrix = attitude_from_radec_roll(33.0, 47.0, 71.0)
    rng = np.random.default_rng(4)
    camera_dirs = np.column_stack([np.ones(40), rng.uniform(-0.06, 0.06, 40), rng.uniform(-0.04, 0.04, 40)])
    camera_dirs /= np.linalg.norm(camera_dirs, axis=1, keepdims=True)
    x, y = camera.uvw_to_pixel(camera_dirs)
    jac = np.zeros((2, N_PARAMS))
    parameters = camera_parameters(camera)
    for k, direction in enumerate(camera_dirs @ matrix):
        px, py, ok = _project(direction, matrix, theta, np.exp(theta[P_SCALE]), parameters, jac, True)
        assert ok and px == pytest.approx(x[k], abs=1e-7) and py == pytest.approx(y[k], abs=1e-7)
    assert edge_fov_x_deg(PinholeCamera.from_fov(1000, 700, 8.0)) == pytest.approx(8.0, abs=1e-9)
