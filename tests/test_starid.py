"""Lost-in-space star identification on a sky patch (no all-sky database in tests)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from opnav.attitude import attitude_from_radec_roll
from opnav.camera import PinholeCamera
from opnav.catalog import load_catalog
from opnav.errors import InputError, NoSolutionError
from opnav.frames import radec_deg_to_unit
from opnav.starid import (DatabaseMismatchError, attitude_table, identify_stars, no_solution_attitude_table)
from opnav.starid.database import DatabaseOptions, build_database
from opnav.tables import read_table, write_table
from starid_sim import centroid_list

EPOCH = "2015-03-05T00:00:00"
MAG = 7.5
CAMERA = PinholeCamera.from_fov(800, 800, 5.0)


@pytest.fixture(scope="module")
def patch(tmp_path_factory):
    """Hipparcos to Hp 7.5 within 12° of (RA 150°, Dec 12°) and its pattern database for 4–6.25° cameras."""
    hipparcos = load_catalog("hipparcos", cache_dir=tmp_path_factory.mktemp("catalogs"))
    catalog = hipparcos.cone(radec_deg_to_unit(150.0, 12.0), np.radians(12.0), EPOCH, mag_limit=MAG)
    database = build_database(catalog, DatabaseOptions(4.0, 6.25, MAG))
    return catalog, database


def _solve(patch, detections, **options):
    catalog, database = patch
    return identify_stars(detections, CAMERA, star_catalog=catalog, database=database, epoch_utc=EPOCH,
                          mag_limit=MAG, **options)


def _pointing_error(matrix, truth):
    return Rotation.from_matrix(matrix @ truth.T).as_rotvec()


@pytest.mark.parametrize("seed", [0, 2, 3, 4, 5, 6])
def test_lost_in_space_with_noise_false_objects_and_missing_stars(patch, seed):
    rng = np.random.default_rng(seed)
    truth = attitude_from_radec_roll(150.0 + rng.uniform(-4, 4), 12.0 + rng.uniform(-4, 4), rng.uniform(0, 360))
    detections, truth_index = centroid_list(patch[0], CAMERA, truth, EPOCH, rng, noise_px=0.25, n_false=4,
                                            drop_frac=0.2, false_mag=-1.0)  # four "planets" brighter than any star
    stars, attitude = _solve(patch, detections)
    error = _pointing_error(attitude.matrix, truth)
    assert np.all(np.abs(error) < 5.0 * np.sqrt(np.diag(attitude.covariance)))
    assert attitude.chance_probability < 1e-5 and attitude.method == "lost_in_space+svd"
    # every identified star is the right one, and no false object was taken for a star
    expected = dict(zip(detections["det_id"], truth_index))
    for det_id, star_id in zip(stars["det_id"], stars["star_id"]):
        assert expected[det_id] >= 0 and patch[0].star_id[expected[det_id]] == star_id
    assert len(stars) >= 0.8 * np.count_nonzero(truth_index >= 0)


def test_mirrored_image_is_named_never_passed_as_the_frame(patch):
    """A pixel-convention mix-up (x flipped: a mirror image of the sky) never passes for the frame's attitude: it is
    solved only as a mirrored frame (Attitude.mirrored, the method says so), whose attitude is the mirror image's,
    and without the mirrored search there is no solution."""
    rng = np.random.default_rng(1)
    truth = attitude_from_radec_roll(151.0, 11.0, 20.0)
    detections, _ = centroid_list(patch[0], CAMERA, truth, EPOCH, rng, noise_px=0.2)
    _, upright = _solve(patch, detections)  # the true image solves
    assert not upright.mirrored and not upright.method.endswith("+mirrored")
    mirrored = detections.assign(x_px=CAMERA.width_px - detections["x_px"])
    _, attitude = _solve(patch, mirrored)
    assert attitude.mirrored and attitude.method.endswith("+mirrored")
    # the attitude is that of the input mirrored back (x → W − x): here the scene's own, boresight and roll
    assert np.degrees(np.linalg.norm(_pointing_error(attitude.matrix, truth))) < 0.01
    with pytest.raises(NoSolutionError):
        _solve(patch, mirrored, mirrored_search=False)


def test_random_points_give_no_solution(patch):
    rng = np.random.default_rng(5)
    for _ in range(20):
        n = int(rng.integers(6, 30))
        detections = pd.DataFrame({"x_px": rng.uniform(0, 800, n), "y_px": rng.uniform(0, 800, n),
                                   "flux": rng.uniform(1, 100, n), "sigma_x_px": 0.25, "sigma_y_px": 0.25})
        with pytest.raises(NoSolutionError):
            _solve(patch, detections)


def test_too_few_and_nan_centroids(patch):
    rng = np.random.default_rng(2)
    truth = attitude_from_radec_roll(150.0, 12.0, 0.0)
    detections, _ = centroid_list(patch[0], CAMERA, truth, EPOCH, rng)
    with pytest.raises(NoSolutionError, match="at least 3"):
        _solve(patch, detections.iloc[:2])
    with_nan = detections.copy()
    with_nan.loc[0, "x_px"] = np.nan
    stars, _ = _solve(patch, with_nan)  # the NaN row is ignored, not fatal
    assert 0 not in set(stars["det_id"])
    with pytest.raises(NoSolutionError):
        _solve(patch, detections.assign(x_px=np.nan))
    with pytest.raises(InputError, match="x_px"):
        _solve(patch, detections.drop(columns="x_px"))


def test_database_for_another_field_of_view_is_refused(patch):
    narrow = PinholeCamera.from_fov(1024, 1024, 1.0)
    rng = np.random.default_rng(0)
    detections = pd.DataFrame({"x_px": rng.uniform(0, 1024, 10), "y_px": rng.uniform(0, 1024, 10)})
    with pytest.raises(DatabaseMismatchError, match="4–6.25°.*0.9"):
        identify_stars(detections, narrow, star_catalog=patch[0], database=patch[1], epoch_utc=EPOCH, mag_limit=MAG)


def test_unknown_option_and_catalog(patch):
    detections = pd.DataFrame({"x_px": [1.0, 2.0, 3.0], "y_px": [1.0, 2.0, 3.0]})
    with pytest.raises(InputError, match="unknown star-ID option"):
        identify_stars(detections, CAMERA, match_radius=3)
    with pytest.raises(InputError, match="unknown star catalog"):
        identify_stars(detections, CAMERA, catalog="nosuch")


def test_outputs_follow_the_table_schemas(patch, tmp_path):
    rng = np.random.default_rng(4)
    truth = attitude_from_radec_roll(149.0, 13.0, 45.0)
    detections, _ = centroid_list(patch[0], CAMERA, truth, EPOCH, rng)
    stars, attitude = _solve(patch, detections, wahba_method="q-method")
    write_table(stars, tmp_path / "stars.parquet", "stars", frame="ICRF")
    write_table(attitude_table(attitude), tmp_path / "attitude.parquet", "attitude", frame="ICRF")
    back = read_table(tmp_path / "attitude.parquet", "attitude")
    assert back["method"].iloc[0] == "lost_in_space+q-method" and back["n_stars"].iloc[0] == len(stars)
    q = back[["q_w", "q_x", "q_y", "q_z"]].to_numpy()[0]
    assert np.allclose(Rotation.from_quat(q, scalar_first=True).as_matrix(), attitude.matrix, atol=1e-9)
    assert np.all(np.abs(stars["residual_arcsec"]) < 30.0)
    # the refitted camera rides along: field of view (5° ± a few 0.001°), k1 near 0 (no distortion rendered)
    assert back["fov_x_deg"].iloc[0] == pytest.approx(5.0, abs=5 * back["fov_x_sigma_deg"].iloc[0] + 1e-3)
    assert abs(back["k1"].iloc[0]) < 5 * back["k1_sigma"].iloc[0] + 1e-9
    assert back["residual_rms_px"].iloc[0] < 0.5 and back["n_stars"].iloc[0] >= 6
    marker = no_solution_attitude_table("no pattern")
    assert marker["method"].iloc[0] == "none" and np.isnan(marker["q_w"].iloc[0])
    assert list(marker.columns) == list(back.columns)
