"""Which pixels each Gaussian fit sees, its first guesses, and the checks on its result.

Isolated, unsaturated objects are fitted on equal square stamps centred on
their peak pixels. Blended components (K peaks, one joint K-Gaussian fit),
saturated objects (saturated pixels and bleed trail left out) and objects
larger than a stamp are fitted one region (their pixels' bounding box plus
the stamp radius) at a time. In every stamp, pixels of other components,
masked pixels and excluded (saturated / bleed) pixels carry no weight. Both
kinds run in one compiled call each (:func:`opnav.image.centroid.fit_in_frame`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from opnav.image.centroid import MEMBER_COLUMNS, SIGMA_BOUNDS_PX, GaussFit, fit_in_frame, gauss_fit_from_arrays

MAX_SHIFT_PX = 2.0
"""Largest distance, px, an isolated object's fitted centre may lie from its first guess (3×3 centre of
mass of its peak); beyond it the fit is taken as failed."""
POOL_OUTLIER_FACTOR = 5.0
"""Stamps whose own photon-noise estimate exceeds this many times the typical one stay out of the frame's pooled
estimate (:meth:`ObjectFits.pool_photon_noise`)."""
MAX_REGION_PX = 96
"""Largest side of a region fitted as one stamp, px; larger objects get no PSF fit (extended)."""


@dataclass(frozen=True)
class FrameArrays:
    """Per-pixel arrays of one frame shared by every fit ([row, column], numpy indices)."""

    residual: np.ndarray
    """Background-subtracted pixels, DN (float32; 0 where unusable)."""
    rms_grid: np.ndarray
    """Background noise σ, DN, on the background's coarse grid (Mesh.coarse_grid)."""
    grid_step: int
    """Spacing of that grid, px."""
    usable: np.ndarray | None
    """bool: pixels that may enter a fit (valid and not excluded as saturated / bleed trail); None = all."""
    labels: np.ndarray
    """Component number of each pixel (0 = sky)."""


@dataclass
class ObjectFits:
    """Gaussian-fit results per object (NaN / False where not fitted)."""

    x_px: np.ndarray
    y_px: np.ndarray
    sigma_x_px: np.ndarray
    sigma_y_px: np.ndarray
    flux: np.ndarray
    sigma_flux: np.ndarray
    psf_sigma_px: np.ndarray
    ok: np.ndarray
    variance_parts: np.ndarray
    """(n, 6) background and photon parts of the variances of x, y, flux (GaussFit.variance_parts)."""
    excess_chi2: np.ndarray
    """Excess χ² of the object's stamp (shared by a blend's members)."""
    photon_factor: np.ndarray
    """Photon factor of the object's stamp (GaussFit.photon_factor)."""

    @classmethod
    def empty(cls, n: int) -> ObjectFits:
        nan = np.full(n, np.nan)
        return cls(*(nan.copy() for _ in range(7)), ok=np.zeros(n, dtype=bool), variance_parts=np.full((n, 6), np.nan),
                   excess_chi2=nan.copy(), photon_factor=nan.copy())

    def store(self, index: np.ndarray, fit: GaussFit, members_per_group: np.ndarray) -> None:
        """Copy the fit's members (groups of ``members_per_group`` each, flattened) into objects ``index``."""
        for name in ("x_px", "y_px", "sigma_x_px", "sigma_y_px", "flux", "sigma_flux"):
            getattr(self, name)[index] = getattr(fit, name).ravel()
        self.variance_parts[index] = fit.variance_parts.reshape(-1, 6)
        for name in ("psf_sigma_px", "ok", "excess_chi2", "photon_factor"):
            getattr(self, name)[index] = np.repeat(getattr(fit, name), members_per_group)

    def pool_photon_noise(self, stamps: np.ndarray) -> float | None:
        """Without a gain: the σ of every fit from the photon noise of the whole frame (1/ĝ pooled over the
        isolated fits ``stamps``; opnav.image.centroid._covariance_model); returns 1/ĝ, DN/e⁻ (None when nothing
        was fitted without a gain).

        One stamp's excess χ² is a noisy measure of its photon noise (a PSF of σ ≈ 0.7 px puts it in a few
        pixels, and a negative excess would leave a bright star with the background's σ alone); the frame has one
        gain, which all its stars measure together: 1/ĝ = Σ excess / Σ factor over the stamps whose own estimate
        is at most POOL_OUTLIER_FACTOR × the median of the brighter half's (a star saturated at a level the
        options do not state, a blend, a misshapen PSF would otherwise set the frame's gain); such a stamp keeps
        its own, larger, estimate. Measured on rendered frames (opnav.simulate, gain 3 e⁻/DN, PSF σ 0.7–1.5 px,
        8 frames each, isolated stars): 1/ĝ 0.23–0.48 for 0.33, and the RMS of centroid error / reported σ
        0.89–1.08 in every SNR bin from 5 to > 500 (1.15–3.3 with the χ²-scaled covariance).
        """
        good = stamps[self.ok[stamps] & np.isfinite(self.photon_factor[stamps]) & (self.photon_factor[stamps] > 0)]
        if good.size == 0:
            return None
        excess, factor = self.excess_chi2[good], self.photon_factor[good]
        each = excess / factor
        typical = max(float(np.median(each[factor >= np.median(factor)])), 1e-12)
        usual = each <= POOL_OUTLIER_FACTOR * typical  # not saturated, blended or misshapen
        pooled = max(float(excess[usual].sum() / factor[usual].sum()), 0.0)
        fitted = np.flatnonzero(np.isfinite(self.variance_parts[:, 0]))
        factor_fitted = self.photon_factor[fitted]
        own = np.divide(self.excess_chi2[fitted], factor_fitted, out=np.zeros(fitted.size),
                        where=np.nan_to_num(factor_fitted) > 0)
        inv_gain = np.where(own > POOL_OUTLIER_FACTOR * typical, own, pooled)
        parts = self.variance_parts[fitted]
        for column, name in enumerate(("sigma_x_px", "sigma_y_px", "sigma_flux")):
            variance = parts[:, column] + inv_gain * parts[:, column + 3]
            getattr(self, name)[fitted] = np.sqrt(np.where(variance > 0, variance, np.nan))
        return pooled


def first_guess_xy(residual: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass of the positive 3×3 pixels around each peak, opnav convention (centre + 0.5)."""
    height, width = residual.shape
    d = np.arange(-1, 2)
    rr = np.minimum(np.maximum(rows[:, None, None] + d[None, :, None], 0), height - 1)  # np.clip, without its overhead
    cc = np.minimum(np.maximum(cols[:, None, None] + d[None, None, :], 0), width - 1)
    v = np.maximum(residual[rr, cc].astype(np.float64), 0.0)
    total = v.sum(axis=(1, 2))
    total = np.where(total > 0, total, 1.0)
    x = cols + 0.5 + (v.sum(axis=1) * d).sum(axis=1) / total
    y = rows + 0.5 + (v.sum(axis=2) * d).sum(axis=1) / total
    return x, y


def fit_isolated(frame: FrameArrays, index: np.ndarray, peak_row: np.ndarray, peak_col: np.ndarray,
                 component: np.ndarray, radius: int, sigma0: float, gain: float | None,
                 max_iterations: int, fits: ObjectFits) -> None:
    """One compiled pass fitting (2·radius+1)² stamps centred on the peaks of objects ``index``."""
    if index.size == 0:
        return
    rows, cols = peak_row[index], peak_col[index]
    size = 2 * radius + 1
    bbox = np.column_stack([rows - radius, cols - radius, np.full(index.size, size), np.full(index.size, size)])
    x0, y0 = first_guess_xy(frame.residual, rows, cols)
    fit = _fit(frame, np.arange(index.size + 1), component[index], bbox, np.full(index.size, -1), x0, y0,
               np.full(index.size, np.nan), np.full(index.size, sigma0), gain, max_iterations)
    _sanity(fit, x0[:, None], y0[:, None], np.full(index.size, MAX_SHIFT_PX))
    fits.store(index, fit, np.ones(index.size, dtype=np.int64))


def fit_regions(frame: FrameArrays, index: np.ndarray, component: np.ndarray, peak_row: np.ndarray,
                peak_col: np.ndarray, extent: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                flux0: np.ndarray, radius: int, sigma0: float, gain: float | None, max_iterations: int,
                fits: ObjectFits) -> None:
    """Joint fits of the objects ``index`` grouped by component, each over its members' pixel box + radius.

    ``extent`` = (row_min, row_max, col_min, col_max) of every object's pixels; ``flux0`` per object.
    Groups whose region is larger than MAX_REGION_PX are not fitted (nothing stored).
    """
    if index.size == 0:
        return
    index = index[np.argsort(component[index], kind="stable")]
    comps = component[index]
    starts = np.flatnonzero(np.r_[True, comps[1:] != comps[:-1]])
    row_min, row_max, col_min, col_max = (np.asarray(e)[index] for e in extent)
    r0 = np.minimum.reduceat(row_min, starts) - radius
    c0 = np.minimum.reduceat(col_min, starts) - radius
    h = np.maximum.reduceat(row_max, starts) + radius + 1 - r0
    w = np.maximum.reduceat(col_max, starts) + radius + 1 - c0
    small = np.maximum(h, w) <= MAX_REGION_PX
    counts = np.diff(np.r_[starts, index.size])
    in_small = np.repeat(small, counts)
    index, counts = index[in_small], counts[small]
    if index.size == 0:
        return
    starts = np.r_[0, np.cumsum(counts)]
    rows, cols = peak_row[index], peak_col[index]
    x0, y0 = first_guess_xy(frame.residual, rows, cols)
    saturated_core = np.zeros(rows.size, dtype=bool) if frame.usable is None else ~frame.usable[rows, cols]
    core_groups = np.add.reduceat(saturated_core, starts[:-1]) > 0
    first_core = np.where(core_groups, _first_true(saturated_core, starts) - starts[:-1], -1)
    bbox = np.column_stack([r0[small], c0[small], h[small], w[small]])
    fit = _fit(frame, starts, component[index[starts[:-1]]], bbox, first_core, x0, y0, flux0[index].astype(np.float64),
               np.full(counts.size, sigma0), gain, max_iterations)
    group = np.repeat(np.arange(counts.size), counts)
    _sanity(fit, x0[:, None], y0[:, None], np.repeat(np.maximum(h[small], w[small]) / 2, counts), group)
    fits.store(index, fit, counts)


def _first_true(flags: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Index of the first True of each group starts[g]:starts[g+1] (the group's end when none)."""
    position = np.where(flags, np.arange(flags.size), flags.size)
    return np.minimum.reduceat(position, starts[:-1])


def _fit(frame, offsets, comps, bbox, wing_member, x0, y0, flux0, sigma0, gain, max_iterations) -> GaussFit:
    usable = np.zeros((1, 1), dtype=bool) if frame.usable is None else frame.usable
    members, groups = fit_in_frame(frame.residual, frame.rms_grid, frame.grid_step, usable, frame.usable is not None,
                                   frame.labels,
                                   -1.0 if gain is None else float(gain), offsets.astype(np.int64),
                                   comps.astype(np.int64), bbox.astype(np.int64), wing_member.astype(np.int64), x0,
                                   y0, flux0, sigma0.astype(np.float64), int(max_iterations))
    n = x0.size
    return gauss_fit_from_arrays(members.reshape(n, 1, MEMBER_COLUMNS), groups)


def _sanity(fit: GaussFit, x0: np.ndarray, y0: np.ndarray, max_shift_px: np.ndarray,
            group: np.ndarray | None = None) -> None:
    """Mark as failed (in place) fits that wandered from their first guess, hit the σ bound or lost the flux.

    Members are rows of the fit's (n, 1) arrays; ``group`` maps each member to its group (None: one each).
    """
    shift = np.maximum(np.abs(fit.x_px - x0), np.abs(fit.y_px - y0))[:, 0]
    member_bad = (shift > max_shift_px) | ~(fit.flux > fit.sigma_flux)[:, 0]
    if group is None:
        bad = member_bad
    else:
        bad = np.bincount(group, weights=member_bad, minlength=fit.ok.size) > 0
    fit.ok[:] = fit.ok & ~bad & (fit.psf_sigma_px < SIGMA_BOUNDS_PX[1] * 0.999)
