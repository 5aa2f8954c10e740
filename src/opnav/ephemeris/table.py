"""Ephemeris from a table of state vectors (bundled CSV, or a Horizons cache), interpolated in time.

Table format (CSV, ``#`` starts a comment line; docs/ephemerides.md)::

    body, epoch_utc, frame, origin, x_km, y_km, z_km [, vx_km_s, vy_km_s, vz_km_s]

``frame`` (``ICRF`` or ``ECLIPJ2000``) and ``origin`` are mandatory on every
row: a table without them is rejected, since the paper's Table 6-7 vectors are
ecliptic while its stars are equatorial, and guessing is how that mix-up
happened. Rows are converted to ICRF on load and back to the asked frame on
output.

Evaluation at an epoch ``t`` for one (body, origin):

* ``t`` equal to a tabulated epoch (within 1 ms): that row.
* ``t`` between two epochs at most ``max_gap_s`` apart: cubic Hermite
  interpolation when the rows hold velocities (position and velocity
  continuous; error ~ h⁴·|r⁗|/384, e.g. 0.05 km for Europa with h = 1 h,
  ~50 km for Charon with h = 1 d), otherwise a cubic spline through all the
  body's epochs (linear with only two; ``velocity_km_s`` is then ``None``).
  A wider gap is refused rather than interpolated.
* ``t`` outside the tabulated span (or a single epoch): the nearest row, moved
  by its velocity times the offset when it has one, provided the offset is at
  most ``hold_s`` (default 1 s); beyond that, :class:`InputError`. Light time
  needs the target at ``t - τ`` (minutes to hours): give the table epochs
  spanning it, raise ``hold_s`` knowingly, or switch light time off.

Origins: the table's own, or another one if the table also holds that
origin's state from a common origin (``r_body/earth = r_body/sun - r_earth/sun``).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from astropy.time import Time
from numpy.typing import NDArray

from opnav.errors import InputError
from opnav.ephemeris.base import BodyState, EpochLike, epoch_label, normalize_name, tdb_jd
from opnav.frames import Frame, convert

log = logging.getLogger(__name__)

REQUIRED_COLUMNS = ("body", "epoch_utc", "frame", "origin", "x_km", "y_km", "z_km")
VELOCITY_COLUMNS = ("vx_km_s", "vy_km_s", "vz_km_s")
J2000_JD = 2451545.0
EXACT_EPOCH_S = 1e-3
"""Offsets below this (s) count as the tabulated epoch itself."""


def tdb_seconds(epochs: Time) -> NDArray[np.float64]:
    """TDB seconds since J2000.0 (JD 2451545.0 TDB) of astropy times."""
    tdb = epochs.tdb
    return ((tdb.jd1 - J2000_JD) + tdb.jd2) * 86400.0


@dataclass(frozen=True)
class TableOptions:
    """How a state table is evaluated between and beyond its epochs."""

    hold_s: float = 1.0
    """Largest offset, seconds, outside the tabulated span (or from a single epoch) that is answered
    with the nearest row (propagated by its velocity when it has one); beyond it, InputError."""
    max_gap_s: float = 86400.0
    """Largest interval, seconds, between two epochs across which the table is interpolated."""


@dataclass(frozen=True)
class _Track:
    """States of one body from one origin, ICRF, sorted by epoch."""

    t_s: NDArray[np.float64]
    position_km: NDArray[np.float64]
    velocity_km_s: NDArray[np.float64] | None
    epochs_utc: tuple[str, ...]


def _rows_frame(values: pd.Series, source: str) -> list[Frame]:
    frames = []
    for row, value in values.items():
        if pd.isna(value) or not str(value).strip():
            raise InputError(f"{source}: row {row}: empty 'frame' (ICRF or ECLIPJ2000 required)")
        try:
            frames.append(Frame.parse(str(value)))
        except InputError as error:
            raise InputError(f"{source}: row {row}: {error}") from None
    return frames


class StateTable:
    """Tabulated geometric states, evaluated by interpolation (see the module docstring)."""

    def __init__(self, rows: pd.DataFrame, source: str, options: TableOptions = TableOptions()) -> None:
        self.source = source
        self.options = options
        missing = [name for name in REQUIRED_COLUMNS if name not in rows.columns]
        if missing:
            raise InputError(f"{source}: missing column(s) {', '.join(missing)}; an ephemeris table needs "
                             f"{', '.join(REQUIRED_COLUMNS)} (frame and origin on every row)")
        if rows.empty:
            raise InputError(f"{source}: the ephemeris table has no rows")
        for name in ("body", "origin", "epoch_utc"):
            empty = rows[name].isna() | (rows[name].astype(str).str.strip() == "")
            if empty.any():
                raise InputError(f"{source}: row {int(np.flatnonzero(empty.to_numpy())[0])}: empty {name!r}")
        frames = _rows_frame(rows["frame"], source)
        try:
            xyz = np.array(rows[["x_km", "y_km", "z_km"]].to_numpy(dtype=float), dtype=float)
        except ValueError as error:
            raise InputError(f"{source}: x_km, y_km, z_km must be numbers ({error})") from None
        if not np.isfinite(xyz).all():
            raise InputError(f"{source}: row {int(np.flatnonzero(~np.isfinite(xyz).all(axis=1))[0])}: "
                             "x_km, y_km, z_km must be finite")
        has_velocity = [name in rows.columns for name in VELOCITY_COLUMNS]
        if any(has_velocity) and not all(has_velocity):
            raise InputError(f"{source}: give all of {', '.join(VELOCITY_COLUMNS)} or none")
        vel = None
        if all(has_velocity):
            try:
                vel = np.array(rows[list(VELOCITY_COLUMNS)].to_numpy(dtype=float), dtype=float)
            except ValueError as error:
                raise InputError(f"{source}: vx_km_s, vy_km_s, vz_km_s must be numbers ({error})") from None
        try:
            epochs = Time([str(e).strip() for e in rows["epoch_utc"]], scale="utc")
        except ValueError as error:
            raise InputError(f"{source}: column epoch_utc: not all UTC ISO dates ({error})") from None
        t_s = tdb_seconds(epochs)
        frame_arr = np.array([f.value for f in frames])
        for value in np.unique(frame_arr):  # rotate every row to ICRF once
            mask = frame_arr == value
            xyz[mask] = convert(xyz[mask], value, Frame.ICRF)
            if vel is not None:
                vel[mask] = convert(vel[mask], value, Frame.ICRF)
        bodies = [normalize_name(b) for b in rows["body"]]
        origins = [normalize_name(o) for o in rows["origin"]]
        labels = [str(e).strip() for e in rows["epoch_utc"]]
        self._tracks: dict[tuple[str, str], _Track] = {}
        keys = sorted(set(zip(bodies, origins)))
        key_arr = np.array([f"{b}\0{o}" for b, o in zip(bodies, origins)])
        for body, origin in keys:
            idx = np.flatnonzero(key_arr == f"{body}\0{origin}")
            idx = idx[np.argsort(t_s[idx], kind="stable")]
            self._tracks[(body, origin)] = self._make_track(body, origin, idx, t_s, xyz, vel, labels)

    def _make_track(self, body: str, origin: str, idx: NDArray[np.int64], t_s: NDArray[np.float64],
                    xyz: NDArray[np.float64], vel: NDArray[np.float64] | None, labels: list[str]) -> _Track:
        keep = [idx[0]]
        for i in idx[1:]:
            if t_s[i] - t_s[keep[-1]] < EXACT_EPOCH_S:
                if not np.allclose(xyz[i], xyz[keep[-1]], rtol=0, atol=1e-6):
                    raise InputError(f"{self.source}: {body!r} from {origin!r} has two different positions "
                                     f"at {labels[i]}")
                continue
            keep.append(i)
        keep_arr = np.array(keep)
        velocity = None
        if vel is not None and np.isfinite(vel[keep_arr]).all():
            velocity = vel[keep_arr]
        return _Track(t_s[keep_arr], xyz[keep_arr], velocity, tuple(labels[i] for i in keep_arr))

    @property
    def keys(self) -> list[tuple[str, str]]:
        """(body, origin) pairs the table holds."""
        return list(self._tracks)

    def origins_of(self, body: str) -> list[str]:
        """Origins from which the table holds ``body``."""
        return [o for b, o in self._tracks if b == normalize_name(body)]

    def evaluate(self, body: str, origin: str, t_s: float, epoch_text: str) -> tuple[np.ndarray, np.ndarray | None]:
        """ICRF position (km) and velocity (km/s, or None) of ``body`` from ``origin`` at TDB ``t_s``."""
        track = self._tracks[(body, origin)]
        t, n = track.t_s, len(track.t_s)
        first, last = t[0], t[-1]
        if t_s < first - EXACT_EPOCH_S or t_s > last + EXACT_EPOCH_S or n == 1:
            end = 0 if abs(t_s - first) <= abs(t_s - last) else n - 1
            offset = t_s - t[end]
            if abs(offset) <= max(self.options.hold_s, EXACT_EPOCH_S):
                if track.velocity_km_s is None:
                    return track.position_km[end].copy(), None
                v = track.velocity_km_s[end]
                return track.position_km[end] + v * offset, v.copy()
            span = track.epochs_utc[0] if n == 1 else f"{track.epochs_utc[0]} to {track.epochs_utc[-1]}"
            raise InputError(
                f"{self.source}: {body!r} from {origin!r} is tabulated at {span} only; {epoch_text} is "
                f"{abs(offset):.3f} s beyond (hold_s = {self.options.hold_s:g} s). Add epochs to the table, "
                "raise hold_s in the ephemeris block, or switch light time off")
        i = int(np.clip(np.searchsorted(t, t_s, side="right") - 1, 0, n - 2))
        if abs(t_s - t[i]) < EXACT_EPOCH_S or abs(t_s - t[i + 1]) < EXACT_EPOCH_S:
            j = i if abs(t_s - t[i]) < EXACT_EPOCH_S else i + 1
            v = None if track.velocity_km_s is None else track.velocity_km_s[j].copy()
            return track.position_km[j].copy(), v
        h = t[i + 1] - t[i]
        if h > self.options.max_gap_s:
            raise InputError(
                f"{self.source}: {body!r} from {origin!r}: {epoch_text} falls between {track.epochs_utc[i]} and "
                f"{track.epochs_utc[i + 1]}, {h:.0f} s apart (max_gap_s = {self.options.max_gap_s:g} s); "
                "refusing to interpolate across the gap")
        if track.velocity_km_s is not None:
            return _hermite(t[i], h, track.position_km[i], track.position_km[i + 1],
                            track.velocity_km_s[i], track.velocity_km_s[i + 1], t_s)
        if n == 2:
            s = (t_s - t[0]) / h
            return (1.0 - s) * track.position_km[0] + s * track.position_km[1], None
        from scipy.interpolate import CubicSpline  # ~0.8 s to import: only for tracks without velocities

        spline = CubicSpline(t, track.position_km, axis=0)
        return np.asarray(spline(t_s), dtype=float), None


def _hermite(t0: float, h: float, p0: np.ndarray, p1: np.ndarray, v0: np.ndarray, v1: np.ndarray,
             t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite position and its derivative on [t0, t0+h] (km, km/s)."""
    s = (t_s - t0) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    position = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    velocity = (d00 * p0 + d01 * p1) / h + d10 * v0 + d11 * v1
    return position, velocity


class TableProvider:
    """Ephemeris provider over a :class:`StateTable` (a bundled CSV or cached Horizons vectors)."""

    name = "table"

    def __init__(self, table: StateTable) -> None:
        self.table = table

    @classmethod
    def from_csv(cls, path: str | Path, options: TableOptions = TableOptions()) -> TableProvider:
        """Read a CSV in the table format (module docstring); InputError names the file and the problem."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"ephemeris table {path} not found")
        try:
            rows = pd.read_csv(path, comment="#", skipinitialspace=True)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as error:
            raise InputError(f"{path}: cannot read as CSV ({error})") from None
        rows.columns = [str(c).strip() for c in rows.columns]
        return cls(StateTable(rows, str(path), options))

    def _icrf(self, body: str, origin: str, t_s: float, epoch_text: str) -> tuple[np.ndarray, np.ndarray | None]:
        if body == origin:
            return np.zeros(3), np.zeros(3)
        if (body, origin) in self.table.keys:
            return self.table.evaluate(body, origin, t_s, epoch_text)
        for common in self.table.origins_of(body):
            if (origin, common) in self.table.keys:
                p_b, v_b = self.table.evaluate(body, common, t_s, epoch_text)
                p_o, v_o = self.table.evaluate(origin, common, t_s, epoch_text)
                v = None if v_b is None or v_o is None else v_b - v_o
                return p_b - p_o, v
        available = self.table.origins_of(body)
        if not available:
            bodies = sorted({b for b, _ in self.table.keys})
            raise InputError(f"{self.table.source}: no body {body!r} in the table; it holds {', '.join(bodies)}")
        raise InputError(f"{self.table.source}: {body!r} is tabulated from origin {', '.join(available)} only; "
                         f"origin {origin!r} needs the state of {origin!r} from that origin in the same table")

    def state(self, body: str, epoch_utc: EpochLike, frame: Frame | str = Frame.ICRF,
              origin: str | None = None) -> BodyState:
        """Geometric state of ``body`` at ``epoch_utc`` from ``origin`` (default: the table's) in ``frame``."""
        frame = Frame.parse(frame)
        name = normalize_name(body)
        if origin is None:
            available = self.table.origins_of(name)
            if not available:
                bodies = sorted({b for b, _ in self.table.keys})
                raise InputError(f"{self.table.source}: no body {body!r} in the table; it holds {', '.join(bodies)}")
            if len(available) > 1:
                raise InputError(f"{self.table.source}: {body!r} is tabulated from several origins "
                                 f"({', '.join(available)}); say which")
            origin_name = available[0]
        else:
            origin_name = normalize_name(origin)
        jd1, jd2 = tdb_jd(epoch_utc)
        text = epoch_label(epoch_utc)
        position, velocity = self._icrf(name, origin_name, ((jd1 - J2000_JD) + jd2) * 86400.0, text)
        position = convert(position, Frame.ICRF, frame)
        velocity = None if velocity is None else convert(velocity, Frame.ICRF, frame)
        return BodyState(name, text, position, velocity, frame, origin_name, self.table.source)


def table_options(spec: Mapping, where: str) -> TableOptions:
    """TableOptions from an ``ephemeris:`` block's optional ``hold_s`` and ``max_gap_s``."""
    values = {}
    for key in ("hold_s", "max_gap_s"):
        if key in spec:
            try:
                values[key] = float(spec[key])
            except (TypeError, ValueError):
                raise InputError(f"{where}: ephemeris {key} must be a number of seconds, got {spec[key]!r}") from None
            if values[key] < 0:
                raise InputError(f"{where}: ephemeris {key} must not be negative")
    return TableOptions(**values)
