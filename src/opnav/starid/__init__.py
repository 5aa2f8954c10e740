"""Star identification and attitude: lost-in-space (pattern hash) and tracking (prior) modes.

:func:`identify_stars` is the top-level call (DESIGN.md): detections (the
``detections`` table: pixel centroids, x right, y down, origin at the upper-left
corner, pixel centres at +0.5) and a camera model in, a ``stars`` table and an
:class:`Attitude` (ICRF → camera) out. It never returns a guess: a solution is
accepted only when the chance that the matched stars line up by accident is
below a stated threshold (opnav.starid.verify); otherwise it raises
:class:`opnav.errors.NoSolutionError`.

:func:`identify_centroids` is the same solve for centroids given as arrays.

Modules: ``database`` (4-star pattern hash, Tetra-style), ``lost_in_space``,
``tracking``, ``verify`` (projection, matching, chance probability),
``kernels`` (the compiled search and verification loops), ``prior`` (a-priori
attitudes from a WCS or a quaternion), ``options`` (:class:`StarIdOptions`).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from opnav.attitude import (RAD_TO_ARCSEC, attitude_from_radec_roll, matrix_to_quaternion,
                            radec_roll_from_attitude)
from opnav.camera import CameraModelError, PinholeCamera
from opnav.catalog import StarCatalog, epoch_to_jyear, load_catalog
from opnav.errors import InputError, NoSolutionError
from opnav.frames import unit_to_radec_deg
from opnav.starid.database import (DatabaseMismatchError, DatabaseOptions, PatternDatabase,
                                   load_or_build_database)
from opnav.starid.kernels import usable_centroids
from opnav.starid.lost_in_space import solve_lost_in_space
from opnav.starid.options import MODES, StarIdOptions
from opnav.starid.tracking import solve_tracking
from opnav.starid.verify import Detections, Verification
from opnav.tables import conform

log = logging.getLogger(__name__)

__all__ = ["Attitude", "StarIdOptions", "StarMatch", "identify_stars", "identify_centroids", "prepare_centroids",
           "attitude_table", "no_solution_attitude_table", "attitude_from_table", "prepare_detections",
           "database_for_camera", "default_mag_limit", "DatabaseMismatchError", "PatternDatabase"]

STARS_PER_FIELD_TARGET = 25.0
"""Default magnitude limit: the catalog depth giving about this many stars per field on average."""
HIPPARCOS_MAG_CAP = 8.0
"""Default magnitude limits never go fainter than this (Hipparcos is complete to about V = 7.3–9)."""


@dataclass(frozen=True, eq=False)
class Attitude:
    """A solved attitude, ICRF → camera (opnav.attitude conventions)."""

    matrix: NDArray[np.float64]
    """3×3 rotation, v_camera = matrix @ v_icrf."""
    quaternion: NDArray[np.float64]
    """Scalar-first (q_w, q_x, q_y, q_z), q_w ≥ 0, of ``matrix``."""
    ra_deg: float
    """Boresight right ascension, ICRF, degrees."""
    dec_deg: float
    """Boresight declination, ICRF, degrees."""
    roll_deg: float
    """Position angle of the image up axis (w), north through east, degrees."""
    sigma_arcsec: float
    """1-σ pointing uncertainty, √ of the mean cross-boresight variance, arcsec."""
    covariance: NDArray[np.float64]
    """3×3 covariance of the rotation error about the camera axes (u, v, w), rad²."""
    n_stars: int
    """Stars used in the final fit."""
    method: str
    """``lost_in_space+svd``, ``tracking+q-method``, …"""
    chance_probability: float = float("nan")
    """Probability that the matched stars line up by chance (the acceptance test)."""

    @property
    def roll_sigma_arcsec(self) -> float:
        """1-σ rotation uncertainty about the boresight, arcsec."""
        return float(np.sqrt(self.covariance[0, 0]) * RAD_TO_ARCSEC)

    @classmethod
    def from_matrix(cls, matrix: NDArray, covariance: NDArray, n_stars: int, method: str,
                    chance_probability: float = float("nan")) -> Attitude:
        """Attitude with the quaternion, boresight and σ derived from ``matrix`` and ``covariance`` (rad²)."""
        ra, dec, roll = radec_roll_from_attitude(matrix)
        sigma = float(np.sqrt(0.5 * (covariance[1, 1] + covariance[2, 2])) * RAD_TO_ARCSEC)
        return cls(np.asarray(matrix, float), matrix_to_quaternion(matrix), ra, dec, roll, sigma,
                   np.asarray(covariance, float), int(n_stars), method, float(chance_probability))


def attitude_table(attitude: Attitude) -> pd.DataFrame:
    """The one-row ``attitude`` table (opnav.tables) of an :class:`Attitude`, with the covariance as extra columns."""
    q = attitude.quaternion
    c = attitude.covariance * RAD_TO_ARCSEC**2
    row = {"q_w": q[0], "q_x": q[1], "q_y": q[2], "q_z": q[3], "ra_deg": attitude.ra_deg,
           "dec_deg": attitude.dec_deg, "roll_deg": attitude.roll_deg, "sigma_arcsec": attitude.sigma_arcsec,
           "n_stars": attitude.n_stars, "method": attitude.method,
           "roll_sigma_arcsec": attitude.roll_sigma_arcsec, "chance_probability": attitude.chance_probability,
           "cov_uu_arcsec2": c[0, 0], "cov_uv_arcsec2": c[0, 1], "cov_uw_arcsec2": c[0, 2],
           "cov_vv_arcsec2": c[1, 1], "cov_vw_arcsec2": c[1, 2], "cov_ww_arcsec2": c[2, 2], "reason": ""}
    return conform(pd.DataFrame([row]), "attitude", source="attitude")


def no_solution_attitude_table(reason: str) -> pd.DataFrame:
    """The marker row written for an image without a solution: NaN values, ``n_stars`` 0, ``method`` ``none``."""
    nan = float("nan")
    row = {k: nan for k in ("q_w", "q_x", "q_y", "q_z", "ra_deg", "dec_deg", "roll_deg", "sigma_arcsec",
                            "roll_sigma_arcsec", "chance_probability", "cov_uu_arcsec2", "cov_uv_arcsec2",
                            "cov_uw_arcsec2", "cov_vv_arcsec2", "cov_vw_arcsec2", "cov_ww_arcsec2")}
    row.update({"n_stars": 0, "method": "none", "reason": str(reason)})
    return conform(pd.DataFrame([row]), "attitude", source="attitude")


def attitude_from_table(table: pd.DataFrame, source: str = "attitude table") -> Attitude:
    """The :class:`Attitude` of a one-row attitude table (e.g. the previous frame's, for tracking)."""
    if len(table) != 1:
        raise InputError(f"{source}: an attitude table has one row, found {len(table)}")
    row = table.iloc[0]
    if row["method"] == "none" or not np.isfinite(row["q_w"]):
        raise NoSolutionError(f"{source}: holds no attitude ({row.get('reason', '')})")
    from opnav.attitude import quaternion_to_matrix
    matrix = quaternion_to_matrix([row["q_w"], row["q_x"], row["q_y"], row["q_z"]])
    sigma = float(row["sigma_arcsec"]) / RAD_TO_ARCSEC
    return Attitude.from_matrix(matrix, np.diag([sigma**2, sigma**2, sigma**2]), int(row["n_stars"]),
                                str(row["method"]))


# --------------------------------------------------------------------- inputs
def _numeric(column: pd.Series) -> NDArray[np.float64]:
    """A column as float64, non-numbers as NaN."""
    try:
        return column.to_numpy(dtype=float)
    except (TypeError, ValueError):
        return pd.to_numeric(column, errors="coerce").to_numpy(float)


_DETECTION_COLUMNS = ("x_px", "y_px", "sigma_x_px", "sigma_y_px", "flux", "det_id", "extended")
"""The detections columns star identification reads."""


def prepare_detections(detections: pd.DataFrame, camera: PinholeCamera, options: StarIdOptions) -> Detections:
    """Usable detections of a ``detections`` table, brightest first (:func:`prepare_centroids`)."""
    if not isinstance(detections, pd.DataFrame):
        raise InputError(f"detections must be a DataFrame, got {type(detections).__name__}")
    present = set(detections.columns)
    missing = [c for c in ("x_px", "y_px") if c not in present]
    if missing:
        raise InputError(f"detections lack column(s) {missing}")
    columns = {c: detections[c] for c in _DETECTION_COLUMNS if c in present}  # each column used, once
    sigma = None
    if "sigma_x_px" in columns and "sigma_y_px" in columns:
        sigma = 0.5 * (_numeric(columns["sigma_x_px"]) + _numeric(columns["sigma_y_px"]))
    extended = columns["extended"].fillna(False).to_numpy(dtype=bool) if "extended" in columns else None
    det_id = columns["det_id"].to_numpy() if "det_id" in columns else None
    return prepare_centroids(_numeric(columns["x_px"]), _numeric(columns["y_px"]), camera, options, sigma_px=sigma,
                             brightness=_numeric(columns["flux"]) if "flux" in columns else None,
                             extended=extended, det_id=det_id)


def prepare_centroids(x_px: NDArray, y_px: NDArray, camera: PinholeCamera, options: StarIdOptions,
                      sigma_px: NDArray | None = None, brightness: NDArray | None = None,
                      extended: NDArray | None = None, det_id: NDArray | None = None) -> Detections:
    """Usable centroids, brightest first: finite, inside the image, not extended (if so chosen).

    ``x_px, y_px`` (N,) pixel centroids (x right, y down, origin at the upper-left corner, pixel
    centres at +0.5); ``sigma_px`` (N,) their 1-σ error per axis (``options.centroid_sigma_px`` where
    missing or not positive); ``brightness`` (N,) any measure growing with brightness (the input order
    where missing: first brightest); ``extended`` (N,) flags of planet and moon disks; ``det_id`` (N,)
    the ids reported back (the positions where missing).
    """
    x, y = np.ascontiguousarray(x_px, dtype=float).ravel(), np.ascontiguousarray(y_px, dtype=float).ravel()
    n = len(x)
    for name, value in (("y_px", y), ("sigma_px", sigma_px), ("brightness", brightness), ("extended", extended),
                        ("det_id", det_id)):
        if value is not None and np.shape(value) != (n,):
            raise InputError(f"centroids: {name} has shape {np.shape(value)}, x_px has ({n},)")
    excluded = (np.ascontiguousarray(extended, dtype=bool) if options.exclude_extended and extended is not None
                else np.zeros(n, dtype=bool))
    level = (np.ascontiguousarray(brightness, dtype=float) if brightness is not None
             else -np.arange(n, dtype=float))  # none given: the input order, first brightest
    sigma = (np.ascontiguousarray(sigma_px, dtype=float) if sigma_px is not None
             else np.full(n, options.centroid_sigma_px))
    rows, x, y, sigma_px_total, sigma_rad, n_bad = usable_centroids(
        x, y, sigma, level, excluded, float(camera.width_px), float(camera.height_px), options.centroid_sigma_px,
        options.centroid_sigma_floor_px, camera.pixel_scale_rad, math.radians(options.catalog_sigma_arcsec / 3600.0))
    if n_bad:
        log.warning("%d detection(s) with NaN or infinite centroids ignored", n_bad)
    ids = np.asarray(det_id)[rows].astype(np.int64) if det_id is not None else rows
    try:
        vectors = camera.pixel_to_uvw(x, y)
    except CameraModelError as error:
        raise InputError(f"detections: {error}") from None
    return Detections(rows, ids, x, y, sigma_px_total, vectors, sigma_rad)


def default_mag_limit(catalog: StarCatalog, camera: PinholeCamera) -> float:
    """Magnitude limit giving about 25 catalog stars per field on average (at most 8.0); all stars of a table."""
    mags = np.sort(catalog.mag[np.isfinite(catalog.mag)])
    if catalog.name not in ("hipparcos", "gaia") or not len(mags):
        return float(np.inf)
    field_sr = camera.width_px * camera.height_px * camera.pixel_scale_rad**2
    wanted = int(STARS_PER_FIELD_TARGET * 4.0 * np.pi / field_sr)
    return float(min(mags[min(wanted, len(mags) - 1)], HIPPARCOS_MAG_CAP))


def narrow_fov_deg(camera: PinholeCamera) -> float:
    """The camera's smaller full field of view, degrees."""
    return float(min(camera.fov_x_deg, camera.fov_y_deg))


def database_for_camera(catalog: StarCatalog, camera: PinholeCamera, mag_limit: float,
                        fov_range_deg: tuple[float, float] | None = None,
                        db_dir: Path = Path("resources/starid")) -> PatternDatabase:
    """The cached (or newly built) pattern database serving ``camera`` with ``catalog`` to ``mag_limit``."""
    fov = narrow_fov_deg(camera)
    lo, hi = fov_range_deg if fov_range_deg is not None else (round(0.8 * fov, 3), round(1.25 * fov, 3))
    database = load_or_build_database(catalog, DatabaseOptions(float(lo), float(hi), float(mag_limit)), db_dir)
    database.check_fov(fov)
    return database


# ----------------------------------------------------------------------- main
_OPTION_NAMES = frozenset(f.name for f in dataclasses.fields(StarIdOptions))


@functools.lru_cache(maxsize=256)
def _replaced(base: StarIdOptions, items: tuple[tuple[str, Any], ...]) -> StarIdOptions:
    """``base`` with the fields ``items`` replaced, memoized (the options are immutable; the workflow and the
    benchmarks ask for the same ones for every image)."""
    return dataclasses.replace(base, **dict(items))
def _resolve_options(options: dict[str, Any]) -> tuple[StarIdOptions, dict[str, Any]]:
    objects = {k: options.pop(k) for k in ("database", "prior_matrix", "star_catalog") if k in options}
    base = options.pop("options", None) or StarIdOptions()
    unknown = set(options) - _OPTION_NAMES
    if unknown:
        raise InputError(f"unknown star-ID option(s) {sorted(unknown)}; known: {sorted(_OPTION_NAMES)} "
                         "and database, prior_matrix, star_catalog")
    try:
        resolved = _replaced(base, tuple(sorted(options.items()))) if options else base
    except TypeError:  # an unhashable value (a list for a tuple field): no memo
        resolved = dataclasses.replace(base, **options)
    if resolved.mode not in MODES:
        raise InputError(f"star-ID mode must be one of {MODES}, got {resolved.mode!r}")
    return resolved, objects


@dataclass(frozen=True, eq=False)
class StarMatch:
    """The identified stars of one image (one entry per star, in the fit's order) and the attitude."""

    attitude: Attitude
    detection_row: NDArray[np.int64]
    """Position of each star's detection in the caller's input (table row or array index)."""
    det_id: NDArray[np.int64]
    """The detection ids (``det_id`` column or ids given; the positions otherwise)."""
    x_px: NDArray[np.float64]
    y_px: NDArray[np.float64]
    catalog: StarCatalog
    """The catalog the stars were identified in (to the magnitude limit used)."""
    catalog_index: NDArray[np.int64]
    """Position of each star in ``catalog``."""
    directions_icrf: NDArray[np.float64]
    """(n, 3) ICRF unit vectors of the stars at the image epoch."""
    residual_arcsec: NDArray[np.float64]
    """Angle between each detection's direction and its star's with the solved attitude, arcsec."""

    def stars_table(self) -> pd.DataFrame:
        """The ``stars`` table (opnav.tables, with its dtypes) plus ``x_px, y_px``."""
        n = len(self.detection_row)
        ra, dec = unit_to_radec_deg(self.directions_icrf)
        # both text columns in one conversion to pandas' string dtype (what the DataFrame would infer)
        text = pd.array(np.concatenate([np.full(n, self.catalog.name, dtype=object),
                                        self.catalog.star_id[self.catalog_index].astype(object)]), dtype="str")
        return pd.DataFrame({
            "det_id": self.det_id, "catalog": text[:n], "star_id": text[n:],
            "ra_deg": ra.astype(float), "dec_deg": dec.astype(float),
            "mag": self.catalog.mag[self.catalog_index].astype(float), "residual_arcsec": self.residual_arcsec,
            "x_px": self.x_px, "y_px": self.y_px}, copy=False)


def identify_centroids(x_px: NDArray, y_px: NDArray, camera: PinholeCamera, sigma_px: NDArray | None = None,
                       brightness: NDArray | None = None, **options: Any) -> StarMatch:
    """Identify the stars among centroids given as arrays and solve the attitude (ICRF → camera).

    The array form of :func:`identify_stars` (same ``options``, same errors): ``x_px, y_px`` (N,)
    pixel centroids (x right, y down, origin at the upper-left corner, pixel centres at +0.5),
    ``sigma_px`` (N,) their 1-σ error per axis, ``brightness`` (N,) flux or any measure growing with
    it (without it the input order is taken as brightest first). Returns the :class:`StarMatch`.
    """
    opts, objects = _resolve_options(dict(options))
    prepared = prepare_centroids(x_px, y_px, camera, opts, sigma_px=sigma_px, brightness=brightness)
    return _identify(prepared, camera, opts, objects)


def identify_stars(detections: pd.DataFrame, camera: PinholeCamera, **options: Any) -> tuple[pd.DataFrame, Attitude]:
    """Identify the stars among ``detections`` and solve the attitude (ICRF → camera).

    ``options`` are the fields of :class:`StarIdOptions` (or ``options=StarIdOptions(...)``), plus
    ``star_catalog`` (a loaded :class:`StarCatalog`, instead of ``catalog``), ``database`` (a loaded
    :class:`PatternDatabase`) and ``prior_matrix`` (3×3 ICRF → camera, instead of ``prior_radec_roll_deg``).

    Returns the ``stars`` table (opnav.tables; extra columns ``x_px, y_px``), one row per identified
    star with RA/Dec at the image epoch and the fit residual, and the :class:`Attitude`.
    Raises :class:`InputError` for bad input (missing columns, unknown catalog or option, a
    database built for another field of view) and :class:`NoSolutionError` when no solution verifies.
    """
    opts, objects = _resolve_options(dict(options))
    match = _identify(prepare_detections(detections, camera, opts), camera, opts, objects)
    return match.stars_table(), match.attitude


def _identify(prepared: Detections, camera: PinholeCamera, opts: StarIdOptions, objects: dict[str, Any]) -> StarMatch:
    if len(prepared) < opts.min_stars:
        raise NoSolutionError(f"only {len(prepared)} usable detection(s); star identification needs at least "
                              f"{opts.min_stars}")
    catalog = objects.get("star_catalog")
    if catalog is None:
        catalog = load_catalog(opts.catalog, cache_dir=opts.catalog_dir)
    if opts.epoch_utc is None:
        log.warning("no image epoch given: star positions are taken at J2000.0")
        epoch = 2000.0
    else:
        epoch = epoch_to_jyear(opts.epoch_utc)
    mag_limit = opts.mag_limit if opts.mag_limit is not None else default_mag_limit(catalog, camera)
    if not np.isfinite(mag_limit) or catalog.faintest_mag <= mag_limit:
        verification_catalog = catalog  # keeps its KD-tree across calls
    else:
        verification_catalog = catalog.brighter_than(mag_limit)
    prior = objects.get("prior_matrix")
    if prior is None and opts.prior_radec_roll_deg is not None:
        prior = attitude_from_radec_roll(*opts.prior_radec_roll_deg)
    mode = opts.mode if opts.mode != "auto" else ("tracking" if prior is not None else "lost_in_space")
    if mode == "tracking":
        if prior is None:
            raise InputError("tracking mode needs a prior attitude (prior_radec_roll_deg or prior_matrix)")
        result = solve_tracking(prepared, camera, verification_catalog, np.asarray(prior, float), epoch, opts)
    else:
        database = objects.get("database")
        if database is None:
            database = database_for_camera(catalog, camera, mag_limit, opts.database_fov_range_deg, opts.database_dir)
        else:
            database.check_fov(narrow_fov_deg(camera))
        if database.options.mag_limit != mag_limit and opts.mag_limit is not None:
            log.info("verification to mag %.2f with a database built to %.2f", mag_limit, database.options.mag_limit)
        result = solve_lost_in_space(prepared, camera, database, verification_catalog, epoch, opts)
    fit = result.fit
    attitude = Attitude.from_matrix(fit.matrix, fit.covariance_rad2, fit.n_stars, f"{mode}+{opts.wahba_method}",
                                    result.chance_probability)
    rows = result.det_index
    return StarMatch(attitude, prepared.row[rows], prepared.det_id[rows], prepared.x_px[rows], prepared.y_px[rows],
                     verification_catalog, result.catalog_index, result.star_directions_icrf, fit.residuals_arcsec)
