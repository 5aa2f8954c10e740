"""Options of target identification (SIRA) and the expected appearance of each target.

Everything here is plain configuration, read from an image set's ``targetid:``
block by :meth:`TargetIdOptions.from_mapping` (docs/targetid.md); the
algorithm lives in :mod:`opnav.targetid.associate` and
:mod:`opnav.targetid.predict`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from opnav.ephemeris.base import normalize_name
from opnav.errors import InputError


@functools.lru_cache(maxsize=256)
def chi2_quantile(probability: float, dof: int) -> float:
    """The χ² quantile of ``probability`` with ``dof`` degrees of freedom, memoized: a pure function
    that the matching asks for a few times per frame with the same few arguments (each costs ~0.1 ms).
    ``2·gammaincinv(dof/2, p)``, what ``scipy.stats.chi2.ppf`` computes (identical values), without importing
    scipy.stats (~0.5 s of every process's start-up)."""
    from scipy.special import gammaincinv

    return float(2.0 * gammaincinv(dof / 2.0, probability))


@dataclass(frozen=True)
class TargetExpectation:
    """What one target is expected to look like in the image, when known (all fields optional).

    Brightness is used as a hard filter on the candidate detections of this
    target (docs/targetid.md): a detection that contradicts any stated field is
    never assigned to the target. It separates two candidates only when exactly
    one of them passes; otherwise they stay ambiguous.
    """

    saturated: bool | None = None
    """True: the target's detection must be saturated (a bright planet); False: must not be; None: either."""
    extended: bool | None = None
    """True: must be a resolved (extended) detection; False: must be point-like; None: either."""
    min_flux_dn: float | None = None
    """Smallest acceptable background-subtracted flux, DN. Not tested on a saturated detection
    (its flux is clipped, a lower bound of the true flux)."""
    max_flux_dn: float | None = None
    """Largest acceptable flux, DN (tested on saturated detections too: clipping only lowers the flux)."""
    mag: float | None = None
    """Predicted apparent magnitude; with :attr:`TargetIdOptions.zero_point_flux_dn` it gives the flux
    range ``F0·10^(-0.4(mag ± mag_tolerance))``, intersected with min/max_flux_dn when those are given."""
    mag_tolerance: float = 1.5
    """Half-width of the accepted magnitude range, mag (phase law, albedo and photometry uncertainty)."""
    ephemeris_sigma_km: float | None = None
    """1-σ error per axis of this target's ephemeris, km (independent of the other targets); None:
    :attr:`TargetIdOptions.ephemeris_sigma_km`."""

    def flux_range_dn(self, zero_point_flux_dn: float | None) -> tuple[float, float]:
        """Accepted (low, high) flux in DN; (0, inf) when nothing is known."""
        low, high = 0.0, math.inf
        if self.mag is not None:
            if zero_point_flux_dn is None:
                raise InputError("targetid: a target's 'mag' needs targetid.zero_point_flux_dn "
                                 "(DN of a magnitude-0 source in this exposure)")
            low = zero_point_flux_dn * 10.0 ** (-0.4 * (self.mag + self.mag_tolerance))
            high = zero_point_flux_dn * 10.0 ** (-0.4 * (self.mag - self.mag_tolerance))
        if self.min_flux_dn is not None:
            low = max(low, self.min_flux_dn)
        if self.max_flux_dn is not None:
            high = min(high, self.max_flux_dn)
        return low, high

    @property
    def states_brightness(self) -> bool:
        """True when any brightness field is given."""
        return any(value is not None for value in (self.saturated, self.extended, self.min_flux_dn,
                                                   self.max_flux_dn, self.mag))


@dataclass(frozen=True)
class TargetIdOptions:
    """How targets are predicted and matched (docs/targetid.md)."""

    gate_probability: float = 0.999
    """Probability that a correct detection passes its gate. The gate is the χ² quantile with 2 degrees
    of freedom (one target; 13.8 at 0.999) of the Mahalanobis distance squared, computed with the
    predicted covariance plus the centroid covariance; a joint hypothesis of k targets must also pass
    the quantile with 2k degrees of freedom."""
    default_prior_sigma_km: float = 1.0e6
    """1-σ a-priori observer position error per axis, km, used when the image gives none (a WARNING
    says so): 10⁶ km is a cruise-phase a-priori knowledge without ground tracking."""
    ephemeris_sigma_km: float = 0.0
    """1-σ error per axis of every target's ephemeris, km, independent between targets (override per
    target in :attr:`expected`). 0: ephemerides taken as exact next to the observer's uncertainty."""
    centroid_sigma_floor_px: float = 0.1
    """Smallest centroid 1-σ per axis, px, used in the gates for point-like detections (an
    optimistic σ from the image stage must not reject the right detection)."""
    resolved_sigma_floor_px: float = 1.0
    """Smallest centroid 1-σ per axis, px, used in the gates for saturated or extended detections
    (bleed trails and the centre-of-brightness offset of a phased disk bias them by ~1 px)."""
    use_brightness: bool = True
    """Apply the :attr:`expected` brightness filters (False: geometry alone)."""
    zero_point_flux_dn: float | None = None
    """Flux in DN of a magnitude-0 source in this exposure; needed only by ``expected.*.mag``."""
    reject_flagged: bool = True
    """Never assign a detection whose ``flag`` column (when present) is not ``ok`` (hot pixels and
    cosmic rays kept by the image stage's ``keep_flagged``)."""
    pattern_search: bool = True
    """When targets stay unmatched, search again with the common image offset left free (the relative
    geometry of the targets kept): a pattern found there means the a-priori state is wrong beyond its
    σ. It is reported (status ``outside_gate``), never matched."""
    max_hypotheses: int = 200_000
    """Largest number of search nodes explored; beyond it every searched target is ``ambiguous``
    (the gates are too wide for the clutter: give brightness expectations or a better prior)."""
    expected: Mapping[str, TargetExpectation] = field(default_factory=dict)
    """Expected appearance per target name (names compared case-insensitively)."""

    def __post_init__(self) -> None:
        if not 0.5 <= self.gate_probability < 1.0:
            raise InputError(f"targetid.gate_probability must be in [0.5, 1), got {self.gate_probability}")
        for name in ("default_prior_sigma_km", "centroid_sigma_floor_px", "resolved_sigma_floor_px"):
            if not getattr(self, name) > 0:
                raise InputError(f"targetid.{name} must be positive, got {getattr(self, name)}")
        if not self.ephemeris_sigma_km >= 0:
            raise InputError(f"targetid.ephemeris_sigma_km must be >= 0, got {self.ephemeris_sigma_km}")
        if self.max_hypotheses < 1:
            raise InputError("targetid.max_hypotheses must be at least 1")
        object.__setattr__(self, "expected", {normalize_name(k): v for k, v in dict(self.expected).items()})

    def gate(self, n_targets: int = 1) -> float:
        """χ² gate on the squared Mahalanobis distance of ``n_targets`` jointly (2 dof each)."""
        return chi2_quantile(self.gate_probability, 2 * n_targets)

    def expectation(self, target: str) -> TargetExpectation:
        """The expectation of ``target`` (an empty one when none is configured)."""
        return self.expected.get(normalize_name(target), TargetExpectation())

    def target_ephemeris_sigma_km(self, target: str) -> float:
        """1-σ ephemeris error per axis of ``target``, km."""
        own = self.expectation(target).ephemeris_sigma_km
        return self.ephemeris_sigma_km if own is None else float(own)

    @classmethod
    def from_mapping(cls, block: Mapping[str, Any] | None, source: str = "targetid") -> TargetIdOptions:
        """Options from an image set's ``targetid:`` block; unknown keys raise InputError naming them."""
        if not block:
            return cls()
        if not isinstance(block, Mapping):
            raise InputError(f"{source}: expected a mapping, got {type(block).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(block) - known)
        if unknown:
            raise InputError(f"{source}: unknown option(s) {unknown}; known: {sorted(known)}")
        values = dict(block)
        expected_block = values.pop("expected", None) or {}
        if not isinstance(expected_block, Mapping):
            raise InputError(f"{source}.expected: expected a mapping of target name -> expectation")
        expectation_keys = {f.name for f in fields(TargetExpectation)}
        expected = {}
        for name, spec in expected_block.items():
            spec = spec or {}
            bad = sorted(set(spec) - expectation_keys)
            if bad:
                raise InputError(f"{source}.expected.{name}: unknown key(s) {bad}; known: {sorted(expectation_keys)}")
            expected[str(name)] = TargetExpectation(**spec)
        try:
            return cls(**values, expected=expected)
        except TypeError as error:
            raise InputError(f"{source}: {error}") from None
