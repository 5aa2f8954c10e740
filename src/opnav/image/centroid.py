"""Sub-pixel centroids with 1-σ uncertainties: the pixel-integrated Gaussian fit, compiled (numba).

Coordinates here are already opnav's (DESIGN.md): the pixel of numpy index
[i, j] covers x ∈ [j, j+1], y ∈ [i, i+1], its centre at (j + 0.5, i + 0.5).

The model of a stamp holding K circular Gaussians with a shared σ and a local
background is P(x,y) = Σ_k F_k·E(x_k)·E(y_k) + B, with E the difference of
error functions over a pixel's edges. Weighted least squares by Gauss–Newton
on the normal equations (a 10⁻³ Levenberg damping of the diagonal, steps
limited to 1 px in position and 30 % in σ), each stamp until its own steps
fall below 10⁻³ px and 10⁻³ relative. Pixel variance = background noise² +
model/gain; the covariance is (JᵀWJ)⁻¹ scaled by max(1, χ²/dof), or, without a gain, the sandwich
covariance of a background-weighted fit whose photon noise is estimated from the stamp's excess χ²
(:func:`_covariance_model`). Pixels with
zero weight (saturated, bleed trail, masked, other objects) drop out, which is
the saturation-aware centroid. Its precision reaches the Cramér–Rao bound of a
Gaussian PSF (Winick 1986, JOSA A 3, 1809; Lindegren 2013 for the form
σ² ≈ (s² + a²/12)/N + 8π s⁴ b²/(a² N²); :mod:`opnav.crb` for the exact bound).

Why compiled: a fit is a few hundred multiply-adds per pixel over ~100 pixels;
batched numpy spent most of its time allocating (N, 3K+2, h·w) Jacobians. The
loops run per stamp, so each stops at its own convergence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from opnav.image.robust import grid_value

SIGMA_BOUNDS_PX = (0.25, 12.0)
"""PSF σ the fit may take, px."""
MAX_STEP_PX = 1.0
"""Largest position change per Gauss–Newton iteration, px (keeps the fit inside its stamp)."""
CONVERGED_STEP = 1e-3
"""A fit has converged when its last step moved the centre by at most this many px and the flux and σ by at
most this fraction: Gauss–Newton converges fast near the solution, so the error left is far smaller, against
centroid errors of ≥ 0.005 px."""
MEMBER_COLUMNS = 12
"""Per-source row of the kernels: x, y, flux, σ_x, σ_y, σ_flux, then (without a gain) the background part
(H⁻¹)_pp of the variance of x, y, flux and its photon part (H⁻¹MH⁻¹)_pp (:func:`_covariance_model`)."""
GROUP_COLUMNS = 7
"""Per-stamp row: σ_psf, background, χ²_red, ok (1/0), iterations, excess χ², photon factor Σwm − tr(H⁻¹M)."""
_INV_SQRT2 = 1.0 / math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


@dataclass(frozen=True)
class GaussFit:
    """Result of :func:`fit_gaussians` for N stamps of K sources each (opnav pixel convention)."""

    x_px: np.ndarray
    """(N, K) centre x, px."""
    y_px: np.ndarray
    """(N, K) centre y, px."""
    flux: np.ndarray
    """(N, K) total flux of each Gaussian (integral over the plane), DN."""
    sigma_x_px: np.ndarray
    """(N, K) 1-σ uncertainty of x, px."""
    sigma_y_px: np.ndarray
    """(N, K) 1-σ uncertainty of y, px."""
    sigma_flux: np.ndarray
    """(N, K) 1-σ uncertainty of the flux, DN."""
    psf_sigma_px: np.ndarray
    """(N,) fitted PSF σ, px."""
    background: np.ndarray
    """(N,) fitted residual background, DN per pixel."""
    chi2_red: np.ndarray
    """(N,) χ² per degree of freedom at the solution."""
    ok: np.ndarray
    """(N,) the fit converged to finite values with its centres inside the stamp."""
    variance_parts: np.ndarray
    """(N, K, 6) without a gain: the background part of the variance of x, y, flux (px², px², DN²) and its photon
    part per unit 1/g (:func:`_covariance_model`); NaN with a gain."""
    excess_chi2: np.ndarray
    """(N,) χ² − (pixels − parameters) of each stamp."""
    photon_factor: np.ndarray
    """(N,) Σ w·m − tr(H⁻¹M) of each stamp (without a gain; NaN with one): excess χ² = this / g on average."""


def fit_gaussians(stamps: np.ndarray, valid: np.ndarray, noise_var: np.ndarray, row0: np.ndarray,
                  col0: np.ndarray, x0: np.ndarray, y0: np.ndarray, flux0: np.ndarray, sigma0: np.ndarray,
                  gain_e_per_dn: float | None = None, max_iterations: int = 12) -> GaussFit:
    """Fit K pixel-integrated circular Gaussians (shared σ, background) to each of N stamps.

    ``stamps`` (N, h, w): background-subtracted pixels, DN; ``valid`` (N, h, w) bool:
    pixels that enter the fit; ``noise_var`` (N, h, w): background noise variance, DN²;
    ``row0``, ``col0`` (N,): numpy index of each stamp's upper-left pixel; ``x0, y0,
    flux0`` (N, K) and ``sigma0`` (N,): first guesses in opnav's convention.
    """
    stamps = np.ascontiguousarray(stamps, dtype=np.float64)
    n, _, _ = stamps.shape
    k = np.asarray(x0).shape[1]
    members, groups = _fit_stamps(stamps, np.ascontiguousarray(valid, dtype=np.bool_),
                                  np.ascontiguousarray(noise_var, dtype=np.float64),
                                  np.asarray(row0, dtype=np.int64), np.asarray(col0, dtype=np.int64),
                                  np.ascontiguousarray(np.asarray(x0, dtype=np.float64).ravel()),
                                  np.ascontiguousarray(np.asarray(y0, dtype=np.float64).ravel()),
                                  np.ascontiguousarray(np.asarray(flux0, dtype=np.float64).ravel()),
                                  np.asarray(sigma0, dtype=np.float64), k, _gain(gain_e_per_dn), int(max_iterations))
    return gauss_fit_from_arrays(members.reshape(n, k, MEMBER_COLUMNS), groups)


def gauss_fit_from_arrays(members: np.ndarray, groups: np.ndarray) -> GaussFit:
    """GaussFit from the kernels' (N, K, MEMBER_COLUMNS) member rows and (N, GROUP_COLUMNS) stamp rows."""
    return GaussFit(x_px=members[..., 0], y_px=members[..., 1], flux=members[..., 2], sigma_x_px=members[..., 3],
                    sigma_y_px=members[..., 4], sigma_flux=members[..., 5], psf_sigma_px=groups[:, 0],
                    background=groups[:, 1], chi2_red=groups[:, 2], ok=groups[:, 3] > 0,
                    variance_parts=members[..., 6:12], excess_chi2=groups[:, 5], photon_factor=groups[:, 6])


def _gain(gain_e_per_dn: float | None) -> float:
    return -1.0 if gain_e_per_dn is None else float(gain_e_per_dn)


@njit(cache=True)
def _stamp_terms(edge0, n_pix, centre, sigma, value, d_centre, d_sigma):
    """Per-pixel integral E of a unit Gaussian over pixels [edge0 + i, edge0 + i + 1] and its derivatives."""
    t_prev = (edge0 - centre) / sigma
    cdf_prev = 0.5 * math.erf(t_prev * _INV_SQRT2)
    pdf_prev = math.exp(-0.5 * t_prev * t_prev) * _INV_SQRT_2PI
    for i in range(n_pix):
        t = (edge0 + i + 1 - centre) / sigma  # edge0 is a whole number: the next edge's t_prev is this t exactly
        cdf = 0.5 * math.erf(t * _INV_SQRT2)
        pdf = math.exp(-0.5 * t * t) * _INV_SQRT_2PI
        value[i] = cdf - cdf_prev
        d_centre[i] = -(pdf - pdf_prev) / sigma
        d_sigma[i] = -(t * pdf - t_prev * pdf_prev) / sigma
        t_prev, cdf_prev, pdf_prev = t, cdf, pdf


@njit(cache=True)
def _cholesky(a, low):
    """Lower Cholesky factor of the symmetric positive-definite ``a``, written into ``low`` (all NaN when ``a`` is
    not). Into a given array: a fit factors a matrix at every iteration, and allocating costs more than that."""
    n = a.shape[0]
    low[:, :] = 0.0
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for m in range(j):
                s -= low[i, m] * low[j, m]
            if i == j:
                if not s > 0:
                    low[:, :] = np.nan
                    return
                low[i, i] = math.sqrt(s)
            else:
                low[i, j] = s / low[j, j]


@njit(cache=True)
def _cholesky_solve(low, b, x, y):
    """``x`` with (low·lowᵀ)·x = b (``y``: scratch of the same length)."""
    n = low.shape[0]
    for i in range(n):
        s = b[i]
        for m in range(i):
            s -= low[i, m] * y[m]
        y[i] = s / low[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for m in range(i + 1, n):
            s -= low[m, i] * x[m]
        x[i] = s / low[i, i]


@njit(cache=True, error_model="numpy")
def _normal_equations(params, k, data, weight_mask, bg_var, inv_var, row0, col0, gain, normal, gradient, jac, ex, dex,
                      sex, ey, dey, sey, photon):
    """Fill ``normal`` = JᵀWJ and ``gradient`` = JᵀW(d − m) at ``params``; returns (χ², Σ weight mask, Σ w·m).

    ``bg_var``: background variance per pixel, DN²; ``inv_var`` its inverse (the weight without photon noise,
    computed once per fit: the same division, so the same weights, as 1/variance at every iteration).

    With ``photon`` of shape (n_par, n_par) (the final pass of a fit without a gain) it also accumulates
    Σ w² m J Jᵀ, m the model where positive: the information a photon-noise variance ∝ m adds to the sandwich
    covariance (:func:`fit_one`); pass a (0, 0) array otherwise."""
    h, w = data.shape
    n_par = 3 * k + 2
    sigma, background = params[3 * k], params[3 * k + 1]
    for s in range(k):
        _stamp_terms(float(col0), w, params[s], sigma, ex[s], dex[s], sex[s])
        _stamp_terms(float(row0), h, params[k + s], sigma, ey[s], dey[s], sey[s])
    want_photon = photon.shape[0] == n_par
    if k == 1:
        return _normal_equations_single(params, data, weight_mask, bg_var, inv_var, gain, normal, gradient, ex[0],
                                        dex[0], sex[0], ey[0], dey[0], sey[0], photon, want_photon)
    normal[:, :] = 0.0
    gradient[:] = 0.0
    if want_photon:
        photon[:, :] = 0.0
    chi2 = 0.0
    used = 0.0
    signal = 0.0
    for i in range(h):
        for j in range(w):
            if not weight_mask[i, j]:
                continue
            model = background
            d_sigma = 0.0
            for s in range(k):
                f = params[2 * k + s]
                exy = ex[s, j] * ey[s, i]
                model += f * exy
                jac[s] = f * ey[s, i] * dex[s, j]
                jac[k + s] = f * dey[s, i] * ex[s, j]
                jac[2 * k + s] = exy
                d_sigma += f * (sey[s, i] * ex[s, j] + ey[s, i] * sex[s, j])
            jac[3 * k] = d_sigma
            jac[3 * k + 1] = 1.0
            weight = inv_var[i, j]
            if gain > 0 and model > 0:
                weight = 1.0 / (bg_var[i, j] + model / gain)
            residual = data[i, j] - model
            chi2 += weight * residual * residual
            used += 1.0
            for p in range(n_par):
                wp = weight * jac[p]
                gradient[p] += wp * residual
                for q in range(p + 1):
                    normal[p, q] += wp * jac[q]
            if want_photon and model > 0:
                signal += weight * model
                w2m = weight * weight * model
                for p in range(n_par):
                    for q in range(p + 1):
                        photon[p, q] += w2m * jac[p] * jac[q]
    for p in range(n_par):
        for q in range(p + 1, n_par):
            normal[p, q] = normal[q, p]
            if want_photon:
                photon[p, q] = photon[q, p]
    return chi2, used, signal


@njit(cache=True, error_model="numpy")
def _normal_equations_single(params, data, weight_mask, bg_var, inv_var, gain, normal, gradient, ex, dex, sex, ey, dey,
                             sey, photon, want_photon):
    """:func:`_normal_equations` of one Gaussian (k = 1), the stamp terms given: the same arithmetic in the
    same order (so the same numbers to the last bit), its 15 sums of JᵀWJ, 5 of JᵀW(d − m) and 15 photon sums
    (``want_photon``) held in scalars rather than arrays, about twice as fast (most fits are of one star)."""
    h, w = data.shape
    f, background = params[2], params[4]
    n00 = n10 = n11 = n20 = n21 = n22 = n30 = n31 = n32 = n33 = n40 = n41 = n42 = n43 = n44 = 0.0
    p00 = p10 = p11 = p20 = p21 = p22 = p30 = p31 = p32 = p33 = p40 = p41 = p42 = p43 = p44 = 0.0
    g0 = g1 = g2 = g3 = g4 = 0.0
    chi2 = 0.0
    used = 0.0
    signal = 0.0
    for i in range(h):
        for j in range(w):
            if not weight_mask[i, j]:
                continue
            exy = ex[j] * ey[i]
            model = background + f * exy
            j0 = f * ey[i] * dex[j]
            j1 = f * dey[i] * ex[j]
            j2 = exy
            j3 = 0.0 + f * (sey[i] * ex[j] + ey[i] * sex[j])
            weight = inv_var[i, j]
            if gain > 0 and model > 0:
                weight = 1.0 / (bg_var[i, j] + model / gain)
            residual = data[i, j] - model
            chi2 += weight * residual * residual
            used += 1.0
            w0, w1, w2, w3, w4 = weight * j0, weight * j1, weight * j2, weight * j3, weight * 1.0
            g0 += w0 * residual
            n00 += w0 * j0
            g1 += w1 * residual
            n10 += w1 * j0
            n11 += w1 * j1
            g2 += w2 * residual
            n20 += w2 * j0
            n21 += w2 * j1
            n22 += w2 * j2
            g3 += w3 * residual
            n30 += w3 * j0
            n31 += w3 * j1
            n32 += w3 * j2
            n33 += w3 * j3
            g4 += w4 * residual
            n40 += w4 * j0
            n41 += w4 * j1
            n42 += w4 * j2
            n43 += w4 * j3
            n44 += w4 * 1.0
            if want_photon and model > 0:
                signal += weight * model
                w2m = weight * weight * model
                p00 += w2m * j0 * j0
                p10 += w2m * j1 * j0
                p11 += w2m * j1 * j1
                p20 += w2m * j2 * j0
                p21 += w2m * j2 * j1
                p22 += w2m * j2 * j2
                p30 += w2m * j3 * j0
                p31 += w2m * j3 * j1
                p32 += w2m * j3 * j2
                p33 += w2m * j3 * j3
                p40 += w2m * 1.0 * j0
                p41 += w2m * 1.0 * j1
                p42 += w2m * 1.0 * j2
                p43 += w2m * 1.0 * j3
                p44 += w2m * 1.0 * 1.0
    normal[0, 0], normal[1, 1], normal[2, 2], normal[3, 3], normal[4, 4] = n00, n11, n22, n33, n44
    normal[1, 0] = normal[0, 1] = n10
    normal[2, 0] = normal[0, 2] = n20
    normal[2, 1] = normal[1, 2] = n21
    normal[3, 0] = normal[0, 3] = n30
    normal[3, 1] = normal[1, 3] = n31
    normal[3, 2] = normal[2, 3] = n32
    normal[4, 0] = normal[0, 4] = n40
    normal[4, 1] = normal[1, 4] = n41
    normal[4, 2] = normal[2, 4] = n42
    normal[4, 3] = normal[3, 4] = n43
    gradient[0], gradient[1], gradient[2], gradient[3], gradient[4] = g0, g1, g2, g3, g4
    if want_photon:
        photon[0, 0], photon[1, 1], photon[2, 2], photon[3, 3], photon[4, 4] = p00, p11, p22, p33, p44
        photon[1, 0] = photon[0, 1] = p10
        photon[2, 0] = photon[0, 2] = p20
        photon[2, 1] = photon[1, 2] = p21
        photon[3, 0] = photon[0, 3] = p30
        photon[3, 1] = photon[1, 3] = p31
        photon[3, 2] = photon[2, 3] = p32
        photon[4, 0] = photon[0, 4] = p40
        photon[4, 1] = photon[1, 4] = p41
        photon[4, 2] = photon[2, 4] = p42
        photon[4, 3] = photon[3, 4] = p43
    return chi2, used, signal


@njit(cache=True, error_model="numpy")
def _covariance_model(inverse, photon, chi2, used, signal, n_par, gain):
    """(scale of H⁻¹, excess χ², photon factor) of the fit's covariance, H = JᵀWJ.

    With a gain the weights hold the photon noise: the covariance is H⁻¹ scaled by max(1, χ²/dof) (model
    error). Without one they hold the background noise alone, while the pixels' true variance is
    v = σ_bg² + m/g (m the model): the least-squares estimate then has the sandwich covariance
    H⁻¹ (Σ w² v J Jᵀ) H⁻¹ = H⁻¹ + (1/g) H⁻¹ M H⁻¹, M = Σ w² m J Jᵀ (White 1980). 1/g is estimated from the
    stamp's own excess χ²: E[χ²] = N − p + (1/g)(Σ w m − tr(H⁻¹M)), so 1/ĝ = excess / that factor (the σ
    written uses it, at least 0; a frame pools every stamp's, opnav.image.fitting.ObjectFits.pool_photon_noise).
    Scaling H⁻¹ by χ²/dof instead (the uniform-noise assumption) puts the excess where the position carries no
    information and left the σ of bright stars 1.3–3× too small (a star's core, where photon noise is, is
    also where its position is measured).
    """
    if gain > 0:
        return max(1.0, chi2 / max(used - n_par, 1.0)), np.nan, np.nan
    trace = 0.0
    for a in range(n_par):
        for b in range(n_par):
            trace += inverse[a, b] * photon[b, a]
    return 1.0, chi2 - (used - n_par), signal - trace


@njit(cache=True, error_model="numpy")
def fit_one(data, weight_mask, bg_var, row0, col0, x0, y0, flux0, sigma0, gain, max_iterations, member_out,
            group_out):
    """Fit K = len(x0) Gaussians to one (h, w) stamp whose upper-left pixel is numpy [row0, col0].

    Writes member_out (K, MEMBER_COLUMNS) and group_out (GROUP_COLUMNS,) (their layouts: the constants).
    """
    h, w = data.shape
    k = x0.size
    n_par = 3 * k + 2
    params = np.empty(n_par)
    params[:k] = x0
    params[k:2 * k] = y0
    for s in range(k):
        params[2 * k + s] = max(flux0[s], 1e-6)
    params[3 * k] = sigma0
    params[3 * k + 1] = 0.0
    normal = np.empty((n_par, n_par))
    gradient = np.empty(n_par)
    jac = np.empty(n_par)
    ex, dex, sex = np.empty((k, w)), np.empty((k, w)), np.empty((k, w))
    ey, dey, sey = np.empty((k, h)), np.empty((k, h)), np.empty((k, h))
    damped = np.empty((n_par, n_par))
    no_photon = np.empty((0, 0))
    inv_var = 1.0 / bg_var
    low = np.empty((n_par, n_par))
    step, scratch = np.empty(n_par), np.empty(n_par)
    iterations = 0
    for _ in range(max_iterations):
        iterations += 1
        _normal_equations(params, k, data, weight_mask, bg_var, inv_var, row0, col0, gain, normal, gradient, jac, ex,
                          dex, sex, ey, dey, sey, no_photon)
        damped[:, :] = normal
        for p in range(n_par):
            damped[p, p] = normal[p, p] * (1.0 + 1e-3) if normal[p, p] > 0 else 1.0
        _cholesky(damped, low)
        _cholesky_solve(low, gradient, step, scratch)
        largest_move, largest_relative = 0.0, 0.0
        sigma = params[3 * k]
        for p in range(n_par):
            value = step[p] if math.isfinite(step[p]) else 0.0
            if p < 2 * k:
                value = min(max(value, -MAX_STEP_PX), MAX_STEP_PX)
                largest_move = max(largest_move, abs(value))
            elif p == 3 * k:
                value = min(max(value, -0.3 * sigma), 0.3 * sigma)
            step[p] = value
        for p in range(n_par):
            params[p] += step[p]
        params[3 * k] = min(max(params[3 * k], SIGMA_BOUNDS_PX[0]), SIGMA_BOUNDS_PX[1])
        for s in range(k):
            params[2 * k + s] = max(params[2 * k + s], 1e-6)
        for p in range(2 * k, 3 * k + 1):
            largest_relative = max(largest_relative, abs(step[p]) / max(params[p], 1e-6))
        if largest_move <= CONVERGED_STEP and largest_relative <= CONVERGED_STEP:
            break
    photon = np.empty((n_par, n_par)) if gain <= 0 else no_photon
    chi2, used, signal = _normal_equations(params, k, data, weight_mask, bg_var, inv_var, row0, col0, gain, normal,
                                           gradient, jac, ex, dex, sex, ey, dey, sey, photon)
    dof = max(used - n_par, 1.0)
    chi2_red = chi2 / dof
    for p in range(n_par):
        damped[p, :] = normal[p, :]
        damped[p, p] = normal[p, p] * (1.0 + 1e-12)
    _cholesky(damped, low)
    inverse = np.empty((n_par, n_par))  # H⁻¹, H = JᵀWJ
    unit = np.zeros(n_par)
    for p in range(n_par):
        unit[:] = 0.0
        unit[p] = 1.0
        _cholesky_solve(low, unit, step, scratch)
        inverse[:, p] = step
    scale, excess, factor = _covariance_model(inverse, photon, chi2, used, signal, n_par, gain)
    inv_gain = excess / factor if factor > 0.0 else 0.0
    finite = True
    for p in range(n_par):
        finite = finite and math.isfinite(params[p])
    for s in range(k):
        member_out[s, 0], member_out[s, 1], member_out[s, 2] = params[s], params[k + s], params[2 * k + s]
        for column in range(3, 6):  # σ of x, y, flux: parameters s, k + s, 2k + s
            p = (column - 3) * k + s
            variance = inverse[p, p] * scale
            extra = np.nan
            if gain <= 0:  # the photon part (H⁻¹ M H⁻¹)_pp per unit 1/g
                extra = 0.0
                for a in range(n_par):
                    for b in range(n_par):
                        extra += inverse[p, a] * photon[a, b] * inverse[b, p]
                variance += max(inv_gain, 0.0) * extra
            member_out[s, column + 3] = inverse[p, p] if gain <= 0 else np.nan
            member_out[s, column + 6] = extra
            member_out[s, column] = math.sqrt(variance) if variance > 0 else np.nan
            finite = finite and math.isfinite(member_out[s, column])
        inside = (col0 <= params[s] <= col0 + w) and (row0 <= params[k + s] <= row0 + h)
        finite = finite and inside
    group_out[0], group_out[1], group_out[2] = params[3 * k], params[3 * k + 1], chi2_red
    group_out[3] = 1.0 if (finite and used - n_par > 1) else 0.0
    group_out[4] = iterations
    group_out[5], group_out[6] = chi2 - (used - n_par), factor


@njit(cache=True, error_model="numpy")
def _fit_stamps(stamps, valid, noise_var, row0, col0, x0, y0, flux0, sigma0, k, gain, max_iterations):
    """fit_one over N stamps of K sources (x0, y0, flux0 flattened (N·K,))."""
    n = stamps.shape[0]
    members = np.empty((n * k, MEMBER_COLUMNS))
    groups = np.empty((n, GROUP_COLUMNS))
    for i in range(n):
        bg_var = np.maximum(noise_var[i], 1e-12)
        data = np.where(valid[i], stamps[i], 0.0)
        fit_one(data, valid[i], bg_var, row0[i], col0[i], x0[i * k:(i + 1) * k], y0[i * k:(i + 1) * k],
                flux0[i * k:(i + 1) * k], sigma0[i], gain, max_iterations, members[i * k:(i + 1) * k], groups[i])
    return members, groups


@njit(cache=True, error_model="numpy")
def fit_in_frame(residual, rms_grid, grid_step, usable, use_usable, labels, gain, group_offsets, group_comp, bbox,
                 wing_member, x0, y0, flux0, sigma0, max_iterations):
    """Fit groups of objects directly in the frame arrays (no stamp copies made in Python).

    Group g fits the members group_offsets[g]:group_offsets[g+1] (their first guesses in x0, y0,
    flux0) over the box bbox[g] = (row0, col0, h, w); a pixel enters when it is inside the frame,
    ``usable`` (when ``use_usable``) and of the group's component ``group_comp[g]`` or of none (label 0). A NaN flux0 is
    replaced by the sum of the box's positive pixels; with ``wing_member[g]`` ≥ 0 that member's first
    guess (a saturated core) is replaced by the centre of mass of the box's positive usable pixels
    (the PSF wings). The background noise σ is bilinear on ``rms_grid`` (a coarse grid of ``grid_step`` px).
    x0 and y0 are updated in place with the guesses used. Returns the (members, MEMBER_COLUMNS)
    and (groups, GROUP_COLUMNS) arrays of :func:`fit_one`.
    """
    height, width = residual.shape
    n_groups = group_comp.size
    members = np.empty((x0.size, MEMBER_COLUMNS))
    groups = np.empty((n_groups, GROUP_COLUMNS))
    for g in range(n_groups):
        r0, c0, h, w = bbox[g, 0], bbox[g, 1], bbox[g, 2], bbox[g, 3]
        data = np.zeros((h, w))
        mask = np.zeros((h, w), dtype=np.bool_)
        bg_var = np.ones((h, w))
        for i in range(h):
            r = r0 + i
            if r < 0 or r >= height:
                continue
            for j in range(w):
                c = c0 + j
                if c < 0 or c >= width:
                    continue
                label = labels[r, c]
                if (not use_usable or usable[r, c]) and (label == 0 or label == group_comp[g]):
                    mask[i, j] = True
                    data[i, j] = residual[r, c]
                    bg_var[i, j] = max(grid_value(rms_grid, grid_step, r, c) ** 2, 1e-12)
        a, b = group_offsets[g], group_offsets[g + 1]
        total, sum_x, sum_y = 0.0, 0.0, 0.0
        for i in range(h):
            for j in range(w):
                if mask[i, j] and data[i, j] > 0:
                    total += data[i, j]
                    sum_x += data[i, j] * j
                    sum_y += data[i, j] * i
        for m in range(a, b):
            if not math.isfinite(flux0[m]):
                flux0[m] = total
        if wing_member[g] >= 0 and total > 0:
            x0[a + wing_member[g]] = c0 + 0.5 + sum_x / total
            y0[a + wing_member[g]] = r0 + 0.5 + sum_y / total
        fit_one(data, mask, bg_var, r0, c0, x0[a:b], y0[a:b], flux0[a:b], sigma0[g], gain, max_iterations,
                members[a:b], groups[g])
    return members, groups
