"""The forward model of the Gaussian fit on a small shaded sphere (opnav.image.body_model), and the simulator's
sampling of sub-pixel disks that the model is checked against."""

import math

import numpy as np
import pytest

from opnav.camera import PinholeCamera
from opnav.image import detect
from opnav.image.body_model import fit_phase_correction_px, fitted_phase_offset, shaded_disk_samples
from opnav.phase import centroid_offset_ratio
from opnav.simulate.detector import DetectorOptions, read_out
from opnav.simulate.photometry import disk_stamp

NAVCAM_SCALE_DEG = 5.0 / 800  # the paper's NAVCAM: 22.5" per pixel


@pytest.mark.parametrize("law", ["lambert", "lommel_seeliger"])
@pytest.mark.parametrize("alpha_deg", [20.0, 90.0, 135.0])
def test_shaded_disk_first_moment_is_the_analytic_offset(law, alpha_deg):
    dx, dy, radiance = shaded_disk_samples(0.5, math.radians(alpha_deg), (0.6, -0.8), law)
    x, y = (dx * radiance).sum() / radiance.sum(), (dy * radiance).sum() / radiance.sum()
    expected = 0.5 * centroid_offset_ratio(math.radians(alpha_deg), law)
    tolerance = 0.5 * 2e-3  # R = 0.5 px: the sampled limb and terminator, ≤ 2e-3 R
    assert x == pytest.approx(0.6 * expected, abs=tolerance) and y == pytest.approx(-0.8 * expected, abs=tolerance)


@pytest.mark.parametrize("radius_px", [0.2, 0.56])
def test_an_unsaturated_fit_meets_the_first_moment(radius_px):
    """Below R = 0.8 PSF σ, unsaturated: the fit is at the first moment (the analytic correction holds)."""
    for alpha in (0.5, 2.5):
        offset = fitted_phase_offset(radius_px, alpha, (0.6, 0.8), 3.0e4, 0.7, (100.3, 60.6), gain_e_per_dn=3.0,
                                     noise_dn=3.7)
        assert offset.saturated_px == 0
        assert offset.dx_px == pytest.approx(offset.first_moment_dx_px, abs=5e-4)
        assert offset.dy_px == pytest.approx(offset.first_moment_dy_px, abs=5e-4)


def _crescent_scene(radius_px, alpha_deg, x_fig, y_fig):
    """A NAVCAM-scale camera and a sphere at (x_fig, y_fig) px lit from the image's −x side at phase alpha."""
    camera = PinholeCamera.from_fov(64, 64, 64 * NAVCAM_SCALE_DEG)
    distance_km = 1.2e8
    radius_km = distance_km * math.sin(radius_px * camera.pixel_scale_rad)
    d = np.asarray(camera.pixel_to_uvw(x_fig, y_fig), float).ravel()
    d /= np.linalg.norm(d)
    left = np.asarray(camera.pixel_to_uvw(x_fig - 1.0, y_fig), float).ravel()
    across = left - (left @ d) * d
    across /= np.linalg.norm(across)
    alpha = math.radians(alpha_deg)
    sun_dir = -math.cos(alpha) * d + math.sin(alpha) * across  # body -> Sun: phase alpha, towards −x in the image
    return camera, d * distance_km, radius_km, sun_dir


def test_sub_pixel_disks_are_drawn_with_their_first_moment():
    """The simulator's disk of a 0.08 px Moon and a 0.35 px crescent has the analytic first moment (a coarse
    sampling of the limb left 0.002-0.009 px, more than the centroid σ of 0.001-0.002 px of such bodies)."""
    for radius_px in (0.08, 0.35):
        camera, centre, radius_km, sun_dir = _crescent_scene(radius_px, 100.0, 30.37, 31.81)
        col0, row0, stamp = disk_stamp(camera, centre, radius_km, sun_dir, "lambert", 0.7, 1.0, 30.37, 31.81,
                                       radius_px)
        rows, cols = np.indices(stamp.shape)
        x = col0 + 0.5 + (stamp * cols).sum() / stamp.sum()
        expected = radius_px * centroid_offset_ratio(math.radians(100.0), "lambert")
        assert 30.37 - x == pytest.approx(expected, abs=5e-4)


def test_the_saturated_crescent_fit_is_corrected_by_its_forward_model():
    """A saturated Earth crescent (R 0.54 px, phase 117°, 54 full wells, column bleed: aster_cruise_synth's first
    frame) rendered with noise: the Gaussian fit of its wings sits ~0.013 px (8 σ) beyond the first moment, so the
    analytic correction leaves that error; the fit's forward model removes it and its σ covers what is left."""
    x_fig, y_fig, radius_px, alpha_deg = 30.10, 31.81, 0.54, 117.0
    camera, centre, radius_km, sun_dir = _crescent_scene(radius_px, alpha_deg, x_fig, y_fig)
    detector = DetectorOptions(psf_sigma_px=0.7, full_well_e=1.5e5, gain_e_per_dn=3.0, read_noise_e=10.0,
                               dark_e_s=1.0)
    col0, row0, stamp = disk_stamp(camera, centre, radius_km, sun_dir, "lambert", 0.7, 8.1e6, x_fig, y_fig,
                                   radius_px)
    signal = np.zeros((64, 64))
    signal[row0:row0 + stamp.shape[0], col0:col0 + stamp.shape[1]] += stamp
    analytic_dx = radius_px * centroid_offset_ratio(math.radians(alpha_deg), "lambert")  # to ADD: Sun at −x
    options = dict(saturation_dn=50100.0, bleed_axis="column", gain_e_per_dn=3.0, psf_sigma_px=0.7)
    from opnav.image.options import DetectionOptions

    opts = DetectionOptions(**options)
    analytic, chain, sigma = [], [], []
    for seed in range(4):
        pixels = read_out(signal.copy(), detector, 0.5, 40.0, seed).pixels_dn
        table = detect(pixels, options=opts)
        row = table.iloc[0]
        assert row["saturated"] and row["centroid_method"] == "gauss"
        fitted = fit_phase_correction_px(table, int(row["det_id"]), opts, radius_px, math.radians(alpha_deg),
                                         analytic_dx, 0.0)
        assert fitted is not None
        analytic.append(row["x_px"] + analytic_dx - x_fig)
        chain.append((row["x_px"] + fitted.dx_px - x_fig, row["y_px"] + fitted.dy_px - y_fig))
        sigma.append((math.hypot(row["sigma_x_px"], fitted.sigma_px), math.hypot(row["sigma_y_px"], fitted.sigma_px)))
    analytic, chain, sigma = np.array(analytic), np.array(chain), np.array(sigma)
    assert np.all(np.abs(analytic) > 3 * sigma[:, 0])  # the first-moment correction is off by many σ
    assert np.sqrt(np.mean((chain / sigma) ** 2)) < 2.0
    assert np.all(np.abs(chain) < 0.004)


def test_unsaturated_or_given_centroids_keep_the_analytic_correction():
    from opnav.image.options import DetectionOptions

    camera, centre, radius_km, sun_dir = _crescent_scene(0.3, 90.0, 30.4, 31.6)
    col0, row0, stamp = disk_stamp(camera, centre, radius_km, sun_dir, "lambert", 0.7, 3.0e5, 30.4, 31.6, 0.3)
    signal = np.zeros((64, 64))
    signal[row0:row0 + stamp.shape[0], col0:col0 + stamp.shape[1]] += stamp
    detector = DetectorOptions(psf_sigma_px=0.7, full_well_e=1.5e5, gain_e_per_dn=3.0)
    opts = DetectionOptions(saturation_dn=50100.0, gain_e_per_dn=3.0, psf_sigma_px=0.7)
    table = detect(read_out(signal, detector, 0.5, 40.0, 1).pixels_dn, options=opts)
    assert not table.iloc[0]["saturated"]
    assert fit_phase_correction_px(table, 0, opts, 0.3, math.radians(90.0), 0.1, 0.0) is None
    given = table[["det_id", "x_px", "y_px", "sigma_x_px", "sigma_y_px"]]  # a table of given centroids
    assert fit_phase_correction_px(given, 0, opts, 0.3, math.radians(90.0), 0.1, 0.0) is None
