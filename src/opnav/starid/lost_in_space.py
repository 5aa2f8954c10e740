"""Lost-in-space solve: 4-detection patterns looked up in the pattern database, then verified.

Patterns are formed from the brightest detections, brightest combinations first
(all four-subsets of the ``max_pattern_detections`` brightest, ordered by their
faintest member), as in Tetra (Brown & Stubis 2017), one brightness level at a
time. Every subset whose largest edge fits the database's pattern span is
looked up; each hit whose ratios and absolute size agree within the propagated
tolerance gives a star-to-star correspondence (canonical order) and a 4-star
Wahba attitude, kept if all four stars fit it (the compiled loop:
opnav.starid.kernels.search_patterns). Each such candidate is verified
(opnav.starid.verify); the first whose chance-match probability is below the
threshold is the solution; if none is, there is no solution.

Expected chance hypotheses, for the verification: a pattern hits by chance about
(n_bins + 1)·Π(2·tolᵢ)/V_bins · f_L database patterns, with n_bins the patterns
in the hash bins searched (volume V_bins) and f_L the fraction of database
patterns whose size is within the scale tolerance; summed over every pattern
looked up so far (PatternDatabase.lookup).
"""

from __future__ import annotations

import functools
import logging
from itertools import combinations
from math import comb

import numpy as np
from numpy.typing import NDArray

from opnav.camera import PinholeCamera
from opnav.catalog import StarCatalog
from opnav.errors import NoSolutionError
from opnav.starid.database import PatternDatabase
from opnav.starid.kernels import search_patterns
from opnav.starid.options import StarIdOptions
from opnav.starid.verify import Detections, Verification, verify_attitude

log = logging.getLogger(__name__)


def _ordered_quads(n: int) -> NDArray[np.int64]:
    """All 4-subsets of range(n), ordered by their largest member (so those of range(m) come first)."""
    quads = np.array(list(combinations(range(n), 4)), dtype=np.int64).reshape(-1, 4)
    order = np.lexsort((quads[:, 0], quads[:, 1], quads[:, 2], quads[:, 3]))
    quads = quads[order]
    quads.setflags(write=False)
    return quads


LEVELS = (4, 5, 6, 8, 10, 12, 16)
"""The search takes the patterns among the 4 brightest detections first (one pattern), then those adding the
5th, the 6th, the 7th–8th, …: most frames solve with the first few patterns, so each level's lookups and
verifications stop as soon as one verifies."""

@functools.lru_cache(maxsize=1)
def _quads_40() -> NDArray[np.int64]:
    """Read-only table of the 4-subsets of the 40 brightest detections (a prefix serves any smaller n); built on
    first use, not at import (about 30 ms)."""
    return _ordered_quads(40)


def quads_of(n: int) -> NDArray[np.int64]:
    """The 4-subsets of range(n) in brightness order (a prefix of a constant table when n ≤ 40)."""
    if n <= 40:
        return _quads_40()[: comb(n, 4)]
    return _ordered_quads(n)


def solve_lost_in_space(detections: Detections, camera: PinholeCamera, database: PatternDatabase,
                        catalog: StarCatalog, epoch_jyear: float, options: StarIdOptions) -> Verification:
    """Identify the stars of ``detections`` with no prior; raises :class:`NoSolutionError` when none verifies.

    ``catalog`` is the verification catalog (the database's catalog to its magnitude limit).
    """
    if not len(database.patterns):
        raise NoSolutionError(f"the pattern database of catalog {database.catalog_name!r} holds no patterns "
                              f"({len(database.star_vectors)} pattern stars): lost in space is impossible; "
                              "give an a-priori attitude (tracking mode)")
    n_use = min(len(detections), options.max_pattern_detections)
    if n_use < 4:
        raise NoSolutionError(f"lost-in-space needs at least 4 usable detections, got {len(detections)}")
    all_quads = quads_of(n_use)
    vectors = np.ascontiguousarray(detections.vectors_uvw[:n_use])
    sigma_rad = np.ascontiguousarray(detections.sigma_rad[:n_use])
    span = database.pattern_span_rad * (1.0 + options.fov_tolerance_frac) + 4.0 * float(sigma_rad.max())
    tables = database.search_tables
    radius_px = max(options.match_n_sigma * float(detections.sigma_px.max()), options.min_match_radius_px)
    expected_chance = 0.0
    tried = n_patterns = n_hits = n_verified = 0
    previous = 4
    # progressively fainter (LEVELS)
    for level in sorted({min(n, n_use) for n in LEVELS + (n_use,)}):
        first, last = comb(previous, 4), comb(level, 4)  # the quads of range(m) are the first C(m, 4)
        previous = level
        if tried >= options.max_candidates or first == last:
            continue
        candidates, looked_up, hits, taken, expected = search_patterns(
            vectors, sigma_rad, all_quads[first:last], span, options.pattern_n_sigma, options.fov_tolerance_frac,
            tables.key_start, tables.rank_terms, tables.log_edges, database.ratios, database.patterns,
            database.star_vectors, tables.cdf_start, tables.cdf_step, tables.cdf, options.max_candidates - tried)
        n_patterns += looked_up
        n_hits += hits
        tried += taken
        expected_chance += expected
        for candidate in candidates:
            n_verified += 1
            result = verify_attitude(candidate, detections, catalog, camera, epoch_jyear, radius_px,
                                     n_anchor=4, expected_chance_hypotheses=expected_chance,
                                     wahba_method=options.wahba_method, k_sigma=options.outlier_k_sigma,
                                     min_stars=max(options.min_stars, 4))
            if result is None:
                continue
            if result.chance_probability <= options.max_chance_probability:
                log.info("lost in space: solved with %d stars after %d candidates (chance probability %.2g)",
                         result.fit.n_stars, n_verified, result.chance_probability)
                return result
            log.debug("candidate %d rejected: %d stars, chance probability %.2g", n_verified, result.fit.n_stars,
                      result.chance_probability)
    if n_patterns == 0:
        raise NoSolutionError("no four bright detections lie close enough together to form a pattern")
    raise NoSolutionError(f"no star pattern verified: {n_patterns} patterns, {n_hits} database hits, "
                          f"{n_verified} consistent and verified, none with a chance-match probability below "
                          f"{options.max_chance_probability:g}")
