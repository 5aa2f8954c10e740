"""Inputs of star identification: usable centroids, brightest first, with their σ and nominal directions."""

from __future__ import annotations

import functools
import logging
import math
from typing import NamedTuple

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from opnav.camera import CameraModelError, PinholeCamera
from opnav.errors import InputError
from opnav.starid.kernels import centroid_inputs
from opnav.starid.options import StarIdOptions
from opnav.starid.verify import Detections

log = logging.getLogger(__name__)


def _numeric(column: pd.Series) -> NDArray[np.float64]:
    """A column as float64, non-numbers as NaN."""
    try:
        return column.to_numpy(dtype=float)
    except (TypeError, ValueError):
        return pd.to_numeric(column, errors="coerce").to_numpy(float)


def prepare_detections(detections: pd.DataFrame, camera: PinholeCamera, options: StarIdOptions) -> Detections:
    """Usable detections of a ``detections`` table, brightest first (:func:`prepare_centroids`); rows whose
    ``flag`` (opnav.image) is not ``ok`` are left out like ``extended`` ones."""
    if not isinstance(detections, pd.DataFrame):
        raise InputError(f"detections must be a DataFrame, got {type(detections).__name__}")
    present = set(detections.columns)
    missing = [c for c in ("x_px", "y_px") if c not in present]
    if missing:
        raise InputError(f"detections lack column(s) {missing}")
    # each column read once (a pandas column access costs tens of µs; the solve itself about a millisecond)
    sigma = None
    if "sigma_x_px" in present and "sigma_y_px" in present:
        sigma = 0.5 * (_numeric(detections["sigma_x_px"]) + _numeric(detections["sigma_y_px"]))
    extended = None
    if "extended" in present:
        column = detections["extended"]
        extended = (column.to_numpy() if column.dtype == bool else column.fillna(False).to_numpy(dtype=bool))
    # opnav.image with keep_flagged: hot pixels and cosmic rays are not stars (a missing flag is not "ok")
    flagged = detections["flag"].to_numpy(dtype=object) != "ok" if "flag" in present else None
    det_id = detections["det_id"].to_numpy() if "det_id" in present else None
    return prepare_centroids(_numeric(detections["x_px"]), _numeric(detections["y_px"]), camera, options,
                             sigma_px=sigma, brightness=_numeric(detections["flux"]) if "flux" in present else None,
                             extended=extended, det_id=det_id, excluded=flagged)


class InputConstants(NamedTuple):
    """The scalars of a camera and options that opnav.starid.kernels.centroid_inputs takes after the arrays, in its
    order."""

    width_px: float
    height_px: float
    default_sigma_px: float
    sigma_floor_px: float
    pixel_scale_rad: float
    catalog_sigma_rad: float
    catalog_variance_px2: float
    """Per-axis catalog variance in pixels at the nominal plate scale, px²."""
    pinhole: bool
    """The camera has no distortion (directions by the compiled pinhole formulas)."""
    focal_x_px: float
    focal_y_px: float
    center_x_px: float
    center_y_px: float


@functools.lru_cache(maxsize=64)
def _input_constants(camera: PinholeCamera, options: StarIdOptions) -> InputConstants:
    """:class:`InputConstants` of ``camera`` under ``options``, memoized (both are immutable)."""
    catalog_rad = math.radians(options.catalog_sigma_arcsec / 3600.0)
    catalog_px = catalog_rad / camera.pixel_scale_rad
    return InputConstants(float(camera.width_px), float(camera.height_px), float(options.centroid_sigma_px),
                          float(options.centroid_sigma_floor_px), float(camera.pixel_scale_rad), catalog_rad,
                          catalog_px**2, bool(camera.distortion.is_identity), float(camera.focal_x_px),
                          float(camera.focal_y_px), float(camera.center_x_px), float(camera.center_y_px))


def prepare_centroids(x_px: NDArray, y_px: NDArray, camera: PinholeCamera, options: StarIdOptions,
                      sigma_px: NDArray | None = None, brightness: NDArray | None = None,
                      extended: NDArray | None = None, det_id: NDArray | None = None,
                      excluded: NDArray | None = None) -> Detections:
    """Usable centroids, brightest first: finite, inside the image, not ``excluded``.

    ``x_px, y_px`` (N,) pixel centroids (x right, y down, origin at the upper-left corner, pixel
    centres at +0.5); ``sigma_px`` (N,) their 1-σ error per axis (``options.centroid_sigma_px`` where
    missing or not positive); ``brightness`` (N,) any measure growing with brightness (the input order
    where missing: first brightest); ``extended`` (N,) flags of resolved disks (patterns take them last,
    opnav.starid.lost_in_space); ``det_id`` (N,)
    the ids reported back (the positions where missing); ``excluded`` (N,) rows left out whatever
    ``options.exclude_extended`` says.
    """
    x, y = np.ascontiguousarray(x_px, dtype=float).ravel(), np.ascontiguousarray(y_px, dtype=float).ravel()
    n = len(x)
    for name, value in (("y_px", y), ("sigma_px", sigma_px), ("brightness", brightness), ("extended", extended),
                        ("det_id", det_id), ("excluded", excluded)):
        if value is not None and np.shape(value) != (n,):
            raise InputError(f"centroids: {name} has shape {np.shape(value)}, x_px has ({n},)")
    flagged = np.ascontiguousarray(extended, dtype=bool) if extended is not None else np.zeros(n, dtype=bool)
    left_out = np.ascontiguousarray(excluded, dtype=bool) if excluded is not None else np.zeros(n, dtype=bool)
    level = (np.ascontiguousarray(brightness, dtype=float) if brightness is not None
             else -np.arange(n, dtype=float))  # none given: the input order, first brightest
    sigma = (np.ascontiguousarray(sigma_px, dtype=float) if sigma_px is not None
             else np.full(n, options.centroid_sigma_px))
    try:
        constants = _input_constants(camera, options)
    except TypeError:  # an unhashable option value
        constants = _input_constants.__wrapped__(camera, options)
    rows, x, y, sigma_px_total, sigma_rad, n_bad, variance, extended_rows, vectors = centroid_inputs(
        x, y, sigma, level, left_out, flagged, *constants)
    if n_bad:
        log.warning("%d detection(s) with NaN or infinite centroids ignored", n_bad)
    ids = np.asarray(det_id)[rows].astype(np.int64) if det_id is not None else rows
    if not constants.pinhole:
        try:
            vectors = camera.pixel_to_uvw(x, y)
        except CameraModelError as error:
            raise InputError(f"detections: {error}") from None
    return Detections(rows, ids, x, y, sigma_px_total, vectors, sigma_rad, extended_rows, variance)
