"""Star identification benchmark: opnav.starid beside tetra3rs and cedar-solve, on real frames and synthetic lists.

    python benchmarks/bench_starid.py --realframes DIR [--repeat 3] [--no-cedar] [--no-tetra3rs]
    python benchmarks/bench_starid.py [--frames 1000] [--random 1000] [--rendered 1000] [--distorted 20]
                                      [--camera navcam|startracker|both] [--skip-lists] [--no-cedar] [--no-tetra3rs]

``--realframes DIR``: a folder of real frames with a reference.csv (benchmarks/starid_realframes.py: each solver
with its own extractor, then on opnav's centroid list; the field of view exact, 5 % off, unknown; speed).
``--distorted N``: rendered frames with radial distortion (benchmarks/starid_distorted.py: fitted k1, residual after
the refit against the centroid σ, the WCS).

For each camera (the paper's 800×800 px 5° NAVCAM; a 1024×768 px 11° star camera) it draws
``--frames`` random pointings (uniform on the sphere, random roll), projects Hipparcos 2 stars
brighter than the camera's limit through the camera model (epoch 2015.0), adds centroid noise
σ = 0.1 + 0.25·10^(0.4(m − m_lim)) px (0.1 px bright, 0.35 px at the limit; the same σ is given to
opnav), drops ⌊f·n⌋ stars (f uniform in [0, 0.2]) and adds 0–5 false objects (uniform positions,
brightness anywhere from brighter than every star to the limit). ``--random`` lists of random
points with the same counts must give no solution. Outcomes: solved (attitude within 5σ per axis and
pointing within 1′), wrong (returned but outside that), no solution. Peers are judged on the
boresight direction only (their roll conventions differ); a peer answer more than 1′ off is wrong.

Solve times are CPU time (``time.process_time``: what other processes on the shared cores take does not
count; tetra3rs solves in the calling thread, so its CPU time is its wall time on an idle machine), medians
over the solved frames, taken twice: interleaved (opnav and tetra3rs take each frame in turn, so that a drift
of the machine's speed touches both alike, and each starts with caches the other has used, as star ID between
the other steps of a pipeline does) and in blocks of 50 frames (each solver through a block, then the next:
warm caches, drift still shared; cedar-solve runs all frames this way in its own process, wall time). opnav's
headline time is ``opnav.starid.identify_centroids`` on the frame's arrays (x, y, σ, flux in; attitude and
matched stars out), as the peers are timed (tetra3rs ``solve_from_centroids`` on an array; cedar-solve in its
own process on arrays); ``identify_stars`` (detections DataFrame in, stars DataFrame out) is printed beside it.
The compiled kernels are loaded (or compiled) before any timing. Ratios compare
medians taken in the same run.

cedar-solve runs in benchmarks/.venv-cedar (created by benchmarks/setup_cedar.sh); its databases are
built here from a Hipparcos 2 extract written in its hip_main format, to the same magnitude limit and
field-of-view range as ours, and cached in resources/bench/ with their build time.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from opnav.attitude import RAD_TO_ARCSEC, attitude_from_radec_roll  # noqa: E402
from opnav.camera import PinholeCamera  # noqa: E402
from opnav.catalog import load_catalog  # noqa: E402
from opnav.errors import NoSolutionError  # noqa: E402
from opnav.frames import radec_deg_to_unit  # noqa: E402
from opnav.starid import identify_centroids, identify_stars, load_resources  # noqa: E402


BENCH = ROOT / "resources" / "bench"
CEDAR_PY = ROOT / "benchmarks" / ".venv-cedar" / "bin" / "python"
EPOCH = 2015.0
EPOCH_UTC = "2015-01-01T12:00:00"


@dataclass(frozen=True)
class BenchCamera:
    name: str
    camera: PinholeCamera
    mag_limit: float
    cedar_fov: tuple[float, float]
    """cedar/tetra3rs database range of the horizontal field of view, degrees."""


CAMERAS = {
    "navcam": BenchCamera("navcam 800x800 5deg", PinholeCamera.from_fov(800, 800, 5.0), 7.5, (4.0, 6.25)),
    "startracker": BenchCamera("star camera 1024x768 11deg",
                               PinholeCamera.from_fov(1024, 768, 11.0, np.degrees(2 * np.arctan(
                                   768 / 1024 * np.tan(np.radians(5.5))))), 6.5, (8.8, 13.75)),
}


def make_frames(cam: BenchCamera, catalog, n: int, seed: int):
    """Centroid lists at random pointings: (detections DataFrame, truth matrix, stars in frame)."""
    rng = np.random.default_rng(seed)
    directions = catalog.directions_icrf(EPOCH)
    camera = cam.camera
    frames = []
    for _ in range(n):
        ra, dec, roll = rng.uniform(0, 360), np.degrees(np.arcsin(rng.uniform(-1, 1))), rng.uniform(0, 360)
        truth = attitude_from_radec_roll(ra, dec, roll)
        v = directions @ truth.T
        idx = np.flatnonzero(v[:, 0] > 0.9)
        x, y = camera.uvw_to_pixel(v[idx])
        inside = camera.in_frame(x, y)
        idx, x, y = idx[inside], x[inside], y[inside]
        n_stars = len(idx)
        n_drop = int(np.floor(rng.uniform(0, 0.2) * n_stars))
        keep = np.sort(rng.permutation(n_stars)[n_drop:])
        idx, x, y = idx[keep], x[keep], y[keep]
        mag = catalog.mag[idx]
        sigma = 0.1 + 0.25 * 10 ** (0.4 * (mag - cam.mag_limit))
        x, y = x + rng.normal(0, 1, len(x)) * sigma, y + rng.normal(0, 1, len(y)) * sigma
        n_false = int(rng.integers(0, 6))
        false_mag = rng.uniform(-1.5, cam.mag_limit, n_false)
        x = np.r_[x, rng.uniform(0, camera.width_px, n_false)]
        y = np.r_[y, rng.uniform(0, camera.height_px, n_false)]
        mag = np.r_[mag, false_mag]
        sigma = np.r_[sigma, np.full(n_false, 0.3)]
        order = rng.permutation(len(x))
        det = pd.DataFrame({"x_px": x[order], "y_px": y[order], "sigma_x_px": sigma[order],
                            "sigma_y_px": sigma[order], "flux": 10 ** (-0.4 * mag[order])})
        frames.append((det, truth, n_stars))
    return frames


def rendered_frames(cam: BenchCamera, n: int, seed: int):
    """Frames rendered by opnav.simulate (stars to the limit + 1 mag, PSF, photon/read noise, 0–5 hot pixels,
    0–2 cosmic rays), detected by opnav.image.detect with ``DetectionOptions.star_id()`` (as ``opnav starid``),
    then up to 20 % of the detections dropped."""
    from opnav.image import DetectionOptions, detect
    from opnav.simulate import parse_scene, simulate
    rng = np.random.default_rng(seed)
    camera = cam.camera
    frames = []
    for k in range(n):
        ra, dec, roll = rng.uniform(0, 360), np.degrees(np.arcsin(rng.uniform(-1, 1))), rng.uniform(0, 360)
        spec = {"epoch_utc": EPOCH_UTC,
                "camera": {"width_px": camera.width_px, "height_px": camera.height_px,
                           "fov_x_deg": camera.fov_x_deg, "fov_y_deg": camera.fov_y_deg},
                "observer": {"frame": "ICRF", "origin": "sun", "position_km": [1.496e8, 0.0, 0.0]},
                "attitude": {"ra_deg": ra, "dec_deg": dec, "roll_deg": roll},
                "stars": {"catalog": "hipparcos", "mag_limit": cam.mag_limit + 1.0},
                "photometry": {"exposure_s": 0.5, "zero_point_e_s": 2.4e6, "sky_e_s_px": 40.0},
                "detector": {"psf_sigma_px": 0.8, "full_well_e": 1.5e5, "gain_e_per_dn": 3.0, "read_noise_e": 10.0,
                             "hot_pixels": {"count": int(rng.integers(0, 6)), "seed": int(rng.integers(1 << 30))},
                             "cosmic_rays": {"count": int(rng.integers(0, 3))}},
                "seed": int(rng.integers(1 << 30))}
        sim = simulate(parse_scene(spec, source=f"bench frame {k}", root=ROOT))
        det = detect(sim.pixels, options=DetectionOptions.star_id())
        truth_stars = sim.truth[(sim.truth["kind"] == "star") & (sim.truth["mag"] <= cam.mag_limit)]
        n_drop = int(np.floor(rng.uniform(0, 0.2) * len(det)))
        det = det.iloc[np.sort(rng.permutation(len(det))[n_drop:])].reset_index(drop=True)
        frames.append((det, attitude_from_radec_roll(ra, dec, roll), len(truth_stars)))
    return frames


def random_lists(cam: BenchCamera, counts, seed: int):
    rng = np.random.default_rng(seed)
    out = []
    for n in counts:
        n = max(int(n), 4)
        out.append(pd.DataFrame({"x_px": rng.uniform(0, cam.camera.width_px, n),
                                 "y_px": rng.uniform(0, cam.camera.height_px, n),
                                 "sigma_x_px": 0.25, "sigma_y_px": 0.25, "flux": 10 ** rng.uniform(-3, 0, n)}))
    return out


def boresight_error_arcsec(ra_deg, dec_deg, truth) -> float:
    b = radec_deg_to_unit(ra_deg, dec_deg)
    return float(np.degrees(np.arccos(np.clip(b @ truth[0], -1, 1))) * 3600.0)


def solve_opnav(cam, options: dict, det: pd.DataFrame, truth, n_stars: int, api: str = "centroids"):
    """One frame: ``api="centroids"`` times opnav.starid.identify_centroids on the frame's arrays (what the peers
    get: a centroid list in, attitude and matched stars out), ``"table"`` times identify_stars (detections DataFrame
    in, stars DataFrame and Attitude out). Returns (outcome, ms, stars in frame, error/σ per axis, (pointing error,
    reported σ) in arcsec)."""
    arrays = (det["x_px"].to_numpy(float), det["y_px"].to_numpy(float),
              (0.5 * (det["sigma_x_px"] + det["sigma_y_px"])).to_numpy(float), det["flux"].to_numpy(float))
    start = time.process_time()
    try:
        if api == "centroids":
            att = identify_centroids(arrays[0], arrays[1], cam.camera, sigma_px=arrays[2], brightness=arrays[3],
                                     **options).attitude
        else:
            _, att = identify_stars(det, cam.camera, **options)
    except NoSolutionError:
        return ("none", (time.process_time() - start) * 1e3, n_stars, None, None)
    ms = (time.process_time() - start) * 1e3
    if truth is None:
        return ("wrong", ms, n_stars, None, None)
    err = Rotation.from_matrix(att.matrix @ truth.T).as_rotvec()
    z = err / np.sqrt(np.diag(att.covariance))
    pointing = np.hypot(err[1], err[2]) * RAD_TO_ARCSEC
    outcome = "wrong" if (np.abs(z).max() > 5 or pointing > 60.0) else "solved"
    return (outcome, ms, n_stars, z, (pointing, att.sigma_arcsec))


FOV_TOLERANCE_FRAC = 0.01
"""opnav's field-of-view tolerance in the synthetic runs: the peers get ±0.05° (1 % of the NAVCAM's 5°)."""


def opnav_options(cam, catalog, database) -> dict:
    return dict(star_catalog=catalog, database=database, epoch_utc=EPOCH_UTC, mag_limit=cam.mag_limit,
                mode="lost_in_space", fov_tolerance_frac=FOV_TOLERANCE_FRAC)


def run_opnav(cam, catalog, database, frames, api: str = "centroids"):
    """:func:`solve_opnav` on every frame."""
    options = opnav_options(cam, catalog, database)
    return [solve_opnav(cam, options, det, truth, n_stars, api) for det, truth, n_stars in frames]


def run_interleaved(cam, catalog, database, tetra_db, frames):
    """Each frame in turn by opnav (arrays), opnav (tables) and tetra3rs (when ``tetra_db``), so that a change in
    the machine's speed during the run touches all three alike. Returns the three lists of rows."""
    options = opnav_options(cam, catalog, database)
    ours, tables, tetra = [], [], []
    for det, truth, n_stars in frames:
        ours.append(solve_opnav(cam, options, det, truth, n_stars))
        tables.append(solve_opnav(cam, options, det, truth, n_stars, api="table"))
        if tetra_db is not None:
            tetra.append(solve_tetra3rs(cam, tetra_db, det, truth, n_stars))
    return ours, tables, tetra


def sigma_check(rows, label: str) -> None:
    """rms of the attitude error in units of the reported σ per axis, and observed vs reported pointing scatter."""
    z = np.array([r[3] for r in rows if r[0] == "solved"])
    pointing = np.array([r[4] for r in rows if r[0] == "solved"])
    if not len(z):
        return
    rms = np.sqrt(np.mean(z ** 2, axis=0))
    observed = np.sqrt(np.mean(pointing[:, 0] ** 2) / 2.0)  # per axis
    reported = np.sqrt(np.mean(pointing[:, 1] ** 2))
    print(f"  opnav sigma check ({label}): rms(error/sigma) roll {rms[0]:.3f}, v {rms[1]:.3f}, w {rms[2]:.3f}; "
          f"observed per-axis pointing scatter {observed:.3f}\" vs reported sigma {reported:.3f}\" "
          f"(ratio {observed / reported:.3f})")


BLOCK_FRAMES = 50
"""Frames per block of :func:`run_in_blocks`."""


def run_in_blocks(cam, catalog, database, tetra_db, frames) -> dict[str, float]:
    """Median solve times with warm caches: blocks of BLOCK_FRAMES frames, each solved by opnav (arrays), opnav
    (tables) and tetra3rs in turn, so that a drift of the machine's speed touches all alike."""
    rows: dict[str, list] = {"opnav": [], "opnav identify_stars": [], "tetra3rs": []}
    for start in range(0, len(frames), BLOCK_FRAMES):
        block = frames[start:start + BLOCK_FRAMES]
        rows["opnav"] += run_opnav(cam, catalog, database, block)
        rows["opnav identify_stars"] += run_opnav(cam, catalog, database, block, api="table")
        if tetra_db is not None:
            rows["tetra3rs"] += run_tetra3rs(cam, tetra_db, block)
    return {k: solved_median(v) for k, v in rows.items() if v}


def solved_median(rows) -> float:
    """Median solve time (ms) of the solved frames."""
    times = [r[1] for r in rows if r[0] == "solved"]
    return float(np.median(times)) if times else float("nan")


def print_ratios(medians: dict[str, float], label: str) -> None:
    """Median solve-time ratios of each opnav timing to each peer's, on the same frames."""
    for ours_key in [k for k in medians if k.startswith("opnav")]:
        ratios = ", ".join(f"{ours_key}/{k} = {medians[ours_key] / v:.2f}" for k, v in medians.items()
                           if not k.startswith("opnav"))
        if ratios:
            print(f"  median solve-time ratios ({label}): {ratios}")


def tetra3rs_database(cam: BenchCamera):
    import tetra3rs
    path = BENCH / f"tetra3rs_{cam.cedar_fov[0]:g}-{cam.cedar_fov[1]:g}_mag{cam.mag_limit:g}.bin"
    meta = path.with_suffix(".json")
    if path.exists() and meta.exists():
        return tetra3rs.SolverDatabase.load_from_file(str(path)), json.loads(meta.read_text())["build_s"], False
    start = time.perf_counter()
    db = tetra3rs.SolverDatabase.generate_from_gaia(max_fov_deg=cam.cedar_fov[1], min_fov_deg=cam.cedar_fov[0],
                                                    star_max_magnitude=cam.mag_limit,
                                                    epoch_proper_motion_year=EPOCH)
    build = time.perf_counter() - start
    BENCH.mkdir(parents=True, exist_ok=True)
    db.save_to_file(str(path))
    meta.write_text(json.dumps({"build_s": build}))
    return db, build, True


def solve_tetra3rs(cam, db, det: pd.DataFrame, truth, n_stars: int):
    """One frame by tetra3rs (centred pixel coordinates, brightest first); (outcome, ms, stars in frame)."""
    w, h = cam.camera.width_px, cam.camera.height_px
    pts = np.column_stack([det["x_px"] - w / 2, det["y_px"] - h / 2, det["flux"]]).astype(float)
    pts = pts[np.argsort(-pts[:, 2])]
    start = time.process_time()
    r = db.solve_from_centroids(pts, fov_estimate_deg=cam.camera.fov_x_deg, fov_max_error_deg=0.05,
                                image_shape=(h, w), solve_timeout_ms=200)
    ms = (time.process_time() - start) * 1e3
    if not r:
        return ("none", ms, n_stars)
    if truth is None:
        return ("wrong", ms, n_stars)
    e = boresight_error_arcsec(r.ra_deg, r.dec_deg, truth)
    return ("solved" if e <= 60 else "wrong", ms, n_stars)


def run_tetra3rs(cam, db, frames):
    """:func:`solve_tetra3rs` on every frame."""
    return [solve_tetra3rs(cam, db, det, truth, n_stars) for det, truth, n_stars in frames]


def cedar_database(cam: BenchCamera):
    path = BENCH / f"cedar_{'5deg' if cam.camera.width_px == 800 else '11deg'}.npz"
    meta = path.with_suffix(".json")
    if not path.exists():
        catalog = BENCH / "hip_main.dat"
        if not catalog.exists():
            write_hip_main(catalog)
        out = subprocess.run([str(CEDAR_PY), str(ROOT / "benchmarks/cedar_worker.py"), "build", str(catalog),
                              str(cam.cedar_fov[0]), str(cam.cedar_fov[1]), str(cam.mag_limit), str(EPOCH),
                              str(path)], capture_output=True, text=True, check=True)
        meta.write_text(out.stdout.strip().splitlines()[-1])
    build = json.loads(meta.read_text())["build_s"] if meta.exists() else float("nan")
    return path, build


def write_hip_main(path: Path) -> None:
    """Hipparcos 2 in the pipe-separated I/239 layout cedar reads (HIP, mag, RA/Dec J1991.25 deg, pm)."""
    hip = load_catalog("hipparcos", cache_dir=ROOT / "resources/catalogs")
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as handle:
        for sid, ra, dec, mag, pa, pd_ in zip(hip.star_id, hip.ra_deg, hip.dec_deg, hip.mag,
                                               hip.pm_ra_cosdec_mas_yr, hip.pm_dec_mas_yr):
            fields = [" "] * 78
            fields[0], fields[1], fields[5] = "H", sid.split()[1], f"{mag:.2f}"
            fields[8], fields[9], fields[12], fields[13] = f"{ra:.8f}", f"{dec:.8f}", f"{pa:.2f}", f"{pd_:.2f}"
            handle.write("|".join(fields) + "\n")


def run_cedar(cam, db_path, frames, tag):
    yx, counts = [], []
    for det, _, _ in frames:
        order = np.argsort(-det["flux"].to_numpy())
        yx.append(np.column_stack([det["y_px"].to_numpy()[order], det["x_px"].to_numpy()[order]]))
        counts.append(len(det))
    npz = BENCH / f"cedar_in_{tag}.npz"
    out = BENCH / f"cedar_out_{tag}.json"
    np.savez(npz, yx=np.concatenate(yx), counts=np.array(counts), shape=np.array([cam.camera.height_px,
                                                                                 cam.camera.width_px]))
    subprocess.run([str(CEDAR_PY), str(ROOT / "benchmarks/cedar_worker.py"), "solve", str(db_path), str(npz),
                    str(cam.camera.fov_x_deg), "0.05", str(out)], check=True, capture_output=True, text=True)
    rows = []
    for r, (det, truth, n_stars) in zip(json.loads(out.read_text()), frames):
        if not r["ok"]:
            rows.append(("none", r["wall_ms"], n_stars))
        elif truth is None:
            rows.append(("wrong", r["wall_ms"], n_stars))
        else:
            e = boresight_error_arcsec(r["ra"], r["dec"], truth)
            rows.append(("solved" if e <= 60 else "wrong", r["wall_ms"], n_stars))
    return rows


def summarize(name, rows, min_stars=6):
    eligible = [r for r in rows if r[2] >= min_stars]
    count = {k: sum(1 for r in eligible if r[0] == k) for k in ("solved", "wrong", "none")}
    all_count = {k: sum(1 for r in rows if r[0] == k) for k in ("solved", "wrong", "none")}
    solved_ms = [r[1] for r in rows if r[0] == "solved"]
    median = float(np.median(solved_ms)) if solved_ms else float("nan")
    n = max(len(eligible), 1)
    print(f"  {name:<12} frames with >= {min_stars} stars: {len(eligible):5d}  solved {100 * count['solved'] / n:6.2f} %  "
          f"wrong {count['wrong']:3d}  none {count['none']:4d} | all frames: solved {all_count['solved']}, "
          f"wrong {all_count['wrong']}, none {all_count['none']} | median solve {median:7.3f} ms, "
          f"p95 {np.percentile(solved_ms, 95) if solved_ms else float('nan'):7.3f} ms")
    return median


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--random", type=int, default=1000)
    parser.add_argument("--camera", choices=["navcam", "startracker", "both"], default="both")
    parser.add_argument("--rendered", type=int, default=0,
                        help="also run this many frames rendered by opnav.simulate and detected by opnav.image")
    parser.add_argument("--skip-lists", action="store_true",
                        help="skip the centroid-list and random-list runs (with --rendered: rendered frames only)")
    parser.add_argument("--no-cedar", action="store_true")
    parser.add_argument("--no-tetra3rs", action="store_true")
    parser.add_argument("--realframes", type=Path, metavar="DIR", help="a folder of real frames with reference.csv")
    parser.add_argument("--repeat", type=int, default=3, help="timing repeats per real frame (median taken)")
    parser.add_argument("--crop", type=float, default=None, metavar="FRACTION",
                        help="with --realframes: the centred FRACTION of each frame's width and height (narrower "
                             "fields from the same optics; cedar-solve, which reads the files, is left out)")
    parser.add_argument("--mirror", action="store_true",
                        help="with --realframes: each frame mirrored left-right (a camera behind a mirror, a "
                             "flipped file; cedar-solve left out)")
    parser.add_argument("--distorted", type=int, default=0, metavar="N",
                        help="N rendered frames with radial distortion: the fitted k1, the residual after the refit "
                             "against the centroid sigma, the WCS (benchmarks/starid_distorted.py)")
    args = parser.parse_args()
    if args.distorted:
        from starid_distorted import run as run_distorted
        run_distorted(args.distorted, ROOT)
        if args.skip_lists and not args.rendered:
            return
    if args.realframes is not None:
        from starid_realframes import run
        run(args.realframes, args.repeat, not args.no_tetra3rs, not args.no_cedar and args.crop is None
            and not args.mirror, CEDAR_PY, ROOT / "benchmarks/cedar_worker.py", BENCH, write_hip_main, crop=args.crop,
            mirror=args.mirror)
        return
    hipparcos = load_catalog("hipparcos", cache_dir=ROOT / "resources/catalogs")
    names = ["navcam", "startracker"] if args.camera == "both" else [args.camera]
    for key in names:
        cam = CAMERAS[key]
        catalog = hipparcos.brighter_than(cam.mag_limit)
        print(f"\n=== {cam.name}: Hipparcos 2 to Hp {cam.mag_limit} ({len(catalog)} stars), "
              f"{args.frames} frames, {args.random} random lists")
        database = load_resources(cam.camera, star_catalog=catalog, mag_limit=cam.mag_limit,
                                  fov_tolerance_frac=FOV_TOLERANCE_FRAC).database
        for db in database:
            print(f"  database opnav: {len(db.patterns)} patterns, {db.path.stat().st_size / 1e6:.1f} MB file, built "
                  f"in {db.build_time_s:.1f} s (FOV {db.options.fov_min_deg:g}–{db.options.fov_max_deg:g}° narrow "
                  f"side, one file for every camera of the range)")
        if not args.no_tetra3rs:
            db, t_build, fresh = tetra3rs_database(cam)
            print(f"  database tetra3rs: FOV {cam.cedar_fov[0]}–{cam.cedar_fov[1]}° (horizontal), G <= {cam.mag_limit}, "
                  f"{'built' if fresh else 'cached, built'} in {t_build:.1f} s")
        if not args.no_cedar and CEDAR_PY.exists():
            db_path, c_build = cedar_database(cam)
            print(f"  database cedar-solve: FOV {cam.cedar_fov[0]}–{cam.cedar_fov[1]}°, Hp <= {cam.mag_limit}, "
                  f"{db_path.stat().st_size / 1e6:.1f} MB, built in {c_build:.1f} s")
        warm = make_frames(cam, catalog, 3, seed=99)
        run_opnav(cam, catalog, database, warm)  # compiled kernels: loaded from the on-disk cache (or compiled) once
        batches = []
        if not args.skip_lists:
            frames = make_frames(cam, catalog, args.frames, seed=1 if key == "navcam" else 2)
            counts = [len(f[0]) for f in frames]
            noise = [(d, None, 0) for d in random_lists(cam, counts[: args.random] if args.random <= len(counts)
                                                        else np.resize(counts, args.random), seed=3)]
            batches.append(("centroid lists", key, frames, noise))
        if args.rendered:
            start = time.perf_counter()
            rendered = rendered_frames(cam, args.rendered, seed=11 if key == "navcam" else 12)
            print(f"  rendered frames: {len(rendered)} rendered and detected in {time.perf_counter() - start:.0f} s "
                  f"(stars to Hp {cam.mag_limit + 1}, 'stars' below = catalog stars <= Hp {cam.mag_limit} in frame)")
            batches.append(("rendered frames", key + "_rendered", rendered, []))
        for label, tag, frames, noise in batches:
            print(f"  -- {label}")
            medians = {}
            ours, table_rows, tetra_rows = run_interleaved(cam, catalog, database,
                                                           None if args.no_tetra3rs else db, frames)
            medians["opnav"] = summarize("opnav", ours)
            medians["opnav identify_stars"] = float(np.median([r[1] for r in table_rows if r[0] == "solved"]))
            print(f"  opnav identify_stars (detections DataFrame in, stars DataFrame out): median "
                  f"{medians['opnav identify_stars']:.3f} ms; same outcomes: "
                  f"{[r[0] for r in table_rows] == [r[0] for r in ours]}")
            sigma_check(ours, label)
            if noise:
                noise_ours = run_opnav(cam, catalog, database, noise)
                print(f"  random lists: opnav solutions {sum(r[0] != 'none' for r in noise_ours)} / {len(noise)}")
            if not args.no_tetra3rs:
                medians["tetra3rs"] = summarize("tetra3rs", tetra_rows)
                if noise:
                    noise_t = run_tetra3rs(cam, db, noise)
                    print(f"  random lists: tetra3rs solutions {sum(r[0] != 'none' for r in noise_t)} / {len(noise)}")
            if not args.no_cedar and CEDAR_PY.exists():
                medians["cedar"] = summarize("cedar-solve", run_cedar(cam, db_path, frames, tag))
                if noise:
                    noise_c = run_cedar(cam, db_path, noise, tag + "_random")
                    print(f"  random lists: cedar-solve solutions {sum(r[0] != 'none' for r in noise_c)} / {len(noise)}")
            print_ratios(medians, f"{label}, opnav and tetra3rs interleaved frame by frame: caches cold, as in a pipeline")
            sequence = run_in_blocks(cam, catalog, database, None if args.no_tetra3rs else db, frames)
            if "cedar" in medians:
                sequence["cedar"] = medians["cedar"]
            print(f"  in blocks of {BLOCK_FRAMES} frames (each solver through a block, then the next: caches warm): "
                  "median solve " + ", ".join(f"{k} {v:.3f} ms" for k, v in sequence.items()))
            print_ratios(sequence, f"{label}, in blocks")

if __name__ == "__main__":
    main()
