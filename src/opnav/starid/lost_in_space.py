"""Lost-in-space solve: 4-detection patterns looked up in the pattern database(s), then verified.

Patterns are formed from the brightest detections, brightest combinations first
(all four-subsets of the ``max_pattern_detections`` brightest, ordered by their
faintest member), as in Tetra (Brown & Stubis 2017), one brightness level at a
time. Every subset whose largest edge fits the database's pattern span is
looked up; each hit whose ratios agree and whose size fits a focal length of
the window searched gives a star-to-star correspondence (canonical order), the
plate scale it implies and a 4-star attitude, kept if all four stars fit it
(the compiled loop: opnav.starid.kernels.search_levels). Each such candidate
is verified with a refitted camera (opnav.starid.verify); the first whose
chance-match probability is below the threshold is the solution; if none is,
there is no solution.

**Unknown focal length.** The window of plate scales g = f / f_nominal (the
camera's ``fov_tolerance_frac``, or ``fov_search_deg`` when its field of view is
unknown) is cut into trial scales. Detection directions are formed at a trial
scale; a direction formed with a scale off the true one by a factor e^ε has its
angles off by about ε (common to all edges: the size test absorbs it) plus a
part that varies across the field, at most 2|ε|t² relative (t the tangent of
the half-diagonal), which the ratio tolerance must absorb. Trials are spaced so
that this part stays below ``TRIAL_RATIO_SLACK`` (one trial for a calibrated
camera, a few for ±5 %, about twenty for 3–30°); each trial searches the
database(s) serving its fields of view.

Expected chance hypotheses, for the verification: a pattern hits by chance about
(n_bins + 1)·Π(2·tolᵢ)/V_bins · f_L database patterns, with n_bins the patterns
in the hash bins searched (volume V_bins) and f_L the fraction of database
patterns whose size is within the window; summed over every pattern looked up
so far.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations
from math import comb

import numpy as np
from numpy.typing import NDArray

from opnav.camera import PinholeCamera
from opnav.catalog import StarCatalog
from opnav.errors import NoSolutionError
from opnav.starid.database import PatternDatabase, SearchTables
from opnav.starid.kernels import search_levels
from opnav.starid.options import StarIdOptions
from opnav.starid.resources import NO_BLENDS
from opnav.starid.verify import CameraPrior, Detections, Verification, corner_radius2, verify_candidate

log = logging.getLogger(__name__)

TRIAL_RATIO_SLACK = 0.006
"""Largest relative ratio error a trial plate scale may add (module docstring)."""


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


@functools.lru_cache(maxsize=64)
def level_bounds(n: int) -> NDArray[np.int64]:
    """Read-only bounds of the search levels (LEVELS) among the quads of ``n`` detections (:func:`quads_of`):
    level i takes quads[bounds[i]:bounds[i + 1]] (levels without new quads left out): the first level is quad 0,
    the four brightest detections alone (LEVELS); until 2026-12-17 the bounds started at quad 1 and that
    pattern was never looked up."""
    bounds = [0]
    for level in sorted({min(m, n) for m in LEVELS + (n,)}):
        if comb(level, 4) != bounds[-1]:
            bounds.append(comb(level, 4))
    array = np.array(bounds, dtype=np.int64)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class Trial:
    """One trial plate scale of the search: directions formed at ``scale`` stand for true scales in
    [scale·e^lo, scale·e^hi]."""

    scale: float
    """g = f / f_nominal at which the detection directions are formed."""
    log_lo: float
    """ln(true g / trial g) at the window's small end (≤ 0)."""
    log_hi: float
    """… at its large end (≥ 0)."""
    ratio_slack: float
    """Relative ratio tolerance this trial adds (module docstring)."""
    narrow_fov_deg: tuple[float, float]
    """Narrow-side fields of view (degrees) of the true scales it stands for (widest first)."""


def narrow_fov_at(camera: PinholeCamera, scale: float) -> float:
    """Narrow-side full field of view (degrees) of ``camera`` with its focal lengths times ``scale``."""
    return min(math.degrees(2.0 * math.atan(camera.width_px / (2.0 * scale * camera.focal_x_px))),
               math.degrees(2.0 * math.atan(camera.height_px / (2.0 * scale * camera.focal_y_px))))


@functools.lru_cache(maxsize=64)
def trial_scales(camera: PinholeCamera, window: tuple[float, float]) -> tuple[Trial, ...]:
    """The trials covering plate scales ``window`` = (g_lo, g_hi) (module docstring), narrowest field first;
    memoized (cameras are immutable)."""
    g_lo, g_hi = window
    rc2 = corner_radius2(camera)
    trials = []
    start = math.log(g_lo)
    end = math.log(g_hi)
    while True:
        t2 = rc2 / math.exp(2.0 * start)  # the widest field of this trial sets its spacing
        width = TRIAL_RATIO_SLACK / (2.0 * t2)  # |ε| ≤ width/2 either side of the trial
        stop = min(start + width, end)
        centre = 0.5 * (start + stop)
        half = 0.5 * (stop - start)
        g = math.exp(centre)
        trials.append(Trial(g, -half, half, 2.0 * half * t2 + 1e-12,
                            (narrow_fov_at(camera, math.exp(start)), narrow_fov_at(camera, math.exp(stop)))))
        if stop >= end:
            break
        start = stop
    return tuple(trials[::-1])


def pattern_passes(detections: Detections, options: StarIdOptions) -> list[NDArray[np.int64]]:
    """The detections patterns are formed from, pass by pass (positions, brightest first, at most
    ``max_pattern_detections``): those not flagged extended, then all (``exclude_extended``)."""
    everything = np.arange(min(len(detections), options.max_pattern_detections))
    if not (options.exclude_extended and np.count_nonzero(detections.extended)):
        return [everything]
    compact = np.flatnonzero(~detections.extended)[: options.max_pattern_detections]
    return [compact, everything] if len(compact) >= 4 else [everything]


@dataclass(frozen=True, eq=False)
class TrialSearch:
    """One trial plate scale searched in one database, as the compiled search reads them."""

    trial: Trial
    tables: SearchTables
    span_base_rad: float
    """Largest pattern edge looked up before the detections' σ is added: the database's pattern span at the
    trial's smallest true scale, radians."""


@dataclass(frozen=True, eq=False)
class SearchPlan:
    """What a solve of one camera with one set of databases and options searches (memoized: :func:`search_plan`)."""

    searches: tuple[TrialSearch, ...]
    """Every (trial, database) pair whose fields of view meet, trials narrowest field first."""
    max_hits: int
    """Hash hits verified at most before giving up (``max_candidates`` per trial)."""
    model_sigma_rad: float
    """The camera model's error before any refit, radians (``model_sigma_px`` at the nominal plate scale)."""
    levels_per_call: int
    """Levels one call of the compiled search may go through: all with one search, else one (the searches take
    each level in turn)."""


def search_plan(camera: PinholeCamera, window: tuple[float, float], databases: tuple[PatternDatabase, ...],
                options: StarIdOptions) -> SearchPlan:
    """The :class:`SearchPlan` of ``camera`` over the plate-scale ``window`` with ``databases`` under ``options``;
    memoized (cameras, databases and options are immutable)."""
    try:
        return _search_plan(camera, window, databases, options)
    except TypeError:  # an unhashable option value
        return _search_plan.__wrapped__(camera, window, databases, options)


@functools.lru_cache(maxsize=64)
def _search_plan(camera: PinholeCamera, window: tuple[float, float], databases: tuple[PatternDatabase, ...],
                 options: StarIdOptions) -> SearchPlan:
    trials = trial_scales(camera, window)
    searches = []
    for trial in trials:
        wide, narrow = trial.narrow_fov_deg
        for db in databases:
            lo, hi = db.fov_range_deg
            if narrow <= hi * (1 + 1e-9) and wide >= lo * (1 - 1e-9):
                searches.append(TrialSearch(trial, db.search_tables, db.pattern_span_rad * math.exp(-trial.log_lo)))
    return SearchPlan(tuple(searches), options.max_candidates * len(trials),
                      float(options.model_sigma_px * camera.pixel_scale_rad), LEVELS_ALL if len(searches) == 1 else 1)


LEVELS_ALL = len(LEVELS) + 2
"""More levels than any search has (:func:`level_bounds`)."""


def solve_lost_in_space(detections: Detections, camera: PinholeCamera, databases: Sequence[PatternDatabase],
                        catalog: StarCatalog, epoch_jyear: float, options: StarIdOptions, prior: CameraPrior,
                        method: str, blended: NDArray[np.bool_] = NO_BLENDS) -> Verification:
    """Identify the stars of ``detections`` with no prior attitude; raises :class:`NoSolutionError` when none
    verifies.

    ``databases`` serve the fields of view of the plate-scale window ``prior.scale_window``; ``catalog`` is the
    verification catalog (to its magnitude limit); ``blended`` its stars that leave the fit
    (opnav.starid.resources.blended_stars).
    """
    if not any(len(db.patterns) for db in databases):
        raise NoSolutionError(f"the pattern database of catalog {databases[0].catalog_name!r} holds no patterns: "
                              "lost in space is impossible; give an a-priori attitude (tracking mode)")
    if len(detections) < 4:
        raise NoSolutionError(f"lost-in-space needs at least 4 usable detections, got {len(detections)}")
    plan = search_plan(camera, prior.scale_window, tuple(databases), options)
    count = _Count()
    for rows in pattern_passes(detections, options):
        result = _search(rows, detections, camera, plan, catalog, epoch_jyear, options, prior, method, count,
                         blended)
        if result is not None:
            return result
    if count.patterns == 0:
        raise NoSolutionError("no four bright detections lie close enough together to form a pattern")
    raise NoSolutionError(f"no star pattern verified: {count.patterns} patterns, {count.hits} database hits, "
                          f"{count.verified} consistent and verified, none with a chance-match probability below "
                          f"{options.max_chance_probability:g}")


@dataclass
class _Count:
    """Running totals of one solve (the expected chance hits accumulate over every lookup)."""

    patterns: int = 0
    hits: int = 0
    taken: int = 0
    verified: int = 0
    expected_chance: float = 0.0


def _search(rows: NDArray[np.int64], detections: Detections, camera: PinholeCamera, plan: SearchPlan,
            catalog: StarCatalog, epoch_jyear: float, options: StarIdOptions, prior: CameraPrior, method: str,
            count: _Count, blended: NDArray[np.bool_]) -> Verification | None:
    """One pass of the search over the patterns of detections ``rows`` (module docstring).

    Level by level (LEVELS), each trial scale and database in turn; with one of them (a calibrated camera) the
    compiled search runs through the levels itself until one gives candidates (opnav.starid.kernels.search_levels),
    which finds the same candidates in the same order with fewer crossings. The pattern tolerances take each
    detection's σ and the camera model's error before any refit in quadrature, at the trial scale."""
    n_use = len(rows)
    if n_use < 4 or not plan.searches:
        return None
    all_quads = quads_of(n_use)
    bounds = level_bounds(n_use)
    level = 0
    while level < len(bounds) - 1:
        for search in plan.searches:
            trial, tables = search.trial, search.tables
            matrices, scales, anchors, _, directions, looked_up, hits, taken, expected, level_after, capped = \
                search_levels(detections.vectors_uvw, detections.sigma_rad, rows, trial.scale, plan.model_sigma_rad,
                              search.span_base_rad, options.pattern_n_sigma, trial.log_lo, trial.log_hi,
                              trial.ratio_slack, all_quads, bounds, level, plan.levels_per_call, count.expected_chance,
                              tables.key_start, tables.key_occupied, tables.rank_terms, tables.log_edges,
                              tables.ratios, tables.patterns, tables.star_vectors, tables.cdf_start, tables.cdf_step,
                              tables.cdf, plan.max_hits - count.taken)
            count.patterns += looked_up
            count.hits += hits
            count.taken += taken
            count.expected_chance = expected
            if capped:
                return None
            for h in range(len(scales)):
                count.verified += 1
                result = verify_candidate(matrices[h], scales[h], anchors[h], directions[h], detections, catalog,
                                          camera, epoch_jyear, prior, options, count.expected_chance, method,
                                          options.max_chance_probability, blended)
                if result is not None:
                    log.info("lost in space: solved with %d stars (%d before the refit, %d detections) after %d "
                             "candidates (chance probability %.2g), field of view %.4g°", result.fit.n_stars,
                             result.n_matched_before, result.n_detections_used, count.verified,
                             result.chance_probability, result.camera.fov_x_deg)
                    return result
        level = level_after
    return None
