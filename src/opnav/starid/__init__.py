"""Star identification and attitude: lost-in-space (pattern hash) and tracking (prior) modes.

:func:`identify_stars` is the top-level call (DESIGN.md): detections (the
``detections`` table: pixel centroids, x right, y down, origin at the upper-left
corner, pixel centres at +0.5) and a camera model in, a ``stars`` table and an
:class:`Attitude` (ICRF → camera, with the camera refitted from the stars:
field of view, radial distortion, optionally the principal point, each with
its σ) out. It never returns a guess: a solution is accepted only when the
chance that the matched stars line up by accident is below a stated threshold
(opnav.starid.verify); otherwise it raises :class:`opnav.errors.NoSolutionError`.

:func:`identify_centroids` is the same solve for centroids given as arrays.

Fast by default: catalogs, their magnitude cuts and the memory-mapped pattern
databases are loaded once per process (opnav.starid.resources); a job may load
them itself (:func:`load_resources`) and pass ``star_catalog=``/``database=``.

Modules: ``database`` (multi-scale 4-star pattern hash, Tetra-style, and its
file), ``cache`` (which database serves a camera; building, listing, pruning),
``lost_in_space``, ``tracking``, ``verify`` (matching through the refitted
camera, chance probability), ``camera_fit`` and ``kernels`` (compiled loops),
``inputs``, ``resources``, ``solution`` (:class:`Attitude` and its table),
``wcs`` (the TAN-SIP WCS of a solved frame), ``prior`` (a-priori attitudes from
a WCS or a quaternion), ``options`` (:class:`StarIdOptions`), ``warmup``
(compiling the loops once, with a message).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from opnav.attitude import attitude_from_radec_roll
from opnav.camera import PinholeCamera
from opnav.catalog import StarCatalog, epoch_to_jyear
from opnav.errors import InputError, NoSolutionError
from opnav.frames import unit_to_radec_deg
from opnav.starid.database import DatabaseMismatchError, PatternDatabase
from opnav.starid.inputs import prepare_centroids, prepare_detections
from opnav.starid.lost_in_space import solve_lost_in_space
from opnav.starid.options import DISTORTION_FITS, MODES, StarIdOptions
from opnav.starid.resources import (StarIdResources, blended_stars, cached_catalog, catalog_to, check_databases,
                                    databases_for, default_mag_limit, load_resources, narrow_fov_deg)
from opnav.starid.solution import (Attitude, attitude_from_table, attitude_table, no_solution_attitude_table)
from opnav.starid.tracking import solve_tracking
from opnav.starid.verify import CameraPrior, CameraSolution, Detections, camera_prior

log = logging.getLogger(__name__)

__all__ = ["Attitude", "CameraSolution", "StarIdOptions", "StarMatch", "StarIdResources", "identify_stars",
           "identify_centroids", "prepare_centroids", "prepare_detections", "attitude_table", "database_for_camera",
           "no_solution_attitude_table", "attitude_from_table", "load_resources", "default_mag_limit",
           "narrow_fov_deg", "resolve_options", "DatabaseMismatchError", "PatternDatabase"]

_OPTION_NAMES = frozenset(f.name for f in dataclasses.fields(StarIdOptions))
_OBJECTS = ("database", "prior_matrix", "star_catalog")
_DEFAULT_OPTIONS = StarIdOptions()
"""The defaults (immutable; made once, not per call)."""


@functools.lru_cache(maxsize=256)
def _replaced(base: StarIdOptions, items: tuple[tuple[str, Any], ...]) -> StarIdOptions:
    """``base`` with the fields ``items`` replaced, memoized (the options are immutable; the workflow and the
    benchmarks ask for the same ones for every image)."""
    return dataclasses.replace(base, **dict(items))


def resolve_options(options: dict[str, Any]) -> tuple[StarIdOptions, dict[str, Any]]:
    """The :class:`StarIdOptions` of keyword ``options`` (fields, or ``options=StarIdOptions(...)`` with fields
    replacing its values) and the loaded objects among them (``database``, ``prior_matrix``, ``star_catalog``)."""
    objects = {k: options.pop(k) for k in _OBJECTS if k in options}
    base = options.pop("options", None) or _DEFAULT_OPTIONS
    unknown = set(options) - _OPTION_NAMES
    if unknown:
        raise InputError(f"unknown star-ID option(s) {sorted(unknown)}; known: {sorted(_OPTION_NAMES)} "
                         "and database, prior_matrix, star_catalog")
    for key in ("fov_search_deg", "database_fov_range_deg", "prior_radec_roll_deg"):
        if isinstance(options.get(key), list):
            options[key] = tuple(options[key])
    try:
        resolved = _replaced(base, tuple(sorted(options.items()))) if options else base
    except TypeError:  # an unhashable value: no memo
        resolved = dataclasses.replace(base, **options)
    if resolved.mode not in MODES:
        raise InputError(f"star-ID mode must be one of {MODES}, got {resolved.mode!r}")
    if resolved.fit_distortion not in DISTORTION_FITS:
        raise InputError(f"fit_distortion must be one of {DISTORTION_FITS}, got {resolved.fit_distortion!r}")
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
    """Angle between each detection's direction (through the refitted camera) and its star's with the solved
    attitude, arcsec."""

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
                       brightness: NDArray | None = None, extended: NDArray | None = None,
                       **options: Any) -> StarMatch:
    """Identify the stars among centroids given as arrays and solve the attitude (ICRF → camera).

    The array form of :func:`identify_stars` (same ``options``, same errors): ``x_px, y_px`` (N,)
    pixel centroids (x right, y down, origin at the upper-left corner, pixel centres at +0.5),
    ``sigma_px`` (N,) their 1-σ error per axis, ``brightness`` (N,) flux or any measure growing with
    it (without it the input order is taken as brightest first), ``extended`` (N,) True for objects flagged
    ``extended`` (resolved disks, blooming stars: patterns take them last, as :func:`identify_stars` does with a
    detections table's ``extended`` column). Returns the :class:`StarMatch`.
    """
    opts, objects = resolve_options(dict(options))
    prepared = prepare_centroids(x_px, y_px, camera, opts, sigma_px=sigma_px, brightness=brightness,
                                 extended=extended)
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
    opts, objects = resolve_options(dict(options))
    match = _identify(prepare_detections(detections, camera, opts), camera, opts, objects)
    return match.stars_table(), match.attitude


def database_for_camera(catalog: StarCatalog, camera: PinholeCamera, mag_limit: float | None = None,
                        fov_range_deg: tuple[float, float] | None = None,
                        db_dir: Path = StarIdOptions.database_dir, **options: Any) -> list[PatternDatabase]:
    """The cached (or newly built) pattern databases serving ``camera`` with ``catalog``: the standard ranges its
    window of fields touches (opnav.starid.cache), or ``fov_range_deg`` (narrow side, degrees); the pattern stars
    to ``mag_limit`` (None: the range's default, so every camera of a range shares the file). ``options``: other
    :class:`StarIdOptions` fields (``fov_tolerance_frac``, ``fov_search_deg``, …). Pass the result as
    ``database=`` to :func:`identify_stars` (a list is accepted)."""
    opts = StarIdOptions(database_fov_range_deg=None if fov_range_deg is None else tuple(fov_range_deg),
                         database_dir=Path(db_dir), **options)
    return databases_for(catalog, camera, opts, mag_limit)


def _databases(objects: dict[str, Any], catalog: StarCatalog, camera: PinholeCamera,
               opts: StarIdOptions) -> list[PatternDatabase]:
    given = objects.get("database")
    if given is None:
        return databases_for(catalog, camera, opts, opts.mag_limit)
    databases = [given] if isinstance(given, PatternDatabase) else list(given)
    check_databases(databases, camera, opts)
    return databases


def verification_depth(catalog: StarCatalog, camera: PinholeCamera, prior: CameraPrior, n_detections: int) -> float:
    """The catalog depth verification matches against when no ``mag_limit`` is given: :func:`default_mag_limit`
    for the *narrowest* field the plate-scale window allows (``prior.scale_window``), so that a field of view
    searched over 3–30° still finds, on a 5° frame, as many catalog stars as detections (the nominal camera's
    field would leave it a ninth as many, too few for any chance-match probability to verify), at most
    HIPPARCOS_MAG_CAP. A known field of view (the window ±1 %) gives its own depth."""
    return _verification_depth(catalog, camera, float(prior.scale_window[1]), int(n_detections))


@functools.lru_cache(maxsize=256)
def _verification_depth(catalog: StarCatalog, camera: PinholeCamera, scale: float, n_detections: int) -> float:
    """:func:`verification_depth` for the camera's focal lengths × ``scale``; memoized (every solve of a stream
    asks it again; catalogs and cameras are immutable)."""
    narrowest = dataclasses.replace(camera, focal_x_px=camera.focal_x_px * scale,
                                    focal_y_px=camera.focal_y_px * scale)
    return default_mag_limit(catalog, narrowest, n_detections)


def mirrors_itself(camera: PinholeCamera) -> bool:
    """True when ``camera`` seen mirrored left–right (x → W − x) is the same camera: principal point at the image
    centre's column and no tangential distortion, so that the mirrored frame's directions are the frame's with
    v → −v."""
    d = camera.distortion
    return abs(camera.center_x_px - 0.5 * camera.width_px) < 1e-9 and d.p1 == 0.0 and d.p2 == 0.0


def _solve_mirrored(prepared: Detections, camera: PinholeCamera, databases, catalog: StarCatalog, epoch: float,
                    opts: StarIdOptions, refit: CameraPrior, method: str, blended, error: NoSolutionError):
    """The lost-in-space search on the frame mirrored left–right (StarIdOptions.mirrored_search), accepted below
    half the threshold; re-raises ``error`` (the unmirrored search's) when it is off, impossible or fails."""
    if not opts.mirrored_search or not mirrors_itself(camera):
        raise error
    mirror = dataclasses.replace(prepared, x_px=camera.width_px - prepared.x_px,
                                 vectors_uvw=prepared.vectors_uvw * np.array([1.0, -1.0, 1.0]))
    stricter = dataclasses.replace(opts, max_chance_probability=0.5 * opts.max_chance_probability)
    try:
        result = solve_lost_in_space(mirror, camera, databases, catalog, epoch, stricter, refit, method, blended)
    except NoSolutionError:
        raise error from None
    log.warning("the frame matches the sky only mirrored left-right (%d stars, chance probability %.2g): the "
                "camera model has the wrong handedness for it (a mirror, or a flipped readout or file); the "
                "attitude returned is the mirrored frame's", result.fit.n_stars, result.chance_probability)
    return result


def _identify(prepared: Detections, camera: PinholeCamera, opts: StarIdOptions, objects: dict[str, Any]) -> StarMatch:
    from opnav.starid.warmup import ensure_compiled
    ensure_compiled()
    if len(prepared) < opts.min_stars:
        raise NoSolutionError(f"only {len(prepared)} usable detection(s); star identification needs at least "
                              f"{opts.min_stars}")
    catalog = objects.get("star_catalog")
    if catalog is None:
        catalog = cached_catalog(opts.catalog, opts.catalog_dir)
    if opts.epoch_utc is None:
        log.warning("no image epoch given: star positions are taken at J2000.0")
        epoch = 2000.0
    else:
        epoch = epoch_to_jyear(opts.epoch_utc)
    refit = camera_prior(camera, opts)
    mag_limit = opts.mag_limit if opts.mag_limit is not None else verification_depth(catalog, camera, refit,
                                                                                     len(prepared))
    verification_catalog = catalog_to(catalog, float(mag_limit))
    prior = objects.get("prior_matrix")
    if prior is None and opts.prior_radec_roll_deg is not None:
        prior = attitude_from_radec_roll(*opts.prior_radec_roll_deg)
    mode = opts.mode if opts.mode != "auto" else ("tracking" if prior is not None else "lost_in_space")
    mirrored = False
    method = f"{mode}+{opts.wahba_method}"
    blended = blended_stars(verification_catalog, catalog, camera, opts)  # they leave the fit (verify_model)
    if mode == "tracking":
        if prior is None:
            raise InputError("tracking mode needs a prior attitude (prior_radec_roll_deg or prior_matrix)")
        result = solve_tracking(prepared, camera, verification_catalog, np.asarray(prior, float), epoch, opts,
                                refit, method, blended)
    else:
        databases = _databases(objects, catalog, camera, opts)
        try:
            result = solve_lost_in_space(prepared, camera, databases, verification_catalog, epoch, opts, refit,
                                         method, blended)
        except NoSolutionError as error:
            result = _solve_mirrored(prepared, camera, databases, verification_catalog, epoch, opts, refit, method,
                                     blended, error)
            mirrored = True
    fit = result.fit
    attitude = Attitude.from_matrix(fit.matrix, fit.covariance_rad2, fit.n_stars, method, result.chance_probability,
                                    result.camera, mirrored)
    rows = result.det_index
    return StarMatch(attitude, prepared.row[rows], prepared.det_id[rows], prepared.x_px[rows], prepared.y_px[rows],
                     verification_catalog, result.catalog_index, result.star_directions_icrf, fit.residuals_arcsec)
