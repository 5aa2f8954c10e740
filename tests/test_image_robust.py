"""Background and threshold on hard skies (quantised, censored, correlated noise), the cap and the star-ID preset."""

import json
import logging
import subprocess
import sys

import cv2
import numpy as np
import pytest

from opnav.image import DetectionOptions, detect, estimate_background
from opnav.image.options import STAR_ID_EXTENDED_SIGMA_PX, STAR_ID_MAX_OBJECTS
from opnav.image.robust import clipped_statistics, quantile_sorted, sort_whole_rows
from opnav.image.synthetic import star_frame


def _eight_bit(frame):
    return np.clip(np.round(frame), 0, 255)


def test_dequantised_quantiles_of_integer_data():
    """Integer codes of N(4.3, 1.2): the median and σ come out unbiased, the nearest code would be off by 0.3."""
    rng = np.random.default_rng(1)
    codes = np.sort(np.round(rng.normal(4.3, 1.2, 200_000)))
    n = codes.size
    assert quantile_sorted(codes, 0, n, 0.5, 1.0) == pytest.approx(4.3, abs=0.02)
    assert quantile_sorted(codes, 0, n, 0.5, 0.0) == 4.0  # the plain median sits on a code
    level, sigma, _ = clipped_statistics(codes[None, :].astype(np.float32), np.array([n]), 3.0, 1.0, 0.0, False, 6)
    assert level[0] == pytest.approx(4.3, abs=0.02)
    assert sigma[0] == pytest.approx(np.sqrt(1.2 ** 2 + 1 / 12), rel=0.03)  # the rounding is noise too


def test_counting_sort_gives_numpy_sorted_rows():
    """sort_whole_rows sorts the whole-number rows exactly as np.sort (bit for bit, NaN last, negative values and
    differences included) and leaves the others (fractional steps, too wide, inf, no finite value) for numpy."""
    rng = np.random.default_rng(4)
    rows = np.round(rng.normal(3.0, 40.0, (9, 300))).astype(np.float32)
    rows[1, ::7] = np.nan  # masked pixels
    rows[2] += 0.5  # half codes: still whole steps from the least value
    rows[8, ::3] += 0.25  # not whole steps
    rows[3, 5] = 1e6  # span beyond the limit
    rows[4, 9] = np.inf
    rows[5] = np.nan
    rows[6] = np.round(rows[6] / 40.0)  # few distinct values, long runs of one
    rows[7, 3] = -0.0
    expected = np.sort(rows, axis=1)
    finite, done = sort_whole_rows(rows, 2048)
    assert done.tolist() == [True, True, True, False, False, False, True, True, False]
    np.testing.assert_array_equal(finite, np.isfinite(expected).sum(axis=1))
    np.testing.assert_array_equal(rows[done], expected[done])  # NaN compare equal here; finite values exactly
    assert np.isnan(rows[1, -43:]).all() and np.isfinite(rows[1, :-43]).all()
    rows[~done] = np.sort(rows[~done], axis=1)  # what Mesh.sorted_samples does with the rest
    np.testing.assert_array_equal(rows, expected)


def test_quantised_dark_sky_level_and_noise_unbiased():
    """An 8-bit dark sky (4.3 DN, σ 1.2 DN): level within 0.05 DN, noise within 5 %, no false detection."""
    rng = np.random.default_rng(2)
    frame = _eight_bit(rng.normal(4.3, 1.2, (256, 320)))
    background = estimate_background(frame)
    assert background.quantum_dn == 1.0 and not background.censored
    assert float(np.median(background.level_mesh)) == pytest.approx(4.3, abs=0.05)
    assert background.global_rms == pytest.approx(np.sqrt(1.2 ** 2 + 1 / 12), rel=0.05)
    assert len(detect(frame)) == 0


def test_quantised_sky_with_a_gradient_and_a_glow():
    """An 8-bit frame whose sky climbs 30 DN across it plus a glow, σ 1.3 DN: every star, no false detection."""
    rng = np.random.default_rng(6)
    n = 15
    x, y = rng.uniform(20, 380, n), rng.uniform(20, 280, n)
    yy, xx = np.mgrid[0:300, 0:400]
    sky = 10.0 + 0.06 * xx + 0.04 * yy + 15.0 * np.exp(-((xx - 300.0) ** 2 + (yy - 80.0) ** 2) / (2 * 90.0 ** 2))
    stars = star_frame((300, 400), x, y, np.full(n, 600.0), sigma_px=1.3, sky_e=0.0, read_noise_e=0.0, rng=rng)
    frame = _eight_bit(sky + rng.normal(0.0, 1.3, sky.shape) + stars)
    table = detect(frame)
    distance = np.hypot(table["x_px"].to_numpy()[:, None] - x, table["y_px"].to_numpy()[:, None] - y).min(axis=0)
    assert np.all(distance < 0.3) and len(table) <= n + 1


@pytest.mark.parametrize("mean", [-0.6, 0.5])
def test_censored_background_subtracted_sky(mean, caplog):
    """A background-subtracted frame stored with negatives at 0 (median pixel 0 for the first): the Gaussian
    sky under the floor is recovered, stars are found and the noise is not taken as zero."""
    rng = np.random.default_rng(3)
    x, y = rng.uniform(20, 300, 12), rng.uniform(20, 236, 12)
    sky = rng.normal(mean, 1.5, (256, 320))
    stars = star_frame((256, 320), x, y, np.full(12, 400.0), sigma_px=1.2, sky_e=0.0, read_noise_e=0.0,
                       rng=rng)
    frame = _eight_bit(sky + stars)
    if mean < 0:
        assert np.median(frame) == 0
    with caplog.at_level(logging.WARNING, logger="opnav.image"):
        background = estimate_background(frame)
        table = detect(frame)
    assert background.censored and "no noise" not in caplog.text
    assert float(np.median(background.level_mesh)) == pytest.approx(mean, abs=0.15)
    assert background.global_rms == pytest.approx(np.sqrt(1.5 ** 2 + 1 / 12), rel=0.1)
    distance = np.hypot(table["x_px"].to_numpy()[:, None] - x, table["y_px"].to_numpy()[:, None] - y).min(axis=0)
    assert np.all(distance < 0.3) and len(table) <= 13


def test_correlated_noise_raises_the_threshold(caplog):
    """Noise smoothed by a 3×3 kernel (JPEG, demosaicing): the filtered frame's own σ sets the threshold, so a
    star-free frame gives no detection; from the pixel noise alone it would give many."""
    rng = np.random.default_rng(4)
    white = rng.normal(0.0, 3.0, (512, 512)).astype(np.float32)
    frame = cv2.blur(white, (3, 3)) + 100.0
    with caplog.at_level(logging.INFO, logger="opnav.image"):
        table = detect(frame)
    assert "white-noise value" in caplog.text
    assert len(table) <= 1
    # the same frame with its noise measured by pixel differences alone (the correction turned off) is swamped
    import opnav.image.segment as segment

    original = segment._threshold_mesh

    def white_noise_threshold(filtered, background, noise_gain, threshold_sigma, clip_sigma):
        mesh, _ = original(filtered, background, noise_gain, threshold_sigma, clip_sigma)
        return threshold_sigma * noise_gain * background.rms_mesh, 1.0

    segment._threshold_mesh = white_noise_threshold
    try:
        assert len(detect(frame)) > 50
    finally:
        segment._threshold_mesh = original


def test_cap_keeps_the_brightest_and_hot_pixels_do_not_count(caplog):
    rng = np.random.default_rng(5)
    n = 30
    x, y = rng.uniform(12, 244, n), rng.uniform(12, 244, n)
    flux = np.geomspace(2e3, 2e5, n)
    hot = [(int(r), int(c), 5e4) for r, c in rng.integers(5, 250, (8, 2))]
    frame = star_frame((256, 256), x, y, flux, sigma_px=1.0, rng=rng, hot_pixels=hot)
    everything = detect(frame, gain_e_per_dn=1.0)
    with caplog.at_level(logging.INFO, logger="opnav.image"):
        capped = detect(frame, gain_e_per_dn=1.0, max_objects=10)
    assert len(capped) == 10 and "the 10 brightest kept" in caplog.text
    assert (capped["flag"] == "ok").all()
    np.testing.assert_allclose(capped[["x_px", "y_px"]].to_numpy(), everything[["x_px", "y_px"]].to_numpy()[:10],
                               atol=1e-6)
    brightest = np.argsort(-flux)[:10]
    distance = np.hypot(capped["x_px"].to_numpy()[:, None] - x[brightest], capped["y_px"].to_numpy()[:, None] -
                        y[brightest]).min(axis=0)
    assert np.all(distance < 0.05)


def test_star_id_preset():
    options = DetectionOptions.star_id(saturation_dn=255.0)
    assert options.max_objects == STAR_ID_MAX_OBJECTS == 100
    assert options.extended_sigma_px == STAR_ID_EXTENDED_SIGMA_PX and options.saturation_dn == 255.0
    assert DetectionOptions.star_id(max_objects=40).max_objects == 40
    assert options.threshold_sigma == DetectionOptions().threshold_sigma  # everything else at its default
    json.dumps(options.__dict__)  # recorded in the detections' metadata as JSON


def test_options_module_imports_no_heavy_package():
    code = ("import sys, opnav.image.options; print(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'cv2', 'scipy', 'astropy', 'numba', 'numpy', 'pandas'}))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
