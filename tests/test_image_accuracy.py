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


@pytest.mark.parametrize("k", [1, 2])
@pytest.mark.parametrize("gain", [0.0, 2.0])
def test_normal_equations_match_a_numpy_reference(k, gain):
    """The compiled sums (the one-Gaussian path for k = 1, the general loop otherwise) against JᵀWJ, JᵀW(d − m)
    and Σ w² m J Jᵀ built from the same pixel terms with numpy."""
    from opnav.image.centroid import _normal_equations

    rng = np.random.default_rng(7 + k)
    h, w, n_par = 11, 13, 3 * k + 2
    params = np.concatenate([rng.uniform(4, 8, k), rng.uniform(4, 7, k), rng.uniform(500, 2000, k), [1.1, 10.0]])
    data = rng.normal(20.0, 3.0, (h, w))
    mask = rng.random((h, w)) > 0.1
    bg_var = rng.uniform(4.0, 9.0, (h, w))
    normal, gradient, jac = np.empty((n_par, n_par)), np.empty(n_par), np.empty(n_par)
    ex, dex, sex = (np.empty((k, w)) for _ in range(3))
    ey, dey, sey = (np.empty((k, h)) for _ in range(3))
    photon = np.empty((n_par, n_par))
    chi2, used, signal = _normal_equations(params, k, data, mask, bg_var, 1.0 / bg_var, 3, 2, gain, normal, gradient,
                                           jac, ex, dex, sex, ey, dey, sey, photon)
    flux, background = params[2 * k:3 * k], params[3 * k + 1]
    model = background + np.einsum("s,si,sj->ij", flux, ey, ex)
    columns = ([flux[s] * np.outer(ey[s], dex[s]) for s in range(k)] + [flux[s] * np.outer(dey[s], ex[s])
               for s in range(k)] + [np.outer(ey[s], ex[s]) for s in range(k)]
               + [sum(flux[s] * (np.outer(sey[s], ex[s]) + np.outer(ey[s], sex[s])) for s in range(k)),
                  np.ones((h, w))])
    jacobian = np.stack([c[mask] for c in columns], axis=1)
    variance = bg_var + (np.where(model > 0, model, 0.0) / gain if gain > 0 else 0.0)
    weight, m, residual = 1.0 / variance[mask], model[mask], (data - model)[mask]
    np.testing.assert_allclose(normal, jacobian.T @ (weight[:, None] * jacobian), rtol=1e-12)
    np.testing.assert_allclose(gradient, jacobian.T @ (weight * residual), rtol=1e-10, atol=1e-12)
    assert chi2 == pytest.approx(float(np.sum(weight * residual ** 2)), rel=1e-12)
    assert used == mask.sum()
    positive = m > 0
    np.testing.assert_allclose(photon, jacobian[positive].T @ ((weight ** 2 * m)[positive][:, None]
                                                               * jacobian[positive]), rtol=1e-12)
    assert signal == pytest.approx(float(np.sum((weight * m)[positive])), rel=1e-12)
