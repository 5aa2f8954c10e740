"""New Horizons LORRI FITS headers: image metadata, the a-priori attitude, and the opnav pixel orientation.

Header keywords read (LORRI Level-2 ``*_sci.fit`` primary header, written by
the New Horizons SOC pipeline; see the NH LORRI SIS and the ``NOTE`` of each
PDS label: "FITS header values ... were chosen to serve operational purposes
and should be used with care"):

=========  ==============================================================
SPCSCET    mid-exposure time, TDB seconds past J2000 (float)
SPCUTCAL   mid-exposure time, UTC calendar (ISO string)
SPCUTCJD   mid-exposure time, UTC Julian date, a string ``'JD 2457047.6438...'``
EXPTIME    exposure, s
SFORMAT    binning, ``'1X1     '`` or ``'4X4     '``
SPCBRRA/   boresight RA/Dec, degrees, EME J2000 (ICRF to ~20 mas)
SPCBRDEC
SPCQA,     NH_LORRI attitude quaternion, scalar first (SPCQA = cos(θ/2)), SPICE
SPCQX-Z    formula; its matrix (SPICE q2m = opnav quaternion_to_matrix) takes
           NH_LORRI components to J2000 ones (header comment: "Quaternion to
           transform instrument vectors to EME J2000 vectors"): it rotates the
           J2000 axes onto the NH_LORRI axes. The label's ``QUATERNION`` is the
           spacecraft's (NH_SPACECRAFT, the header's SPCSCQ*), not LORRI's.
SPCSSCX-Z  **Sun relative to the spacecraft**, km, EME J2000 ("Sun vec wrt
           S/C observer"): the spacecraft's heliocentric position is minus it
CRPIX/CRVAL/CD/PC/CTYPE (+ SIP A_p_q, B_p_q)  the WCS
=========  ==============================================================

Missing geometry is written as -1E+32 by the pipeline and read as NaN here.

Header pointing is a *prior*, not truth: it comes from the spacecraft's
attitude estimate at the time (Cheng et al. 2008 quote the LORRI pointing
knowledge as tens of µrad), and opnav's star identification refines it.

Pixel orientation: PDS labels say ``LINE_DISPLAY_DIRECTION = "UP"`` for
LORRI, i.e. the first stored row is the *bottom* of the displayed sky (the
FITS convention). opnav wants row 0 at the top (y down, DESIGN.md), so
:func:`to_opnav_orientation` reverses the rows (and the columns if
``SAMPLE_DISPLAY_DIRECTION = "LEFT"``) and rewrites the WCS (CRPIX, the CD/PC
column and the SIP coefficients) so that astropy's WCS of the written file
maps opnav pixels (x = column + 0.5, y = row + 0.5) to the same sky.
:func:`prior_attitude_from_wcs` then gives the ICRF → camera (uvw: u
boresight, v left, w up) attitude of that orientation; a mirrored sky
(det = −1) is refused because no pinhole camera sees one.

:func:`prior_attitude_from_quaternion` gives the same prior from SPCQ*:
A = M · C(q)ᵀ with C(q) = quaternion_to_matrix(q) (NH_LORRI → J2000) and the
fixed alignment :data:`NH_LORRI_TO_CAMERA` M (u = −Z_LORRI, the boresight;
v = −X_LORRI, image left; w = +Y_LORRI, image up, in the opnav orientation).
Checked on real products (the numbers are in docs/starid.md): on the Level-2
header of lor_0030713591_0x633_sci (4×4, 2007-01-10) the quaternion prior and
the WCS prior differ by 5.8″ (one binned pixel along each image axis: the
SOC's WCS puts the SPICE boresight at CRPIX 127.5, the image centre is at
128.5) and by 0.3″ in roll; the transposed or mirrored alignment is off by
~90° or flips the sky. With the spacecraft-to-LORRI rotation of that header,
the label quaternion of lor_0284676508_0x630_sci (1×1, 2015) puts Pluto within
1.3 px of the label's APPROX_TARGET_LINE/SAMPLE and north at the label's
CELESTIAL_NORTH_CLOCK_ANGLE (27.8°).
"""

from __future__ import annotations

import logging
import math
import re
import warnings
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from opnav.attitude import matrix_to_quaternion, radec_roll_from_attitude
from opnav.errors import InputError
from opnav.frames import radec_deg_to_unit

log = logging.getLogger(__name__)

MISSING_VALUE = -1e32
"""The NH pipeline's marker for geometry it could not compute."""
UTC_TDB_CONSISTENCY_S = 0.05
"""Largest accepted difference between SPCUTCAL/SPCUTCJD and SPCSCET, seconds (SPCUTCJD has 7 decimals ≈ 9 ms)."""
NH_LORRI_TO_CAMERA = ((0.0, 0.0, -1.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
"""NH_LORRI frame → opnav uvw for the opnav orientation of a LINE UP / SAMPLE RIGHT product (rows
reversed): rows are u = −Z (boresight), v = −X (image left), w = +Y (image up) in NH_LORRI (module docstring)."""
HEADER_QUATERNION_ORDER = "scalar_first"
"""Component order of SPCQA, SPCQX, SPCQY, SPCQZ."""
HEADER_QUATERNION_DIRECTION = "instrument_to_icrf"
"""What the matrix of the SPCQ* quaternion transforms (opnav.starid.prior conventions)."""
WCS_KEY = re.compile(r"^(CRPIX\d|CRVAL\d|CDELT\d|CTYPE\d|CUNIT\d|CROTA\d|CD\d_\d|PC\d_\d|PC0\d_0\d|LONPOLE|LATPOLE|"
                     r"RADESYS|EQUINOX|WCSAXES|[AB]P?_ORDER|[AB]P?_\d+_\d+|[AB]P?_DMAX)$")


def _number(header: Any, key: str) -> float:
    """A header float, NaN when absent or the pipeline's missing marker."""
    value = header.get(key)
    if value is None:
        return math.nan
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(f"FITS keyword {key} = {value!r} is not a number") from None
    return math.nan if number <= MISSING_VALUE * 0.1 else number


def parse_sformat(value: Any) -> int:
    """Binning factor of an SFORMAT value (``'4X4     '`` → 4); InputError otherwise."""
    match = re.fullmatch(r"\s*(\d)X(\d)\s*", str(value).upper())
    if not match or match.group(1) != match.group(2):
        raise InputError(f"FITS keyword SFORMAT = {value!r}: expected '1X1' or '4X4'")
    return int(match.group(1))


def parse_spcutcjd(value: Any) -> float:
    """Julian date of an SPCUTCJD string ``'JD 2454110.7369313'`` (UTC)."""
    match = re.fullmatch(r"\s*(?:JD)?\s*([0-9]+(?:\.[0-9]*)?)\s*", str(value))
    if not match:
        raise InputError(f"FITS keyword SPCUTCJD = {value!r}: expected 'JD <julian date>'")
    return float(match.group(1))


@dataclass(frozen=True)
class LorriMetadata:
    """LORRI header facts, in opnav units. Pointing fields are priors (module docstring)."""

    epoch_utc: str
    """Mid-exposure UTC, ISO 8601 (SPCUTCAL, else from SPCUTCJD, else from SPCSCET)."""
    epoch_tdb_s_past_j2000: float
    """Mid-exposure, TDB seconds past J2000 (SPCSCET)."""
    exposure_s: float
    binning: int
    width_px: int
    height_px: int
    header_boresight_ra_deg: float
    header_boresight_dec_deg: float
    header_quaternion_j2000_to_lorri_wxyz: tuple[float, float, float, float]
    """SPCQA, SPCQX, SPCQY, SPCQZ as written: rotates the J2000 axes onto the NH_LORRI axes, so its matrix
    takes NH_LORRI components to J2000 (order ``scalar_first``, direction ``instrument_to_icrf``); NH_LORRI is
    not opnav's uvw (:data:`NH_LORRI_TO_CAMERA`)."""
    sun_from_spacecraft_icrf_km: tuple[float, float, float]
    """SPCSSCX/Y/Z: the Sun's position relative to the spacecraft, EME J2000 ≈ ICRF, km."""
    target: str
    product_id: str

    @property
    def spacecraft_from_sun_icrf_km(self) -> tuple[float, float, float]:
        """The spacecraft's heliocentric position, ICRF, km (minus the header's Sun vector)."""
        return tuple(-c for c in self.sun_from_spacecraft_icrf_km)  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (NaN becomes None)."""
        def clean(value: Any) -> Any:
            if isinstance(value, float) and not math.isfinite(value):
                return None
            if isinstance(value, (tuple, list)):
                return [clean(v) for v in value]
            return value

        out = {key: clean(value) for key, value in asdict(self).items()}
        out["spacecraft_from_sun_icrf_km"] = clean(self.spacecraft_from_sun_icrf_km)
        return out


def lorri_metadata(header: Any, source: str = "FITS header") -> LorriMetadata:
    """Read the LORRI keywords (module docstring) of a primary header; InputError naming ``source``."""
    from astropy.time import Time

    try:
        width, height = int(header["NAXIS1"]), int(header["NAXIS2"])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{source}: no NAXIS1/NAXIS2 image size") from None
    try:
        binning = parse_sformat(header["SFORMAT"]) if "SFORMAT" in header else max(1, 1024 // height)
        scet = _number(header, "SPCSCET")
        if "SPCUTCAL" in header:
            epoch = Time(str(header["SPCUTCAL"]).strip(), scale="utc")
        elif "SPCUTCJD" in header:
            epoch = Time(parse_spcutcjd(header["SPCUTCJD"]), format="jd", scale="utc")
        elif math.isfinite(scet):
            epoch = Time(2451545.0, scet / 86400.0, format="jd", scale="tdb").utc
        else:
            raise InputError(f"{source}: no mid-exposure time (SPCUTCAL, SPCUTCJD or SPCSCET)")
    except InputError as error:
        raise InputError(f"{source}: {error}") from None
    except ValueError as error:
        raise InputError(f"{source}: unreadable mid-exposure time ({error})") from None
    if math.isfinite(scet):
        from_scet = Time(2451545.0, scet / 86400.0, format="jd", scale="tdb")
        gap = abs((epoch.tdb - from_scet).to_value("s"))
        if gap > UTC_TDB_CONSISTENCY_S:
            log.warning("%s: SPCUTCAL/SPCUTCJD and SPCSCET differ by %.3f s; using the UTC keyword", source, gap)
    else:
        scet = float((epoch.tdb - Time(2451545.0, format="jd", scale="tdb")).to_value("s"))
    quaternion = tuple(_number(header, key) for key in ("SPCQA", "SPCQX", "SPCQY", "SPCQZ"))
    sun = tuple(_number(header, key) for key in ("SPCSSCX", "SPCSSCY", "SPCSSCZ"))
    return LorriMetadata(
        epoch_utc=epoch.utc.isot, epoch_tdb_s_past_j2000=float(scet), exposure_s=_number(header, "EXPTIME"),
        binning=binning, width_px=width, height_px=height,
        header_boresight_ra_deg=_number(header, "SPCBRRA"), header_boresight_dec_deg=_number(header, "SPCBRDEC"),
        header_quaternion_j2000_to_lorri_wxyz=quaternion,  # type: ignore[arg-type]
        sun_from_spacecraft_icrf_km=sun,  # type: ignore[arg-type]
        target=str(header.get("TARGET", "")).strip(), product_id=str(header.get("OBSNAME", "")).strip())


# ---------------------------------------------------------------- orientation
def _flip_wcs_axis(header: Any, axis: int, length: int) -> None:
    """Rewrite the WCS of ``header`` in place for a reversal of pixel axis ``axis`` (1 = x, 2 = y).

    Pixel offset d = p − CRPIX becomes −d' with CRPIX' = N + 1 − CRPIX; the linear
    matrix's column ``axis`` changes sign; SIP forward/inverse terms follow
    A'_pq = s^q A_pq etc. (s = −1 on the flipped axis), with an extra sign on
    the polynomial of the flipped axis itself (Shupe et al. 2005, the SIP convention).
    """
    key = f"CRPIX{axis}"
    if key in header:
        header[key] = length + 1 - float(header[key])
    flipped_any = False
    for i in (1, 2):
        for name in (f"CD{i}_{axis}", f"PC{i}_{axis}"):
            if name in header:
                header[name] = -float(header[name])
                flipped_any = True
    if not flipped_any:  # CDELT form without a matrix (PC = identity)
        name = f"CDELT{axis}"
        if name not in header:
            raise InputError(f"WCS has neither CD/PC nor CDELT{axis}: cannot re-orient it")
        if any(k in header for k in ("CROTA1", "CROTA2")):
            raise InputError("WCS uses CROTA: re-orienting it is not supported")
        header[name] = -float(header[name])
    for card in list(header.keys()):
        match = re.fullmatch(r"(A|B|AP|BP)_(\d+)_(\d+)", card)
        if not match:
            continue
        poly, p, q = match.group(1), int(match.group(2)), int(match.group(3))
        power = p if axis == 1 else q
        sign = (-1) ** power
        own_axis = (poly in ("A", "AP") and axis == 1) or (poly in ("B", "BP") and axis == 2)
        if own_axis:
            sign = -sign
        header[card] = sign * float(header[card])


@dataclass(frozen=True)
class Oriented:
    """Pixels and header in opnav orientation (row 0 at the top, x to the right)."""

    pixels: NDArray[np.float32]
    header: Any
    flipped_rows: bool
    flipped_columns: bool


def to_opnav_orientation(data: NDArray, header: Any, line_display_direction: str = "UP",
                         sample_display_direction: str = "RIGHT") -> Oriented:
    """Reverse rows/columns as the PDS display directions require (module docstring) and fix the WCS.

    ``line_display_direction``: ``UP`` (first stored row at the bottom, the FITS and
    LORRI convention) or ``DOWN``; ``sample_display_direction``: ``RIGHT`` or ``LEFT``.
    """
    line = line_display_direction.upper()
    sample = sample_display_direction.upper()
    if line not in ("UP", "DOWN") or sample not in ("RIGHT", "LEFT"):
        raise InputError(f"unsupported display directions LINE={line!r} SAMPLE={sample!r} (rotated layouts "
                         "are not handled)")
    pixels = np.asarray(data, dtype=np.float32)
    if pixels.ndim != 2:
        raise InputError(f"LORRI image must be 2-D, got shape {pixels.shape}")
    out = header.copy()
    height, width = pixels.shape
    flip_rows, flip_columns = line == "UP", sample == "LEFT"
    if flip_rows:
        pixels = pixels[::-1, :]
        _flip_wcs_axis(out, 2, height)
    if flip_columns:
        pixels = pixels[:, ::-1]
        _flip_wcs_axis(out, 1, width)
    out["OPNVORNT"] = ("ROW0=TOP", "opnav: row 0 is the top of the image, x right")
    out["OPNVFLPY"] = (flip_rows, "opnav reversed the stored rows")
    out["OPNVFLPX"] = (flip_columns, "opnav reversed the stored columns")
    return Oriented(np.ascontiguousarray(pixels), out, flip_rows, flip_columns)


def celestial_wcs(header: Any, source: str = "FITS header") -> Any:
    """astropy WCS of the header's celestial axes; InputError if it has none."""
    from astropy.wcs import WCS, FITSFixedWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FITSFixedWarning)
        try:
            wcs = WCS(header, relax=True).celestial
        except Exception as error:  # noqa: BLE001 - astropy raises several types on bad WCS
            raise InputError(f"{source}: unusable WCS ({error})") from None
    if not wcs.has_celestial:
        raise InputError(f"{source}: no celestial WCS (CTYPE RA---/DEC--)")
    return wcs


def pixel_to_icrf(wcs: Any, x_px: Any, y_px: Any) -> NDArray[np.float64]:
    """ICRF unit vectors of opnav pixel coordinates (x right, y down, pixel centres at +0.5)."""
    ra, dec = wcs.all_pix2world(np.asarray(x_px, float) - 0.5, np.asarray(y_px, float) - 0.5, 0)
    return radec_deg_to_unit(ra, dec)


@dataclass(frozen=True)
class PriorAttitude:
    """A-priori attitude from the header (WCS or quaternion): ICRF → camera (uvw), a prior not truth."""

    matrix: NDArray[np.float64]
    q_wxyz: tuple[float, float, float, float]
    ra_deg: float
    dec_deg: float
    roll_deg: float
    pixel_scale_arcsec: float
    """Mean pixel scale at the image centre, arcsec/px (NaN from a quaternion, which has no scale)."""


def prior_attitude_from_wcs(header: Any, source: str = "FITS header") -> PriorAttitude:
    """Attitude of an opnav-oriented image (row 0 at the top) from its WCS.

    u = direction of the image centre (W/2, H/2); v = towards decreasing x
    (image left); w = towards decreasing y (image up); orthonormalised (u kept,
    v made perpendicular, w = u × v). InputError if the sky appears mirrored.
    """
    wcs = celestial_wcs(header, source)
    width, height = int(header["NAXIS1"]), int(header["NAXIS2"])
    cx, cy = width / 2.0, height / 2.0
    centre, left, up = pixel_to_icrf(wcs, [cx, cx - 1.0, cx], [cy, cy, cy - 1.0])
    u = centre / np.linalg.norm(centre)
    v = left - u * (left @ u)
    v /= np.linalg.norm(v)
    w_measured = up - u * (up @ u)
    w = np.cross(u, v)
    if w @ w_measured < 0:
        raise InputError(f"{source}: the WCS shows a mirrored sky in opnav orientation; check the label's "
                         "LINE/SAMPLE_DISPLAY_DIRECTION handling")
    matrix = np.vstack([u, v, w])
    ra, dec, roll = radec_roll_from_attitude(matrix)
    scale = math.degrees(math.acos(min(1.0, float(left @ centre)))) * 3600.0
    q = tuple(float(c) for c in matrix_to_quaternion(matrix))
    return PriorAttitude(matrix, q, ra, dec, roll, scale)  # type: ignore[arg-type]


def prior_attitude_from_quaternion(q_wxyz: Any, flipped_rows: bool = True, flipped_columns: bool = False,
                                   source: str = "FITS header") -> PriorAttitude:
    """Attitude of an opnav-oriented image from the header quaternion SPCQA, SPCQX-Z (module docstring).

    ``q_wxyz``: the four SPCQ* values as written (:attr:`LorriMetadata.header_quaternion_j2000_to_lorri_wxyz`);
    ``flipped_rows``/``flipped_columns``: what :func:`to_opnav_orientation` did. Only the LORRI layout
    (rows reversed, columns kept) was checked against real headers; any other is refused, as is a
    missing (NaN), non-finite or non-unit quaternion (InputError naming ``source``).
    """
    from opnav.starid.prior import prior_from_quaternion

    if not (flipped_rows and not flipped_columns):
        raise InputError(f"{source}: the NH_LORRI → camera alignment is known only for LINE_DISPLAY_DIRECTION UP, "
                         "SAMPLE_DISPLAY_DIRECTION RIGHT (rows reversed, columns kept); use the WCS prior")
    q = np.asarray(q_wxyz, dtype=float)
    if q.shape == (4,) and np.all(np.isnan(q)):
        raise InputError(f"{source}: no header quaternion (SPCQA, SPCQX, SPCQY, SPCQZ missing)")
    matrix = prior_from_quaternion(q, HEADER_QUATERNION_ORDER, HEADER_QUATERNION_DIRECTION, NH_LORRI_TO_CAMERA,
                                   source=f"{source}: SPCQA-SPCQZ")
    ra, dec, roll = radec_roll_from_attitude(matrix)
    quaternion = tuple(float(c) for c in matrix_to_quaternion(matrix))
    return PriorAttitude(matrix, quaternion, ra, dec, roll, math.nan)  # type: ignore[arg-type]


def wcs_cards(header: Any) -> list[str]:
    """Names of the WCS keywords present in ``header``."""
    return [key for key in header.keys() if WCS_KEY.match(key)]
