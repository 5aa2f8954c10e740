"""Camera models: pixel centroids <-> unit vectors in the camera (uvw) frame.

Conventions (docs/conventions.md):

* Pixels: x to the right, y down, origin at the upper-left corner of the
  image, centre of the upper-left pixel at (0.5, 0.5) (the paper, Fig. 3a).
* Camera frame ``uvw`` (the paper, Fig. 3b): u along the boresight out of the
  camera, v and w in the image plane with w up; (u, v, w) is right-handed, so
  v points to the image's left. A direction with normalized array coordinates
  (S_x', S_y') is (1, S_x', S_y') / sqrt(1 + S_x'² + S_y'²).

Two models:

* :func:`paper_pixel_to_uvw` / :func:`paper_uvw_to_pixel`: the paper's NAVCAM
  model, Eq. 6a, 6b and 7 (after Fialho 2003), with the typo of Eq. 7
  corrected to S_u = 1/sqrt(1 + S_x'² + S_y'²), and its exact inverse.
* :class:`PinholeCamera`: focal lengths and principal point in pixels, with
  Brown–Conrady distortion (Brown 1966; Conrady 1919; the OpenCV form with
  k1, k2, k3, p1, p2). With no distortion and the principal point at the image
  centre it equals the paper's model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from opnav.errors import InputError
from opnav.yaml_files import read_yaml


class CameraModelError(InputError):
    """A camera description is invalid, or a model computation cannot proceed."""


class DistortionInversionError(CameraModelError):
    """The iterative removal of lens distortion did not converge for some points."""


def _as_xy(x_px: ArrayLike, y_px: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    x = np.asarray(x_px, dtype=float)
    y = np.asarray(y_px, dtype=float)
    if x.shape != y.shape:
        raise CameraModelError(f"x and y have different shapes {x.shape} and {y.shape}")
    return x, y


def _unit_from_normalized(sx: NDArray[np.float64], sy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Paper Eq. 7 (corrected): (S_x', S_y') -> unit vector (S_u, S_v, S_w)."""
    su = 1.0 / np.sqrt(1.0 + sx * sx + sy * sy)
    out = np.empty(np.shape(su) + (3,))
    out[..., 0] = su
    np.multiply(sx, su, out=out[..., 1])
    np.multiply(sy, su, out=out[..., 2])
    return out


def _normalized_from_unit(vectors_uvw: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of Eq. 7: unit vector -> (S_x', S_y'); directions behind the camera are rejected."""
    v = np.asarray(vectors_uvw, dtype=float)
    if v.shape[-1] != 3:
        raise CameraModelError(f"camera-frame vectors need a last axis of 3, got shape {v.shape}")
    u = v[..., 0]
    if np.any(u <= 0.0):
        raise CameraModelError("direction at or behind the image plane (u <= 0) cannot be projected")
    return v[..., 1] / u, v[..., 2] / u


def paper_pixel_to_uvw(
    x_px: ArrayLike, y_px: ArrayLike, width_px: int, height_px: int, fov_w_deg: float, fov_h_deg: float
) -> NDArray[np.float64]:
    """The paper's NAVCAM model, Eq. 6a, 6b and 7: centroid -> unit vector in uvw.

    S_x' = (0.5·imgw − x_c)/imgw · 2·tan(fov_w/2),  S_y' = (0.5·imgh − y_c)/imgh · 2·tan(fov_h/2),
    S_u = 1/sqrt(1 + S_x'² + S_y'²) (Eq. 7 with its typo corrected), S_v = S_x'·S_u, S_w = S_y'·S_u.

    Pixel coordinates in the paper's convention (upper-left corner origin, pixel
    centres at +0.5); fields of view in degrees. Returns shape (..., 3).
    """
    x, y = _as_xy(x_px, y_px)
    sx_max = math.tan(math.radians(fov_w_deg) / 2.0)
    sy_max = math.tan(math.radians(fov_h_deg) / 2.0)
    sx = (0.5 * width_px - x) / width_px * 2.0 * sx_max
    sy = (0.5 * height_px - y) / height_px * 2.0 * sy_max
    return _unit_from_normalized(sx, sy)


def paper_uvw_to_pixel(
    vectors_uvw: ArrayLike, width_px: int, height_px: int, fov_w_deg: float, fov_h_deg: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact inverse of :func:`paper_pixel_to_uvw`: unit vector(s) in uvw -> (x_px, y_px)."""
    sx, sy = _normalized_from_unit(vectors_uvw)
    sx_max = math.tan(math.radians(fov_w_deg) / 2.0)
    sy_max = math.tan(math.radians(fov_h_deg) / 2.0)
    x = 0.5 * width_px - sx * width_px / (2.0 * sx_max)
    y = 0.5 * height_px - sy * height_px / (2.0 * sy_max)
    return x, y


@dataclass(frozen=True)
class BrownConrady:
    """Brown–Conrady lens distortion on normalized image coordinates (OpenCV's form).

    With (x, y) the undistorted normalized coordinates (x right, y down, unit
    focal length) and r² = x² + y², the distorted coordinates are
    x_d = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²) and
    y_d = y·(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y.
    All coefficients are dimensionless.
    """

    k1: float = 0.0
    """Radial coefficient of r²."""
    k2: float = 0.0
    """Radial coefficient of r⁴."""
    k3: float = 0.0
    """Radial coefficient of r⁶."""
    p1: float = 0.0
    """Tangential (decentring) coefficient."""
    p2: float = 0.0
    """Tangential (decentring) coefficient."""

    @property
    def is_identity(self) -> bool:
        """True when every coefficient is zero."""
        return not any((self.k1, self.k2, self.k3, self.p1, self.p2))

    def distort(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """Undistorted -> distorted normalized coordinates (closed form)."""
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return xd, yd

    def _jacobian(self, x: NDArray, y: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        d_radial_d_r2 = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2)
        dxd_dx = radial + 2.0 * x * x * d_radial_d_r2 + 2.0 * self.p1 * y + 6.0 * self.p2 * x
        dxd_dy = 2.0 * x * y * d_radial_d_r2 + 2.0 * self.p1 * x + 2.0 * self.p2 * y
        dyd_dx = 2.0 * x * y * d_radial_d_r2 + 2.0 * self.p1 * x + 2.0 * self.p2 * y
        dyd_dy = radial + 2.0 * y * y * d_radial_d_r2 + 6.0 * self.p1 * y + 2.0 * self.p2 * x
        return dxd_dx, dxd_dy, dyd_dx, dyd_dy

    def undistort(
        self, xd: NDArray[np.float64], yd: NDArray[np.float64], tolerance: float = 1e-14, max_iterations: int = 50
    ) -> tuple[NDArray, NDArray]:
        """Distorted -> undistorted normalized coordinates by Newton iteration.

        ``tolerance`` is in normalized units (a focal length of 1): 1e-14 is far
        below 1e-9 px for any practical focal length. Raises
        :class:`DistortionInversionError` naming how many points did not converge.
        """
        if self.is_identity:
            return xd.copy(), yd.copy()
        x, y = xd.copy(), yd.copy()
        residual = np.inf
        for _ in range(max_iterations):
            fx, fy = self.distort(x, y)
            rx, ry = fx - xd, fy - yd
            a, b, c, d = self._jacobian(x, y)
            det = a * d - b * c
            with np.errstate(divide="ignore", invalid="ignore"):
                x = x - (d * rx - b * ry) / det
                y = y - (-c * rx + a * ry) / det
            residual = np.hypot(rx, ry)
            if np.all(residual < tolerance):
                break
        fx, fy = self.distort(x, y)
        residual = np.hypot(fx - xd, fy - yd)
        a, b, c, d = self._jacobian(x, y)
        r2 = x * x + y * y
        radial_slope = 1.0 + r2 * (3.0 * self.k1 + r2 * (5.0 * self.k2 + r2 * 7.0 * self.k3))
        # A root where the model folds over (radius no longer growing with radius) is not the physical one.
        bad = ~(residual < max(tolerance * 100.0, 1e-12)) | ~(a * d - b * c > 0) | ~(radial_slope > 0)
        if np.any(bad):
            raise DistortionInversionError(
                f"distortion inversion did not converge for {int(np.count_nonzero(bad))} of "
                f"{bad.size} points (largest residual {np.nanmax(residual):.3g} in normalized units); "
                "the points may lie outside the region where the distortion model is invertible"
            )
        return x, y


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera with optional Brown–Conrady distortion.

    Pixel coordinates follow the paper's convention (x right, y down, origin at
    the upper-left corner, pixel centres at +0.5). The camera frame is the
    paper's uvw (u out along the boresight, v left, w up).
    """

    width_px: int
    """Image width in pixels (number of columns)."""
    height_px: int
    """Image height in pixels (number of rows)."""
    focal_x_px: float
    """Focal length expressed in pixel widths."""
    focal_y_px: float
    """Focal length expressed in pixel heights."""
    center_x_px: float | None = None
    """Principal point x in pixels; the image centre (width/2) when None."""
    center_y_px: float | None = None
    """Principal point y in pixels; the image centre (height/2) when None."""
    distortion: BrownConrady = field(default_factory=BrownConrady)
    """Lens distortion; none by default."""

    def __post_init__(self) -> None:
        if self.width_px <= 0 or self.height_px <= 0:
            raise CameraModelError(f"image size must be positive, got {self.width_px}×{self.height_px} px")
        if not (self.focal_x_px > 0 and self.focal_y_px > 0):
            raise CameraModelError(f"focal lengths must be positive, got {self.focal_x_px}, {self.focal_y_px} px")
        if self.center_x_px is None:
            object.__setattr__(self, "center_x_px", self.width_px / 2.0)
        if self.center_y_px is None:
            object.__setattr__(self, "center_y_px", self.height_px / 2.0)

    @classmethod
    def from_fov(cls, width_px: int, height_px: int, fov_x_deg: float, fov_y_deg: float | None = None,
                 distortion: BrownConrady | None = None, **kwargs: Any) -> PinholeCamera:
        """Camera whose full fields of view (degrees, edge to edge through the centre) are given.

        ``fov_y_deg`` None: square pixels (f_y = f_x, so tan(fov_y/2) = tan(fov_x/2)·H/W), not fov_y = fov_x,
        which would give a non-square image non-square pixels.
        """
        checked = (("fov_x_deg", fov_x_deg),) if fov_y_deg is None else (("fov_x_deg", fov_x_deg),
                                                                             ("fov_y_deg", fov_y_deg))
        for name, value in checked:
            if not 0.0 < value < 180.0:
                raise CameraModelError(f"{name} must be in (0, 180) degrees, got {value}")
        fx = width_px / (2.0 * math.tan(math.radians(fov_x_deg) / 2.0))
        fy = fx if fov_y_deg is None else height_px / (2.0 * math.tan(math.radians(fov_y_deg) / 2.0))
        return cls(width_px, height_px, fx, fy, distortion=distortion or BrownConrady(), **kwargs)

    @classmethod
    def from_focal_length(cls, width_px: int, height_px: int, focal_length_mm: float, pixel_pitch_um: float,
                          distortion: BrownConrady | None = None, **kwargs: Any) -> PinholeCamera:
        """Camera from a focal length (mm) and a square pixel pitch (µm)."""
        if not (focal_length_mm > 0 and pixel_pitch_um > 0):
            raise CameraModelError("focal_length_mm and pixel_pitch_um must be positive")
        f_px = focal_length_mm * 1000.0 / pixel_pitch_um
        return cls(width_px, height_px, f_px, f_px, distortion=distortion or BrownConrady(), **kwargs)

    @property
    def fov_x_deg(self) -> float:
        """Full horizontal field of view through the principal point, degrees (no distortion)."""
        return math.degrees(2.0 * math.atan(self.width_px / (2.0 * self.focal_x_px)))

    @property
    def fov_y_deg(self) -> float:
        """Full vertical field of view through the principal point, degrees (no distortion)."""
        return math.degrees(2.0 * math.atan(self.height_px / (2.0 * self.focal_y_px)))

    @property
    def diagonal_fov_deg(self) -> float:
        """Full diagonal field of view, degrees (no distortion)."""
        half_x = self.width_px / (2.0 * self.focal_x_px)
        half_y = self.height_px / (2.0 * self.focal_y_px)
        return math.degrees(2.0 * math.atan(math.hypot(half_x, half_y)))

    @property
    def pixel_scale_rad(self) -> float:
        """Angular size of one pixel at the principal point, radians (mean of x and y)."""
        return 2.0 / (self.focal_x_px + self.focal_y_px)

    def pixel_to_uvw(self, x_px: ArrayLike, y_px: ArrayLike) -> NDArray[np.float64]:
        """Unit vector(s) in the camera uvw frame, shape (..., 3), of pixel position(s).

        Removing the distortion is iterative; raises :class:`DistortionInversionError`
        when it does not converge.
        """
        x, y = _as_xy(x_px, y_px)
        # image x right / y down -> S_x' = -x_n (v is left), S_y' = -y_n (w is up)
        sx = (self.center_x_px - x) / self.focal_x_px
        sy = (self.center_y_px - y) / self.focal_y_px
        if not self.distortion.is_identity:
            xn, yn = self.distortion.undistort(-sx, -sy)
            sx, sy = -xn, -yn
        return _unit_from_normalized(sx, sy)

    def uvw_to_pixel(self, vectors_uvw: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pixel position(s) (x_px, y_px) of camera-frame direction(s) (..., 3), closed form."""
        sx, sy = _normalized_from_unit(vectors_uvw)
        xd, yd = self.distortion.distort(-sx, -sy)
        return self.center_x_px + self.focal_x_px * xd, self.center_y_px + self.focal_y_px * yd

    def check_image_size(self, width_px: int, height_px: int, source: str) -> None:
        """Raise :class:`CameraModelError` naming ``source`` when an image of ``width_px`` × ``height_px`` pixels
        is not this camera's (a camera file for another sensor, or a binned frame): its principal point and
        focal length in pixels would be wrong, and star ID would return an attitude and field of view for a
        camera the frame did not come from."""
        if (int(width_px), int(height_px)) != (self.width_px, self.height_px):
            raise CameraModelError(f"{source}: the image is {int(width_px)}×{int(height_px)} px but the camera is "
                                   f"{self.width_px}×{self.height_px} px (width × height); give the camera of "
                                   "this frame")

    def in_frame(self, x_px: ArrayLike, y_px: ArrayLike, margin_px: float = 0.0) -> NDArray[np.bool_]:
        """True where (x, y) lies inside the image, at least ``margin_px`` from its edges."""
        x, y = _as_xy(x_px, y_px)
        return (x >= margin_px) & (x <= self.width_px - margin_px) & (y >= margin_px) & (y <= self.height_px - margin_px)

    def pixel_jacobian(self, x_px: ArrayLike, y_px: ArrayLike, step_px: float = 1e-3) -> NDArray[np.float64]:
        """d(unit vector in uvw)/d(x_px, y_px), shape (..., 3, 2), by central differences.

        Used to propagate centroid covariances (px²) into direction covariances.
        """
        x, y = _as_xy(x_px, y_px)
        dx = (self.pixel_to_uvw(x + step_px, y) - self.pixel_to_uvw(x - step_px, y)) / (2.0 * step_px)
        dy = (self.pixel_to_uvw(x, y + step_px) - self.pixel_to_uvw(x, y - step_px)) / (2.0 * step_px)
        return np.stack([dx, dy], axis=-1)


CAMERA_KEYS = {"width_px", "height_px", "fov_x_deg", "fov_y_deg", "focal_length_mm", "pixel_pitch_um",
               "center_x_px", "center_y_px", "distortion", "name", "model"}


def _number(spec: Mapping[str, Any], key: str, source: str) -> float:
    """``spec[key]`` as a finite float; CameraModelError naming ``source`` and the key otherwise."""
    value = spec[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CameraModelError(f"{source}: {key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise CameraModelError(f"{source}: {key} must be finite, got {value!r}")
    return float(value)


def camera_from_dict(spec: Mapping[str, Any], source: str = "camera") -> PinholeCamera:
    """Build a camera from the camera-file keys of docs/camera.md.

    ``width_px, height_px`` and either ``fov_x_deg`` and optionally ``fov_y_deg`` (degrees; without it the
    pixels are square: tan(fov_y/2) = tan(fov_x/2)·height/width) or
    ``focal_length_mm, pixel_pitch_um``; optional ``center_x_px, center_y_px``
    (principal point, pixels) and ``distortion: {k1, k2, k3, p1, p2}``.
    ``source`` names the file or block in error messages: every wrong key, type or
    value is one :class:`CameraModelError` line naming ``source`` and the key.
    """
    if not isinstance(spec, Mapping):
        raise CameraModelError(f"{source}: a camera must be a mapping of keys, got {type(spec).__name__}")
    unknown = set(spec) - CAMERA_KEYS
    if unknown:
        raise CameraModelError(f"{source}: unknown camera key(s) {sorted(unknown)}; allowed: {sorted(CAMERA_KEYS)}")
    for key in ("width_px", "height_px"):
        if key not in spec:
            raise CameraModelError(f"{source}: missing required key {key!r}")
        if isinstance(spec[key], bool) or not isinstance(spec[key], int) or spec[key] <= 0:
            raise CameraModelError(f"{source}: {key} must be a positive integer, got {spec[key]!r}")
    for key in ("name", "model"):
        if key in spec and not isinstance(spec[key], str):
            raise CameraModelError(f"{source}: {key} must be text, got {spec[key]!r}")
    numbers = {key: _number(spec, key, source) for key in
               ("fov_x_deg", "fov_y_deg", "focal_length_mm", "pixel_pitch_um", "center_x_px", "center_y_px")
               if key in spec}
    dist_spec = spec.get("distortion")
    if dist_spec is None:
        dist_spec = {}
    if not isinstance(dist_spec, Mapping):
        raise CameraModelError(f"{source}: distortion must be a mapping of coefficients {{k1, k2, k3, p1, p2}}, "
                               f"got {dist_spec!r}")
    bad = set(dist_spec) - {"k1", "k2", "k3", "p1", "p2"}
    if bad:
        raise CameraModelError(f"{source}: unknown distortion coefficient(s) {sorted(bad)}")
    distortion = BrownConrady(**{k: _number(dist_spec, k, f"{source}: distortion") for k in dist_spec})
    centre = {k: numbers[k] for k in ("center_x_px", "center_y_px") if k in numbers}
    try:
        if "fov_x_deg" in numbers:
            if "focal_length_mm" in numbers:
                raise CameraModelError(f"{source}: give either fov_x_deg/fov_y_deg or focal_length_mm/pixel_pitch_um, not both")
            return PinholeCamera.from_fov(spec["width_px"], spec["height_px"], numbers["fov_x_deg"],
                                          numbers.get("fov_y_deg"), distortion, **centre)  # none: square pixels
        if "focal_length_mm" in numbers and "pixel_pitch_um" in numbers:
            return PinholeCamera.from_focal_length(spec["width_px"], spec["height_px"], numbers["focal_length_mm"],
                                                   numbers["pixel_pitch_um"], distortion, **centre)
    except CameraModelError as error:
        if str(error).startswith(source):
            raise
        raise CameraModelError(f"{source}: {error}") from None
    raise CameraModelError(f"{source}: needs fov_x_deg (and fov_y_deg) or focal_length_mm and pixel_pitch_um")


def load_camera(path: str | Path) -> PinholeCamera:
    """Read a camera YAML file (docs/camera.md); errors name the file."""
    return camera_from_dict(read_yaml(path, "camera file", CameraModelError), source=str(path))
