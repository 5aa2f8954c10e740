"""The result of star identification: :class:`Attitude` (with the refitted camera) and its one-row table."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from opnav.attitude import RAD_TO_ARCSEC, matrix_to_quaternion, quaternion_to_matrix, radec_roll_from_attitude
from opnav.errors import InputError, NoSolutionError
from opnav.starid.verify import CameraSolution
from opnav.tables import conform

ATTITUDE_EXTRA_COLUMNS = (
    "roll_sigma_arcsec", "chance_probability", "cov_uu_arcsec2", "cov_uv_arcsec2", "cov_uw_arcsec2", "cov_vv_arcsec2",
    "cov_vw_arcsec2", "cov_ww_arcsec2", "fov_x_deg", "fov_x_sigma_deg", "fov_y_deg", "fov_x_edge_deg", "focal_px",
    "focal_sigma_px", "k1", "k1_sigma", "k2", "k2_sigma", "center_x_px", "center_x_sigma_px", "center_y_px", "center_y_sigma_px",
    "system_sigma_px", "residual_rms_px", "centroid_rms_sigma_px", "reason")
"""Columns of the attitude table after the schema's (docs/tables.md)."""
MIRRORED_SUFFIX = "+mirrored"
"""End of the ``method`` of an attitude found on the frame mirrored left–right (:attr:`Attitude.mirrored`)."""


@dataclass(frozen=True, eq=False)
class Attitude:
    """A solved attitude, ICRF → camera (opnav.attitude conventions)."""

    matrix: NDArray[np.float64]
    """3×3 rotation, v_camera = matrix @ v_icrf."""
    quaternion: NDArray[np.float64]
    """Scalar-first (q_w, q_x, q_y, q_z), q_w ≥ 0, of ``matrix``."""
    ra_deg: float
    """Boresight right ascension, ICRF, degrees."""
    dec_deg: float
    """Boresight declination, ICRF, degrees."""
    roll_deg: float
    """Position angle of the image up axis (w), north through east, degrees."""
    sigma_arcsec: float
    """1-σ pointing uncertainty, √ of the mean cross-boresight variance, arcsec."""
    covariance: NDArray[np.float64]
    """3×3 covariance of the rotation error about the camera axes (u, v, w), rad² (the camera's refitted
    parameters marginalized)."""
    n_stars: int
    """Stars used in the final fit."""
    method: str
    """``lost_in_space+svd``, ``tracking+q-method``, …"""
    chance_probability: float = float("nan")
    """Probability that the matched stars line up by chance (the acceptance test)."""
    camera: CameraSolution | None = None
    """The camera refitted with the attitude (field of view, distortion, principal point, with σ)."""

    @property
    def mirrored(self) -> bool:
        """The frame matched the sky only mirrored left–right (StarIdOptions.mirrored_search; the method ends in
        :data:`MIRRORED_SUFFIX`): ``matrix`` and ``camera`` are those of the frame with x → W − x, i.e. the camera
        model given has the wrong handedness for this frame; the boresight (``ra_deg``, ``dec_deg``) is the
        frame's, the roll that of the mirror image."""
        return self.method.endswith(MIRRORED_SUFFIX)

    @property
    def roll_sigma_arcsec(self) -> float:
        """1-σ rotation uncertainty about the boresight, arcsec."""
        return float(np.sqrt(self.covariance[0, 0]) * RAD_TO_ARCSEC)

    @classmethod
    def from_matrix(cls, matrix: NDArray, covariance: NDArray, n_stars: int, method: str,
                    chance_probability: float = float("nan"), camera: CameraSolution | None = None,
                    mirrored: bool = False) -> Attitude:
        """Attitude with the quaternion, boresight and σ derived from ``matrix`` and ``covariance`` (rad²); a
        ``mirrored`` one has ``+mirrored`` appended to its method (what the attitude table records)."""
        ra, dec, roll = radec_roll_from_attitude(matrix)
        sigma = float(np.sqrt(0.5 * (covariance[1, 1] + covariance[2, 2])) * RAD_TO_ARCSEC)
        method = f"{method}{MIRRORED_SUFFIX}" if mirrored and not method.endswith(MIRRORED_SUFFIX) else method
        return cls(np.asarray(matrix, float), matrix_to_quaternion(matrix), ra, dec, roll, sigma,
                   np.asarray(covariance, float), int(n_stars), method, float(chance_probability), camera)


def _camera_columns(camera: CameraSolution | None) -> dict[str, float]:
    nan = math.nan
    if camera is None:
        return {k: nan for k in ATTITUDE_EXTRA_COLUMNS[8:-1]}
    return {"fov_x_deg": camera.fov_x_deg, "fov_x_sigma_deg": camera.fov_x_sigma_deg, "fov_y_deg": camera.fov_y_deg,
            "fov_x_edge_deg": camera.fov_x_edge_deg, "focal_px": camera.focal_x_px,
            "focal_sigma_px": camera.focal_sigma_px, "k1": camera.k1, "k1_sigma": camera.k1_sigma, "k2": camera.k2, "k2_sigma": camera.k2_sigma,
            "center_x_px": camera.center_x_px, "center_x_sigma_px": camera.center_x_sigma_px,
            "center_y_px": camera.center_y_px, "center_y_sigma_px": camera.center_y_sigma_px,
            "system_sigma_px": camera.system_sigma_px, "residual_rms_px": camera.residual_rms_px,
            "centroid_rms_sigma_px": camera.centroid_rms_sigma_px}


def attitude_table(attitude: Attitude) -> pd.DataFrame:
    """The one-row ``attitude`` table (opnav.tables) of an :class:`Attitude`, with :data:`ATTITUDE_EXTRA_COLUMNS`."""
    q = attitude.quaternion
    c = attitude.covariance * RAD_TO_ARCSEC**2
    row = {"q_w": q[0], "q_x": q[1], "q_y": q[2], "q_z": q[3], "ra_deg": attitude.ra_deg,
           "dec_deg": attitude.dec_deg, "roll_deg": attitude.roll_deg, "sigma_arcsec": attitude.sigma_arcsec,
           "n_stars": attitude.n_stars, "method": attitude.method,
           "roll_sigma_arcsec": attitude.roll_sigma_arcsec, "chance_probability": attitude.chance_probability,
           "cov_uu_arcsec2": c[0, 0], "cov_uv_arcsec2": c[0, 1], "cov_uw_arcsec2": c[0, 2],
           "cov_vv_arcsec2": c[1, 1], "cov_vw_arcsec2": c[1, 2], "cov_ww_arcsec2": c[2, 2],
           **_camera_columns(attitude.camera), "reason": ""}
    return conform(pd.DataFrame([row]), "attitude", source="attitude")


def no_solution_attitude_table(reason: str) -> pd.DataFrame:
    """The marker row written for an image without a solution: NaN values, ``n_stars`` 0, ``method`` ``none``."""
    nan = float("nan")
    row = {k: nan for k in ("q_w", "q_x", "q_y", "q_z", "ra_deg", "dec_deg", "roll_deg", "sigma_arcsec",
                            *ATTITUDE_EXTRA_COLUMNS[:-1])}
    row.update({"n_stars": 0, "method": "none", "reason": str(reason)})
    return conform(pd.DataFrame([row]), "attitude", source="attitude")


def attitude_from_table(table: pd.DataFrame, source: str = "attitude table") -> Attitude:
    """The :class:`Attitude` of a one-row attitude table (e.g. the previous frame's, for tracking)."""
    if len(table) != 1:
        raise InputError(f"{source}: an attitude table has one row, found {len(table)}")
    row = table.iloc[0]
    if row["method"] == "none" or not np.isfinite(row["q_w"]):
        raise NoSolutionError(f"{source}: holds no attitude ({row.get('reason', '')})")
    matrix = quaternion_to_matrix([row["q_w"], row["q_x"], row["q_y"], row["q_z"]])
    sigma = float(row["sigma_arcsec"]) / RAD_TO_ARCSEC
    return Attitude.from_matrix(matrix, np.diag([sigma**2, sigma**2, sigma**2]), int(row["n_stars"]),
                                str(row["method"]))
