"""Background level and noise maps of a frame: robust statistics on a coarse mesh.

The method is SExtractor's (Bertin & Arnouts 1996, A&AS 117, 393, §3.1): the
frame is cut into square cells of ``mesh_px``; in each cell the sky level is
the median of the pixels left after iterative clipping at ±``clip_sigma``;
the mesh of cells is interpolated to every pixel by a natural cubic spline
through the cell centres, separable in x and y and nearly linear beyond the
outer centres (a gradient stays a gradient up to the border). The noise of a
cell comes from differences of horizontally adjacent pixels, so a steep
gradient or glow across a cell does not inflate it. An optional median filter
of the mesh about its best-fit plane removes cells raised by a bright object.

Real 8-bit frames need two more things (:mod:`opnav.image.robust`):

* **Quantised data** (integer codes, or a mean of integer channels): the
  quantum is found from the samples and every quantile is dequantised, so
  the level and the noise are not off by up to half a code.
* **Censored skies**: when a notable share of the pixels sits at the frame's
  lowest value (a background-subtracted frame stored with negatives set to 0,
  its median pixel 0; a dark sky clipped at code 0), cells with ≥ 10 % of
  their samples there take the Gaussian level and σ from quantiles above the
  floor, and their noise from the pixel values (differences of two censored
  pixels are 0 and would make the noise vanish).

Units are those of the pixels (DN); pixel centres at +0.5.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage
from scipy.interpolate import CubicSpline

from opnav.errors import InputError
from opnav.image.robust import (cell_samples, clipped_statistics, difference_sigma, matrix_product, sample_quantum,
                                sort_whole_rows)

log = logging.getLogger(__name__)

MAX_SAMPLES_PER_CELL = 1024
"""Cells are subsampled on a regular grid to at most this many pixels (the statistics of 1024
pixels fix the level to 3 % of σ, and sorting stays cheap)."""
CENSORED_FRAME_SHARE = 0.02
"""A frame whose lowest value holds at least this share of the samples is censored at that floor (an
uncensored Gaussian sky puts far less than 1 % in its lowest code)."""
CLIP_ITERATIONS = 6
REFINE_BIAS_FRACTION = 0.02
"""The refinement of the cell levels runs when a cell median may miss the surface by more than this fraction
of the noise (:func:`_median_bias`): on a flat or linear sky it would only add the medians' noise."""
COUNTING_SORT_MAX_SPAN = 2048
"""Cells whose whole-number samples span at most this many units are sorted by counting (robust.sort_whole_rows);
wider ones (a 16-bit cell holding a star) by numpy."""
MAP_STEPS_PER_CELL = 8
"""Maps are evaluated exactly every cell/8 px and interpolated bilinearly in between (Mesh)."""


@dataclass(frozen=True)
class Mesh:
    """The cells of a frame and how cell values become a map.

    A map is the natural cubic spline through the cell centres (separable in x and y, nearly linear
    beyond the outer centres), evaluated exactly on a grid ``map_step`` px apart (an eighth of a
    cell, one sample beyond each border) and carried to every pixel by bilinear interpolation
    (OpenCV's resize). The spline's curvature over an eighth of a cell leaves at most about 1 % of
    the change between neighbouring cells (nothing on a plane: a gradient is kept exactly), for a
    small part of the cost of evaluating the spline at every pixel.
    """

    ny: int
    nx: int
    cell_rows: int
    """Cell height, px (the last cell row also covers the rows left over)."""
    cell_cols: int
    step: int
    """Sampling step inside a cell, px."""
    height: int
    width: int
    map_step: int
    """Spacing of the grid on which maps are evaluated exactly, px."""

    @property
    def padded_shape(self) -> tuple[int, int]:
        """Shape of the array a map is cut from (:meth:`grid_to_pixels`): the coarse grid × ``map_step``."""
        step = self.map_step
        return ((-(-self.height // step) + 2) * step, (-(-self.width // step) + 2) * step)

    def spline_weights(self, axis: int, positions: np.ndarray) -> np.ndarray:
        """(n, cells) weights of the cells of ``axis`` (0 rows, 1 columns) at pixel coordinates ``positions``
        (opnav convention: pixel centres at +0.5)."""
        n_cells, cell_px = (self.ny, self.cell_rows) if axis == 0 else (self.nx, self.cell_cols)
        return _spline_weights(n_cells, cell_px, tuple(np.asarray(positions, dtype=float)))

    def coarse_grid(self, values: np.ndarray) -> np.ndarray:
        """The spline of cell ``values`` (ny, nx) at rows and columns (m − ½)·map_step, m = 0, 1, …, one
        sample beyond each border of the frame (float32)."""
        step = self.map_step
        rows = (np.arange(-(-self.height // step) + 2) - 0.5) * step
        cols = (np.arange(-(-self.width // step) + 2) - 0.5) * step
        return _product(self.spline_weights(0, rows), np.asarray(values, dtype=np.float64),
                        self.spline_weights(1, cols)).astype(np.float32)

    def at_samples(self, values: np.ndarray) -> np.ndarray:
        """The map of cell ``values`` on the sample grid of :meth:`sorted_samples` ((ny·a, nx·b), float32),
        by the same bilinear interpolation of :meth:`coarse_grid` as :meth:`to_pixels`."""
        grid = self.coarse_grid(values)
        rows = (np.arange(self.ny)[:, None] * self.cell_rows + np.arange(0, self.cell_rows, self.step)).ravel()
        cols = (np.arange(self.nx)[:, None] * self.cell_cols + np.arange(0, self.cell_cols, self.step)).ravel()
        return _bilinear(_bilinear(grid, rows, self.map_step).T, cols, self.map_step).T

    def to_pixels(self, values: np.ndarray, copy: bool = True, out: np.ndarray | None = None) -> np.ndarray:
        """(ny, nx) cell values → (height, width) float32 map (a view into a larger array unless ``copy``;
        ``out`` as :meth:`grid_to_pixels`)."""
        return self.grid_to_pixels(self.coarse_grid(values), copy, out)

    def grid_at(self, grid: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Values of :meth:`grid_to_pixels` at numpy pixels (rows, cols) (float64)."""
        u = (np.asarray(rows) + 0.5) / self.map_step + 0.5
        v = (np.asarray(cols) + 0.5) / self.map_step + 0.5
        m, n = u.astype(np.int64), v.astype(np.int64)
        fu, fv = u - m, v - n
        return ((1 - fu) * ((1 - fv) * grid[m, n] + fv * grid[m, n + 1])
                + fu * ((1 - fv) * grid[m + 1, n] + fv * grid[m + 1, n + 1]))

    def grid_to_pixels(self, grid: np.ndarray, copy: bool = True, out: np.ndarray | None = None) -> np.ndarray:
        """A :meth:`coarse_grid` → (height, width) float32 map by bilinear interpolation (OpenCV).

        ``out``: a float32 array of :attr:`padded_shape` the map is written into and cut from (a buffer reused
        for several maps, opnav.image.segment.FrameBuffers), instead of a new one.
        """
        step = self.map_step
        # OpenCV's sample m of a resize to m_size·step px stands at (m + 0.5)·step px of its output, here
        # at (m − 0.5)·step px of the frame: the frame is the output less one step on each side
        size = (grid.shape[1] * step, grid.shape[0] * step)
        if out is not None and (out.shape != size[::-1] or out.dtype != np.float32):
            raise ValueError(f"grid_to_pixels: out of shape {out.shape} {out.dtype}, not {size[::-1]} float32")
        image = cv2.resize(grid, size, dst=out, interpolation=cv2.INTER_LINEAR)
        view = image[step:step + self.height, step:step + self.width]
        return np.ascontiguousarray(view) if copy else view

    def sorted_samples(self, image: np.ndarray, mode: int = 0, surface: np.ndarray | None = None,
                       step: int | None = None, whole: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Each cell's samples as one row, sorted with NaN last, and each row's finite count.

        ``mode`` as :func:`opnav.image.robust.cell_samples` (0 values, 1 horizontal differences,
        2 values minus ``surface`` on the sample grid); ``step`` defaults to the mesh's. ``whole``: the
        samples may be whole numbers (an integer frame), sorted by counting where they are; False for
        continuous data (a filtered frame), which numpy sorts at once.
        """
        step = step or self.step
        dummy = surface if surface is not None else np.zeros((1, 1), dtype=np.float32)
        rows = cell_samples(image, self.ny, self.nx, self.cell_rows, self.cell_cols, step, mode, dummy)
        if not whole:
            rows.sort(axis=1)
            return rows, np.isfinite(rows).sum(axis=1)
        finite, done = sort_whole_rows(rows, COUNTING_SORT_MAX_SPAN)
        if not done.all():
            rest = np.flatnonzero(~done)
            rows[rest] = np.sort(rows[rest], axis=1)
        return rows, finite


def make_mesh(height: int, width: int, mesh_px: int) -> Mesh:
    """The mesh of ``mesh_px`` cells over a (height, width) frame."""
    ny, nx = max(1, round(height / mesh_px)), max(1, round(width / mesh_px))
    cy, cx = height // ny, width // nx
    step = max(1, int(np.ceil(np.sqrt(cy * cx / MAX_SAMPLES_PER_CELL))))
    return Mesh(ny, nx, cy, cx, step, height, width, max(1, min(cy, cx) // MAP_STEPS_PER_CELL))


@dataclass(frozen=True)
class Background:
    """Sky level and noise at every pixel, DN, indexed [row, column]."""

    rms_grid: np.ndarray
    """1-σ noise of one pixel of sky, DN, on the mesh's coarse grid (:meth:`Mesh.coarse_grid`, at least 5 %
    of the global noise); :attr:`rms` is its map, :meth:`rms_at` its value at given pixels."""
    global_level: float
    """Median of the cell levels, DN."""
    global_rms: float
    """Median of the cell noises, DN."""
    mesh_shape: tuple[int, int]
    """Number of cells (rows, columns)."""
    quantum_dn: float = 0.0
    """Step between the frame's possible values, DN (1 for integer data); 0 = continuous."""
    censored: bool = False
    """The frame is clipped at its lowest value (e.g. a background-subtracted frame with median pixel 0)."""
    mesh: Mesh | None = None
    """The cells and interpolation weights the maps were made with."""
    level_mesh: np.ndarray | None = None
    """(ny, nx) sky level per cell, DN."""
    rms_mesh: np.ndarray | None = None
    """(ny, nx) noise per cell, DN."""

    @functools.cached_property
    def level(self) -> np.ndarray:
        """Sky level, DN (float32, the frame's shape; made on first use)."""
        return self.mesh.to_pixels(self.level_mesh)

    @functools.cached_property
    def rms(self) -> np.ndarray:
        """1-σ noise of one pixel of sky, DN (float32, the frame's shape; made on first use)."""
        return self.mesh.grid_to_pixels(self.rms_grid)

    def rms_at(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """1-σ noise at numpy pixels (rows, cols), DN: the values of :attr:`rms` there, without the map."""
        return self.mesh.grid_at(self.rms_grid, rows, cols)


def estimate_background(pixels: np.ndarray, mask: np.ndarray | None = None, *, mesh_px: int = 64,
                        mesh_filter: int = 1, clip_sigma: float = 3.0) -> Background:
    """Background and noise maps of ``pixels`` (2-D, [row, column]); ``mask`` True = ignore.

    Raises :class:`InputError` when no cell has usable pixels, or the frame is constant
    (zero noise: nothing can be detected against it).
    """
    data = np.asarray(pixels, dtype=np.float32)
    height, width = data.shape
    if mask is not None and mask.any():
        data = data.copy()
        data[mask] = np.nan
    mesh = make_mesh(height, width, mesh_px)
    ny, nx = mesh.ny, mesh.nx
    samples, valid = mesh.sorted_samples(data)
    quantum, floor, floor_share = sample_quantum(samples, valid)
    censored = bool(floor_share >= CENSORED_FRAME_SHARE)
    level, spread, from_floor = clipped_statistics(samples, valid, clip_sigma, quantum, floor, censored,
                                                   CLIP_ITERATIONS)
    rms = np.where(from_floor, spread, _difference_noise(data, mesh, quantum))
    if censored:
        log.info("background: %.0f %% of the sky at the floor %.4g DN (a clipped or background-subtracted "
                 "frame): %d of %d cells estimated from above it", 100 * floor_share, floor, from_floor.sum(),
                 from_floor.size)
    level, rms = level.reshape(ny, nx), rms.reshape(ny, nx)
    good = np.isfinite(level) & np.isfinite(rms)
    if not good.any():  # no cell measurable alone: one level and noise from all samples pooled
        pooled = np.sort(samples[np.isfinite(samples)])[None, :]
        one_level, one_rms, _ = clipped_statistics(pooled, np.array([pooled.shape[1]]), clip_sigma, quantum, floor,
                                                   censored, CLIP_ITERATIONS)
        if not np.isfinite(one_level[0]):
            raise InputError("background: no cell of the image has enough valid pixels")
        level = np.full((ny, nx), one_level[0])
        rms = np.full((ny, nx), one_rms[0] if np.isfinite(one_rms[0]) else 0.0)
    elif not good.all():
        log.info("background: %d of %d cells without enough valid pixels, filled from neighbours",
                 (~good).sum(), good.size)
        nearest = ndimage.distance_transform_edt(~good, return_distances=False, return_indices=True)
        level, rms = level[tuple(nearest)], rms[tuple(nearest)]
    if mesh_filter > 1 and min(ny, nx) >= 2:
        level, rms = _median_about_plane(level, mesh_filter), _median_about_plane(rms, mesh_filter)
    global_rms = float(np.median(rms))
    if not global_rms > 0:
        global_rms = _noise_floor(data, quantum)
        rms = np.maximum(rms, global_rms)
    rms = np.maximum(rms, 0.05 * global_rms)
    if quantum == 0.0 and not censored and _median_bias(level) > REFINE_BIAS_FRACTION * global_rms:
        level = level + _refinement(data, mesh, level, clip_sigma)
    return Background(rms_grid=np.maximum(mesh.coarse_grid(rms), np.float32(0.05 * global_rms)),
                      global_level=float(np.median(level)), global_rms=global_rms, mesh_shape=(ny, nx),
                      quantum_dn=float(quantum), censored=censored, mesh=mesh, level_mesh=level, rms_mesh=rms)


def _median_bias(level: np.ndarray) -> float:
    """Largest bias of a cell median against the spline at its centre where the sky curves, DN.

    For a sky of curvature f'' the median of a cell of side L exceeds its centre value by about
    f''·L²/24 = Δ²/24, Δ² the second difference of neighbouring cell levels.
    """
    second = [np.abs(np.diff(level, 2, axis=axis)).max() for axis in (0, 1) if level.shape[axis] >= 3]
    return max(second, default=0.0) / 24.0


def _refinement(data: np.ndarray, mesh: Mesh, level: np.ndarray, clip_sigma: float) -> np.ndarray:
    """Clipped median of what the interpolated surface leaves in each cell, on the same samples.

    It removes the bias of a cell median against the surface at the cell centre where the sky
    curves (a planet's glow). Continuous data only: on quantised data the median of pixel minus
    surface is off by up to half a code, more than it corrects.
    """
    surface = mesh.at_samples(level)
    left, valid = mesh.sorted_samples(data, 2, surface, whole=False)
    correction, _, _ = clipped_statistics(left, valid, clip_sigma, 0.0, 0.0, False, CLIP_ITERATIONS)
    return np.nan_to_num(correction.reshape(mesh.ny, mesh.nx))


def _noise_floor(data: np.ndarray, quantum: float) -> float:
    """Noise assumed for a frame whose sky shows none (a noise-free rendering), DN.

    The quantisation noise quantum/√12 of quantised data, else 10⁻⁶ of the largest value;
    a constant frame raises :class:`InputError` (nothing can be detected against it).
    """
    lowest, highest = float(np.nanmin(data)), float(np.nanmax(data))
    if not highest > lowest:
        raise InputError("background: the image is constant (no noise, no object); nothing to detect")
    floor = quantum / np.sqrt(12.0) if quantum > 0 else 1e-6 * max(abs(lowest), abs(highest))
    log.warning("background: the sky shows no noise (a noise-free rendering?); assuming %.3g DN per pixel", floor)
    return floor


def _difference_noise(data: np.ndarray, mesh: Mesh, quantum: float) -> np.ndarray:
    """Per-cell noise from differences of horizontally adjacent pixels: σ = IQR68(Δ)/(2√2).

    Differences cancel the sky level and its gradient across the cell (which would
    otherwise inflate a cell's spread), and stars only fill the tails.
    """
    return difference_sigma(*mesh.sorted_samples(data, 1), quantum)


def _median_about_plane(mesh: np.ndarray, size: int) -> np.ndarray:
    """Median-filter the mesh after removing its least-squares plane (so a gradient is kept exactly)."""
    ny, nx = mesh.shape
    yy, xx = np.mgrid[0:ny, 0:nx]
    design = np.column_stack([np.ones(mesh.size), xx.ravel(), yy.ravel()])
    coefficients = np.linalg.lstsq(design, mesh.ravel(), rcond=None)[0]
    plane = (design @ coefficients).reshape(ny, nx)
    return ndimage.median_filter(mesh - plane, size=size, mode="nearest") + plane


def _bilinear(grid: np.ndarray, rows: np.ndarray, step: int) -> np.ndarray:
    """Rows of a :meth:`Mesh.coarse_grid` (samples at (m − ½)·step px) linearly interpolated to numpy ``rows``."""
    u = (rows + 0.5) / step + 0.5
    below = np.floor(u).astype(np.int64)
    weight = (u - below).astype(np.float32)[:, None]
    return (1 - weight) * grid[below] + weight * grid[below + 1]


def _product(row_weights: np.ndarray, values: np.ndarray, col_weights: np.ndarray) -> np.ndarray:
    """row_weights · values · col_weightsᵀ (compiled, single-threaded: see robust.matrix_product)."""
    return matrix_product(matrix_product(np.ascontiguousarray(row_weights), np.ascontiguousarray(values)),
                          np.ascontiguousarray(col_weights.T))


@functools.lru_cache(maxsize=64)
def _spline_weights(n_cells: int, cell_px: int, positions: tuple[float, ...]) -> np.ndarray:
    """(len(positions), n_cells) weights interpolating cell values (centres at (k + 0.5)·cell_px) to ``positions``.

    A natural cubic spline through the cell centres (3 cells or more), linear for 2, constant for 1.
    Memoized (a frame size recurs for every frame of a set); the array is read-only.
    """
    x = np.asarray(positions, dtype=float)
    if n_cells == 1:
        matrix = np.ones((x.size, 1))
    elif n_cells >= 3:  # natural cubic spline through the cell centres (nearly linear beyond the outer ones)
        centres = (np.arange(n_cells) + 0.5) * cell_px
        matrix = CubicSpline(centres, np.eye(n_cells), bc_type="natural", extrapolate=True)(x)
    else:
        w = x / cell_px - 0.5
        matrix = np.column_stack([1.0 - w, w])
    matrix.flags.writeable = False
    return matrix
