"""``detect(pixels)``: objects of a frame with sub-pixel centroids and 1-σ uncertainties.

The steps (docs/image.md): background and noise maps (:mod:`.background`);
matched filter, threshold, components and deblending (:mod:`.segment`);
hot-pixel / cosmic-ray flags; pixel-integrated Gaussian fits or centres of
mass (:mod:`.centroid`, :mod:`.fitting`); one row per object in the
``detections`` table of :mod:`opnav.tables`, brightest first. Input pixels are
[row, column] = [y, x] numpy arrays; output coordinates follow opnav's
convention (x right, y down, pixel centres at +0.5): the conversion is made
here and nowhere else.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any, NamedTuple

import cv2
import numpy as np
import pandas as pd

from opnav.errors import InputError
from opnav.image.background import estimate_background
from opnav.image.components import measure_objects
from opnav.image.fitting import FrameArrays, ObjectFits, fit_isolated, fit_regions
from opnav.image.frame_passes import float32_copy
from opnav.image.options import DetectionOptions
from opnav.image.segment import FrameBuffers, find_objects, or_dummy, sharp_peaks
from opnav.tables import columns, empty_table

log = logging.getLogger(__name__)

SATURATION_NOISE_MARGIN = 3.0
"""A pixel within this many background-noise σ of ``saturation_dn`` counts as saturated: a pixel
at full well reads below it whenever its read noise is negative."""

EXTRA_COLUMNS = ("flag", "centroid_method", "psf_sigma_px", "n_saturated")
"""Columns after the schema's: ``flag`` (ok, hot_pixel, cosmic_ray), ``centroid_method``
(gauss, com, brightness = centre of brightness of an extended object), ``psf_sigma_px``
(fitted Gaussian σ, px; NaN without a fit), ``n_saturated`` (saturated pixels of the object, bleed trail
included; what the forward model of a saturated body's fit matches, opnav.image.body_model)."""


def detect(pixels: np.ndarray, mask: np.ndarray | None = None, options: DetectionOptions | None = None,
           **overrides: Any) -> pd.DataFrame:
    """Detect and centroid the objects of a frame.

    ``pixels``: 2-D array [row, column] = [y, x], DN; ``mask``: True = unusable
    pixel (NaN and inf are masked anyway); ``options`` and/or keyword overrides
    of :class:`DetectionOptions`. Returns a ``detections`` DataFrame (opnav.tables)
    plus :data:`EXTRA_COLUMNS`, brightest first: at most ``max_objects`` objects,
    the brightest by summed signal (the fainter are never fitted). Hot pixels and
    cosmic rays are dropped (count logged) unless ``keep_flagged``. An image with
    no object gives an empty table (reason logged); an unusable image raises
    :class:`InputError`.
    """
    opts = options or DetectionOptions()
    if overrides:
        unknown = sorted(set(overrides) - set(DetectionOptions.__dataclass_fields__))
        if unknown:
            raise InputError(f"detect: unknown option(s) {unknown}")
        opts = replace(opts, **overrides)
    frame, finite = _checked_pixels(pixels)
    valid = _valid_pixels(frame, finite, mask)
    background = estimate_background(frame, None if valid is None else ~valid, mesh_px=opts.mesh_px,
                                     mesh_filter=opts.mesh_filter, clip_sigma=opts.clip_sigma)
    buffers = FrameBuffers.allocate(background.mesh)
    residual = np.subtract(frame, background.mesh.to_pixels(background.level_mesh, copy=False,
                                                            out=buffers.padded_map), out=buffers.residual)
    if valid is not None:
        residual[~valid] = 0.0
    saturated = _saturated_pixels(frame, background, valid, opts.saturation_dn)
    seg = find_objects(residual, background, valid, saturated, threshold_sigma=opts.threshold_sigma,
                       min_area_px=opts.min_area_px, filter_sigma_px=opts.filter_sigma_px, deblend=opts.deblend,
                       deblend_contrast=opts.deblend_contrast, deblend_nsigma=opts.deblend_nsigma,
                       clip_sigma=opts.clip_sigma, buffers=buffers)
    if seg.component.size == 0:
        log.info("detect: no object above %.1f σ of the background (noise %.4g DN)", opts.threshold_sigma,
                 background.global_rms)
        return empty_detections()
    gain = -1.0 if opts.gain_e_per_dn is None else float(opts.gain_e_per_dn)
    com = CentreOfMass(*measure_objects(residual, background.rms_grid, background.mesh.map_step, or_dummy(saturated),
                                        saturated is not None, gain, seg.components, seg.offsets, seg.pixel_row,
                                        seg.pixel_col, seg.component, seg.peak_row, seg.peak_col, seg.height).T)
    peak = residual[seg.peak_row, seg.peak_col].astype(np.float64)
    sharp, single = sharp_peaks(residual, background.rms_at(seg.peak_row, seg.peak_col), seg.peak_row, seg.peak_col,
                                opts.max_sharpness)
    sharp &= com.n_saturated <= 1  # a saturated plateau with its trail is sharp across the trail, but no hit
    flag = np.where(sharp, np.where(single, "hot_pixel", "cosmic_ray"), "ok")
    # SNR of the object's summed pixels (the detection's significance), whatever the centroid: a
    # joint fit's χ² scaling (a neighbouring disk that is no Gaussian) must not make a moon "faint".
    snr = np.divide(com.flux, com.sigma_flux, out=np.full(com.flux.size, np.nan), where=com.sigma_flux > 0)
    output, fitted = _selection(opts, flag, snr, com.flux, seg)
    is_saturated = com.n_saturated > 0
    fits = _fit_all(opts, seg, residual, background, valid, saturated, is_saturated, fitted, com)
    psf_reference = _psf_reference(opts, fits, is_saturated, seg.blended, fitted)
    extended_limit = opts.extended_sigma_px or 2.0 * psf_reference
    fit_sigma = np.where(fits.ok, fits.psf_sigma_px, np.nan)
    extended = (flag == "ok") & ((fit_sigma > extended_limit) | (~fits.ok & (com.width_px > extended_limit)))
    use_fit = (opts.centroid == "gauss") & fits.ok & ~extended & (flag == "ok")
    failed = (opts.centroid == "gauss") & ~fits.ok & ~extended & (flag == "ok") & output
    if failed.any():
        log.warning("detect: Gaussian fit failed for %d of %d objects; their centroid is the centre of mass",
                    failed.sum(), output.sum())
    columns_out = {
        "x_px": np.where(use_fit, fits.x_px, com.x_px),
        "y_px": np.where(use_fit, fits.y_px, com.y_px),
        "sigma_x_px": np.where(use_fit, fits.sigma_x_px, com.sigma_x_px),
        "sigma_y_px": np.where(use_fit, fits.sigma_y_px, com.sigma_y_px),
        "flux": np.where(use_fit, fits.flux, com.flux),
        "peak": peak,
        "npix": com.npix.astype(np.int64),
        "saturated": is_saturated,
        "extended": extended,
        "snr": snr,
        "flag": flag,
        "centroid_method": np.where(use_fit, "gauss", np.where(extended, "brightness", "com")),
        "psf_sigma_px": fit_sigma,
        "n_saturated": com.n_saturated.astype(np.int64),
    }
    bad = output & ~(np.isfinite(columns_out["x_px"]) & np.isfinite(columns_out["y_px"]))
    if bad.any():
        log.warning("detect: %d objects without a finite centroid dropped", bad.sum())
    rows = np.flatnonzero(output & ~bad)
    rows = rows[np.argsort(-columns_out["flux"][rows], kind="stable")]
    table = pd.DataFrame({"det_id": np.arange(rows.size, dtype=np.int64),
                          **{name: values[rows] for name, values in columns_out.items()}})
    log.info("detect: %d objects (%d saturated, %d extended), background %.4g DN, noise %.4g DN",
             rows.size, np.count_nonzero(is_saturated[rows]), np.count_nonzero(extended[rows]), background.global_level,
             background.global_rms)
    return table


class CentreOfMass(NamedTuple):
    """Per-object pixel sums of :func:`opnav.image.components.measure_objects` (opnav pixel convention)."""

    npix: np.ndarray
    """Pixels of the object (its share of a blend)."""
    n_saturated: np.ndarray
    """Saturated pixels among them."""
    flux: np.ndarray
    """Σ of the background-subtracted pixels, DN."""
    x_px: np.ndarray
    """Brightness-weighted centre x, px (the paper's centre of mass)."""
    y_px: np.ndarray
    sigma_x_px: np.ndarray
    """First-order σ of x: √(Σ (x_i − x̄)² var_i)/|F|, px (1/√12 for an object one pixel wide)."""
    sigma_y_px: np.ndarray
    sigma_flux: np.ndarray
    """√Σ var_i, DN."""
    width_px: np.ndarray
    """√((Ixx + Iyy)/2) of the weighted pixel distribution, px (truncated at the isophote)."""
    row_min: np.ndarray
    row_max: np.ndarray
    col_min: np.ndarray
    col_max: np.ndarray


def _selection(opts: DetectionOptions, flag: np.ndarray, snr: np.ndarray, flux: np.ndarray,
               seg) -> tuple[np.ndarray, np.ndarray]:
    """(objects in the table, objects to fit): the ``max_objects`` brightest unflagged objects above
    ``min_snr`` (and the flagged ones with ``keep_flagged``); fitted: those kept and their blend partners.
    """
    ok = flag == "ok"
    flagged = ~ok
    if flagged.any() and log.isEnabledFor(logging.INFO):
        counts = dict(zip(*np.unique(flag[flagged], return_counts=True)))
        log.info("detect: %s %s", "kept (flag column)" if opts.keep_flagged else "dropped",
                 {str(k): int(v) for k, v in counts.items()})
    faint = ok & ~(snr >= opts.min_snr)
    if faint.any():
        log.info("detect: dropped %d objects with measured SNR below %.1f", faint.sum(), opts.min_snr)
    candidates = np.flatnonzero(ok & ~faint)
    if candidates.size > opts.max_objects:
        brightest = candidates[np.argsort(-flux[candidates], kind="stable")[:opts.max_objects]]
        log.info("detect: %d objects above the thresholds; the %d brightest kept (max_objects)", candidates.size,
                 opts.max_objects)
        candidates = brightest
    output = np.zeros(flag.size, dtype=bool)
    output[candidates] = True
    partners = np.isin(seg.component, seg.component[output & seg.blended])
    fitted = ok & (output | (partners & seg.blended))
    if opts.keep_flagged:
        output |= flagged
    return output, fitted


def empty_detections() -> pd.DataFrame:
    table = empty_table("detections")
    table["flag"] = pd.Series(dtype=object)
    table["centroid_method"] = pd.Series(dtype=object)
    table["psf_sigma_px"] = pd.Series(dtype="float64")
    table["n_saturated"] = pd.Series(dtype="int64")
    return table[columns("detections") + list(EXTRA_COLUMNS)]


def _checked_pixels(pixels: np.ndarray) -> tuple[np.ndarray, bool]:
    """The frame as float32 (``pixels`` itself when it is float32) and whether every pixel is finite."""
    array = np.asarray(pixels)
    if array.ndim != 2:
        raise InputError(f"detect: pixels must be a 2-D [row, column] array, not shape {array.shape}")
    if min(array.shape) < 4:
        raise InputError(f"detect: image of {array.shape} pixels is too small")
    if not np.issubdtype(array.dtype, np.number) or np.iscomplexobj(array):
        raise InputError(f"detect: pixels must be real numbers, not {array.dtype}")
    if array.dtype == np.float64:  # what read_image gives: convert and check in one pass
        frame = np.empty(array.shape, dtype=np.float32)
        return frame, bool(float32_copy(array, frame))
    frame = array.astype(np.float32, copy=False)
    return frame, bool(np.isfinite(frame.max()) and np.isfinite(frame.min()))  # max and min propagate NaN


def _valid_pixels(frame: np.ndarray, finite: bool, mask: np.ndarray | None) -> np.ndarray | None:
    """Usable pixels (finite and not masked), or None when all are (``finite``: no NaN or inf in ``frame``);
    InputError when none is."""
    if finite and (mask is None or not np.any(mask)):
        return None
    valid = np.isfinite(frame)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != frame.shape:
            raise InputError(f"detect: mask shape {mask.shape} differs from the image's {frame.shape}")
        valid &= ~mask
    if not valid.any():
        raise InputError("detect: every pixel is masked or not finite")
    return valid


def _saturated_pixels(frame: np.ndarray, background, valid: np.ndarray | None,
                      saturation_dn: float | None) -> np.ndarray | None:
    """Pixels at or above the saturation level less 3 background σ; None without a level or when none is."""
    if saturation_dn is None:
        return None
    level = np.float32(saturation_dn)
    candidates = np.flatnonzero(frame >= level - SATURATION_NOISE_MARGIN * np.float32(background.rms_grid.max()))
    if candidates.size == 0:
        return None
    rows, cols = np.divmod(candidates, frame.shape[1])
    exact = frame.ravel()[candidates] >= level - SATURATION_NOISE_MARGIN * background.rms_at(rows, cols)
    if valid is not None:
        exact &= valid.ravel()[candidates]
    if not exact.any():
        return None
    saturated = np.zeros(frame.shape, dtype=bool)
    saturated.ravel()[candidates[exact]] = True
    return saturated


def _fit_all(opts: DetectionOptions, seg, residual, background, valid, saturated, is_saturated, good,
             com: CentreOfMass) -> ObjectFits:
    """Gaussian fits of the objects ``good`` (needed for `gauss` and for the extended test)."""
    n = seg.component.size
    fits = ObjectFits.empty(n)
    usable = valid
    if opts.saturation_aware and saturated is not None:
        m = opts.bleed_margin_px
        shape = {"row": (1, 2 * m + 1), "column": (2 * m + 1, 1), "none": (3, 3)}[opts.bleed_axis]
        excluded = cv2.dilate(saturated.view(np.uint8), np.ones(shape, np.uint8)).view(bool)
        usable = ~excluded if valid is None else valid & ~excluded
    frame = FrameArrays(residual=residual, rms_grid=background.rms_grid, grid_step=background.mesh.map_step,
                        usable=usable, labels=seg.labels)
    single = good & ~seg.blended & ~is_saturated
    if opts.psf_sigma_px is not None:
        sigma0 = opts.psf_sigma_px
    else:
        widths = com.width_px[single & np.isfinite(com.width_px)]
        sigma0 = float(np.clip(1.5 * np.median(widths), 0.6, 4.0)) if widths.size else 1.0
    radius = opts.fit_radius_px or int(np.clip(np.ceil(3 * sigma0), 3, 10))
    extent = np.maximum(com.row_max - com.row_min, com.col_max - com.col_min) + 1
    batch = np.flatnonzero(single & (extent <= 4 * (2 * radius + 1)))
    fit_isolated(frame, batch, seg.peak_row, seg.peak_col, seg.component, radius, sigma0, opts.gain_e_per_dn,
                 opts.max_iterations, fits)
    if opts.fit_radius_px is None and opts.psf_sigma_px is None and fits.ok[batch].sum() >= 3:
        sigma_fit = float(np.median(fits.psf_sigma_px[batch][fits.ok[batch]]))
        better = int(np.clip(np.ceil(3 * sigma_fit), 3, 10))
        if better > radius:
            log.info("detect: fitted PSF σ %.2f px: refitting with %d-px stamps", sigma_fit, 2 * better + 1)
            radius, sigma0 = better, sigma_fit
            fits = ObjectFits.empty(n)
            batch = np.flatnonzero(single & (extent <= 4 * (2 * radius + 1)))
            fit_isolated(frame, batch, seg.peak_row, seg.peak_col, seg.component, radius, sigma0,
                         opts.gain_e_per_dn, opts.max_iterations, fits)
        else:
            sigma0 = sigma_fit
    rest = good.copy()
    rest[batch] = False
    isolated = batch
    flux0 = np.maximum(com.flux * np.where(is_saturated, saturated_flux_guess_factor(opts.bleed_axis), 1.0), 1.0)
    fit_regions(frame, np.flatnonzero(rest), seg.component, seg.peak_row, seg.peak_col,
                (com.row_min, com.row_max, com.col_min, com.col_max), flux0, radius, sigma0, opts.gain_e_per_dn,
                opts.max_iterations, fits)
    if opts.gain_e_per_dn is None:
        inv_gain = fits.pool_photon_noise(isolated)
        if inv_gain is not None:
            log.info("detect: no gain given; photon noise of the frame's fits: gain %.3g e-/DN",
                     1.0 / inv_gain if inv_gain > 0 else float("inf"))
    return fits


def saturated_flux_guess_factor(bleed_axis: str) -> float:
    """First guess of a saturated object's total flux over its summed signal: 1 when charge bleeds (blooming
    conserves charge, so the core and its trail hold the whole flux; Janesick 2001, Scientific CCDs, §"blooming"),
    2 when the excess is clipped and lost (``bleed_axis`` none). A guess twice the flux sent 3 of 6 noise
    realisations of the aster_cruise_synth Earth (45-60 full wells, column bleed) to a wing fit 0.1-0.26 px off
    with a PSF σ of 0.78-1.06 px instead of 0.73 (benchmarks/bench_target_sigma.py frames)."""
    return 2.0 if bleed_axis == "none" else 1.0


def _psf_reference(opts, fits: ObjectFits, is_saturated, blended, good) -> float:
    """PSF σ of the frame, px: the option, else the median fitted σ of isolated unsaturated objects."""
    if opts.psf_sigma_px is not None:
        return opts.psf_sigma_px
    sample = fits.psf_sigma_px[fits.ok & ~is_saturated & ~blended & good]
    if sample.size >= 3:
        return float(np.median(sample))
    sample = fits.psf_sigma_px[fits.ok & good]
    if sample.size:
        return float(np.min(sample))
    return 1.0
