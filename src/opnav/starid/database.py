"""Pattern database for lost-in-space star identification: 4-star patterns hashed by their edge ratios.

Method (after the Tetra algorithm: J. Brown & K. Stubis, "TETRA: Star
Identification with Hash Tables", AIAA/USU Small Satellite Conference 2017;
and G. Lohmann's tetra3, ESA): every set of four catalog stars whose six
pairwise angular separations are all below the *pattern span* D is a
pattern. Its six edges are sorted; the five smaller ones divided by the
largest, ``(e₁/e₆ … e₅/e₆)``, are invariant to rotation and to the plate
scale and are quantized into ``ratio_bins`` bins each. The five bins are
non-decreasing (the ratios are sorted), so the key is the rank of that
multiset in the combinatorial number system: keys are dense in
[0, C(ratio_bins + 4, 5)) (3.16 M for 50 bins), and a table of the first
pattern of every key (patterns are sorted by key) makes a lookup one direct
read per hash bin, with no search through the millions of keys. Each pattern stores
its four stars in a canonical order (by distance from the pattern's centroid)
so that a match gives the star-to-star correspondence, its exact ratios (to
test the tolerance after the coarse key) and its largest edge in radians
(the scale: the camera is calibrated, so the absolute size is a second test).

Pattern stars are a brightness-ordered, spatially even subset of the catalog
(tetra3's approach): going from bright to faint, a star is kept unless
``stars_per_region`` brighter kept stars already lie within D of it, and
stars with another catalog star closer than ``min_separation_deg`` (blends)
are left out. The brightest stars of an image are then, largely, pattern
stars whatever the local star density.

A database serves cameras whose narrow-side field of view lies in
``[fov_min_deg, fov_max_deg]``; D = ``pattern_span_frac`` × ``fov_min_deg`` so
every pattern fits in every such image at any roll. It is built on first use
and cached under ``resources/starid/`` as ``.npz`` (no pickle), keyed by the
catalog (name and source file size/time), the field-of-view range, the
magnitude limit and the build options. The search (opnav.starid.kernels) also
counts the expected number of chance hits of each lookup (from the local
density of the hash bins and the distribution of pattern sizes), which the
verification (``opnav.starid.verify``) uses for the chance of a spurious match.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import logging
import time
from dataclasses import asdict, dataclass
from itertools import combinations
from math import comb
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from opnav.catalog import StarCatalog
from opnav.errors import InputError

log = logging.getLogger(__name__)

DATABASE_FORMAT_VERSION = 3
DEFAULT_DB_DIR = Path("resources/starid")


class DatabaseMismatchError(InputError):
    """The pattern database does not suit the camera or catalog at hand."""


@dataclass(frozen=True)
class DatabaseOptions:
    """How a pattern database is built."""

    fov_min_deg: float
    """Smallest narrow-side field of view (degrees) the database serves."""
    fov_max_deg: float
    """Largest narrow-side field of view (degrees) the database serves."""
    mag_limit: float
    """Faintest catalog magnitude used for pattern and verification stars."""
    pattern_span_frac: float = 0.7
    """Largest pattern edge D as a fraction of ``fov_min_deg`` (≤ 1/√2 keeps patterns inside a square field)."""
    stars_per_region: int = 12
    """At most this many pattern stars within D of any pattern star (brightest first)."""
    min_separation_deg: float | None = None
    """Stars with a neighbour closer than this are left out of patterns; None = 0.5 % of fov_min_deg."""
    ratio_bins: int = 50
    """Quantization of each edge ratio for the hash key (bin width 1/ratio_bins ≥ twice the largest tolerance)."""
    epoch_jyear: float = 2020.0
    """Epoch of the pattern star positions (patterns are insensitive to proper motion at this level)."""
    max_neighbours: int = 24
    """At most this many (nearest) neighbours of a star enter its patterns (bounds the build)."""
    wide_span_frac: float = 0.8
    """Second, wide scale: patterns with largest edge in (D, D₂], D₂ = wide_span_frac × ``fov_max_deg``, among
    stars thinned at the scale D₂ (for sparse fields, where no four stars lie within D)."""
    wide_stars_per_region: int = 6
    """Wide-scale pattern stars: at most this many within D₂/2 of any of them (about one image's area)."""
    sparse_stars_per_region: int = 10
    """Every star with at most this many catalog stars within D₂/2 is also a wide-scale pattern star, so that in
    sparse fields (a handful of stars per image) every star takes part in patterns."""


EDGE_FROM, EDGE_TO = np.array([0, 0, 0, 1, 1, 2]), np.array([1, 2, 3, 2, 3, 3])
"""The six edges of a 4-star pattern, as pairs of positions (the compiled search uses the same order)."""
EDGE_FROM.setflags(write=False)
EDGE_TO.setflags(write=False)
LOG_EDGE_CDF_POINTS = 2049
"""Resolution of the tabulated distribution of pattern sizes used for the expected chance hits."""


@functools.lru_cache(maxsize=8)
def _rank_terms(ratio_bins: int) -> NDArray[np.int64]:
    """(5, ratio_bins) table: term i of the rank of bin b at position i is C(b + i, i + 1) (read-only)."""
    terms = np.array([[comb(b + i, i + 1) for b in range(ratio_bins)] for i in range(5)], dtype=np.int64)
    terms.setflags(write=False)
    return terms


def ratio_keys(bins: NDArray[np.int64], ratio_bins: int) -> NDArray[np.int64]:
    """Hash keys of quantized sorted ratios ``bins`` (..., 5), each non-decreasing in [0, ratio_bins).

    The key is the rank of the multiset in the combinatorial number system: with
    cᵢ = bᵢ + i strictly increasing, key = Σᵢ C(cᵢ, i + 1) (Knuth, TAOCP 4A, §7.2.1.3),
    a bijection onto [0, C(ratio_bins + 4, 5)). Callers pass non-decreasing bins only.
    """
    return _rank_terms(ratio_bins)[np.arange(5), bins].sum(axis=-1)


def key_count(ratio_bins: int) -> int:
    """Number of distinct keys, C(ratio_bins + 4, 5)."""
    return comb(ratio_bins + 4, 5)


class SearchTables(NamedTuple):
    """The arrays the compiled search (opnav.starid.kernels.search_patterns) reads."""

    key_start: NDArray[np.int64]
    """First pattern of every key, and the end: the patterns of key k are rows key_start[k]:key_start[k + 1]."""
    rank_terms: NDArray[np.int64]
    """(5, ratio_bins) key terms (:func:`ratio_keys`)."""
    log_edges: NDArray[np.float32]
    """(M,) ln of each pattern's largest edge (radians)."""
    cdf_start: float
    """First point of the uniform grid of ln(largest edge) on which ``cdf`` is tabulated."""
    cdf_step: float
    """Step of that grid."""
    cdf: NDArray[np.float64]
    """Fraction of patterns with ln(largest edge) at or below each grid point."""


@dataclass(frozen=True, eq=False)
class PatternDatabase:
    """A built pattern database (module docstring). Arrays index the pattern stars."""

    options: DatabaseOptions
    catalog_name: str
    catalog_key: str
    star_catalog_index: NDArray[np.int64]
    """Index of each pattern star in the source catalog."""
    star_vectors: NDArray[np.float64]
    """(S, 3) ICRF unit vectors of the pattern stars at ``options.epoch_jyear``."""
    patterns: NDArray[np.int32]
    """(M, 4) pattern-star indices, canonical order, sorted by ``keys``."""
    ratios: NDArray[np.float32]
    """(M, 5) sorted edge ratios e₁/e₆ … e₅/e₆."""
    largest_edge_rad: NDArray[np.float32]
    """(M,) largest edge of each pattern, radians."""
    keys: NDArray[np.int64]
    """(M,) sorted hash keys."""
    build_time_s: float

    @property
    def pattern_span_rad(self) -> float:
        """Largest edge of any pattern (the wide scale D₂), radians."""
        return float(max(np.radians(self.options.pattern_span_frac * self.options.fov_min_deg),
                         np.radians(self.options.wide_span_frac * self.options.fov_max_deg)))

    @property
    def size_bytes(self) -> int:
        """Memory held by the arrays."""
        return sum(a.nbytes for a in (self.star_catalog_index, self.star_vectors, self.patterns, self.ratios,
                                      self.largest_edge_rad, self.keys))

    def check_fov(self, narrow_fov_deg: float, source: str = "camera") -> None:
        """Raise :class:`DatabaseMismatchError` unless ``narrow_fov_deg`` is within the database's range."""
        lo, hi = self.options.fov_min_deg, self.options.fov_max_deg
        if not lo <= narrow_fov_deg <= hi:
            raise DatabaseMismatchError(
                f"{source}: the pattern database was built for fields of view {lo:g}–{hi:g}° "
                f"(narrow side), the camera has {narrow_fov_deg:.4g}°; build one for this camera")

    def check_catalog(self, catalog: StarCatalog) -> None:
        """Raise :class:`DatabaseMismatchError` unless the database was built from ``catalog``."""
        if catalog_key(catalog) != self.catalog_key:
            raise DatabaseMismatchError(
                f"the pattern database was built from catalog {self.catalog_name!r} ({self.catalog_key}), "
                f"not from {catalog.name!r} ({catalog_key(catalog)})")

    # ------------------------------------------------------------------ search
    @functools.cached_property
    def search_tables(self) -> SearchTables:
        """The key table and the distribution of pattern sizes, built on first use (a few tens of ms)."""
        counts = np.bincount(self.keys, minlength=key_count(self.options.ratio_bins))
        key_start = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=key_start[1:])
        log_edges = np.log(self.largest_edge_rad)
        if len(log_edges):
            ordered = np.sort(log_edges.astype(float))
            grid = np.linspace(ordered[0], ordered[-1], LOG_EDGE_CDF_POINTS)
            cdf = np.searchsorted(ordered, grid, side="right") / len(ordered)
            start, step = float(grid[0]), float(grid[1] - grid[0])
        else:
            cdf, start, step = np.zeros(2), 0.0, 0.0
        return SearchTables(key_start, _rank_terms(self.options.ratio_bins), log_edges, start, step, cdf)

    # ------------------------------------------------------------ persistence
    def save(self, path: Path) -> Path:
        """Write the database as ``.npz`` with its options in a JSON string (no pickle)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"format": DATABASE_FORMAT_VERSION, "options": asdict(self.options), "catalog_name": self.catalog_name,
                "catalog_key": self.catalog_key,
                "build_time_s": self.build_time_s}
        tmp = path.with_name(f"{path.name}.{os.getpid()}.part.npz")  # concurrent builders never share a file
        np.savez(tmp, meta=np.array(json.dumps(meta)), star_catalog_index=self.star_catalog_index,
                 star_vectors=self.star_vectors, patterns=self.patterns, ratios=self.ratios,
                 largest_edge_rad=self.largest_edge_rad, keys=self.keys)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: Path) -> PatternDatabase:
        """Read a database written by :meth:`save`; InputError naming the file if it is not one."""
        try:
            with np.load(Path(path), allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                if meta.get("format") != DATABASE_FORMAT_VERSION:
                    raise InputError(f"{path}: pattern database format {meta.get('format')}, "
                                     f"expected {DATABASE_FORMAT_VERSION}; rebuild it")
                return cls(DatabaseOptions(**meta["options"]), meta["catalog_name"], meta["catalog_key"],
                           data["star_catalog_index"], data["star_vectors"], data["patterns"], data["ratios"],
                           data["largest_edge_rad"], data["keys"],
                           float(meta["build_time_s"]))
        except (OSError, KeyError, ValueError) as error:
            raise InputError(f"{path}: not a readable opnav pattern database: {error}") from None


def catalog_key(catalog: StarCatalog) -> str:
    """Short identity of a catalog: name, size and a digest of its ids and positions."""
    digest = hashlib.sha256()
    digest.update(catalog.name.encode())
    digest.update(np.ascontiguousarray(catalog.ra_deg).tobytes())
    digest.update(np.ascontiguousarray(catalog.dec_deg).tobytes())
    return f"{catalog.name}-{len(catalog)}-{digest.hexdigest()[:12]}"


def pattern_geometry(vectors: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
    """Canonical order, sorted edge ratios and largest edge of 4-star patterns.

    ``vectors`` (M, 4, 3) unit vectors (any frame). Returns ``order`` (M, 4)
    (positions sorted by distance from the pattern centroid), ``ratios`` (M, 5)
    and ``largest`` (M,) in radians. Angles use 2·asin(chord/2), accurate for small separations.
    """
    chords = np.linalg.norm(vectors[:, EDGE_FROM] - vectors[:, EDGE_TO], axis=-1)
    edges = 2.0 * np.arcsin(np.clip(chords / 2.0, 0.0, 1.0))
    edges.sort(axis=1)
    largest = edges[:, 5]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = edges[:, :5] / largest[:, None]
    centroid = vectors.mean(axis=1, keepdims=True)
    order = np.argsort(np.linalg.norm(vectors - centroid, axis=-1), axis=1, kind="stable")
    return order, ratios, largest


def _blended(directions: NDArray, min_separation_rad: float) -> NDArray[np.int64]:
    pairs = cKDTree(directions).query_pairs(2.0 * np.sin(min_separation_rad / 2.0), output_type="ndarray")
    return np.unique(pairs.ravel())


def select_pattern_stars(directions: NDArray[np.float64], mags: NDArray[np.float64], span_rad: float,
                         stars_per_region: int, min_separation_rad: float) -> NDArray[np.int64]:
    """Indices of the pattern stars: brightest first, at most ``stars_per_region`` within ``span_rad``, no blends."""
    order = np.argsort(np.where(np.isfinite(mags), mags, np.inf), kind="stable")
    tree = cKDTree(directions)
    close_pairs = tree.query_pairs(2.0 * np.sin(min_separation_rad / 2.0), output_type="ndarray")
    blended = np.zeros(len(directions), dtype=bool)
    blended[close_pairs.ravel()] = True
    neighbours = tree.query_ball_point(directions, 2.0 * np.sin(span_rad / 2.0))
    count = np.zeros(len(directions), dtype=np.int32)
    kept = []
    for i in order:
        if blended[i] or count[i] >= stars_per_region:
            continue
        kept.append(i)
        count[neighbours[i]] += 1
    return np.asarray(kept, dtype=np.int64)


def _triples(k: int, cache: dict[int, NDArray]) -> NDArray:
    if k not in cache:
        cache[k] = np.array(list(combinations(range(k), 3)), dtype=np.int32).reshape(-1, 3)
    return cache[k]


def _patterns_within(vectors: NDArray, span: float, max_neighbours: int, above: float = 0.0) -> NDArray[np.int64]:
    """All 4-subsets of ``vectors`` with every edge ≤ ``span`` and the largest > ``above`` (radians), (M, 4)."""
    tree = cKDTree(vectors)
    neighbour_lists = tree.query_ball_point(vectors, 2.0 * np.sin(span / 2.0))
    cos_span, cos_above = np.cos(span), np.cos(above)
    cache: dict[int, NDArray] = {}
    found = [np.zeros((0, 4), dtype=np.int64)]
    for s, neighbours in enumerate(neighbour_lists):
        nb = np.asarray([j for j in neighbours if j > s], dtype=np.int64)
        if len(nb) < 3:
            continue
        if len(nb) > max_neighbours:
            nb = nb[np.argsort(vectors[nb] @ vectors[s])[::-1][:max_neighbours]]
        dots = vectors[nb] @ vectors[nb].T
        to_s = vectors[nb] @ vectors[s]
        t = _triples(len(nb), cache)
        d01, d02, d12 = dots[t[:, 0], t[:, 1]], dots[t[:, 0], t[:, 2]], dots[t[:, 1], t[:, 2]]
        ok = (d01 >= cos_span) & (d02 >= cos_span) & (d12 >= cos_span)
        if above > 0.0:
            smallest_cos = np.minimum.reduce([d01, d02, d12, to_s[t[:, 0]], to_s[t[:, 1]], to_s[t[:, 2]]])
            ok &= smallest_cos < cos_above
        t = nb[t[ok]]
        found.append(np.column_stack([np.full(len(t), s), t]))
    return np.concatenate(found)


def build_database(catalog: StarCatalog, options: DatabaseOptions) -> PatternDatabase:
    """Build the pattern database for ``catalog`` (module docstring); seconds to a minute for a full sky."""
    if not 0.0 < options.fov_min_deg <= options.fov_max_deg < 90.0:
        raise InputError(f"pattern database field-of-view range {options.fov_min_deg}–{options.fov_max_deg}° is invalid")
    started = time.perf_counter()
    span = float(np.radians(options.pattern_span_frac * options.fov_min_deg))
    wide_span = max(span, float(np.radians(options.wide_span_frac * options.fov_max_deg)))
    min_sep = np.radians(options.min_separation_deg if options.min_separation_deg is not None
                         else 0.005 * options.fov_min_deg)
    usable = np.flatnonzero(catalog.mag <= options.mag_limit)
    directions = catalog.subset(usable).directions_icrf(options.epoch_jyear)
    compact = select_pattern_stars(directions, catalog.mag[usable], span, options.stars_per_region, min_sep)
    wide = select_pattern_stars(directions, catalog.mag[usable], wide_span / 2.0, options.wide_stars_per_region,
                                min_sep)
    local_count = cKDTree(directions).query_ball_point(directions, 2.0 * np.sin(wide_span / 4.0), return_length=True)
    sparse = np.flatnonzero(local_count <= options.sparse_stars_per_region + 1)  # +1: the star itself
    wide = np.union1d(wide, np.setdiff1d(sparse, _blended(directions, min_sep)))
    chosen = np.union1d(compact, wide)
    star_vectors = directions[chosen]
    position = np.searchsorted(chosen, compact), np.searchsorted(chosen, wide)
    patterns = np.concatenate([
        position[0][_patterns_within(star_vectors[position[0]], span, options.max_neighbours)],
        position[1][_patterns_within(star_vectors[position[1]], wide_span, options.max_neighbours, above=span)],
    ])
    order, ratios, largest = pattern_geometry(star_vectors[patterns])
    patterns = np.take_along_axis(patterns, order, axis=1).astype(np.int32)
    nb = options.ratio_bins
    keys = ratio_keys(np.clip(np.floor(ratios * nb), 0, nb - 1).astype(np.int64), nb)
    sort = np.argsort(keys, kind="stable")
    database = PatternDatabase(options, catalog.name, catalog_key(catalog), usable[chosen], star_vectors,
                               patterns[sort], ratios[sort].astype(np.float32), largest[sort].astype(np.float32),
                               keys[sort], time.perf_counter() - started)
    log.info("pattern database: %d stars, %d patterns, %.1f MB, %.1f s", len(star_vectors), len(patterns),
             database.size_bytes / 1e6, database.build_time_s)
    return database


def database_path(catalog: StarCatalog, options: DatabaseOptions, db_dir: Path = DEFAULT_DB_DIR) -> Path:
    """Cache file of the database for this catalog and these options."""
    digest = hashlib.sha256(json.dumps([catalog_key(catalog), asdict(options), DATABASE_FORMAT_VERSION],
                                       sort_keys=True).encode()).hexdigest()[:10]
    return Path(db_dir) / (f"{catalog.name.replace('/', '_')}-fov{options.fov_min_deg:g}-{options.fov_max_deg:g}"
                           f"-mag{options.mag_limit:g}-{digest}.npz")


def load_or_build_database(catalog: StarCatalog, options: DatabaseOptions,
                           db_dir: Path = DEFAULT_DB_DIR) -> PatternDatabase:
    """The cached database for ``catalog`` and ``options``, building and saving it on first use."""
    path = database_path(catalog, options, db_dir)
    if path.exists():
        database = PatternDatabase.load(path)
        database.check_catalog(catalog)
        return database
    log.info("building pattern database %s", path)
    database = build_database(catalog, options)
    try:
        database.save(path)
    except OSError as error:
        log.warning("cannot cache pattern database at %s (%s)", path, error)
    return database
