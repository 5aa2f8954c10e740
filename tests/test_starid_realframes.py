"""Star ID on real optics: the five real star-tracker frames of tests/data/realframes (licences there), detected
by opnav.image with its defaults and identified with library defaults against a sky patch of Hipparcos."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from opnav.camera import PinholeCamera
from opnav.catalog import load_catalog
from opnav.frames import radec_deg_to_unit
from opnav.starid import identify_stars

FRAMES = "tests/data/realframes"
EPOCH = "2024-01-01T00:00:00"  # the frames' dates are unknown; proper motion over a few decades is far below a pixel


@pytest.fixture(scope="module")
def hipparcos(tmp_path_factory):
    return load_catalog("hipparcos", cache_dir=tmp_path_factory.mktemp("catalogs"))


@pytest.fixture(scope="module")
def db_dir(tmp_path_factory):
    """One pattern-database cache for the module: the three cases of a frame share its patch's databases."""
    return tmp_path_factory.mktemp("starid")


@pytest.fixture(scope="module")
def frames():
    from opnav.image import DetectionOptions, read_image
    from opnav.image.run import detect_image

    repo_root = Path(__file__).resolve().parent.parent
    reference = pd.read_csv(repo_root / FRAMES / "reference.csv")
    out = {}
    for _, row in reference.iterrows():
        image = read_image(repo_root / FRAMES / row["file"])
        out[row["file"]] = (row, detect_image(image, DetectionOptions.star_id()).table)  # as opnav starid does
    return out


@functools.lru_cache(maxsize=8)
def _patch(hipparcos, ra_deg, dec_deg):
    """Hipparcos to Hp 8 within 26° of the frame's centre (one object per frame, so its databases are reused)."""
    return hipparcos.cone(radec_deg_to_unit(ra_deg, dec_deg), np.radians(26.0), EPOCH, mag_limit=8.0)


def _camera(row, fov_x_deg):
    half = np.tan(np.radians(fov_x_deg) / 2.0) * row["height"] / row["width"]
    return PinholeCamera.from_fov(int(row["width"]), int(row["height"]), fov_x_deg, np.degrees(2 * np.arctan(half)))


def _error_arcsec(attitude, row):
    b = radec_deg_to_unit(attitude.ra_deg, attitude.dec_deg)
    return np.degrees(np.arccos(min(1.0, b @ radec_deg_to_unit(row["ra_deg"], row["dec_deg"])))) * 3600.0


@pytest.mark.parametrize("name", ["creusot_16mm_north_centered.png", "creusot_8mm_north.png",
                                  "granasat_cisne_02sec.jpg", "granasat_pleyades_8sec.jpg",
                                  "openstartracker_feb16_9.png"])
@pytest.mark.parametrize("case", ["exact", "5% off", "unknown"])
def test_real_frame_solves_like_the_peers(frames, hipparcos, db_dir, name, case):
    row, detections = frames[name]
    patch = _patch(hipparcos, row["ra_deg"], row["dec_deg"])
    fov = row["fov_x_deg"] * (1.05 if case == "5% off" else 1.0)
    options = {"exact": {}, "5% off": {"fov_tolerance_frac": 0.06}, "unknown": {"fov_search_deg": (3.0, 30.0)}}[case]
    stars, attitude = identify_stars(detections, _camera(row, fov), star_catalog=patch, database_dir=db_dir,
                                     epoch_utc=EPOCH, **options)
    # the reference is the consensus of tetra3rs and cedar-solve, good to about their agreement (and a pixel)
    pixel = row["fov_x_deg"] / row["width"] * 3600.0
    assert _error_arcsec(attitude, row) < max(2.0 * row["peers_agree_arcsec"], pixel)
    assert attitude.n_stars >= 8 and attitude.chance_probability < 1e-5
    solved = attitude.camera
    # the peers' own fields of view differ by up to 1 %; opnav's is the distortion-free camera closest to its fit
    assert abs(solved.fov_x_deg / row["fov_x_deg"] - 1.0) < 0.007
    assert min(solved.camera.fov_x_deg, solved.fov_x_edge_deg) <= solved.fov_x_deg + 1e-9
    assert solved.fov_x_deg <= max(solved.camera.fov_x_deg, solved.fov_x_edge_deg) + 1e-9
    assert solved.residual_rms_px < 3.0


@pytest.mark.parametrize("name", ["creusot_16mm_north_centered.png", "granasat_cisne_02sec.jpg"])
def test_a_frame_mirrored_left_right_is_solved_and_flagged(frames, hipparcos, db_dir, name):
    """A camera behind a mirror or a flipped file: the stars match the sky only mirrored (StarIdOptions.
    mirrored_search); the attitude is flagged and its boresight is the frame's; the stars table keeps the frame's
    own pixel coordinates; without the search there is no solution."""
    from opnav.errors import NoSolutionError
    from opnav.image import DetectionOptions, read_image
    from opnav.image.io import ImageData
    from opnav.image.run import detect_image
    from opnav.starid import attitude_from_table, attitude_table

    repo_root = Path(__file__).resolve().parent.parent
    row = pd.read_csv(repo_root / FRAMES / "reference.csv").set_index("file").loc[name]
    image = read_image(repo_root / FRAMES / name)
    flipped = ImageData(np.ascontiguousarray(image.pixels[:, ::-1]), np.ascontiguousarray(image.mask[:, ::-1]),
                        image.metadata)
    detections = detect_image(flipped, DetectionOptions.star_id()).table
    patch = _patch(hipparcos, row["ra_deg"], row["dec_deg"])
    camera = _camera(row, row["fov_x_deg"])
    stars, attitude = identify_stars(detections, camera, star_catalog=patch, database_dir=db_dir, epoch_utc=EPOCH)
    assert attitude.mirrored and attitude.method.endswith("+mirrored")
    pixel = row["fov_x_deg"] / row["width"] * 3600.0
    assert _error_arcsec(attitude, row) < max(2.0 * row["peers_agree_arcsec"], pixel)
    assert attitude.chance_probability < 0.5e-5 and attitude.n_stars >= 8
    assert set(np.round(stars["x_px"], 6)) <= set(np.round(detections["x_px"], 6))  # the frame's own coordinates
    assert attitude_from_table(attitude_table(attitude)).mirrored
    with pytest.raises(NoSolutionError):
        identify_stars(detections, camera, star_catalog=patch, database_dir=db_dir, epoch_utc=EPOCH,
                       mirrored_search=False)
    _, unmirrored = identify_stars(frames[name][1], camera, star_catalog=patch, database_dir=db_dir, epoch_utc=EPOCH)
    assert not unmirrored.mirrored


def test_the_chain_refuses_a_mirrored_frame_by_name():
    """In an image set the camera is the set's: a mirrored frame is a configuration error the chain names."""
    from opnav.errors import InputError
    from opnav.navigation.frame import _check_handedness
    from opnav.starid import Attitude

    attitude = Attitude.from_matrix(np.eye(3), np.eye(3) * 1e-10, 12, "lost_in_space+svd", 1e-9, None, mirrored=True)
    with pytest.raises(InputError, match=r"set/img1: the frame matches the sky only mirrored left-right \(12 stars\)"):
        _check_handedness(attitude, "set/img1")
    _check_handedness(Attitude.from_matrix(np.eye(3), np.eye(3) * 1e-10, 12, "lost_in_space+svd"), "set/img1")
