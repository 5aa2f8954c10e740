"""The field of view star ID reports (opnav.starid.verify.pinhole_equivalent_fov) against an explicit fit.

The attitude table's ``fov_x_deg`` is the field of view of the distortion-free camera that best reproduces the
refitted one at the matched stars (what a plate solver without a distortion model reports). These tests image
stars through :class:`opnav.camera.PinholeCamera` itself (its own Brown–Conrady projection, so a wrong sign or
power of k₁ in the closed form fails), fit a pinhole's focal length to those pixels by scipy's least squares,
and compare; the gradient is checked against central differences.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from opnav.camera import BrownConrady, DistortionInversionError, PinholeCamera
from opnav.starid.camera_fit import P_A1, P_A2, P_CX, P_SCALE
from opnav.starid.verify import corner_radius2, edge_fov, pinhole_equivalent_fov


def _fov(camera: PinholeCamera, uvw: np.ndarray, weights: np.ndarray, rc2: float | None = None):
    """pinhole_equivalent_fov of stars given in the camera frame (identity attitude), weights as centroid σ."""
    rc2 = corner_radius2(camera) if rc2 is None else rc2
    return pinhole_equivalent_fov(camera, rc2, uvw, np.eye(3), 1.0 / np.sqrt(weights), 0.0)


def _stars(camera: PinholeCamera, n: int, seed: int) -> np.ndarray:
    """Camera-frame unit vectors of stars spread over the frame (pixels through the camera's own model)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(5, camera.width_px - 5, n)
    y = rng.uniform(5, camera.height_px - 5, n)
    return camera.pixel_to_uvw(x, y)


def _fitted_pinhole_fov(camera: PinholeCamera, uvw: np.ndarray, weights: np.ndarray) -> float:
    """Horizontal field of view of the pinhole (same principal point) whose pixels best match ``camera``'s."""
    x, y = camera.uvw_to_pixel(uvw)

    def residuals(p):
        flat = PinholeCamera(camera.width_px, camera.height_px, p[0], p[0] * camera.focal_y_px / camera.focal_x_px,
                             camera.center_x_px, camera.center_y_px)
        xf, yf = flat.uvw_to_pixel(uvw)
        return np.sqrt(weights).repeat(2) * np.column_stack([xf - x, yf - y]).ravel()

    focal = least_squares(residuals, [camera.focal_x_px], xtol=1e-14, ftol=1e-14).x[0]
    c = camera.center_x_px
    return math.degrees(math.atan((camera.width_px - c) / focal) + math.atan(c / focal))


@pytest.mark.parametrize("k1, k2", [(-0.39, 0.0), (0.12, 0.0), (-0.2, 0.05)])
def test_matches_an_explicit_pinhole_fit_to_the_distorted_camera(k1, k2):
    camera = PinholeCamera(808, 608, 1590.0, 1590.0, 410.0, 300.0, BrownConrady(k1, k2))
    uvw = _stars(camera, 40, seed=3)
    weights = np.random.default_rng(4).uniform(0.5, 2.0, len(uvw))
    fov_x, fov_y, _ = _fov(camera, uvw, weights)
    assert fov_x == pytest.approx(_fitted_pinhole_fov(camera, uvw, weights), abs=2e-5)
    edge, _ = edge_fov(camera, corner_radius2(camera), 0)
    central = camera.fov_x_deg
    # a barrel lens (k1 < 0) sees more than its central plate scale says: central < reported < edge to edge
    assert min(central, edge) < fov_x < max(central, edge)
    assert (fov_x > central) == (k1 < 0)
    assert fov_y / fov_x == pytest.approx(camera.fov_y_deg / camera.fov_x_deg, rel=2e-3)


def test_equals_the_pinhole_field_of_view_without_distortion():
    camera = PinholeCamera.from_fov(1024, 768, 10.0)
    uvw = _stars(camera, 25, seed=1)
    fov_x, fov_y, _ = _fov(camera, uvw, np.ones(len(uvw)))
    assert fov_x == pytest.approx(10.0, abs=1e-12)
    assert fov_y == pytest.approx(camera.fov_y_deg, abs=1e-12)


def test_gradient_matches_central_differences():
    """d fov / d θ for θ = (ln g, a₁, a₂, δc_x), stars held (the documented approximation)."""
    nominal = PinholeCamera(1000, 800, 2000.0, 2000.0, 500.0, 400.0)
    rc2 = corner_radius2(nominal)
    uvw = _stars(nominal, 30, seed=5)
    weights = np.linspace(0.5, 1.5, len(uvw))

    def camera_at(theta):
        g = math.exp(theta[P_SCALE])
        return PinholeCamera(1000, 800, 2000.0 * g, 2000.0 * g, 500.0 + theta[P_CX], 400.0,
                             BrownConrady(theta[P_A1] / rc2, theta[P_A2] / rc2**2))

    theta = np.zeros(8)
    theta[P_A1], theta[P_A2], theta[P_SCALE], theta[P_CX] = -0.02, 0.004, 0.01, 3.0
    _, _, gradient = _fov(camera_at(theta), uvw, weights, rc2)
    for p, step in ((P_SCALE, 1e-6), (P_A1, 1e-6), (P_A2, 1e-6), (P_CX, 1e-3)):
        plus, minus = theta.copy(), theta.copy()
        plus[p] += step
        minus[p] -= step
        numeric = (_fov(camera_at(plus), uvw, weights, rc2)[0] - _fov(camera_at(minus), uvw, weights, rc2)[0]) / (2 * step)
        assert gradient[p] == pytest.approx(numeric, rel=1e-5, abs=1e-9), p


def test_stars_only_at_the_principal_point_give_no_field_of_view():
    camera = PinholeCamera.from_fov(100, 100, 5.0)
    with pytest.raises(DistortionInversionError):
        _fov(camera, np.array([[1.0, 0.0, 0.0]]), np.ones(1))


def test_verification_depth_serves_the_narrowest_field_of_a_search(tmp_path):
    """With the field of view searched over 3–30°, the catalog verification matches against must be deep enough
    for a 3° frame, not for the nominal camera's 15°: on 5.7° crops of the real 16 mm frames the nominal depth
    left a ninth as many catalog stars as detections, and 10 of the 23 crops the known field solved unsolved."""
    from opnav.catalog import load_catalog
    from opnav.starid import default_mag_limit, verification_depth
    from opnav.starid.options import StarIdOptions
    from opnav.starid.verify import camera_prior

    hipparcos = load_catalog("hipparcos", cache_dir=tmp_path)
    nominal = PinholeCamera.from_fov(808, 608, 15.0)
    searched = camera_prior(nominal, StarIdOptions(fov_search_deg=(3.0, 30.0)))
    deep = verification_depth(hipparcos, nominal, searched, 25)
    three = PinholeCamera.from_fov(808, 608, 3.0 * 808 / 608)  # narrow side 3°
    assert deep >= default_mag_limit(hipparcos, three, 25) - 1e-9
    assert deep > default_mag_limit(hipparcos, nominal, 25) + 0.5
    known = camera_prior(nominal, StarIdOptions())
    assert verification_depth(hipparcos, nominal, known, 25) == pytest.approx(
        default_mag_limit(hipparcos, nominal, 25), abs=0.05)
