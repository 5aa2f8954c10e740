"""Rendered frames with radial distortion (``bench_starid.py --distorted N``): the camera refit and the WCS.

N frames of 1024×1024 px, 12° (a star camera), rendered by opnav.simulate with k₁ giving 2 px of radial
displacement at the image corner, random pointings (|Dec| ≤ 60°) and rolls, Hipparcos to Hp 8.0, PSF σ 1 px,
photon and read noise, gain 3 e⁻/DN (not given to the detection). Detected with ``DetectionOptions.star_id()``
and solved by ``identify_stars`` with the *nominal* camera (no distortion) and the default refit. Per frame:
fitted k₁ against the truth in units of its σ; the refit's residual RMS per axis against (a) the matched
detections' reported centroid σ (RMS, the figure the issue states) and (b) their scatter about the rendered
truth; the TAN-SIP WCS written by opnav.starid.wcs (read back by astropy) against the measured centroids,
RMS per axis.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from opnav.camera import PinholeCamera

EPOCH_UTC = "2015-01-01T12:00:00"
CORNER_PX = 2.0


def run(n_frames: int, root: Path, seed: int = 21) -> None:
    from astropy.io import fits
    from astropy.wcs import WCS
    from scipy.spatial import cKDTree

    from opnav.errors import NoSolutionError
    from opnav.image import DetectionOptions, detect
    from opnav.simulate import parse_scene, simulate
    from opnav.starid import identify_stars
    from opnav.starid.wcs import write_wcs

    nominal = PinholeCamera.from_fov(1024, 1024, 12.0)
    rc = math.hypot(0.5 * 1024 / nominal.focal_x_px, 0.5 * 1024 / nominal.focal_y_px)
    k1 = CORNER_PX / (nominal.focal_x_px * rc**3)
    rng = np.random.default_rng(seed)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(n_frames):
            ra, dec, roll = rng.uniform(0, 360), np.degrees(np.arcsin(rng.uniform(-0.87, 0.87))), rng.uniform(0, 360)
            spec = {"epoch_utc": EPOCH_UTC,
                    "camera": {"width_px": 1024, "height_px": 1024, "fov_x_deg": 12.0, "fov_y_deg": 12.0,
                               "distortion": {"k1": k1}},
                    "observer": {"frame": "ICRF", "origin": "sun", "position_km": [1.496e8, 0.0, 0.0]},
                    "attitude": {"ra_deg": ra, "dec_deg": dec, "roll_deg": roll},
                    "stars": {"catalog": "hipparcos", "mag_limit": 8.0},
                    "photometry": {"exposure_s": 0.5, "zero_point_e_s": 2.4e6, "sky_e_s_px": 40.0},
                    "detector": {"psf_sigma_px": 1.0, "full_well_e": 1.5e5, "gain_e_per_dn": 3.0,
                                 "read_noise_e": 10.0},
                    "seed": int(rng.integers(1 << 30))}
            frame = simulate(parse_scene(spec, source=f"distorted frame {k}", root=root))
            detections = detect(frame.pixels, options=DetectionOptions.star_id())
            try:
                stars, attitude = identify_stars(detections, nominal, epoch_utc=EPOCH_UTC)
            except NoSolutionError:
                rows.append(None)
                continue
            solved = attitude.camera
            truth = frame.truth[frame.truth["kind"] == "star"]
            gap, _ = cKDTree(truth[["x_px", "y_px"]].to_numpy()).query(stars[["x_px", "y_px"]].to_numpy())
            scatter = math.sqrt(float(np.mean(gap**2)) / 2.0)
            path = write_wcs(Path(tmp) / f"{k}.wcs", attitude.matrix, solved.camera, EPOCH_UTC)
            with fits.open(path) as hdul:
                wcs = WCS(hdul[0].header)
            px, py = wcs.all_world2pix(stars["ra_deg"].to_numpy(), stars["dec_deg"].to_numpy(), 1)
            offsets = np.hypot(px - 0.5 - stars["x_px"].to_numpy(), py - 0.5 - stars["y_px"].to_numpy())
            rows.append(((solved.k1 - k1) / solved.k1_sigma, solved.residual_rms_px / solved.centroid_rms_sigma_px,
                         solved.residual_rms_px / scatter, math.sqrt(float(np.mean(offsets**2)) / 2.0), len(stars)))
    solved_rows = np.array([r for r in rows if r is not None])
    print(f"\n=== rendered distorted frames: {n_frames} of 1024×1024 px, 12°, k1 = {k1:.4g} ({CORNER_PX:g} px at the "
          f"corner), solved with the nominal (distortion-free) camera")
    if not len(solved_rows):
        print("  none solved")
        return
    z, to_sigma, to_scatter, wcs_rms, n_stars = solved_rows.T
    print(f"  solved {len(solved_rows)} / {n_frames}; stars per frame median {np.median(n_stars):.0f}")
    print(f"  fitted k1 within 3 sigma of the truth: {int(np.sum(np.abs(z) <= 3))} / {len(z)} (|z| median "
          f"{np.median(np.abs(z)):.2f}, max {np.max(np.abs(z)):.2f}; RMS z {np.sqrt(np.mean(z**2)):.2f})")
    print(f"  residual RMS after the refit / reported centroid sigma (RMS): median {np.median(to_sigma):.3f}, max "
          f"{np.max(to_sigma):.3f}; <= 1.2 in {int(np.sum(to_sigma <= 1.2))} / {len(z)}")
    print(f"  residual RMS after the refit / centroid scatter about the rendered truth: median "
          f"{np.median(to_scatter):.3f}, max {np.max(to_scatter):.3f}")
    print(f"  WCS (TAN-SIP, read back by astropy) catalog stars onto the centroids, RMS per axis: median "
          f"{np.median(wcs_rms):.3f} px, max {np.max(wcs_rms):.3f} px")
