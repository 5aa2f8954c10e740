"""Real frames, side by side (``bench_starid.py --realframes DIR``): opnav, tetra3rs and cedar-solve on a folder of
real night-sky frames with a ``reference.csv`` (``image`` or ``file``, width, height, ra_deg, dec_deg, fov_x_deg,
peers_agree_arcsec).

Per frame, interleaved: opnav (opnav.image.detect with ``DetectionOptions.star_id()`` and the file's saturation
level, as ``opnav starid`` detects a frame, then opnav.starid.identify_centroids on the detections' arrays with
library defaults, and beside it identify_stars on the table) and tetra3rs (its ``extract_centroids``, one thread,
then ``solve_from_centroids``), each with its own extractor; then tetra3rs and opnav on opnav's centroid list.
cedar-solve runs in its own virtual environment (benchmarks/.venv-cedar) on the same images with its own
``get_centroids_from_image``, and on opnav's lists. Every solver gets the reference field of view with its library's
default tolerance ("exact"); opnav then also runs with the field of view 5 % high and 5 % low (tolerance 5 %) and
with none at all (a 3–30° search), and the peers with ±5 % (their ``fov_max_error``) and with none (tetra3rs: 16.5 ±
13.5°; cedar-solve: no estimate).

A solution is correct when its boresight lies within 5 pixels of the reference (the consensus of the two peers),
wrong otherwise; wrong solutions are degrees away. Times are CPU seconds (time.process_time) of extraction and of
the solve, the median of ``--repeat`` runs per frame; the speed figure is the median over frames of opnav's
(extraction + solve) / tetra3rs's (extraction + solve). Databases: opnav's standard ranges (one per range, built
once and cached), tetra3rs's and cedar-solve's for 4–10° and 10–30° (horizontal) as the frames need them, built
with their defaults (proper motion to 2025) and cached in resources/bench; sizes and build times are printed.
"""

from __future__ import annotations

import json
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from opnav.camera import PinholeCamera
from opnav.errors import NoSolutionError
from opnav.frames import radec_deg_to_unit

EPOCH_UTC = "2025-01-01T00:00:00"
PEER_RANGES = ((4.0, 10.0), (10.0, 30.0), (30.0, 75.0))
"""Horizontal field-of-view ranges of the peers' databases (as the reference solutions used)."""
CORRECT_PX = 5.0


@dataclass
class Outcome:
    """One solver on one frame in one case."""

    status: str = "none"
    """``solved``, ``wrong`` or ``none``."""
    error_arcsec: float = float("nan")
    fov_deg: float = float("nan")
    extract_s: float = float("nan")
    solve_s: float = float("nan")
    n_stars: int = 0
    fov_central_deg: float = float("nan")
    """opnav: the fitted pinhole's field of view at the principal point (``fov_deg`` is the attitude table's
    ``fov_x_deg``: the distortion-free camera closest to the fitted one at the matched stars)."""
    fov_edge_deg: float = float("nan")
    """opnav: the fitted camera's field of view edge to edge (``fov_x_edge_deg``)."""


@dataclass
class Frame:
    name: str
    path: Path
    row: pd.Series
    pixels: np.ndarray = field(repr=False)
    saturation_dn: float | None = None
    """The file's saturation level (its integer top code; opnav.image.read_image)."""
    outcomes: dict = field(default_factory=dict)


def camera_for(row: pd.Series, fov_x_deg: float) -> PinholeCamera:
    """Square pixels: the vertical field from the horizontal one and the aspect."""
    half = np.tan(np.radians(fov_x_deg) / 2.0) * row["height"] / row["width"]
    return PinholeCamera.from_fov(int(row["width"]), int(row["height"]), fov_x_deg, np.degrees(2 * np.arctan(half)))


def judge(row: pd.Series, ra_deg, dec_deg) -> tuple[str, float]:
    if ra_deg is None or not np.isfinite(ra_deg):
        return "none", float("nan")
    b = radec_deg_to_unit(ra_deg, dec_deg)
    error = float(np.degrees(np.arccos(np.clip(b @ radec_deg_to_unit(row["ra_deg"], row["dec_deg"]), -1, 1))) * 3600)
    pixel = row["fov_x_deg"] / row["width"] * 3600.0
    return ("solved" if error <= CORRECT_PX * pixel else "wrong"), error


def peer_range(fov_deg: float) -> tuple[float, float]:
    for lo, hi in PEER_RANGES:
        if lo <= fov_deg <= hi:
            return lo, hi
    raise ValueError(f"no peer database range holds {fov_deg}°")


# ------------------------------------------------------------------ opnav
OPNAV_CASES = {"exact": (1.0, {}), "+5%": (1.05, {"fov_tolerance_frac": 0.05}),
               "-5%": (0.95, {"fov_tolerance_frac": 0.05}), "no FOV": (None, {"fov_search_deg": (3.0, 30.0)})}


def opnav_detect(pixels, saturation_dn: float | None = None):
    """opnav's detection for star ID as ``opnav starid`` runs it on a frame: ``DetectionOptions.star_id()`` with the
    saturation level the file gives (the top code of an integer raster; opnav.image.run.detect_image)."""
    from opnav.image import DetectionOptions, detect
    options = DetectionOptions.star_id(saturation_dn=saturation_dn)
    start = time.process_time()
    detections = detect(pixels, options=options)
    return detections, time.process_time() - start


def centroid_arrays(detections) -> dict:
    """The detections table as the arrays :func:`opnav.starid.identify_centroids` takes (made outside the timing,
    as tetra3rs's centroids are made into its array outside its timing)."""
    return {"x_px": detections["x_px"].to_numpy(float), "y_px": detections["y_px"].to_numpy(float),
            "sigma_px": (0.5 * (detections["sigma_x_px"] + detections["sigma_y_px"])).to_numpy(float),
            "brightness": detections["flux"].to_numpy(float), "extended": detections["extended"].to_numpy(bool)}


def opnav_solve(frame: Frame, detections, case: str, api: str = "centroids", **extra) -> Outcome:
    """``api="centroids"``: opnav.starid.identify_centroids on the detections' arrays (centroids in, attitude and
    matched stars out, as the peers are timed); ``"table"``: identify_stars (detections table in, stars table
    out)."""
    from opnav.starid import identify_centroids, identify_stars
    factor, options = OPNAV_CASES[case]
    row = frame.row
    camera = camera_for(row, row["fov_x_deg"] * factor if factor else 15.0)
    arrays = centroid_arrays(detections) if api == "centroids" else None
    start = time.process_time()
    try:
        if api == "centroids":
            attitude = identify_centroids(camera=camera, epoch_utc=EPOCH_UTC, **arrays, **options, **extra).attitude
        else:
            _, attitude = identify_stars(detections, camera, epoch_utc=EPOCH_UTC, **options, **extra)
    except NoSolutionError:
        return Outcome(solve_s=time.process_time() - start)
    elapsed = time.process_time() - start
    status, error = judge(row, attitude.ra_deg, attitude.dec_deg)
    return Outcome(status, error, attitude.camera.fov_x_deg, float("nan"), elapsed, attitude.n_stars,
                   attitude.camera.camera.fov_x_deg, attitude.camera.fov_x_edge_deg)


# --------------------------------------------------------------- tetra3rs
def tetra3rs_databases(frames, root: Path) -> dict:
    import tetra3rs
    needed = {peer_range(f.row["fov_x_deg"]) for f in frames}
    out = {}
    for lo, hi in sorted(needed | {(10.0, 30.0)}):
        path = root / f"tetra3rs_real_{lo:g}-{hi:g}.bin"
        meta = path.with_suffix(".json")
        if path.exists() and meta.exists():
            db = tetra3rs.SolverDatabase.load_from_file(str(path))
            build = json.loads(meta.read_text())["build_s"]
        else:
            start = time.perf_counter()
            db = tetra3rs.SolverDatabase.generate_from_gaia(max_fov_deg=hi, min_fov_deg=lo,
                                                            epoch_proper_motion_year=2025.0)
            build = time.perf_counter() - start
            root.mkdir(parents=True, exist_ok=True)
            db.save_to_file(str(path))
            meta.write_text(json.dumps({"build_s": build}))
        out[(lo, hi)] = (db, path, build)
    return out


TETRA_CASES = {"exact": (1.0, None), "+5%": (1.05, 0.05), "-5%": (0.95, 0.05), "no FOV": (None, None)}


def tetra3rs_solve(frame: Frame, databases, centroids: np.ndarray, case: str) -> Outcome:
    """``centroids`` (N, 3): x, y (origin at the image centre, +x right, +y down), brightness, brightest first."""
    row = frame.row
    factor, error = TETRA_CASES[case]
    if factor is None:
        fov, max_error, key = 16.5, 13.5, (10.0, 30.0)
    else:
        fov = row["fov_x_deg"] * factor
        max_error, key = (fov * error if error else None), peer_range(row["fov_x_deg"])
    db = databases[key][0] if factor is not None else None
    start = time.process_time()
    if db is None:  # no estimate: each database in turn, as the reference solutions were made
        result = None
        for (lo, hi), (each, _, _) in sorted(databases.items(), key=lambda kv: kv[0] != (10.0, 30.0)):
            result = each.solve_from_centroids(centroids, fov_estimate_deg=0.5 * (lo + hi),
                                               fov_max_error_deg=0.5 * (hi - lo),
                                               image_shape=(int(row["height"]), int(row["width"])))
            if result:
                break
    else:
        result = db.solve_from_centroids(centroids, fov_estimate_deg=fov, fov_max_error_deg=max_error,
                                         image_shape=(int(row["height"]), int(row["width"])))
    elapsed = time.process_time() - start
    if not result:
        return Outcome(solve_s=elapsed)
    status, err = judge(row, result.ra_deg, result.dec_deg)
    return Outcome(status, err, float(result.fov_deg), float("nan"), elapsed, int(result.num_matches))


def tetra3rs_extract(pixels: np.ndarray, row: pd.Series) -> tuple[np.ndarray, float]:
    import tetra3rs
    start = time.process_time()
    extracted = tetra3rs.extract_centroids(np.ascontiguousarray(pixels, dtype=np.float32), threads=1)
    elapsed = time.process_time() - start
    points = np.array([[c.x, c.y, c.brightness] for c in extracted.centroids], dtype=float).reshape(-1, 3)
    return points, elapsed


def opnav_list_for_peers(detections, row) -> np.ndarray:
    """opnav's detections as tetra3rs takes them: origin at the image centre, brightest first."""
    table = detections[~detections["extended"].astype(bool)] if "extended" in detections else detections
    points = np.column_stack([table["x_px"] - row["width"] / 2.0, table["y_px"] - row["height"] / 2.0,
                              table["flux"]]).astype(float)
    return points[np.argsort(-points[:, 2])]


# ----------------------------------------------------------------- cedar
def cedar_runs(frames, lists, cedar_py: Path, worker: Path, root: Path, write_hip_main) -> dict:
    """cedar-solve on every frame (own extractor) in the four cases, and on opnav's lists (exact)."""
    databases = {(10.0, 30.0): "default"}
    for lo, hi in {peer_range(f.row["fov_x_deg"]) for f in frames} - {(10.0, 30.0)}:
        path = root / f"cedar_real_{lo:g}-{hi:g}.npz"
        if not path.exists():
            catalog = root / "hip_main.dat"
            if not catalog.exists():
                write_hip_main(catalog)
            subprocess.run([str(cedar_py), str(worker), "build", str(catalog), str(lo), str(hi), "7.0", "2025.0",
                            str(path)], check=True, capture_output=True, text=True)
        databases[(lo, hi)] = str(path)
    jobs, keys = [], []
    for f in frames:
        fov = f.row["fov_x_deg"]
        for case, (factor, error) in TETRA_CASES.items():
            estimate = fov * factor if factor else None
            jobs.append({"path": str(f.path), "fov": estimate, "fov_err": estimate * error if error else None,
                         "db": databases[peer_range(fov)] if factor else "default"})
            keys.append((f.name, case))
    root.mkdir(parents=True, exist_ok=True)
    (root / "cedar_real_jobs.json").write_text(json.dumps(jobs))
    subprocess.run([str(cedar_py), str(worker), "images", str(root / "cedar_real_jobs.json"),
                    str(root / "cedar_real_out.json")], check=True, capture_output=True, text=True)
    out = {}
    rows = {f.name: f.row for f in frames}
    for (name, case), r in zip(keys, json.loads((root / "cedar_real_out.json").read_text())):
        status, err = judge(rows[name], r["ra"], r["dec"]) if r["ok"] else ("none", float("nan"))
        out[(name, case)] = Outcome(status, err, r["fov"] or float("nan"), r["extract_cpu_ms"] / 1e3,
                                    r["solve_cpu_ms"] / 1e3, int(r["matches"] or 0))
    # opnav's centroid lists, each frame with its exact field of view
    for f in frames:
        row, points = f.row, lists[f.name]
        yx = np.column_stack([points[:, 1] + row["height"] / 2.0, points[:, 0] + row["width"] / 2.0])
        npz = root / "cedar_real_list.npz"
        np.savez(npz, yx=yx, counts=np.array([len(yx)]), shape=np.array([row["height"], row["width"]]))
        db = databases[peer_range(row["fov_x_deg"])]
        db_path = db if db != "default" else str(Path(subprocess.run(
            [str(cedar_py), "-c", "import tetra3, os; print(os.path.dirname(tetra3.__file__))"],
            capture_output=True, text=True, check=True).stdout.strip()) / "data" / "default_database.npz")
        subprocess.run([str(cedar_py), str(worker), "solve", db_path, str(npz), str(row["fov_x_deg"]), "0",
                        str(root / "cedar_real_list.json")], check=True, capture_output=True, text=True)
        r = json.loads((root / "cedar_real_list.json").read_text())[0]
        status, err = judge(row, r["ra"], r["dec"]) if r["ok"] else ("none", float("nan"))
        out[(f.name, "list")] = Outcome(status, err, r["fov"] or float("nan"), float("nan"), r["cpu_ms"] / 1e3,
                                        int(r["matches"] or 0))
    return out


# ------------------------------------------------------------------ main
def centre_crop(frame: Frame, fraction: float) -> Frame:
    """The centred ``fraction`` of the frame's width and height (even sizes), its reference row changed to match:
    the same boresight (the principal point stays at the centre) and the field of view of the reference's pinhole
    focal length over the narrower width (for a distorted lens the crop's distortion-free field is then up to ~1 %
    smaller: the solved field is compared for information only)."""
    if not 0.1 <= fraction <= 1.0:
        raise ValueError(f"--crop must be in [0.1, 1], got {fraction}")
    height, width = frame.pixels.shape
    w, h = int(width * fraction) // 2 * 2, int(height * fraction) // 2 * 2
    x0, y0 = (width - w) // 2, (height - h) // 2
    focal = (width / 2.0) / np.tan(np.radians(frame.row["fov_x_deg"]) / 2.0)
    row = frame.row.copy()
    row["width"], row["height"], row["fov_x_deg"] = w, h, float(np.degrees(2.0 * np.arctan(w / (2.0 * focal))))
    pixels = np.ascontiguousarray(frame.pixels[y0:y0 + h, x0:x0 + w])
    return Frame(frame.name, frame.path, row, pixels, frame.saturation_dn)


def mirrored(frame: Frame) -> Frame:
    """The frame mirrored left–right (x → W − x; the boresight unchanged): solvers must find the parity."""
    return Frame(frame.name, frame.path, frame.row, np.ascontiguousarray(frame.pixels[:, ::-1]), frame.saturation_dn)


def run(folder: Path, repeat: int, use_tetra3rs: bool, use_cedar: bool, cedar_py: Path, worker: Path, bench_root: Path,
        write_hip_main, crop: float | None = None, mirror: bool = False) -> None:
    from opnav.image import read_image
    from opnav.starid import load_resources
    from opnav.starid.cache import list_databases

    reference = pd.read_csv(folder / "reference.csv")
    column = "image" if "image" in reference else "file"  # ../shared/realframes and tests/data/realframes
    images = [read_image(folder / name) for name in reference[column]]
    frames = [Frame(row[column], folder / row[column], row, image.pixels, image.metadata.saturation_dn)
              for (_, row), image in zip(reference.iterrows(), images)]
    if crop is not None:
        frames = [centre_crop(f, crop) for f in frames]
    if mirror:
        frames = [mirrored(f) for f in frames]
    fields = [f.row["fov_x_deg"] for f in frames]
    print(f"\n=== real frames: {len(frames)} in {folder}" + (f", centre crops of {crop:g} of each side" if crop else "")
          + (", mirrored left-right" if mirror else "") + f" (horizontal fields {min(fields):.1f}–{max(fields):.1f}°)")
    # opnav's databases: one per standard range over all the frames' cameras and cases
    used = set()
    started = time.process_time()
    for f in frames:
        for case, (factor, options) in OPNAV_CASES.items():
            camera = camera_for(f.row, f.row["fov_x_deg"] * factor if factor else 15.0)
            used |= {db.path for db in load_resources(camera, **options).database}
    built = time.process_time() - started
    used = {Path(p).resolve() for p in used if p is not None}
    entries = [e for e in list_databases(Path("resources/starid")) if e.path.resolve() in used]
    for e in entries:
        print(f"  database opnav: fields {e.fov_range_deg[0]:g}–{e.fov_range_deg[1]:g}° (narrow side), mag ≤ "
              f"{e.mag_limit:g}, {e.n_patterns} patterns, {e.size_bytes / 1e6:.1f} MB, built in {e.build_time_s:.1f} s")
    print(f"  opnav: {len(entries)} database file(s) for all {len(frames)} frames × {len(OPNAV_CASES)} cases "
          f"({built:.1f} s CPU to load or build them here)")
    tetra = tetra3rs_databases(frames, bench_root) if use_tetra3rs else {}
    for (lo, hi), (_, path, build) in tetra.items():
        print(f"  database tetra3rs: {lo:g}–{hi:g}° (horizontal), {path.stat().st_size / 1e6:.1f} MB, "
              f"built in {build:.1f} s")
    from opnav.starid.warmup import ensure_compiled
    ensure_compiled()
    lists = {}
    ratios, table_ratios, table_solve = [], [], []
    for f in frames:
        det_times, solve_times, table_times, tetra_totals = [], [], [], []
        for _ in range(repeat):  # interleaved: opnav, then tetra3rs, on the same frame
            detections, t_det = opnav_detect(f.pixels, f.saturation_dn)
            outcome = opnav_solve(f, detections, "exact")
            table = opnav_solve(f, detections, "exact", api="table")
            if table.status != outcome.status:
                print(f"  {f.name}: identify_stars {table.status}, identify_centroids {outcome.status}")
            det_times.append(t_det)
            solve_times.append(outcome.solve_s)
            table_times.append(table.solve_s)
            if use_tetra3rs:
                points, t_ext = tetra3rs_extract(f.pixels, f.row)
                own = tetra3rs_solve(f, tetra, points, "exact")
                tetra_totals.append(t_ext + own.solve_s)
                own.extract_s = t_ext
                f.outcomes[("tetra3rs", "exact")] = own
        outcome.extract_s, outcome.solve_s = float(np.median(det_times)), float(np.median(solve_times))
        table_solve.append(float(np.median(table_times)))
        f.outcomes[("opnav", "exact")] = outcome
        for case in ("+5%", "-5%", "no FOV"):
            f.outcomes[("opnav", case)] = opnav_solve(f, detections, case)
        # the field of view as a distortion-free fit over the field gives it (what tetra3rs reports)
        f.outcomes[("opnav", "pinhole")] = opnav_solve(f, detections, "exact", fit_distortion="none")
        lists[f.name] = opnav_list_for_peers(detections, f.row)
        if use_tetra3rs:
            ratios.append((outcome.extract_s + outcome.solve_s) / float(np.median(tetra_totals)))
            table_ratios.append((outcome.extract_s + table_solve[-1]) / float(np.median(tetra_totals)))
            for case in ("+5%", "-5%", "no FOV"):
                f.outcomes[("tetra3rs", case)] = tetra3rs_solve(f, tetra, points, case)
            f.outcomes[("tetra3rs", "list")] = tetra3rs_solve(f, tetra, lists[f.name], "exact")
        f.outcomes[("opnav", "list")] = outcome
    if use_cedar and cedar_py.exists():
        for key, value in cedar_runs(frames, lists, cedar_py, worker, bench_root, write_hip_main).items():
            next(f for f in frames if f.name == key[0]).outcomes[("cedar-solve", key[1])] = value
    _report(frames, ratios, table_ratios, table_solve)


def _count(frames, solver, case, status):
    return sum(1 for f in frames if f.outcomes.get((solver, case), Outcome()).status == status)


def _report(frames, ratios, table_ratios, table_solve) -> None:
    solvers = [s for s in ("opnav", "tetra3rs", "cedar-solve") if any((s, "exact") in f.outcomes for f in frames)]
    n = len(frames)
    print(f"\n  | {n} real frames | " + " | ".join(solvers) + " |")
    print("  |---|" + "---|" * len(solvers))
    for label, case in (("solved, each with its own extractor (exact FOV)", "exact"),
                        ("solved from opnav's own centroid list", "list"),
                        ("solved, FOV 5 % high (tolerance 5 %)", "+5%"), ("solved, FOV 5 % low (tolerance 5 %)", "-5%"),
                        ("solved, no FOV (3–30°)", "no FOV")):
        cells = []
        for s in solvers:
            solved, wrong = _count(frames, s, case, "solved"), _count(frames, s, case, "wrong")
            cells.append(f"{solved}" + (f" ({wrong} wrong)" if wrong else ""))
        print(f"  | {label} | " + " | ".join(cells) + " |")
    wrong = sum(_count(frames, s, c, "wrong") for s in solvers for c in ("exact", "list", "+5%", "-5%", "no FOV"))
    print(f"  | wrong (all cases) | " + " | ".join(
        str(sum(_count(frames, s, c, "wrong") for c in ("exact", "list", "+5%", "-5%", "no FOV"))) for s in solvers)
        + " |")
    peers_solved = {f.name for f in frames for s in solvers[1:] if f.outcomes.get((s, "exact"), Outcome()).status
                    == "solved"}
    missed = [f.name for f in frames if f.name in peers_solved
              and f.outcomes[("opnav", "exact")].status != "solved"]
    print(f"  frames a peer solves (own extractor, exact FOV) that opnav does not: {missed or 'none'}; "
          f"wrong in all: {wrong}")
    exact_share = _count(frames, "opnav", "exact", "solved") / n
    for case in ("+5%", "-5%", "no FOV"):
        share = _count(frames, "opnav", case, "solved") / n
        fov_errors = [100 * abs(f.outcomes[("opnav", case)].fov_deg / f.row["fov_x_deg"] - 1) for f in frames
                      if f.outcomes[("opnav", case)].status == "solved"]
        print(f"  opnav {case}: solved {100 * share:.1f} % vs exact {100 * exact_share:.1f} % "
              f"({100 * (share - exact_share):+.1f} points); solved FOV vs reference: median "
              f"{np.median(fov_errors):.2f} %, max {np.max(fov_errors):.2f} %, within 0.5 %: "
              f"{sum(e <= 0.5 for e in fov_errors)}/{len(fov_errors)}")
    fov_exact = [100 * abs(f.outcomes[("opnav", "exact")].fov_deg / f.row["fov_x_deg"] - 1) for f in frames
                 if f.outcomes[("opnav", "exact")].status == "solved"]
    print(f"  opnav exact: solved FOV vs reference median {np.median(fov_exact):.2f} %, max {np.max(fov_exact):.2f} %")
    _fov_report(frames)
    det = [f.outcomes[("opnav", "exact")].extract_s for f in frames]
    sol = [f.outcomes[("opnav", "exact")].solve_s for f in frames]
    print(f"  opnav CPU per frame: detection (DetectionOptions.star_id()) median {1e3 * np.median(det):.1f} ms, star "
          f"ID (identify_centroids) median {1e3 * np.median(sol):.2f} ms (max {1e3 * np.max(sol):.0f} ms); "
          f"identify_stars (table in, table out) median {1e3 * np.median(table_solve):.2f} ms")
    if ratios:
        ext = [f.outcomes[("tetra3rs", "exact")].extract_s for f in frames]
        tsol = [f.outcomes[("tetra3rs", "exact")].solve_s for f in frames]
        print(f"  tetra3rs CPU per frame (one thread): extraction median {1e3 * np.median(ext):.1f} ms, solve median "
              f"{1e3 * np.median(tsol):.1f} ms")
        print(f"  speed: opnav (extraction + solve) / tetra3rs (extraction + solve), median of per-frame ratios "
              f"{np.median(ratios):.2f} (range {np.min(ratios):.2f}–{np.max(ratios):.2f}); with identify_stars "
              f"{np.median(table_ratios):.2f}; star ID alone / tetra3rs solve alone: median "
              f"{np.median(np.array(sol) / np.array(tsol)):.2f}")
    if any(("cedar-solve", "exact") in f.outcomes for f in frames):
        ext = [f.outcomes[("cedar-solve", "exact")].extract_s for f in frames]
        csol = [f.outcomes[("cedar-solve", "exact")].solve_s for f in frames]
        print(f"  cedar-solve CPU per frame: extraction median {1e3 * np.median(ext):.0f} ms, solve median "
              f"{1e3 * np.median(csol):.1f} ms")
    print("\n  per frame (opnav exact: error arcsec / stars / FOV; peers' status):")
    for f in frames:
        o = f.outcomes[("opnav", "exact")]
        peers = " ".join(f"{s}={f.outcomes.get((s, 'exact'), Outcome()).status}" for s in solvers[1:])
        cases = " ".join(f"{c}={f.outcomes[('opnav', c)].status}" for c in ("+5%", "-5%", "no FOV"))
        print(f"    {f.name[-44:]:44s} {o.status:6s} {o.error_arcsec:6.1f}\" {o.n_stars:4d} {o.fov_deg:8.4f}° "
              f"(ref {f.row['fov_x_deg']:.4f}) {cases} | {peers}")


def _peer_fovs(row: pd.Series) -> list[float]:
    """The two peers' own fields of view of a reference row (tetra3rs, cedar-solve; from its notes)."""
    import re
    return [float(v) for v in re.findall(r"FOV ([0-9.]+) deg", str(row.get("notes", "")))]


def _fov_report(frames) -> None:
    """The solved field of view under the definitions in use: opnav's reported one (the distortion-free camera
    closest to the fitted one at the matched stars), edge to edge (distortion fitted), central (pinhole at the
    principal point) and a distortion-free refit (``fit_distortion="none"``), the peers' own values
    (reference.csv notes) and tetra3rs on opnav's centroid list; frames beyond 0.5 % listed."""
    def pct(value, row):
        return 100.0 * (value / row["fov_x_deg"] - 1.0)
    solved = [f for f in frames if f.outcomes[("opnav", "exact")].status == "solved"]
    within = {"reported": 0, "edge": 0, "pinhole": 0}
    for f in solved:
        exact = f.outcomes[("opnav", "exact")]
        pin = f.outcomes.get(("opnav", "pinhole"), Outcome())
        within["reported"] += abs(pct(exact.fov_deg, f.row)) <= 0.5
        within["edge"] += abs(pct(exact.fov_edge_deg, f.row)) <= 0.5
        within["pinhole"] += pin.status == "solved" and abs(pct(pin.fov_deg, f.row)) <= 0.5
    print(f"  solved FOV within 0.5 % of the reference: reported (fov_x_deg) {within['reported']}/{len(solved)}; "
          f"edge to edge (fov_x_edge_deg) {within['edge']}/{len(solved)}, distortion-free refit "
          f"{within['pinhole']}/{len(solved)}")
    for f in solved:
        exact = f.outcomes[("opnav", "exact")]
        if abs(pct(exact.fov_deg, f.row)) <= 0.5:
            continue
        pin = f.outcomes.get(("opnav", "pinhole"), Outcome())
        peers = _peer_fovs(f.row)
        listed = f.outcomes.get(("tetra3rs", "list"), Outcome())
        cedar_list = f.outcomes.get(("cedar-solve", "list"), Outcome())
        print(f"    {f.name[-40:]}: reference {f.row['fov_x_deg']:.4f}°; opnav reported "
              f"{pct(exact.fov_deg, f.row):+.2f} %, edge {pct(exact.fov_edge_deg, f.row):+.2f} %, "
              f"central {pct(exact.fov_central_deg, f.row):+.2f} %, distortion-free fit "
              f"{pct(pin.fov_deg, f.row):+.2f} %; peers' own: "
              + ", ".join(f"{pct(v, f.row):+.2f} %" for v in peers)
              + f"; on opnav's centroid list: tetra3rs {pct(listed.fov_deg, f.row):+.2f} %"
              + (f", cedar-solve {pct(cedar_list.fov_deg, f.row):+.2f} %" if cedar_list.status == "solved" else ""))
