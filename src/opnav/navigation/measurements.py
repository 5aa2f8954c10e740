"""Stage tables -> observations: detections, stars and targets of one image as directions with σ.

The centroids become camera-frame unit vectors through the set's camera
model, with their angular σ from the centroid σ (:func:`angular_sigma_rad`),
and the set's corrections are applied consistently (docs/ephemerides.md):

* **aberration** (``corrections.aberration``): catalog star directions are
  aberrated with the observer's barycentric velocity before the attitude is
  solved (:func:`star_observations`), and the targets' lines of sight, rotated
  into ICRF by that attitude, are un-aberrated before the position fix
  (opnav.navigation.image_chain), so that the attitude does not absorb the
  targets' differential aberration. The a-priori velocity is given relative to
  its block's ``origin`` and made barycentric here (:func:`observer_velocity`);
* **phase** (``phase_correction:``): the centroid of each listed body is moved
  from its centre of brightness to its centre of figure (opnav.phase,
  :func:`target_observations`).
"""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd

from opnav.apparent import aberrate
from opnav.attitude import AttitudeError, wahba_svd
from opnav.ephemeris.base import Epoch, normalize_name
from opnav.errors import InputError
from opnav.frames import Frame, FramedVector, radec_deg_to_unit
from opnav.imageset import ImageSpec, framed_position
from opnav.navigation.context import ChainContext
from opnav.navigation.observations import StarObservation, TargetObservation, angular_sigma_rad
from opnav.phase import phase_correction_px
from opnav.starid import attitude_from_table
from opnav.targetid import matched_rows

log = logging.getLogger(__name__)

ATTITUDE_COVARIANCE_COLUMNS = ("cov_uu_arcsec2", "cov_uv_arcsec2", "cov_uw_arcsec2", "cov_vv_arcsec2",
                               "cov_vw_arcsec2", "cov_ww_arcsec2")
"""The attitude table's full rotation covariance (camera axes, arcsec²), written by star ID."""


class _Centroids:
    """A detections table as arrays with a det_id lookup, and its σ with the set's default where missing."""

    def __init__(self, detections: pd.DataFrame, default_sigma_px: float) -> None:
        self.row = {int(d): i for i, d in enumerate(detections["det_id"].to_numpy())}
        self.x = detections["x_px"].to_numpy(float)
        self.y = detections["y_px"].to_numpy(float)
        n = len(detections)
        self.sigma_x = self._sigma(detections, "sigma_x_px", n, default_sigma_px)
        self.sigma_y = self._sigma(detections, "sigma_y_px", n, default_sigma_px)
        self.default_sigma_px = default_sigma_px

    @staticmethod
    def _sigma(detections: pd.DataFrame, column: str, n: int, default: float) -> np.ndarray:
        """A σ column, ``default`` where the column or a positive value is missing."""
        if column not in detections.columns:
            return np.full(n, default)
        values = detections[column].to_numpy(float)
        return np.where(np.isfinite(values) & (values > 0), values, default)

    def sigmas(self, det_id: int) -> tuple[float, float]:
        """(σx, σy) px of a detection; the default for a detection not in the table."""
        i = self.row.get(int(det_id))
        if i is None:
            return self.default_sigma_px, self.default_sigma_px
        return float(self.sigma_x[i]), float(self.sigma_y[i])


def observer_velocity(context: ChainContext, image: ImageSpec, epoch: Epoch) -> FramedVector | None:
    """The image's a-priori observer velocity relative to the solar-system barycentre (km/s, ICRF), if given.

    The prior block gives ``velocity_km_s`` relative to its ``origin`` in its ``frame``; stellar
    aberration wants it relative to the SSB (BCRS), so the origin's own barycentric velocity at
    the epoch is added: from the set's ephemeris, or from DE421 when the set's cannot give the
    origin from ``ssb`` (a table of heliocentric vectors). An origin neither knows is an
    InputError naming the file and the image.
    """
    prior = image.spec.get("prior", {})
    if "velocity_km_s" not in prior:
        return None
    frame = Frame.parse(prior["frame"])
    relative = FramedVector(np.asarray(prior["velocity_km_s"], float), frame, "relative").to(Frame.ICRF).xyz
    origin = normalize_name(prior["origin"])
    if origin == "ssb":
        return FramedVector(relative, Frame.ICRF, "relative")
    errors = []
    for provider in dict.fromkeys((context.provider, context.de421)):  # the set's ephemeris first, then DE421
        try:
            state = provider.state(origin, epoch, Frame.ICRF, "ssb")
        except InputError as error:
            errors.append(f"{provider.name}: {error}")
            continue
        if state.velocity_km_s is None:
            errors.append(f"{provider.name}: no velocity for {origin!r}")
            continue
        log.debug("%s/%s: a-priori velocity from %r made barycentric with %s (+%s km/s)", context.imageset.name,
                  image.id, origin, provider.name, np.round(state.velocity_km_s, 6))
        return FramedVector(relative + state.velocity_km_s, Frame.ICRF, "relative")
    raise InputError(f"{context.imageset.path}: image {image.id}: prior.velocity_km_s is relative to origin "
                     f"{origin!r}, whose barycentric velocity no ephemeris gives ({'; '.join(errors)}); give the "
                     "prior from 'ssb' or an origin DE421 knows")


def star_observations(context: ChainContext, image_id: str, detections: pd.DataFrame,
                      stars: pd.DataFrame) -> tuple[StarObservation, ...]:
    """Identified stars as observations: measured direction from the detection, catalog direction from the table.

    With aberration on, the catalog directions are aberrated with the observer's barycentric
    velocity (:func:`observer_velocity`); a prior without a velocity is then an InputError.
    """
    imageset = context.imageset
    image = context.image(image_id)
    camera = context.camera
    centroids = _Centroids(detections, imageset.centroid_sigma_px)
    catalog_dirs = np.atleast_2d(radec_deg_to_unit(stars["ra_deg"].to_numpy(float), stars["dec_deg"].to_numpy(float)))
    if imageset.aberration and len(stars):
        velocity = observer_velocity(context, image, context.epoch(image_id))
        if velocity is None:
            raise InputError(f"{imageset.path}: image {image.id}: aberration is on but its prior has no velocity_km_s")
        catalog_dirs = aberrate(catalog_dirs, velocity)
    observations = []
    for det_id, star_id, direction in zip(stars["det_id"].to_numpy(), stars["star_id"].to_numpy(), catalog_dirs):
        i = centroids.row.get(int(det_id))
        if i is None:
            raise InputError(f"stars table of {imageset.name}/{image.id}: det_id {det_id} is not a detection")
        x, y = float(centroids.x[i]), float(centroids.y[i])
        sigma = angular_sigma_rad(camera, x, y, float(centroids.sigma_x[i]), float(centroids.sigma_y[i]))
        star_id = str(star_id)
        observations.append(StarObservation(context.star_labels.get(star_id, star_id), star_id,
                                            camera.pixel_to_uvw(x, y), direction, sigma))
    return tuple(observations)


def target_observations(context: ChainContext, image: ImageSpec | str, detections: pd.DataFrame,
                        targets: pd.DataFrame,
                        attitude_icrf_to_camera: np.ndarray | None = None) -> tuple[TargetObservation, ...]:
    """Matched targets as observations (positions at the epoch; light time is applied by the fix).

    ``image`` is the image's spec or id. With a ``phase_correction:`` block (opnav.phase,
    docs/phase.md), the centroid of each body it lists is moved from the centre of brightness to
    the centre of figure before it becomes a camera direction. The geometry: the observer at the
    image's prior (the correction changes by ~|prior error|/range of itself, 5e-4 for a 5e5 km
    prior at 9e8 km), the target from the set's ephemeris at the epoch, the Sun from the block,
    and ``attitude_icrf_to_camera`` (ICRF -> camera, from the stars) to place the Sun's direction
    in the image; without an attitude the correction is skipped with a warning.
    Observations come in the order of the set's target list.
    """
    imageset = context.imageset
    image = context.image(image) if isinstance(image, str) else image
    epoch = context.epoch(image.id)
    camera = context.camera
    matched = matched_rows(targets)
    centroids = _Centroids(detections, imageset.centroid_sigma_px)
    origin = framed_position(image.spec["prior"]).origin if "prior" in image.spec else None
    phase, sun, matrix = context.phase, None, None
    if phase is not None:
        if image.prior is None:
            raise InputError(f"{imageset.path}: image {image.id}: phase_correction needs the image's prior "
                             "(the observer position of the correction's geometry)")
        sun = phase.sun_position(epoch, image.prior.origin, context.de421 if phase.sun_from else None)
        matrix = attitude_icrf_to_camera
        if matrix is None and len(matched):
            log.warning("%s/%s: phase correction not applied: no attitude (fewer than 2 identified stars)",
                        imageset.name, image.id)
    observations = []
    for name, det_id, x_px, y_px in zip(matched["target"].astype(str), matched["det_id"].to_numpy(),
                                       matched["x_px"].to_numpy(float), matched["y_px"].to_numpy(float)):
        sx, sy = centroids.sigmas(det_id)
        state = context.provider.state(name, epoch, Frame.ICRF, origin)
        x_px, y_px = float(x_px), float(y_px)
        shape = phase.body(name) if phase is not None else None
        if shape is not None and matrix is not None:
            shift = phase_correction_px(state.position, image.prior, sun, shape.radius_km, shape.scattering, camera,
                                        matrix, at_px=(x_px, y_px))
            dx_px, dy_px = shift.dx_px, shift.dy_px
            from opnav.image.body_model import fit_phase_correction_px  # a saturated body's Gaussian fit
            fitted = fit_phase_correction_px(detections, det_id, context.detection, shift.radius_px,
                                             shift.phase_angle_rad, dx_px, dy_px, shape.scattering)
            if fitted is not None:
                dx_px, dy_px = fitted.dx_px, fitted.dy_px
                sx, sy = float(np.hypot(sx, fitted.sigma_px)), float(np.hypot(sy, fitted.sigma_px))
            log.info("%s/%s %s: phase correction (%+.4f, %+.4f) px (phase %.2f deg, radius %.3f px, %s%s)",
                     imageset.name, image.id, name, dx_px, dy_px, np.degrees(shift.phase_angle_rad),
                     shift.radius_px, shape.scattering, "" if fitted is None else ", saturated fit's forward model")
            x_px, y_px = x_px + dx_px, y_px + dy_px
        observations.append(TargetObservation(name, camera.pixel_to_uvw(x_px, y_px),
                                              angular_sigma_rad(camera, x_px, y_px, sx, sy), state.position))
    order = {name: i for i, name in enumerate(imageset.spec["targets"])}
    return tuple(sorted(observations, key=lambda t: order.get(t.name, len(order))))


def star_attitude(stars: tuple[StarObservation, ...]) -> np.ndarray | None:
    """ICRF → camera matrix from the identified stars (Wahba, SVD, weighted), None with fewer than 2 usable."""
    if len(stars) < 2:
        return None
    try:
        return wahba_svd([s.direction_camera for s in stars], [s.direction_icrf for s in stars],
                         [s.sigma_rad for s in stars]).matrix
    except AttitudeError:
        return None


def attitude_with_covariance(attitude: pd.DataFrame, source: str) -> tuple[np.ndarray, np.ndarray]:
    """ICRF → camera matrix and its 3×3 rotation covariance (rad², camera axes) from an attitude table.

    Uses the full covariance columns that star ID writes when present, else σ² on the diagonal.
    NoSolutionError when the table holds no attitude.
    """
    solved = attitude_from_table(attitude, source)
    row = attitude.iloc[0]
    if all(c in attitude.columns and pd.notna(row[c]) for c in ATTITUDE_COVARIANCE_COLUMNS):
        uu, uv, uw, vv, vw, ww = (float(row[c]) for c in ATTITUDE_COVARIANCE_COLUMNS)
        arcsec = np.pi / (180.0 * 3600.0)
        return solved.matrix, np.array([[uu, uv, uw], [uv, vv, vw], [uw, vw, ww]]) * arcsec**2
    return solved.matrix, solved.covariance
