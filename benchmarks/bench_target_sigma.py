"""Target centroids of a synthetic image set against their reported σ: the Earth, the Moon, Saturn...

For a subset of a synthetic set's frames (default: aster_cruise_synth, every k-th frame, fault frames left
out), the frame's expected charge is rendered once (opnav.simulate) and read out with several noise seeds;
each readout goes through ``opnav.image.detect`` with the set's ``detection:`` block. Each body's detection
(nearest to it) is compared with two truths:

* the **brightness centroid** of the body as drawn: the first moment of its noise-free, PSF-blurred disk
  stamp (opnav.simulate.photometry.disk_stamp), which is what a centroid of the image measures
  ("image" columns: the centroid's own error);
* the **figure centre** (the truth table's x_px, y_px) less the phase model's offset
  (opnav.phase.centroid_offset_ratio along the Sun's projected direction) ("phase" columns: the analytic
  first-moment model's error added);
* the figure centre against the centroid with the chain's correction: for a saturated Gaussian fit the
  forward model of the fit (opnav.image.body_model.fit_phase_correction_px), else the analytic one
  ("chain" columns).

Per body and saturation / SNR class it prints the number of measurements, the RMS error per axis, the median
reported σ, the RMS of error/σ (1 when σ is honest), and the split of the error into a part that repeats from
seed to seed (per-frame mean: a bias of the centroid model) and the noise scatter about it, both over the
median σ.

    python benchmarks/bench_target_sigma.py [--imageset config/imagesets/aster_cruise_synth.yaml]
                                            [--frames 20] [--seeds 8] [--prefix sa_] [--csv out.csv]
"""

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from opnav.image import detect  # noqa: E402
from opnav.image.body_model import fit_phase_correction_px  # noqa: E402
from opnav.image.options import DetectionOptions  # noqa: E402
from opnav.imageset import load_imageset  # noqa: E402
from opnav.phase import centroid_offset_ratio  # noqa: E402
from opnav.simulate import render_truth_and_signal, scene_from_imageset  # noqa: E402
from opnav.simulate.detector import read_out  # noqa: E402
from opnav.simulate.geometry import scene_geometry  # noqa: E402
from opnav.simulate.photometry import disk_stamp  # noqa: E402

MATCH_RADIUS_PX = 3.0


def fault_images(root: Path) -> set[str]:
    """Image ids of the set's injected faults (catalogs/aster_cruise/faults.csv), empty when there is none."""
    path = root / "catalogs" / "aster_cruise" / "faults.csv"
    return set(pd.read_csv(path, comment="#")["image"]) if path.exists() else set()


def brightness_centroid(scene, body) -> tuple[float, float]:
    """First moment (x, y) px of the body's noise-free PSF-blurred disk stamp (opnav pixel convention)."""
    col0, row0, stamp = disk_stamp(scene.camera, body.position_cam_km, body.spec.radius_km, body.sun_dir_cam,
                                   body.spec.scattering, scene.detector.psf_sigma_px, 1.0, body.x_px, body.y_px,
                                   body.radius_px)
    rows, cols = np.indices(stamp.shape)
    total = stamp.sum()
    return float(col0 + 0.5 + (stamp * cols).sum() / total), float(row0 + 0.5 + (stamp * rows).sum() / total)


def phase_model_centroid(scene, body) -> tuple[float, float]:
    """Figure centre moved by the phase model's offset towards the projected Sun (opnav.phase), px."""
    if body.sun_dir_cam is None or not body.spec.radius_km:
        return body.x_px, body.y_px
    d = body.position_cam_km / np.linalg.norm(body.position_cam_km)
    s = np.asarray(body.sun_dir_cam, float)
    across = s - (s @ d) * d
    offset = centroid_offset_ratio(body.phase_angle_rad, body.spec.scattering) * body.spec.radius_km / body.distance_km
    moved = math.cos(offset) * d + math.sin(offset) * across / np.linalg.norm(across)
    x, y = scene.camera.uvw_to_pixel(moved)
    return float(np.squeeze(x)), float(np.squeeze(y))


def measure(imageset_path: str, frames: int, seeds: int, prefix: str = "") -> pd.DataFrame:
    imageset = load_imageset(imageset_path)
    root = Path(imageset.root) if getattr(imageset, "root", None) else Path(".")
    skip = fault_images(root)
    ids = [image.id for image in imageset.images if image.id not in skip and image.id.startswith(prefix)]
    chosen = ids[::max(1, len(ids) // frames)][:frames]
    options = DetectionOptions.from_mapping(imageset.spec.get("detection"), "detection")
    rows = []
    for image_id in chosen:
        scene = scene_from_imageset(imageset, image_id)
        geometry = scene_geometry(scene)
        signal, _ = render_truth_and_signal(scene, geometry)
        truths = [(body, brightness_centroid(scene, body), phase_model_centroid(scene, body))
                  for body in geometry.bodies if scene.camera.in_frame(np.array([body.x_px]), np.array([body.y_px]))[0]]
        for k in range(seeds):
            readout = read_out(signal.copy(), scene.detector, scene.photometry.exposure_s, scene.photometry.sky_e_s_px,
                               int(scene.seed) + 7919 * (k + 1))
            table = detect(readout.pixels_dn, options=options)
            x, y = table["x_px"].to_numpy(), table["y_px"].to_numpy()
            for body, (bx, by), (px, py) in truths:
                distance = np.hypot(x - bx, y - by)
                if distance.size == 0 or distance.min() > MATCH_RADIUS_PX:
                    rows.append({"image": image_id, "seed": k, "body": body.spec.name, "found": False})
                    continue
                det = table.iloc[int(np.argmin(distance))]
                analytic = (body.x_px - px, body.y_px - py)  # the chain's analytic correction (to add)
                fitted = fit_phase_correction_px(table, int(det["det_id"]), options, body.radius_px,
                                                 body.phase_angle_rad or 0.0, *analytic, body.spec.scattering)
                cx, cy = (fitted.dx_px, fitted.dy_px) if fitted is not None else analytic
                model_sigma = fitted.sigma_px if fitted is not None else 0.0
                rows.append({"image": image_id, "seed": k, "body": body.spec.name, "found": True,
                             "radius_px": body.radius_px, "phase_deg": math.degrees(body.phase_angle_rad or 0.0),
                             "saturated": bool(det["saturated"]), "extended": bool(det["extended"]),
                             "method": det["centroid_method"], "snr": float(det["snr"]),
                             "psf_sigma_px": float(det["psf_sigma_px"]),
                             "sigma_x_px": float(det["sigma_x_px"]), "sigma_y_px": float(det["sigma_y_px"]),
                             "model_sigma_px": model_sigma,
                             "dx_image_px": float(det["x_px"]) - bx, "dy_image_px": float(det["y_px"]) - by,
                             "dx_phase_px": float(det["x_px"]) - px, "dy_phase_px": float(det["y_px"]) - py,
                             "dx_chain_px": float(det["x_px"]) + cx - body.x_px,
                             "dy_chain_px": float(det["y_px"]) + cy - body.y_px})
    return pd.DataFrame(rows)


def summary(table: pd.DataFrame, truth: str) -> pd.DataFrame:
    """Per body and class: RMS error, median σ, RMS(error/σ), the bias and scatter parts (over the median σ)."""
    found = table[table["found"]].copy()
    found["class"] = np.where(found["saturated"], "saturated",
                              np.where(found["extended"], "extended",
                                       pd.cut(found["snr"], [0, 100, 300, 1000, np.inf],
                                              labels=["snr<100", "100-300", "300-1000", ">1000"]).astype(str)))
    out = []
    for (body, cls), group in found.groupby(["body", "class"]):
        errors = np.concatenate([group[f"dx_{truth}_px"], group[f"dy_{truth}_px"]])
        sigmas = np.concatenate([group["sigma_x_px"], group["sigma_y_px"]])
        if truth == "chain":  # the chain's σ: the detection's with the correction's own
            sigmas = np.hypot(sigmas, np.concatenate([group["model_sigma_px"]] * 2))
        mean = group.groupby("image")[[f"dx_{truth}_px", f"dy_{truth}_px"]].transform("mean")
        bias = np.concatenate([mean[f"dx_{truth}_px"], mean[f"dy_{truth}_px"]])
        sigma = float(np.median(sigmas))
        out.append({"body": body, "class": cls, "n": len(group), "frames": group["image"].nunique(),
                    "rms_err_px": float(np.sqrt(np.mean(errors ** 2))), "median_sigma_px": sigma,
                    "rms_err_over_sigma": float(np.sqrt(np.mean((errors / sigmas) ** 2))),
                    "bias_rms_over_sigma": float(np.sqrt(np.mean(bias ** 2))) / sigma,
                    "scatter_rms_over_sigma": float(np.sqrt(np.mean((errors - bias) ** 2))) / sigma,
                    "radius_px": float(group["radius_px"].median()), "snr": float(group["snr"].median())})
    return pd.DataFrame(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--imageset", default="config/imagesets/aster_cruise_synth.yaml")
    parser.add_argument("--frames", type=int, default=20, help="frames of the set (evenly spaced, faults left out)")
    parser.add_argument("--seeds", type=int, default=8, help="noise realisations per frame")
    parser.add_argument("--prefix", default="", help="only the images whose id starts with this (e.g. sa_)")
    parser.add_argument("--csv", help="write every measurement to this CSV")
    args = parser.parse_args()
    start = time.process_time()
    table = measure(args.imageset, args.frames, args.seeds, args.prefix)
    if args.csv:
        table.to_csv(args.csv, index=False)
    pd.set_option("display.width", 200)
    pd.set_option("display.float_format", lambda v: f"{v:.4g}")
    missed = table[~table["found"]]
    print(f"{args.imageset}: {table['image'].nunique()} frames x {args.seeds} seeds, {len(table)} body images, "
          f"{len(missed)} not detected within {MATCH_RADIUS_PX} px; {time.process_time() - start:.1f} s CPU")
    for truth, what in (("image", "against the brightness centroid of the drawn disk (the centroid's own error)"),
                        ("phase", "against the figure centre moved by the analytic phase model (first moment)"),
                        ("chain", "against the figure centre, with the chain's correction (the fit's forward model "
                                  "for saturated fits, opnav.image.body_model; else the analytic)")):
        print(f"\n{what}:")
        print(summary(table, truth).to_string(index=False))


if __name__ == "__main__":
    main()
