"""What every frame of a set shares, loaded once: catalogs, their magnitude cuts, pattern databases.

``identify_stars`` and ``identify_centroids`` are fast by default because the
immutable data they load is memoized here (``functools.lru_cache``, documented
per function): the parsed catalog per (name or file and its size/mtime, cache
directory), its cut to a magnitude limit per (catalog object, limit) — with
the KD-tree the cut builds on first use —, the default magnitude limit per
(catalog, camera), and the memory-mapped pattern databases
(opnav.starid.cache). A long-lived process holds at most a handful of each.

A caller that loads things itself (a warm chain) passes them in instead:
:func:`load_resources` returns the catalog and databases a camera needs, to be
given as ``star_catalog=`` and ``database=`` to every call of the job.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from opnav.camera import PinholeCamera
from opnav.catalog import StarCatalog, load_catalog
from opnav.starid.cache import (SURVEY_CATALOGS, database_options, load_or_build_database, sorted_mags,
                                standard_ranges)
from opnav.starid.database import DatabaseMismatchError, PatternDatabase, ProgressCallback
from opnav.starid.options import StarIdOptions

STARS_PER_FIELD_RANGE = (25, 60)
"""Default verification depth: the catalog holds, per field on average, as many stars as the frame has usable
detections, within this range (:func:`default_mag_limit`)."""
HIPPARCOS_MAG_CAP = 8.0
"""Default magnitude limits never go fainter than this (Hipparcos is complete to about V = 7.3–9)."""


def cached_catalog(spec: str | Path, cache_dir: Path) -> StarCatalog:
    """``opnav.catalog.load_catalog(spec, cache_dir)``, memoized per (spec, cache directory, and for a file its
    size and modification time)."""
    name = str(spec).strip()
    stamp: tuple[int, int] = (0, 0)
    if name.lower() not in SURVEY_CATALOGS:
        path = Path(name)
        if path.is_file():
            stat = path.stat()
            stamp = (stat.st_size, stat.st_mtime_ns)
    return _catalog(name, str(Path(cache_dir)), stamp)


@functools.lru_cache(maxsize=8)
def _catalog(spec: str, cache_dir: str, stamp: tuple[int, int]) -> StarCatalog:
    return load_catalog(spec, cache_dir=Path(cache_dir))


@functools.lru_cache(maxsize=32)
def catalog_to(catalog: StarCatalog, mag_limit: float) -> StarCatalog:
    """``catalog`` cut to ``mag_limit`` (the catalog itself when nothing is fainter), memoized per catalog object
    and limit, so its KD-tree is built once."""
    if not np.isfinite(mag_limit) or catalog.faintest_mag <= mag_limit:
        return catalog
    return catalog.brighter_than(mag_limit)


SKY_BAND_WIDTH_RAD = float(np.radians(1.0))
"""Declination width of a band of :class:`SkyIndex`, radians: a star-camera cone of a few degrees touches a few
bands, each searched by right ascension."""


class SkyIndex(NamedTuple):
    """A catalog's stars in declination bands of ``band_width_rad`` from −90°, each sorted by right ascension
    (reference-epoch positions; opnav.starid.frame_kernels.band_cone reads it)."""

    band_start: np.ndarray
    """(n_bands + 1,) first entry of each band in ``ra_rad``/``star``."""
    ra_rad: np.ndarray
    """Right ascension of each entry, [0, 2π), ascending within a band."""
    star: np.ndarray
    """Catalog position of each entry."""
    band_width_rad: float


@functools.lru_cache(maxsize=32)
def sky_index(catalog: StarCatalog) -> SkyIndex:
    """The :class:`SkyIndex` of ``catalog``, memoized per catalog object (a catalog is immutable)."""
    ra = np.radians(np.asarray(catalog.ra_deg, float)) % (2.0 * np.pi)
    dec = np.radians(np.asarray(catalog.dec_deg, float))
    n_bands = int(np.ceil(np.pi / SKY_BAND_WIDTH_RAD))
    band = np.clip(np.floor((dec + 0.5 * np.pi) / SKY_BAND_WIDTH_RAD).astype(np.int64), 0, n_bands - 1)
    order = np.lexsort((ra, band))
    start = np.searchsorted(band[order], np.arange(n_bands + 1)).astype(np.int64)
    arrays = (start, np.ascontiguousarray(ra[order]), order.astype(np.int64))
    for array in arrays:
        array.setflags(write=False)
    return SkyIndex(*arrays, SKY_BAND_WIDTH_RAD)


NO_BLENDS = np.zeros(0, dtype=np.bool_)
"""The ``blended`` flags that mean "no blend test" (opnav.starid.camera_fit.verify_model); read-only like the
memoized flags, so that the compiled loop has one signature for both."""
NO_BLENDS.setflags(write=False)


def blended_stars(catalog: StarCatalog, neighbours: StarCatalog, camera: PinholeCamera,
                  options: StarIdOptions) -> np.ndarray:
    """For each star of ``catalog`` (the verification catalog), True when a star of ``neighbours`` (the catalog it
    was cut from, to its full depth) lies within ``options.blend_radius_px`` of it (pixels at ``camera``'s nominal
    plate scale, reference-epoch positions) and can pull its centroid by more than ``options.blend_pull_px``:
    separation × F_n / (F + F_n), fluxes from the catalog magnitudes (a neighbour without one counts as equal).
    :data:`NO_BLENDS` when the test is off. Memoized per (catalogs, plate scale, radius, pull)."""
    if not options.blend_radius_px > 0:
        return NO_BLENDS
    return _blended(catalog, neighbours, float(camera.pixel_scale_rad), float(options.blend_radius_px),
                    float(options.blend_pull_px))


@functools.lru_cache(maxsize=8)
def _unit_tree(catalog: StarCatalog) -> tuple[np.ndarray, cKDTree]:
    """Reference-epoch ICRF unit vectors of ``catalog``'s stars and their KD-tree (memoized per catalog object:
    catalogs are immutable)."""
    from opnav.frames import radec_deg_to_unit
    units = radec_deg_to_unit(catalog.ra_deg, catalog.dec_deg)
    units.setflags(write=False)
    return units, cKDTree(units)


@functools.lru_cache(maxsize=32)
def _blended(catalog: StarCatalog, neighbours: StarCatalog, pixel_rad: float, radius_px: float,
             pull_px: float) -> np.ndarray:
    flags = np.zeros(len(catalog), dtype=np.bool_)
    if len(catalog) and len(neighbours):
        units, tree = _unit_tree(catalog)
        other, other_tree = _unit_tree(neighbours)
        chord = 2.0 * np.sin(0.5 * radius_px * pixel_rad)
        mags, other_mags = np.asarray(catalog.mag, float), np.asarray(neighbours.mag, float)
        # every (star, neighbour) pair within the chord at once (one tree query, no loop over the stars)
        pairs = tree.sparse_distance_matrix(other_tree, chord, output_type="ndarray")
        star, near = pairs["i"], pairs["j"]
        separation = np.arccos(np.clip(np.einsum("ij,ij->i", other[near], units[star]), -1.0, 1.0)) / pixel_rad
        ratio = np.where(np.isfinite(other_mags[near]) & np.isfinite(mags[star]),
                         10.0 ** (-0.4 * (other_mags[near] - mags[star])), 1.0)
        pull = separation * ratio / (1.0 + ratio)
        flags[star[(separation > 1e-3) & (pull > pull_px)]] = True  # the star itself: separation 0
    flags.setflags(write=False)
    return flags


def narrow_fov_deg(camera: PinholeCamera) -> float:
    """The camera's smaller full field of view, degrees."""
    return float(min(camera.fov_x_deg, camera.fov_y_deg))


def default_mag_limit(catalog: StarCatalog, camera: PinholeCamera, n_detections: int = 25) -> float:
    """The verification depth when none is given: the magnitude at which ``catalog`` holds, on average, as many
    stars per field of ``camera`` as there are usable detections (``n_detections``, within
    STARS_PER_FIELD_RANGE, in steps of 5), at most 8.0; every star of a table catalog. A depth chosen by counts
    only: no magnitude calibration of the camera is assumed. Memoized per (catalog, camera, count)."""
    lo, hi = STARS_PER_FIELD_RANGE
    return _default_mag(catalog, camera, int(min(max(5 * round(n_detections / 5), lo), hi)))


@functools.lru_cache(maxsize=64)
def _default_mag(catalog: StarCatalog, camera: PinholeCamera, stars_per_field: int) -> float:
    mags = sorted_mags(catalog)
    if catalog.name not in SURVEY_CATALOGS or not len(mags):  # a table (Tycho-2 cones too): every star
        return float(np.inf)
    field_sr = camera.width_px * camera.height_px * camera.pixel_scale_rad**2
    wanted = int(stars_per_field * 4.0 * np.pi / field_sr)
    return float(min(mags[min(wanted, len(mags) - 1)], HIPPARCOS_MAG_CAP))


def window_fields_deg(camera: PinholeCamera, window: tuple[float, float]) -> tuple[float, float]:
    """Narrow-side fields of view (degrees, smallest first) of the plate-scale window."""
    from opnav.starid.lost_in_space import narrow_fov_at
    return narrow_fov_at(camera, window[1]), narrow_fov_at(camera, window[0])


def databases_for(catalog: StarCatalog, camera: PinholeCamera, options: StarIdOptions, mag_limit: float | None,
                  progress: ProgressCallback | None = None) -> list[PatternDatabase]:
    """The pattern databases serving ``camera``'s window of fields (opnav.starid.cache), loaded or built;
    memoized per (catalog, camera, options, limit): after the first call of a job no file is touched (a database
    pruned meanwhile stays mapped until the process ends).

    ``options.database_fov_range_deg`` names the range; else the standard ranges the window touches.
    ``mag_limit``: the pattern-star depth (``database_mag_limit`` overrides it; None: the range's default);
    ``progress`` follows a build (opnav.starid.database.build_database).
    """
    try:
        return list(_databases_for(catalog, camera, options, mag_limit, progress))
    except TypeError:  # an unhashable option value
        return list(_databases_for.__wrapped__(catalog, camera, options, mag_limit, progress))


@functools.lru_cache(maxsize=32)
def _databases_for(catalog: StarCatalog, camera: PinholeCamera, options: StarIdOptions, mag_limit: float | None,
                   progress: ProgressCallback | None) -> tuple[PatternDatabase, ...]:
    from opnav.starid.verify import camera_prior
    lo, hi = window_fields_deg(camera, camera_prior(camera, options).scale_window)
    depth = options.database_mag_limit if options.database_mag_limit is not None else mag_limit
    if options.database_fov_range_deg is not None:
        ranges = [tuple(float(v) for v in options.database_fov_range_deg)]
        if not (ranges[0][0] * (1 - 1e-9) <= lo and hi <= ranges[0][1] * (1 + 1e-9)):
            raise DatabaseMismatchError(
                f"camera: database_fov_range_deg {ranges[0][0]:g}–{ranges[0][1]:g}° (narrow side) does not cover "
                f"the camera's {lo:.4g}–{hi:.4g}°")
    else:
        ranges = standard_ranges(lo, hi)
    return tuple(load_or_build_database(catalog, database_options(catalog, r, depth), options.database_dir, progress)
                 for r in ranges)


def check_databases(databases: list[PatternDatabase], camera: PinholeCamera, options: StarIdOptions) -> None:
    """:class:`DatabaseMismatchError` unless the given databases together cover the camera's window of fields
    (a success is memoized per (databases, camera, options))."""
    try:
        _checked(tuple(databases), camera, options)
    except TypeError:  # an unhashable option value
        _checked.__wrapped__(tuple(databases), camera, options)


@functools.lru_cache(maxsize=64)
def _checked(databases: tuple[PatternDatabase, ...], camera: PinholeCamera, options: StarIdOptions) -> None:
    from opnav.starid.verify import camera_prior
    lo, hi = window_fields_deg(camera, camera_prior(camera, options).scale_window)
    for fov in (lo, hi):
        if not any(db.serves(fov) for db in databases):
            ranges = ", ".join(f"{a:g}–{b:g}°" for a, b in (db.fov_range_deg for db in databases))
            raise DatabaseMismatchError(
                f"camera: the pattern database was built for fields of view {ranges} (narrow side), the camera "
                f"has {fov:.4g}°; build one for this camera (opnav starid-db build)")


class StarIdResources(NamedTuple):
    """What a job passes to every star-ID call of one camera: ``star_catalog=`` and ``database=``."""

    star_catalog: StarCatalog
    database: list[PatternDatabase]


def load_resources(camera: PinholeCamera, **options) -> StarIdResources:
    """Load (or build) the catalog and pattern databases that ``identify_stars(..., camera, **options)`` uses,
    once, for a job that runs many frames of one camera: pass ``**resources._asdict()`` to each call."""
    from opnav.starid import resolve_options
    opts, objects = resolve_options(dict(options))
    catalog = objects.get("star_catalog") or cached_catalog(opts.catalog, opts.catalog_dir)
    return StarIdResources(catalog, databases_for(catalog, camera, opts, opts.mag_limit))
