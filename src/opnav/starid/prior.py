"""A-priori attitudes for tracking: from a FITS celestial WCS, from a quaternion, or a previous frame's table.

:func:`prior_from_wcs` maps a grid of pixels through the WCS to ICRF directions
and through the camera model to camera-frame directions, and fits the attitude
(Wahba, SVD) that relates them. This needs no assumption about the WCS's
projection or the camera's axes beyond the pixel conventions: astropy's
pixel coordinates are 0-based with the first pixel centre at 0, opnav's put it
at 0.5, so opnav x = astropy x + 0.5. The prior's error is that of the WCS
(for a raw spacecraft header, the spacecraft attitude knowledge and the
camera's alignment), which the caller states as the prior σ.

:func:`prior_from_quaternion` turns an attitude quaternion (a spacecraft or
instrument header's, a C-kernel's) into the same ICRF → camera (uvw) matrix.
Quaternions come in several conventions and nothing in four numbers tells them
apart, so every convention is an argument, never a guess:

* ``order``: ``scalar_first`` (q_w, q_x, q_y, q_z; SPICE, opnav) or
  ``scalar_last`` (q_x, q_y, q_z, q_w; many flight and ROS conventions);
* ``direction``: ``icrf_to_instrument`` when
  :func:`opnav.attitude.quaternion_to_matrix` of it (the SPICE ``q2m``
  matrix, Rotation.from_quat) gives instrument components from ICRF ones,
  as a SPICE C-kernel quaternion and opnav's attitude quaternion do;
  ``instrument_to_icrf`` when that matrix goes the other way (the quaternion
  that rotates the ICRF axes onto the instrument axes, e.g. the New Horizons
  FITS SPCQ* keywords, "quaternion to transform instrument vectors to EME
  J2000 vectors");
* ``instrument_to_camera``: the fixed 3×3 rotation M from the instrument frame
  the quaternion refers to into opnav's camera frame (u boresight out, v left
  in the image, w up; docs/conventions.md): v_camera = M @ v_instrument. Its
  rows are the camera axes u, v, w expressed in the instrument frame. The
  identity when the quaternion already refers to opnav's uvw.

The prior is then A = M @ C with C the ICRF → instrument matrix.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from opnav.attitude import quaternion_to_matrix, wahba_svd
from opnav.camera import PinholeCamera
from opnav.errors import InputError
from opnav.frames import radec_deg_to_unit

ICRS_LIKE = {"ICRS", "FK5", ""}
"""RADESYS values taken as ICRF axes (FK5 J2000 differs from ICRS by < 0.1″)."""
QUATERNION_ORDERS = ("scalar_first", "scalar_last")
"""Component orders of a quaternion (module docstring)."""
QUATERNION_DIRECTIONS = ("icrf_to_instrument", "instrument_to_icrf")
"""What the rotation matrix of a quaternion transforms (module docstring)."""
UNIT_NORM_TOLERANCE = 1e-3
"""Largest accepted | |q| − 1 |: a quaternion further from unit norm is a wrong or garbled input, not rounding."""
ALIGNMENT_TOLERANCE = 1e-6
"""Largest accepted element of |M Mᵀ − I| and |det M − 1| for an alignment matrix (≈ 0.2″ of rotation)."""


def prior_from_wcs(wcs: Any, camera: PinholeCamera, source: str = "WCS", grid: int = 5) -> NDArray[np.float64]:
    """ICRF → camera matrix implied by an astropy celestial WCS for ``camera`` (module docstring)."""
    if wcs is None or not getattr(wcs, "has_celestial", False):
        raise InputError(f"{source}: no celestial WCS to take a prior attitude from")
    frame = str(getattr(wcs.wcs, "radesys", "") or "").strip().upper()
    if frame not in ICRS_LIKE:
        raise InputError(f"{source}: WCS RADESYS {frame!r} is not ICRS/FK5 (J2000); cannot use it as an ICRF prior")
    fractions = np.linspace(0.1, 0.9, grid)
    x, y = np.meshgrid(fractions * camera.width_px, fractions * camera.height_px)
    x, y = x.ravel(), y.ravel()
    try:
        ra, dec = wcs.celestial.pixel_to_world_values(x - 0.5, y - 0.5)
    except Exception as error:  # astropy raises several kinds for broken projections
        raise InputError(f"{source}: WCS cannot map pixels to the sky: {error}") from None
    reference = radec_deg_to_unit(np.asarray(ra, float), np.asarray(dec, float))
    if not np.all(np.isfinite(reference)):
        raise InputError(f"{source}: WCS gives non-finite sky positions inside the image")
    return wahba_svd(camera.pixel_to_uvw(x, y), reference).matrix


def check_alignment(matrix: Any, source: str = "alignment") -> NDArray[np.float64]:
    """A 3×3 proper rotation from ``matrix`` (nested lists or an array), snapped to the nearest rotation.

    InputError naming ``source`` if it is not 3×3, not finite, not orthonormal or
    has det ≠ +1 (a mirror) beyond :data:`ALIGNMENT_TOLERANCE`.
    """
    try:
        m = np.asarray(matrix, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{source}: alignment must be a 3x3 matrix of numbers, got {matrix!r}") from None
    if m.shape != (3, 3):
        raise InputError(f"{source}: alignment must be a 3x3 matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise InputError(f"{source}: alignment matrix has non-finite elements")
    off = float(np.max(np.abs(m @ m.T - np.eye(3))))
    if off > ALIGNMENT_TOLERANCE:
        raise InputError(f"{source}: alignment matrix is not orthonormal (|M Mᵀ − I| up to {off:.3g}); "
                         "give the rotation from the instrument frame into the camera uvw frame")
    det = float(np.linalg.det(m))
    if abs(det - 1.0) > ALIGNMENT_TOLERANCE:
        raise InputError(f"{source}: alignment matrix has determinant {det:.6g}, not +1: it mirrors the frame "
                         "(an axis sign or an axis swap is wrong)")
    u, _, vt = np.linalg.svd(m)
    return u @ vt


def quaternion_wxyz(quaternion: Any, order: str, source: str = "quaternion") -> NDArray[np.float64]:
    """The checked, normalised scalar-first form of ``quaternion`` given in ``order`` (module docstring)."""
    if order not in QUATERNION_ORDERS:
        raise InputError(f"{source}: quaternion order must be one of {list(QUATERNION_ORDERS)}, got {order!r}")
    try:
        q = np.asarray(quaternion, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{source}: quaternion must be 4 numbers, got {quaternion!r}") from None
    if q.shape != (4,):
        raise InputError(f"{source}: quaternion must be 4 numbers, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError(f"{source}: quaternion {q.tolist()} has non-finite components")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > UNIT_NORM_TOLERANCE:
        raise InputError(f"{source}: quaternion {q.tolist()} has norm {norm:.6g}, not 1 (within "
                         f"{UNIT_NORM_TOLERANCE:g}): not an attitude quaternion")
    q = q / norm
    return q if order == "scalar_first" else np.roll(q, 1)


def prior_from_quaternion(quaternion: Any, order: str, direction: str, instrument_to_camera: Any = None,
                          source: str = "quaternion") -> NDArray[np.float64]:
    """ICRF → camera (uvw) prior matrix of an attitude quaternion, conventions explicit (module docstring).

    ``quaternion``: 4 numbers in ``order`` (``scalar_first`` / ``scalar_last``);
    ``direction``: ``icrf_to_instrument`` or ``instrument_to_icrf`` (what
    :func:`opnav.attitude.quaternion_to_matrix` of it transforms);
    ``instrument_to_camera``: 3×3 rotation, instrument → camera uvw (None: identity).
    InputError naming ``source`` for a non-finite or non-unit quaternion (|q| off 1
    by more than :data:`UNIT_NORM_TOLERANCE`), an unknown convention, or a bad alignment.
    """
    if direction not in QUATERNION_DIRECTIONS:
        raise InputError(f"{source}: quaternion direction must be one of {list(QUATERNION_DIRECTIONS)}, "
                         f"got {direction!r}")
    rotation = quaternion_to_matrix(quaternion_wxyz(quaternion, order, source))
    icrf_to_instrument = rotation if direction == "icrf_to_instrument" else rotation.T
    if instrument_to_camera is None:
        return icrf_to_instrument
    return check_alignment(instrument_to_camera, source) @ icrf_to_instrument


def prior_difference_arcsec(matrix_a: Any, matrix_b: Any) -> tuple[float, float, float]:
    """(total rotation, boresight separation, roll about the boresight) between two ICRF → camera matrices, arcsec.

    The roll is the u component of the rotation vector of A·Bᵀ (the small rotation about
    the camera axes taking B to A), signed; the separation is the angle between the u axes.
    """
    from scipy.spatial.transform import Rotation

    a, b = np.asarray(matrix_a, float), np.asarray(matrix_b, float)
    rotvec = Rotation.from_matrix(a @ b.T).as_rotvec()
    separation = np.arccos(np.clip(float(a[0] @ b[0]), -1.0, 1.0))
    to_arcsec = np.degrees(1.0) * 3600.0
    return float(np.linalg.norm(rotvec) * to_arcsec), float(separation * to_arcsec), float(rotvec[0] * to_arcsec)
