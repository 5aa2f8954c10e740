"""Detection and centroiding on small synthetic frames (opnav.image.synthetic, independent of opnav.simulate)."""

import logging

import numpy as np
import pandas as pd
import pytest

from opnav.errors import InputError
from opnav.image import DetectionOptions, detect
from opnav.image.synthetic import star_frame
from opnav.tables import columns, read_table, write_table


def _nearest(table, x, y):
    distance = np.hypot(table["x_px"].to_numpy() - x, table["y_px"].to_numpy() - y)
    return table.iloc[int(np.argmin(distance))], float(distance.min())


@pytest.mark.parametrize("method", ["gauss", "com"])
def test_pixel_convention_and_axes(method):
    """A symmetric pattern centred on numpy pixel [row 12, column 25] is at x = 25.5, y = 12.5."""
    rng = np.random.default_rng(1)
    frame = rng.normal(100.0, 2.0, (40, 64))
    pattern = np.array([[250.0, 500.0, 250.0], [500.0, 1000.0, 500.0], [250.0, 500.0, 250.0]]) * 5
    frame[11:14, 24:27] += pattern
    table = detect(frame, centroid=method)
    assert len(table) == 1
    row = table.iloc[0]
    assert row.x_px == pytest.approx(25.5, abs=0.02) and row.y_px == pytest.approx(12.5, abs=0.02)
    assert row.peak == pytest.approx(5000.0, rel=0.01)


def test_schema_columns_and_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    frame = star_frame((64, 80), [20.3, 50.8], [30.1, 20.6], [2e4, 1e4], rng=rng)
    table = detect(frame)
    assert list(table.columns[:11]) == columns("detections")
    assert list(table["det_id"]) == [0, 1] and table["flux"].iloc[0] > table["flux"].iloc[1]
    back = read_table(write_table(table, tmp_path / "d.parquet", "detections"), "detections")
    pd.testing.assert_frame_equal(back.reset_index(drop=True), table.reset_index(drop=True), check_dtype=False)


def test_gradient_sky_all_stars_no_false_detections():
    rng = np.random.default_rng(3)
    n = 40
    x, y = rng.uniform(10, 246, n), rng.uniform(10, 246, n)
    frame = star_frame((256, 256), x, y, rng.uniform(3e3, 3e4, n), sigma_px=1.2, sky_e=300.0,
                       gradient_e_per_px=(2.0, -1.0), rng=rng)
    table = detect(frame)
    separation = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :]) + 1e9 * np.eye(n)
    isolated = separation.min(axis=1) > 5.0  # closer pairs (3σ) may merge
    matched = np.array([_nearest(table, xi, yi)[1] for xi, yi in zip(x, y)])
    assert isolated.sum() >= n - 4 and np.all(matched[isolated] < 0.1)
    assert len(table) <= n


def test_planet_glow_background():
    """Stars on the glow of a bright planet (a Lorentzian halo 10× the sky, in the photon noise)."""
    rng = np.random.default_rng(4)
    x, y = np.array([160.4, 300.2, 200.7, 270.3]), np.array([170.3, 220.6, 340.1, 250.2])
    yy, xx = np.mgrid[0:512, 0:512]
    glow = 1000.0 / (1 + ((xx + 0.5 - 256) ** 2 + (yy + 0.5 - 256) ** 2) / 40.0 ** 2)
    frame = star_frame((512, 512), x, y, [2e4] * 4, sigma_px=1.0, sky_e=100.0 + glow, rng=rng)
    table = detect(frame, mesh_px=32)
    for xi, yi in zip(x, y):
        assert _nearest(table, xi, yi)[1] < 0.05
    assert len(table) <= 6


def test_blend_of_two_equal_stars_4px_apart():
    rng = np.random.default_rng(5)
    for angle in np.linspace(0, np.pi, 6, endpoint=False):
        x0, y0 = rng.uniform(30, 31, 2)
        xs = np.array([x0, x0 + 4 * np.cos(angle)])
        ys = np.array([y0, y0 + 4 * np.sin(angle)])
        frame = star_frame((64, 64), xs, ys, [2e4, 2e4], sigma_px=1.0, rng=rng)
        table = detect(frame, gain_e_per_dn=1.0)
        assert len(table) == 2
        for xi, yi in zip(xs, ys):
            assert _nearest(table, xi, yi)[1] < 0.1


def test_hot_pixels_and_cosmic_rays_not_passed_on(caplog):
    rng = np.random.default_rng(6)
    track = [(40 + i, 90 + i, 3000.0) for i in range(5)] + [(20, 30 + i, 2500.0) for i in range(4)]
    frame = star_frame((128, 128), [64.3], [64.7], [3e4], sigma_px=0.8, rng=rng,
                       hot_pixels=[(100, 20, 3000.0), (10, 100, 600.0)] + track)
    with caplog.at_level(logging.INFO, logger="opnav.image"):
        table = detect(frame)
    assert len(table) == 1 and _nearest(table, 64.3, 64.7)[1] < 0.05
    assert "hot_pixel" in caplog.text and "cosmic_ray" in caplog.text
    kept = detect(frame, keep_flagged=True)
    flags = kept.set_index(kept["flag"])
    assert (kept["flag"] == "hot_pixel").sum() == 2 and (kept["flag"] == "cosmic_ray").sum() == 2
    assert flags.loc["ok", "x_px"] == pytest.approx(64.3, abs=0.05)


@pytest.mark.parametrize("axis,direction", [("row", "right"), ("column", "down"), ("row", "both")])
def test_saturated_star_with_bleed_trail(axis, direction):
    rng = np.random.default_rng(7)
    errors = {"gauss": [], "com": [], "unaware": []}
    for _ in range(4):
        x0, y0 = rng.uniform(60, 61, 2)
        frame = star_frame((128, 128), [x0], [y0], [3e6], sigma_px=1.2, full_well_e=60000.0,
                           bleed_direction=direction, rng=rng)
        for name, opts in {"gauss": {}, "com": {"centroid": "com"}, "unaware": {"saturation_aware": False}}.items():
            table = detect(frame, saturation_dn=60000.0, bleed_axis=axis, gain_e_per_dn=1.0, **opts)
            row = table.iloc[0]
            assert row.saturated and not row.extended
            errors[name].append((row.x_px - x0, row.y_px - y0))
            if name == "gauss":
                assert row.flux == pytest.approx(3e6, rel=0.05)
    gauss = np.abs(np.mean(errors["gauss"], axis=0))
    com = np.abs(np.mean(errors["com"], axis=0))
    along = 0 if axis == "row" else 1
    assert gauss.max() < 0.05
    if direction != "both":
        assert com[along] > 0.5  # the bias the paper suffered: dragged along the trail
        assert np.abs(np.mean(errors["unaware"], axis=0))[along] > 0.1


def test_extended_disk_centre_of_brightness():
    rng = np.random.default_rng(8)
    frame = star_frame((128, 128), [30.4], [40.2], [2e4], sigma_px=1.0, rng=rng)
    yy, xx = np.mgrid[0:128, 0:128]
    frame += 300.0 * (((xx + 0.5 - 85.3) ** 2 + (yy + 0.5 - 80.6) ** 2) < 12.0 ** 2)
    table = detect(frame, gain_e_per_dn=1.0)
    disk, distance = _nearest(table, 85.3, 80.6)
    assert distance < 0.1 and disk.extended and disk.centroid_method == "brightness"
    assert 0 < disk.sigma_x_px < 0.1
    star, distance = _nearest(table, 30.4, 40.2)
    assert distance < 0.05 and not star.extended


def test_no_objects_gives_empty_table(caplog):
    frame = np.random.default_rng(9).normal(100.0, 5.0, (128, 128))
    with caplog.at_level(logging.INFO, logger="opnav.image"):
        table = detect(frame)
    assert table.empty and list(table.columns[:11]) == columns("detections")
    assert "no object" in caplog.text


@pytest.mark.parametrize("frame,match", [
    (np.full((32, 32), np.nan), "masked or not finite"),
    (np.full((32, 32), 7.0), "constant"),
    (np.zeros((3, 32, 32)), "2-D"),
    (np.zeros((2, 2)), "too small"),
])
def test_bad_frames_raise_input_error(frame, match):
    with pytest.raises(InputError, match=match):
        detect(frame)


def test_mask_excludes_pixels():
    rng = np.random.default_rng(10)
    frame = star_frame((64, 64), [20.5, 45.2], [20.5, 40.3], [2e4, 2e4], rng=rng)
    mask = np.zeros(frame.shape, dtype=bool)
    mask[15:26, 15:26] = True
    table = detect(frame, mask=mask)
    assert len(table) == 1 and _nearest(table, 45.2, 40.3)[1] < 0.05


def test_options_are_checked():
    with pytest.raises(InputError, match="centroid"):
        DetectionOptions(centroid="moments")
    with pytest.raises(InputError, match="unknown"):
        DetectionOptions.from_mapping({"threshold": 3}, "set.yaml: detection")
    with pytest.raises(InputError, match="unknown option"):
        detect(np.zeros((16, 16)), thresh=3)
    assert DetectionOptions.from_mapping({"threshold_sigma": 4, "bleed_axis": "column"}).threshold_sigma == 4


@pytest.mark.parametrize("distance,angle_deg", [(4.0, 45.0), (5.0, 90.0), (5.0, 150.0)])
def test_moon_beside_a_saturated_planet(distance, angle_deg):
    """A faint moon a few px from a saturated planet bleeding to the right (Charon beside Pluto), off the trail."""
    rng = np.random.default_rng(12)
    angle = np.radians(angle_deg)
    xs = np.array([60.3, 60.3 + distance * np.cos(angle)])
    ys = np.array([50.6, 50.6 - distance * np.sin(angle)])
    frame = star_frame((128, 128), xs, ys, [2e6, 5e4], sigma_px=0.8, full_well_e=60000.0,
                       bleed_direction="right", rng=rng)
    table = detect(frame, saturation_dn=60000.0, gain_e_per_dn=1.0)
    planet, d_planet = _nearest(table, xs[0], ys[0])
    moon, d_moon = _nearest(table, xs[1], ys[1])
    assert planet.saturated and d_planet < 0.05
    assert not moon.saturated and d_moon < 0.1


def test_imageset_schema_detection_block_matches_the_options():
    from dataclasses import fields

    from opnav.imageset import imageset_schema

    block = imageset_schema()["properties"]["detection"]
    assert block.get("additionalProperties") is False
    options = {f.name: f.default for f in fields(DetectionOptions)}
    assert set(block["properties"]) == set(options)
    for name, default in options.items():
        assert block["properties"][name].get("default") == default, name


def test_noise_free_rendering_is_measured_not_refused(caplog):
    """A noise-free 8-bit rendering (as the JPL simulator frame of the paper): quantisation noise assumed."""
    frame = np.round(_noise_free(64, [20.3, 40.7], [30.6, 20.2]))
    with caplog.at_level(logging.WARNING, logger="opnav.image"):
        table = detect(frame)
    assert "no noise" in caplog.text
    assert len(table) == 2 and _nearest(table, 20.3, 30.6)[1] < 0.05 and _nearest(table, 40.7, 20.2)[1] < 0.05


def _noise_free(size, xs, ys):
    from opnav.image.synthetic import gaussian_psf_image

    return np.minimum(gaussian_psf_image((size, size), np.array(xs), np.array(ys), np.array([3000.0, 2000.0]), 1.0), 255)


def test_centre_of_mass_one_pixel_wide_gets_the_pixel_quantization_sigma():
    """An object cut to one column by the image edge has no spread in x: σx = 1/√12 px, not 0."""
    from opnav.image.components import measure_objects

    rows, cols = np.array([10, 11, 12]), np.array([0, 0, 0])
    residual = np.zeros((16, 4), dtype=np.float32)
    residual[rows, cols] = [50.0, 100.0, 50.0]
    rms_grid = np.full((18, 6), 2.0, dtype=np.float32)  # a coarse noise grid of 1-px step: σ = 2 DN everywhere
    one = np.array([1])
    com = measure_objects(residual, rms_grid, 1, np.zeros((1, 1), dtype=bool), False, -1.0, one, np.array([0, 3]),
                          rows, cols, one, np.array([11]), np.array([0]), np.array([100.0]))[0]
    npix, _, flux, x, y, sigma_x, sigma_y = com[:7]
    assert npix == 3 and flux == pytest.approx(200.0)
    assert x == pytest.approx(0.5) and y == pytest.approx(11.5)
    assert sigma_x == pytest.approx(1.0 / np.sqrt(12.0))
    assert 0 < sigma_y < 0.1


@pytest.mark.parametrize("shape", [(37, 100), (608, 808)])
def test_frame_buffers_are_separate_views_of_one_block_and_maps_match(shape):
    """detect's frame-sized arrays share one allocation without overlapping, and a map written into the
    reused padded buffer equals the freshly allocated one."""
    from opnav.image.background import make_mesh
    from opnav.image.segment import FrameBuffers

    mesh = make_mesh(*shape, 16 if min(shape) < 64 else 64)
    buffers = FrameBuffers.allocate(mesh)
    arrays = [buffers.residual, buffers.filtered, buffers.above, buffers.labels, buffers.padded_map]
    assert [a.dtype for a in arrays] == [np.float32, np.float32, bool, np.int32, np.float32]
    assert all(a.shape == shape for a in arrays[:4]) and buffers.padded_map.shape == mesh.padded_shape
    assert all(a.flags.c_contiguous for a in arrays)
    for i, a in enumerate(arrays):
        assert all(not np.shares_memory(a, b) for b in arrays[i + 1:])
    values = np.random.default_rng(1).normal(size=(mesh.ny, mesh.nx))
    buffers.padded_map[:] = np.nan
    in_buffer = mesh.to_pixels(values, copy=False, out=buffers.padded_map)
    assert np.shares_memory(in_buffer, buffers.padded_map)
    np.testing.assert_array_equal(in_buffer, mesh.to_pixels(values))
    with pytest.raises(ValueError, match="out of shape"):
        mesh.to_pixels(values, out=buffers.residual)
