"""Finding objects: matched filter, k·σ threshold, connected components, deblending, sharpness.

Pixel indices here are numpy's ([row, column], centres at integers); the
conversion to opnav's convention happens in :mod:`opnav.image.detect`. The
method is SExtractor's (Bertin & Arnouts 1996): the background-subtracted
frame is convolved with a Gaussian (the matched filter of a Gaussian PSF),
thresholded at ``threshold_sigma`` times the filtered noise, and split into
8-connected components (OpenCV); a component holding several local maxima is
split when the filtered profile dips between them by a significant amount
(deblending, compiled in :mod:`opnav.image.components`); a peak sharper than
any PSF is a hot pixel or a cosmic-ray hit.

The threshold is measured on the filtered frame itself. White noise of σ per
pixel gives σ·√Σk² after the filter, but real frames are not white: JPEG
compression, demosaicing and binning correlate neighbouring pixels, so the
filtered noise is larger than that (up to 2× on the real 8-bit frames tried),
and a threshold from the pixel noise alone finds thousands of noise peaks.
The filtered frame's own cell statistics (clipped median and σ, on the
background's mesh) give a residual offset per cell (what the pixel-level
background left, e.g. on quantised data) and the frame's correlation factor
f = median over cells of (measured filtered σ)/(σ·√Σk²), never below 1:
threshold = offset + ``threshold_sigma``·f·σ·√Σk², and the filtered noise
used by the deblending test is f·σ·√Σk².
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import cv2
import numpy as np

from opnav.image.background import CLIP_ITERATIONS, Background, Mesh
from opnav.image.components import component_pixels, find_peaks
from opnav.image.robust import clipped_statistics

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Segmentation:
    """Objects found in a frame; arrays of one entry per object unless stated."""

    labels: np.ndarray
    """(H, W) int32 component number per pixel, 0 = below threshold or too small."""
    component: np.ndarray
    """Component number of each object (several objects share one when deblended); objects of a component
    are consecutive, its highest peak first."""
    peak_row: np.ndarray
    """numpy row of the object's brightest (unfiltered) pixel."""
    peak_col: np.ndarray
    """numpy column of the object's brightest pixel."""
    height: np.ndarray
    """Value at the object's peak, DN (filtered; unfiltered in components with saturated pixels)."""
    blended: np.ndarray
    """bool: the object shares its component with others."""
    components: np.ndarray
    """Component numbers kept (≥ ``min_area_px``), in order."""
    offsets: np.ndarray
    """CSR offsets of each kept component's pixels in ``pixel_row`` / ``pixel_col``."""
    pixel_row: np.ndarray
    """numpy rows of the kept components' pixels, component by component."""
    pixel_col: np.ndarray
    """numpy columns of those pixels."""


@dataclass(frozen=True)
class FrameBuffers:
    """The frame-sized arrays of one detection, cut from one allocation (:meth:`allocate`).

    Separate frame-sized arrays each cost their page faults on every frame (the allocator gives freed
    memory back to the system between frames): four float32 arrays of a 0.5-Mpx frame took 1,900 faults
    and 5.9 ms of CPU to allocate and fill, one block holding them 35 faults and 0.45 ms (numpy asks for
    huge pages for a block of 4 MiB or more), on the project's machine; a star-ID detection of such a
    frame costs about 12 ms.
    """

    residual: np.ndarray
    """(H, W) float32: the background-subtracted frame."""
    filtered: np.ndarray
    """(H, W) float32: the matched-filtered residual."""
    above: np.ndarray
    """(H, W) bool: filtered pixels above the threshold."""
    labels: np.ndarray
    """(H, W) int32: component numbers."""
    padded_map: np.ndarray
    """float32 of the mesh's ``padded_shape``: the level, then the threshold map (Mesh.grid_to_pixels ``out``)."""

    @classmethod
    def allocate(cls, mesh: Mesh) -> FrameBuffers:
        """Uninitialised buffers for a frame of ``mesh`` (its height and width), carved from one block."""
        shape, padded = (mesh.height, mesh.width), mesh.padded_shape
        layout = [(shape, np.float32, 4), (shape, np.float32, 4), (shape, np.bool_, 1), (shape, np.int32, 4),
                  (padded, np.float32, 4)]
        nbytes = [s[0] * s[1] * itemsize for s, _, itemsize in layout]
        block = np.empty(sum(-(-n // 64) * 64 for n in nbytes), dtype=np.uint8)  # each array 64-byte aligned
        arrays, start = [], 0
        for (s, dtype, _), n in zip(layout, nbytes):
            arrays.append(block[start:start + n].view(dtype).reshape(s))
            start += -(-n // 64) * 64
        return cls(*arrays)


@functools.lru_cache(maxsize=8)
def gaussian_kernel(sigma_px: float) -> tuple[np.ndarray, float]:
    """1-D normalised Gaussian kernel of σ ``sigma_px`` and the noise gain √Σk² of its 2-D square.

    Memoized (every frame of a set asks for the same one); the kernel is read-only."""
    half = max(1, int(np.ceil(4 * sigma_px)))
    kernel = cv2.getGaussianKernel(2 * half + 1, sigma_px, cv2.CV_32F)[:, 0]
    kernel.flags.writeable = False
    return kernel, float(np.sum(kernel ** 2))


def find_objects(residual: np.ndarray, background: Background, valid: np.ndarray | None,
                 saturated: np.ndarray | None, *,
                 threshold_sigma: float, min_area_px: int, filter_sigma_px: float, deblend: bool,
                 deblend_contrast: float, deblend_nsigma: float, clip_sigma: float,
                 buffers: FrameBuffers) -> Segmentation:
    """Segment ``residual`` (background-subtracted, float32, 0 where not ``valid``; None = all valid).

    ``saturated``: bool map of saturated pixels, None when there is none. ``buffers``: the frame's
    (``residual`` may be its own), whose filtered, above, labels and padded-map arrays are overwritten.
    """
    if filter_sigma_px > 0:
        kernel, noise_gain = gaussian_kernel(filter_sigma_px)
        filtered = cv2.sepFilter2D(residual, cv2.CV_32F, kernel, kernel, dst=buffers.filtered,
                                   borderType=cv2.BORDER_REFLECT)
    else:
        filtered, noise_gain = residual, 1.0
    threshold, factor = _threshold_mesh(filtered, background, noise_gain, threshold_sigma, clip_sigma)
    above = np.greater(filtered, background.mesh.to_pixels(threshold, copy=False, out=buffers.padded_map),
                       out=buffers.above)
    if valid is not None:
        above &= valid
    n_labels, labels = cv2.connectedComponents(above.view(np.uint8), labels=buffers.labels, connectivity=8,
                                               ltype=cv2.CV_32S)
    if not np.shares_memory(labels, buffers.labels):
        raise RuntimeError("find_objects: OpenCV did not write the labels into the frame's buffer")
    flat = np.flatnonzero(above)
    comps, offsets, rows, cols = component_pixels(labels.reshape(-1), flat, labels.shape[1], int(n_labels),
                                                  int(min_area_px))
    filter_noise_gain = noise_gain * factor
    obj_comp, peak_row, peak_col, height, blended = find_peaks(
        residual, filtered, background.rms_grid, background.mesh.map_step, filter_noise_gain, or_dummy(saturated),
        saturated is not None, comps, offsets, rows, cols, bool(deblend), float(deblend_contrast),
        float(deblend_nsigma))
    return Segmentation(labels=labels, component=obj_comp, peak_row=peak_row, peak_col=peak_col, height=height,
                        blended=blended, components=comps, offsets=offsets, pixel_row=rows, pixel_col=cols)


def or_dummy(mask: np.ndarray | None) -> np.ndarray:
    """``mask``, or a 1×1 stand-in for the compiled kernels (which then never read it)."""
    return np.zeros((1, 1), dtype=bool) if mask is None else mask


def _threshold_mesh(filtered: np.ndarray, background: Background, noise_gain: float, threshold_sigma: float,
                    clip_sigma: float) -> tuple[np.ndarray, float]:
    """Detection threshold on the filtered frame per background cell (DN) and the frame's correlation factor."""
    mesh = background.mesh
    # every other sample of the pixel statistics' grid: the filtered frame is smooth over the filter's width,
    # so closer samples add little, and the offsets only need a fraction of the noise
    samples, valid = mesh.sorted_samples(filtered, step=2 * mesh.step, whole=False)
    offset, spread, _ = clipped_statistics(samples, valid, clip_sigma, 0.0, 0.0, False, CLIP_ITERATIONS)
    predicted = noise_gain * background.rms_mesh.ravel()
    ratio = spread / predicted
    ratio = ratio[np.isfinite(ratio) & (ratio > 0)]
    factor = max(1.0, float(np.median(ratio))) if ratio.size else 1.0
    if factor > 1.1:
        log.info("detect: filtered noise %.2f× the white-noise value (correlated noise: JPEG, demosaicing, "
                 "binning); threshold raised to match", factor)
    offset = np.nan_to_num(offset).reshape(mesh.ny, mesh.nx)
    return offset + threshold_sigma * factor * noise_gain * background.rms_mesh, factor


def sharp_peaks(residual: np.ndarray, rms: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                max_sharpness: float) -> tuple[np.ndarray, np.ndarray]:
    """Hot-pixel / cosmic-ray test at each peak pixel.

    Along a row and along a column, the mean m of the two neighbours of the peak p is
    compared with p: the peak is sharp when m + σ_m < (1 − max_sharpness)·p in either
    direction (σ_m = background noise of m; ``rms``: the background noise σ at each peak). A
    Gaussian PSF of σ ≥ 0.5 px has m/p ≥ 0.23, a hot pixel m ≈ 0, a cosmic-ray track m ≈ 0
    across its length.
    Returns (sharp, single): ``single`` = none of the 8 neighbours above 3 σ (a hot pixel rather
    than a track).
    """
    height, width = residual.shape
    above, below = np.maximum(rows - 1, 0), np.minimum(rows + 1, height - 1)
    before, after = np.maximum(cols - 1, 0), np.minimum(cols + 1, width - 1)
    peak = residual[rows, cols]
    up, down, left, right = residual[above, cols], residual[below, cols], residual[rows, before], residual[rows, after]
    noise = rms / np.sqrt(2.0)
    limit = (1.0 - max_sharpness) * peak
    sharp = (0.5 * (up + down) + noise < limit) | (0.5 * (left + right) + noise < limit)
    low = 3.0 * rms
    single = (up < low) & (down < low) & (left < low) & (right < low)
    for r, c in ((above, before), (above, after), (below, before), (below, after)):  # the diagonal neighbours
        single &= residual[r, c] < low
    return sharp & (peak > 0), single
