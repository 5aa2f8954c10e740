"""Pattern database for lost-in-space star identification: 4-star patterns hashed by their edge ratios.

Method (after the Tetra algorithm: J. Brown & K. Stubis, "TETRA: Star
Identification with Hash Tables", AIAA/USU Small Satellite Conference 2017;
and G. Lohmann's tetra3, ESA, whose databases serve a range of fields of
view): every set of four pattern stars whose six pairwise angular separations
are all below a *pattern span* D is a pattern. Its six edges are sorted; the
five smaller ones divided by the largest, ``(e₁/e₆ … e₅/e₆)``, do not depend
on the rotation or on the plate scale, so one database serves every focal
length of its range. They are quantized into ``ratio_bins`` bins each; the
five bins are non-decreasing, so the key is the rank of that multiset in the
combinatorial number system (dense in [0, C(ratio_bins + 4, 5)), 3.16 M keys
for 50 bins), and a table of the first pattern of every key (patterns are
sorted by key) makes a lookup one direct read per hash bin. Each pattern stores
its four stars in a canonical order (by distance from the pattern's centroid),
so that a match gives the star-to-star correspondence, its ratios (to test the
tolerance after the coarse key) and the logarithm of its largest edge (the
size: a camera whose focal length is known within a tolerance tests it; one
with an unknown focal length searches a window of it, opnav.starid.lost_in_space).

**Several scales.** A database serves cameras whose narrow-side field of view
lies in [``fov_min_deg``, ``fov_max_deg``]. Patterns are made at the scales
F₀ = fov_min_deg, F₁ = ρF₀, …, F_J = fov_max_deg (ρ ≤ ``max_scale_ratio``,
equal steps in log F). At scale F the pattern stars are a brightness-ordered,
spatially even subset of the catalog (tetra3's approach): going from bright to
faint, a star is kept unless ``stars_per_region`` brighter kept stars already
lie within D = ``pattern_span_frac`` × F of it, and stars with a neighbour
closer than ``min_separation_frac`` × F (blends) are left out; the patterns of
that scale are the 4-subsets of those stars with every edge ≤ D. An image of
narrow field F' ∈ [F_j, F_{j+1}] then holds about ``stars_per_region`` pattern
stars of scale j among its brightest stars, whatever the local star density
(the smaller scales' stars are denser, the larger ones' brighter).

**File.** One file per database, written once and memory-mapped on load
(:meth:`PatternDatabase.load`): an 8-byte magic, a JSON header (format,
options, catalog identity, build time, the array table, the data size and its
CRC-32) and the arrays, 64-byte aligned, read-only. A truncated or corrupt file
(wrong magic or format, size, or checksum) raises
:class:`CorruptDatabaseError`; the cache (opnav.starid.cache) removes and
rebuilds it with a WARNING.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import os
import time
import zlib
from collections.abc import Callable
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

DATABASE_FORMAT_VERSION = 4
MAGIC = b"OPNAVPDB"
ALIGN = 64
RATIO_SCALE = 65535.0
"""Ratios are stored as uint16 fixed point, ratio = q / RATIO_SCALE (resolution 1.5e-5)."""
LOG_EDGE_CDF_POINTS = 2049
"""Resolution of the tabulated distribution of pattern sizes used for the expected chance hits."""

ProgressCallback = Callable[[int, int, str], None]
"""``progress(step, total, message)``: called after each build step (a terminal bar, opnav.commands.starid_db)."""


class DatabaseMismatchError(InputError):
    """The pattern database does not suit the camera or catalog at hand."""


class CorruptDatabaseError(InputError):
    """A pattern-database file is truncated, corrupt or of another format."""


@dataclass(frozen=True)
class DatabaseOptions:
    """How a pattern database is built (the cache key, with the catalog)."""

    fov_min_deg: float
    """Smallest narrow-side field of view (degrees) the database serves."""
    fov_max_deg: float
    """Largest narrow-side field of view (degrees) the database serves."""
    mag_limit: float
    """Faintest catalog magnitude of the pattern stars."""
    pattern_span_frac: float = 0.8
    """Largest pattern edge D at scale F, as a fraction of F (≤ √3/2: a set of diameter D lies in a circle of
    radius D/√3, so the pattern fits a square field of narrow side F at any roll)."""
    stars_per_region: int = 16
    """At most this many pattern stars within D of any pattern star of a scale (brightest first): about 10 in an
    image of that narrow field."""
    max_scale_ratio: float = 1.5
    """Largest ratio of successive pattern scales."""
    min_separation_frac: float = 0.005
    """Stars with a neighbour closer than this fraction of the scale are left out of its patterns (blends)."""
    ratio_bins: int = 50
    """Quantization of each edge ratio for the hash key (bin width 1/ratio_bins ≥ twice the largest tolerance)."""
    epoch_jyear: float = 2020.0
    """Epoch of the pattern star positions (patterns are insensitive to proper motion at this level)."""
    max_neighbours: int = 24
    """At most this many (nearest) neighbours of a star enter its patterns (bounds the build)."""

    @property
    def scales_deg(self) -> tuple[float, ...]:
        """The pattern scales F₀ … F_J, degrees (module docstring)."""
        lo, hi = self.fov_min_deg, self.fov_max_deg
        steps = max(1, math.ceil(math.log(hi / lo) / math.log(self.max_scale_ratio) - 1e-9)) if hi > lo else 0
        return tuple(float(lo * (hi / lo) ** (j / steps)) for j in range(steps + 1)) if steps else (float(lo),)

    @property
    def largest_span_rad(self) -> float:
        """The largest pattern edge of any scale, radians."""
        return math.radians(self.pattern_span_frac * self.fov_max_deg)

    def validate(self) -> None:
        """InputError unless the options describe a buildable database."""
        if not 0.0 < self.fov_min_deg <= self.fov_max_deg < 90.0:
            raise InputError(f"pattern database field-of-view range {self.fov_min_deg}–{self.fov_max_deg}° is invalid "
                             "(0 < min ≤ max < 90)")
        if not (0.0 < self.pattern_span_frac <= 1.0 and self.stars_per_region >= 4 and self.max_scale_ratio > 1.0
                and 4 <= self.ratio_bins <= 200 and self.max_neighbours >= 3):
            raise InputError(f"pattern database options are invalid: {self}")


EDGE_FROM, EDGE_TO = np.array([0, 0, 0, 1, 1, 2]), np.array([1, 2, 3, 2, 3, 3])
"""The six edges of a 4-star pattern, as pairs of positions (the compiled search uses the same order)."""
EDGE_FROM.setflags(write=False)
EDGE_TO.setflags(write=False)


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
    """The arrays the compiled search (opnav.starid.kernels.search_levels) reads, all read-only."""

    key_start: NDArray[np.uint32]
    """First pattern of every key, and the end: the patterns of key k are rows key_start[k]:key_start[k + 1]."""
    rank_terms: NDArray[np.int64]
    """(5, ratio_bins) key terms (:func:`ratio_keys`)."""
    log_edges: NDArray[np.float32]
    """(M,) ln of each pattern's largest edge (radians)."""
    ratios: NDArray[np.uint16]
    """(M, 5) sorted edge ratios e₁/e₆ … e₅/e₆ in fixed point (``RATIO_SCALE``)."""
    patterns: NDArray[np.int32]
    """(M, 4) pattern-star positions, canonical order."""
    star_vectors: NDArray[np.float64]
    """(S, 3) ICRF unit vectors of the pattern stars."""
    cdf_start: float
    """First point of the uniform grid of ln(largest edge) on which ``cdf`` is tabulated."""
    cdf_step: float
    """Step of that grid."""
    cdf: NDArray[np.float64]
    """Fraction of patterns with ln(largest edge) at or below each grid point."""
    key_occupied: NDArray[np.uint8]
    """Bit k (of byte k // 8, least significant first) set when key k has patterns: most keys have none, and the
    bits (an eighth of a byte per key, against four of ``key_start``) stay in the processor's caches, so the
    search reads ``key_start`` only where it finds something."""


def occupied_keys(key_start: NDArray[np.uint32]) -> NDArray[np.uint8]:
    """:attr:`SearchTables.key_occupied` of ``key_start`` (read-only)."""
    bits = np.packbits(key_start[1:] != key_start[:-1], bitorder="little")
    bits.setflags(write=False)
    return bits


ARRAY_NAMES = ("star_catalog_index", "star_vectors", "patterns", "ratios", "log_edges", "key_start", "cdf")


@dataclass(frozen=True, eq=False)
class PatternDatabase:
    """A built pattern database (module docstring). Arrays index the pattern stars and are read-only."""

    options: DatabaseOptions
    catalog_name: str
    catalog_key: str
    star_catalog_index: NDArray[np.int64]
    """Index of each pattern star in the source catalog."""
    star_vectors: NDArray[np.float64]
    """(S, 3) ICRF unit vectors of the pattern stars at ``options.epoch_jyear``."""
    patterns: NDArray[np.int32]
    """(M, 4) pattern-star indices, canonical order, sorted by hash key."""
    ratios: NDArray[np.uint16]
    """(M, 5) sorted edge ratios, fixed point (``RATIO_SCALE``)."""
    log_edges: NDArray[np.float32]
    """(M,) ln of the largest edge of each pattern (radians)."""
    key_start: NDArray[np.uint32]
    """(K + 1,) first pattern of each hash key (and the end)."""
    cdf: NDArray[np.float64]
    """Distribution of ``log_edges`` on a uniform grid from its smallest to its largest value."""
    build_time_s: float
    path: Path | None = None
    """File the database was loaded from (None: built in memory)."""

    @property
    def fov_range_deg(self) -> tuple[float, float]:
        """Narrow-side field-of-view range served, degrees."""
        return self.options.fov_min_deg, self.options.fov_max_deg

    @property
    def pattern_span_rad(self) -> float:
        """Largest edge of any pattern, radians."""
        return self.options.largest_span_rad

    @property
    def size_bytes(self) -> int:
        """Bytes held by the arrays (the file's size, less its header)."""
        return sum(getattr(self, name).nbytes for name in ARRAY_NAMES)

    def serves(self, narrow_fov_deg: float) -> bool:
        """True when ``narrow_fov_deg`` lies in the database's range (1e-9 relative slack)."""
        lo, hi = self.fov_range_deg
        return lo * (1 - 1e-9) <= narrow_fov_deg <= hi * (1 + 1e-9)

    def check_catalog(self, catalog: StarCatalog) -> None:
        """Raise :class:`DatabaseMismatchError` unless the database was built from ``catalog``."""
        if catalog_key(catalog) != self.catalog_key:
            raise DatabaseMismatchError(
                f"the pattern database was built from catalog {self.catalog_name!r} ({self.catalog_key}), "
                f"not from {catalog.name!r} ({catalog_key(catalog)})")

    @functools.cached_property
    def search_tables(self) -> SearchTables:
        """The arrays of the compiled search (views, no copy; the grid of ``cdf`` and the occupied keys found
        once)."""
        lo, hi = (float(self.log_edges.min()), float(self.log_edges.max())) if len(self.log_edges) else (0.0, 0.0)
        step = (hi - lo) / (len(self.cdf) - 1) if len(self.cdf) > 1 else 0.0
        return SearchTables(self.key_start, _rank_terms(self.options.ratio_bins), self.log_edges, self.ratios,
                            self.patterns, self.star_vectors, lo, step, self.cdf, occupied_keys(self.key_start))

    # ------------------------------------------------------------ persistence
    def save(self, path: Path) -> Path:
        """Write the database file (module docstring), atomically: a partial file never has the final name."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: np.ascontiguousarray(getattr(self, name)) for name in ARRAY_NAMES}
        table, offset = {}, 0
        for name, array in arrays.items():
            offset = -(-offset // ALIGN) * ALIGN
            table[name] = {"dtype": array.dtype.str, "shape": list(array.shape), "offset": offset}
            offset += array.nbytes
        crc = 0
        for name, array in arrays.items():
            crc = zlib.crc32(array.tobytes(), crc)  # the CRC covers the array bytes, in order, without padding
        header = {"format": DATABASE_FORMAT_VERSION, "options": asdict(self.options),
                  "catalog_name": self.catalog_name, "catalog_key": self.catalog_key,
                  "build_time_s": self.build_time_s, "arrays": table, "data_bytes": offset, "data_crc32": crc}
        encoded = json.dumps(header).encode()
        start = -(-(len(MAGIC) + 8 + len(encoded)) // ALIGN) * ALIGN
        tmp = path.with_name(f"{path.name}.{os.getpid()}.part")  # concurrent builders never share a file
        with open(tmp, "wb") as handle:
            handle.write(MAGIC + len(encoded).to_bytes(8, "little") + encoded)
            handle.write(b"\0" * (start - handle.tell()))
            for name, array in arrays.items():
                handle.write(b"\0" * (start + table[name]["offset"] - handle.tell()))
                handle.write(array.tobytes())
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: Path, verify_checksum: bool = True) -> PatternDatabase:
        """Memory-map a database file written by :meth:`save` (read-only arrays, no copy).

        Raises :class:`CorruptDatabaseError` naming the file for a wrong magic, format, header, size
        or (with ``verify_checksum``, a CRC-32 of the data: about 30 ms per 100 MB) checksum.
        """
        path = Path(path)
        try:
            with open(path, "rb") as handle:
                head = handle.read(len(MAGIC) + 8)
                if len(head) < len(MAGIC) + 8 or head[: len(MAGIC)] != MAGIC:
                    raise CorruptDatabaseError(f"{path}: not an opnav pattern database (bad magic)")
                n = int.from_bytes(head[len(MAGIC):], "little")
                if n > 1 << 24:
                    raise CorruptDatabaseError(f"{path}: corrupt pattern database header")
                header = json.loads(handle.read(n).decode())
            if header.get("format") != DATABASE_FORMAT_VERSION:
                raise CorruptDatabaseError(f"{path}: pattern database format {header.get('format')}, expected "
                                           f"{DATABASE_FORMAT_VERSION}")
            start = -(-(len(MAGIC) + 8 + n) // ALIGN) * ALIGN
            size = path.stat().st_size
            if size != start + header["data_bytes"]:
                raise CorruptDatabaseError(f"{path}: truncated or padded pattern database ({size} bytes, expected "
                                           f"{start + header['data_bytes']})")
            whole = np.memmap(path, dtype=np.uint8, mode="r")
            arrays = {}
            crc = 0
            for name in ARRAY_NAMES:
                spec = header["arrays"][name]
                dtype = np.dtype(spec["dtype"])
                count = int(np.prod(spec["shape"], dtype=np.int64))
                first = start + spec["offset"]
                raw = whole[first:first + count * dtype.itemsize]
                if verify_checksum:
                    crc = zlib.crc32(raw, crc)
                arrays[name] = np.asarray(raw).view(dtype).reshape(spec["shape"])  # a plain read-only ndarray
            if verify_checksum and crc != header["data_crc32"]:
                raise CorruptDatabaseError(f"{path}: pattern database checksum mismatch (corrupt file)")
            return cls(DatabaseOptions(**header["options"]), header["catalog_name"], header["catalog_key"],
                       build_time_s=float(header["build_time_s"]), path=path, **arrays)
        except CorruptDatabaseError:
            raise
        except (OSError, KeyError, ValueError, TypeError, UnicodeDecodeError) as error:
            raise CorruptDatabaseError(f"{path}: not a readable opnav pattern database: {error}") from None


@functools.lru_cache(maxsize=16)
def catalog_key(catalog: StarCatalog) -> str:
    """Short identity of a catalog: name, size and a digest of its positions (memoized per catalog object:
    catalogs are immutable)."""
    import hashlib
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


def _chord(angle_rad: float) -> float:
    return 2.0 * math.sin(angle_rad / 2.0)


def select_pattern_stars(directions: NDArray[np.float64], mags: NDArray[np.float64], span_rad: float,
                         stars_per_region: int, min_separation_rad: float,
                         tree: cKDTree | None = None) -> NDArray[np.int64]:
    """Indices of the pattern stars of a scale: brightest first, at most ``stars_per_region`` within
    ``span_rad`` of a kept star, no star with a neighbour closer than ``min_separation_rad`` (ascending)."""
    tree = tree if tree is not None else cKDTree(directions)
    blended = np.zeros(len(directions), dtype=bool)
    blended[tree.query_pairs(_chord(min_separation_rad), output_type="ndarray").ravel()] = True
    order = np.argsort(np.where(np.isfinite(mags), mags, np.inf), kind="stable")
    count = np.zeros(len(directions), dtype=np.int32)
    kept = []
    chord = _chord(span_rad)
    for i in order:
        if blended[i] or count[i] >= stars_per_region:
            continue
        kept.append(i)
        count[tree.query_ball_point(directions[i], chord)] += 1  # only kept stars raise their neighbours' counts
    return np.sort(np.asarray(kept, dtype=np.int64))


def _triples(k: int, cache: dict[int, NDArray]) -> NDArray:
    if k not in cache:
        cache[k] = np.array(list(combinations(range(k), 3)), dtype=np.int32).reshape(-1, 3)
    return cache[k]


def patterns_within(vectors: NDArray, span_rad: float, max_neighbours: int) -> NDArray[np.int64]:
    """All 4-subsets of ``vectors`` (S, 3) with every edge ≤ ``span_rad``, (M, 4) ascending positions."""
    tree = cKDTree(vectors)
    neighbour_lists = tree.query_ball_point(vectors, _chord(span_rad))
    cos_span = math.cos(span_rad)
    cache: dict[int, NDArray] = {}
    found = [np.zeros((0, 4), dtype=np.int64)]
    for s, neighbours in enumerate(neighbour_lists):
        nb = np.asarray([j for j in neighbours if j > s], dtype=np.int64)
        if len(nb) < 3:
            continue
        if len(nb) > max_neighbours:
            nb = np.sort(nb[np.argsort(vectors[nb] @ vectors[s])[::-1][:max_neighbours]])
        dots = vectors[nb] @ vectors[nb].T
        t = _triples(len(nb), cache)
        ok = ((dots[t[:, 0], t[:, 1]] >= cos_span) & (dots[t[:, 0], t[:, 2]] >= cos_span)
              & (dots[t[:, 1], t[:, 2]] >= cos_span))
        t = nb[t[ok]]
        found.append(np.column_stack([np.full(len(t), s), t]))
    return np.concatenate(found)


def _readonly(array: NDArray) -> NDArray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


def build_database(catalog: StarCatalog, options: DatabaseOptions,
                   progress: ProgressCallback | None = None) -> PatternDatabase:
    """Build the pattern database for ``catalog`` (module docstring): seconds for a full sky.

    Logs one INFO line per scale; ``progress(step, total, message)`` is called after each step as well.
    """
    options.validate()
    started = time.perf_counter()
    scales = options.scales_deg
    total = len(scales) + 1

    def step(k: int, message: str) -> None:
        log.info("pattern database [%d/%d] %s", k, total, message)
        if progress is not None:
            progress(k, total, message)

    usable = np.flatnonzero(catalog.mag <= options.mag_limit)
    directions = catalog.subset(usable).directions_icrf(options.epoch_jyear)
    mags = catalog.mag[usable]
    tree = cKDTree(directions)
    per_scale = []
    for k, scale in enumerate(scales, start=1):
        t0 = time.perf_counter()
        span = math.radians(options.pattern_span_frac * scale)
        stars = select_pattern_stars(directions, mags, span, options.stars_per_region,
                                     math.radians(options.min_separation_frac * scale), tree)
        quads = stars[patterns_within(directions[stars], span, options.max_neighbours)]
        per_scale.append(quads)
        step(k, f"scale {scale:.3g}°: {len(stars)} pattern stars, {len(quads)} patterns "
                f"({time.perf_counter() - t0:.1f} s)")
    quads = np.unique(np.sort(np.concatenate(per_scale), axis=1), axis=0)  # a pattern found at two scales once
    chosen, flat = np.unique(quads.ravel(), return_inverse=True)
    patterns = flat.reshape(quads.shape)
    star_vectors = directions[chosen]
    order, ratios, largest = pattern_geometry(star_vectors[patterns])
    patterns = np.take_along_axis(patterns, order, axis=1).astype(np.int32)
    nb = options.ratio_bins
    keys = ratio_keys(np.clip(np.floor(ratios * nb), 0, nb - 1).astype(np.int64), nb)
    sort = np.argsort(keys, kind="stable")
    key_start = np.zeros(key_count(nb) + 1, dtype=np.int64)
    np.cumsum(np.bincount(keys, minlength=key_count(nb)), out=key_start[1:])
    log_edges = np.log(largest[sort]).astype(np.float32)
    if len(log_edges):
        ordered = np.sort(log_edges.astype(float))
        grid = np.linspace(ordered[0], ordered[-1], LOG_EDGE_CDF_POINTS)
        cdf = np.searchsorted(ordered, grid, side="right") / len(ordered)
    else:
        cdf = np.zeros(2)
    database = PatternDatabase(
        options, catalog.name, catalog_key(catalog), _readonly(usable[chosen].astype(np.int64)),
        _readonly(star_vectors), _readonly(patterns[sort]),
        _readonly(np.round(ratios[sort] * RATIO_SCALE).astype(np.uint16)), _readonly(log_edges),
        _readonly(key_start.astype(np.uint32)), _readonly(cdf.astype(float)), time.perf_counter() - started)
    step(total, f"{len(star_vectors)} pattern stars, {len(patterns)} patterns, {database.size_bytes / 1e6:.1f} MB, "
                f"{database.build_time_s:.1f} s")
    return database
