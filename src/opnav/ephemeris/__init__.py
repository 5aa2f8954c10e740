"""Ephemerides: geometric body states from DE421, JPL Horizons (cached) or a bundled table.

One interface, :class:`EphemerisProvider`, whose ``state(body, epoch_utc,
frame, origin)`` returns a :class:`BodyState` (km, km/s, frame and origin
stated, no light time or aberration: see :mod:`opnav.apparent`). Three
providers, chosen by an image set's ``ephemeris:`` block through
:func:`make_provider`::

    ephemeris: {kind: de421}
    ephemeris: {kind: horizons, cache_dir: resources/ephemerides, offline: true}
    ephemeris: {kind: table, path: catalogs/paper_lorri/table6_bodies.csv, hold_s: 1.0, max_gap_s: 86400}

See docs/ephemerides.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from opnav.errors import InputError
from opnav.ephemeris.base import BodyState, EphemerisProvider, normalize_name, shift_epoch_utc, tdb_jd
from opnav.lazy import lazy_names

# the table provider (pandas, scipy.interpolate: ~0.8 s) is imported when a set or a caller uses it
lazy_names(__name__, {name: "opnav.ephemeris.table" for name in ("StateTable", "TableOptions", "TableProvider")})

KINDS = ("de421", "horizons", "table")

__all__ = ["BodyState", "EphemerisProvider", "make_provider", "normalize_name", "shift_epoch_utc", "tdb_jd",
           "StateTable", "TableOptions", "TableProvider", "KINDS"]


def make_provider(spec: Mapping, root: Path = Path(".")) -> EphemerisProvider:
    """The provider an image set's ``ephemeris:`` block asks for; relative paths are taken from ``root``.

    ``{kind: de421}`` (optional ``path`` of another SPK kernel),
    ``{kind: horizons, cache_dir?: resources/ephemerides, offline?: true}``,
    ``{kind: table, path: FILE.csv, hold_s?: 1.0, max_gap_s?: 86400}``.
    Raises :class:`InputError` naming the field for an unknown kind or a missing path.
    """
    if not isinstance(spec, Mapping):
        raise InputError(f"ephemeris: expected a mapping with a 'kind' ({', '.join(KINDS)}), got {spec!r}")
    kind = str(spec.get("kind", "")).strip().lower()
    root = Path(root)
    if kind == "de421":
        from opnav.ephemeris.de421 import De421Provider

        path = spec.get("path")
        return De421Provider(root / path if path else None)
    if kind == "table":
        from opnav.ephemeris.table import TableProvider, table_options

        if not spec.get("path"):
            raise InputError("ephemeris: kind 'table' needs a 'path' to the CSV")
        return TableProvider.from_csv(root / str(spec["path"]), table_options(spec, "ephemeris"))
    if kind == "horizons":
        from opnav.ephemeris.horizons import HorizonsProvider
        from opnav.ephemeris.table import table_options

        cache_dir = root / str(spec.get("cache_dir", "resources/ephemerides"))
        return HorizonsProvider(cache_dir, offline=bool(spec.get("offline", True)),
                                options=table_options(spec, "ephemeris"))
    raise InputError(f"ephemeris: unknown kind {spec.get('kind')!r}; known: {', '.join(KINDS)}")
