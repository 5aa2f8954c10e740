"""Simulator features for injected faults and small phased disks: placed hot pixels and cosmic rays, the time-tag
error, ``draw: disk``, and the two ways a disk stamp is summed (docs/scene.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from opnav.camera import PinholeCamera
from opnav.errors import InputError
from opnav.phase import centroid_offset_ratio
from opnav.simulate import parse_scene, simulate
from opnav.simulate import photometry
from tests.test_simulate import base_scene, sky_at_pixel

STAR = ("S1", *sky_at_pixel(64.0, 48.0), 5.0)


def test_placed_hot_pixel_adds_its_charge_where_asked(tmp_path):
    clean = simulate(parse_scene(base_scene(tmp_path, [STAR]), root=tmp_path))
    spec = base_scene(tmp_path, [STAR], detector={"hot_pixels": {"placed": [{"x_px": 20.7, "y_px": 10.2,
                                                                             "rate_e_s": 4000.0}]}})
    hot = simulate(parse_scene(spec, root=tmp_path))
    difference = hot.pixels - clean.pixels
    assert difference[10, 20] == pytest.approx(4000.0)  # 1 s exposure, noise off; row = floor(y), col = floor(x)
    assert np.count_nonzero(difference) == 1
    row = hot.truth[hot.truth.kind == "hot_pixel"].iloc[0]
    assert (row.x_px, row.y_px, row.flux_e) == (20.5, 10.5, 4000.0)


def test_placing_artefacts_leaves_the_random_ones_unchanged(tmp_path):
    random_only = {"hot_pixels": {"count": 5, "rate_e_s": 300.0}, "cosmic_rays": {"count": 4}}
    first = simulate(parse_scene(base_scene(tmp_path, [STAR], detector=random_only), root=tmp_path))
    placed = {"hot_pixels": {**random_only["hot_pixels"], "placed": [{"x_px": 3.5, "y_px": 90.5}]},
              "cosmic_rays": {**random_only["cosmic_rays"],
                              "placed": [{"x_px": 100.0, "y_px": 20.0, "charge_e": 900.0, "length_px": 3.0}]}}
    second = simulate(parse_scene(base_scene(tmp_path, [STAR], detector=placed), root=tmp_path))
    kinds = second.truth.kind.value_counts()
    assert kinds["hot_pixel"] == 6 and kinds["cosmic_ray"] == 5
    assert first.truth.equals(second.truth[~second.truth.name.isin(["hot 90,3", "cr 4"])].reset_index(drop=True))
    # the placed hot pixel took the block's rate; the placed track's charge is all in its row
    assert second.pixels[90, 3] - first.pixels[90, 3] == pytest.approx(300.0)
    track = second.pixels[20] - first.pixels[20]  # 6 samples from x = 98.75 to 101.25: 1/6, 2/6, 2/6, 1/6
    assert np.flatnonzero(track).tolist() == [98, 99, 100, 101]
    assert track[98:102] == pytest.approx([150.0, 300.0, 300.0, 150.0])
    assert np.count_nonzero(second.pixels - first.pixels) == 1 + 4


def test_track_direction_follows_the_pixel_convention(tmp_path):
    spec = base_scene(tmp_path, [], detector={"cosmic_rays": {"placed": [
        {"x_px": 40.5, "y_px": 30.5, "charge_e": 600.0, "length_px": 4.0, "angle_deg": 90.0}]}})
    pixels = simulate(parse_scene(spec, root=tmp_path)).pixels
    column = pixels[:, 40]
    assert column.sum() == pytest.approx(600.0) and np.flatnonzero(column).tolist() == [28, 29, 30, 31, 32]


@pytest.mark.parametrize("detector, message", [
    ({"hot_pixels": {"placed": [{"x_px": 500.0, "y_px": 2.0}]}}, "outside the 128 x 96 px frame"),
    ({"hot_pixels": {"placed": [{"x_px": 5.0}]}}, "hot_pixels.placed[0]: needs ['y_px']"),
    ({"cosmic_rays": {"placed": [{"x_px": 5.0, "y_px": 5.0}]}}, "needs ['charge_e']"),
    ({"cosmic_rays": {"placed": [{"x_px": 5.0, "y_px": 5.0, "charge_e": 1.0, "width": 2}]}},
     "unknown key(s) ['width']"),
    ({"cosmic_rays": {"placed": [{"x_px": 5.0, "y_px": 5.0, "charge_e": -1.0}]}}, "charge_e: must be >= 0"),
    ({"hot_pixels": {"placed": {"x_px": 5.0}}}, "must be a list"),
])
def test_bad_placed_artefacts_are_named(tmp_path, detector, message):
    with pytest.raises(InputError, match=None) as error:
        simulate(parse_scene(base_scene(tmp_path, [STAR], detector=detector), root=tmp_path))
    assert message in str(error.value)


def test_time_tag_error_moves_the_header_not_the_geometry(tmp_path):
    right = simulate(parse_scene(base_scene(tmp_path, [STAR]), root=tmp_path))
    late = simulate(parse_scene(base_scene(tmp_path, [STAR], time_tag_error_s=600.0), root=tmp_path))
    assert right.header["DATE-OBS"] == right.header["TRUEEPOC"] == "2020-01-01T00:00:00.000"
    assert late.header["DATE-OBS"] == "2020-01-01T00:10:00.000" and late.header["TRUEEPOC"] == "2020-01-01T00:00:00.000"
    assert late.header["MJD-OBS"] - right.header["MJD-OBS"] == pytest.approx(600.0 / 86400.0)
    assert np.array_equal(right.pixels, late.pixels) and right.truth.equals(late.truth)
    with pytest.raises(InputError, match="time_tag_error_s"):
        parse_scene(base_scene(tmp_path, [STAR], time_tag_error_s="soon"), root=tmp_path)


def _moon_scene(tmp_path, draw):
    """A Moon-sized body 3e8 km ahead (phase 26.6 deg): 0.31 px radius at 3.8 arcsec/px, below the PSF sigma."""
    camera = {"width_px": 128, "height_px": 128, "fov_x_deg": 0.0675, "fov_y_deg": 0.0675}
    return {"epoch_utc": "2020-01-01T00:00:00", "camera": camera,
            "observer": {"frame": "ICRF", "origin": "sun", "position_km": [1.5e8, 0.0, 0.0]},
            "attitude": {"ra_deg": 90.0, "dec_deg": 0.0, "roll_deg": 0.0},
            "sun": {"frame": "ICRF", "origin": "sun", "position_km": [0.0, 0.0, 0.0]},
            "bodies": [{"name": "moonlet", "radius_km": 1737.4, "geometric_albedo": 0.12, "draw": draw,
                        "position": {"frame": "ICRF", "origin": "sun", "position_km": [1.5e8, 3.0e8, 0.0]}}],
            "photometry": {"exposure_s": 1.0, "zero_point_e_s": 1.0e9},
            "detector": {"psf_sigma_px": 0.7, "full_well_e": 1e12, "noise": False, "quantize": False, "bias_dn": 0.0,
                         "adc_max_dn": 1e15}}


def test_draw_disk_carries_the_phase_offset_of_a_body_smaller_than_the_psf(tmp_path):
    results = {draw: simulate(parse_scene(_moon_scene(tmp_path, draw), root=tmp_path)) for draw in ("auto", "disk")}
    truth = results["disk"].truth.iloc[0]
    rows, cols = np.mgrid[0:128, 0:128]
    moments = {}
    for draw, result in results.items():
        image = result.pixels
        moments[draw] = ((image * (cols + 0.5)).sum() / image.sum(), (image * (rows + 0.5)).sum() / image.sum())
    camera = PinholeCamera.from_fov(128, 128, 0.0675, 0.0675)
    radius_px = math.asin(1737.4 / 3.0e8) / camera.pixel_scale_rad
    assert 0.2 < radius_px < 0.7  # below the PSF sigma: "auto" draws a point
    phase = math.atan2(1.5e8, 3.0e8)  # Sun-body-observer
    expected = centroid_offset_ratio(phase, "lambert") * radius_px
    assert expected > 0.04
    assert math.hypot(moments["auto"][0] - truth.x_px, moments["auto"][1] - truth.y_px) < 1e-6
    offset = (moments["disk"][0] - truth.x_px, moments["disk"][1] - truth.y_px)
    assert math.hypot(*offset) == pytest.approx(expected, abs=1e-3)
    # towards the Sun: from the body the Sun lies along -x and -y ICRF; in this pointing ICRF -x is image left (-x)
    assert offset[0] < 0 and abs(offset[1]) < 1e-3
    with pytest.raises(InputError, match="disk needs radius_km"):
        spec = _moon_scene(tmp_path, "disk")
        spec["bodies"][0] = {"name": "x", "mag": 3.0, "draw": "disk"}
        parse_scene(spec)


@pytest.mark.parametrize("radius_km", [1737.4, 6371.0, 60000.0])
def test_disk_stamp_sums_agree_sample_by_sample_and_on_the_grid(monkeypatch, radius_km):
    camera = PinholeCamera.from_fov(800, 800, 5.0, 5.0)
    centre = np.array([1.0e8, 2.0e3, -1.0e3])
    x, y = camera.uvw_to_pixel(centre / np.linalg.norm(centre))
    radius_px = math.asin(radius_km / 1.0e8) / camera.pixel_scale_rad
    sun = np.array([0.3, 0.9, 0.1]) / np.linalg.norm([0.3, 0.9, 0.1])
    args = (camera, centre, radius_km, sun, "lambert", 0.7, 1.0e5, float(x), float(y), radius_px)
    # both paths draw the same samples; a sub-pixel disk (the Moon here, 0.16 px) is sampled 400 times per
    # pixel side by default, which the grid path (never taken for such a disk) would blur for 80 s
    monkeypatch.setattr(photometry, "SAMPLES_PER_RADIUS", 8)
    direct = photometry.disk_stamp(*args)[2]
    monkeypatch.setattr(photometry, "DIRECT_DISK_LIMIT", 0.0)
    grid = photometry.disk_stamp(*args)[2]
    rows, cols = np.mgrid[0:direct.shape[0], 0:direct.shape[1]]
    for stamp in (direct, grid):
        assert stamp.sum() == pytest.approx(1.0e5)
    assert (direct * cols).sum() / 1e5 == pytest.approx((grid * cols).sum() / 1e5, abs=1e-4)
    assert (direct * rows).sum() / 1e5 == pytest.approx((grid * rows).sum() / 1e5, abs=1e-4)
    assert np.abs(direct - grid).max() < 1e-3 * direct.max()
