"""Centroid precision against the Cramér–Rao bound, and honesty of the reported 1-σ."""

import numpy as np
import pytest

from opnav.image import detect
from opnav.image.synthetic import star_frame

SKY_E, READ_E = 100.0, 5.0


def _monte_carlo(sigma_psf, snr, frames, seed, centroid="gauss"):
    rng = np.random.default_rng(seed)
    b2 = SKY_E + READ_E ** 2
    area = 4 * np.pi * sigma_psf ** 2
    n_e = 0.5 * (snr ** 2 + np.sqrt(snr ** 4 + 4 * snr ** 2 * area * b2))
    grid = np.arange(24, 240, 32, dtype=float)
    gx, gy = (g.ravel() for g in np.meshgrid(grid, grid))
    errors, reported = [], []
    for _ in range(frames):
        x, y = gx + rng.uniform(-0.5, 0.5, gx.size), gy + rng.uniform(-0.5, 0.5, gy.size)
        frame = star_frame((256, 256), x, y, np.full(gx.size, n_e), sigma_px=sigma_psf, sky_e=SKY_E,
                           read_noise_e=READ_E, gain_e_per_dn=1.0, rng=rng)
        table = detect(frame, gain_e_per_dn=1.0, centroid=centroid)
        tx, ty = table["x_px"].to_numpy(), table["y_px"].to_numpy()
        nearest = np.argmin(np.hypot(tx[None, :] - x[:, None], ty[None, :] - y[:, None]), axis=1)
        assert len(table) == gx.size
        errors += list(tx[nearest] - x) + list(ty[nearest] - y)
        reported += list(table["sigma_x_px"].to_numpy()[nearest]) + list(table["sigma_y_px"].to_numpy()[nearest])
    bound = np.sqrt((sigma_psf ** 2 + 1 / 12) / n_e + 8 * np.pi * sigma_psf ** 4 * b2 / n_e ** 2)
    errors, reported = np.array(errors), np.array(reported)
    return np.sqrt(np.mean(errors ** 2)), np.sqrt(np.mean(reported ** 2)), bound, np.mean(errors)


@pytest.mark.parametrize("sigma_psf,snr", [(0.8, 100), (1.0, 50), (2.0, 30)])
def test_gauss_reaches_the_cramer_rao_bound_with_honest_sigma(sigma_psf, snr):
    rms, reported, bound, bias = _monte_carlo(sigma_psf, snr, frames=10, seed=int(10 * sigma_psf + snr))
    assert rms <= 1.2 * bound
    assert abs(reported / rms - 1) <= 0.2
    assert abs(bias) < 0.2 * rms + 3 * rms / np.sqrt(980)  # no offset: a pixel-convention slip shows here


def test_com_is_worse_than_gauss():
    rms_gauss, _, bound, _ = _monte_carlo(1.0, 100, frames=3, seed=5)
    rms_com, _, _, _ = _monte_carlo(1.0, 100, frames=3, seed=5, centroid="com")
    assert rms_com > 1.2 * rms_gauss


@pytest.mark.parametrize("sigma_psf,snr", [(0.8, 300), (1.0, 100)])
def test_sigma_is_honest_without_a_gain(sigma_psf, snr):
    """No gain given: the fits weigh by the background noise alone and the photon noise is estimated from the
    frame's excess χ² (sandwich covariance); with the χ²-scaled covariance these σ were 2.2–3.4× too small."""
    rng = np.random.default_rng(int(10 * sigma_psf + snr))
    b2 = SKY_E + READ_E ** 2
    n_e = 0.5 * (snr ** 2 + np.sqrt(snr ** 4 + 4 * snr ** 2 * 4 * np.pi * sigma_psf ** 2 * b2))
    grid = np.arange(24, 240, 32, dtype=float)
    gx, gy = (g.ravel() for g in np.meshgrid(grid, grid))
    normalized = []
    for _ in range(6):
        x, y = gx + rng.uniform(-0.5, 0.5, gx.size), gy + rng.uniform(-0.5, 0.5, gy.size)
        frame = star_frame((256, 256), x, y, np.full(gx.size, n_e), sigma_px=sigma_psf, sky_e=SKY_E,
                           read_noise_e=READ_E, gain_e_per_dn=3.0, rng=rng)
        table = detect(frame, gain_e_per_dn=None)
        tx, ty = table["x_px"].to_numpy(), table["y_px"].to_numpy()
        nearest = np.argmin(np.hypot(tx[None, :] - x[:, None], ty[None, :] - y[:, None]), axis=1)
        normalized += list((tx[nearest] - x) / table["sigma_x_px"].to_numpy()[nearest])
        normalized += list((ty[nearest] - y) / table["sigma_y_px"].to_numpy()[nearest])
    assert abs(np.sqrt(np.mean(np.square(normalized))) - 1) <= 0.2
