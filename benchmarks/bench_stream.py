"""A stream of rendered cruise frames through the whole chain, beside sep's detection on the same frames.

Two measurements, both printed:

1. **The warm chain on one frame** (issue 13: ≤ 100 ms CPU per 1-Mpx cruise frame, ≤ 4× sep's detection):
   the first frame of the stream set is run REPEATS times through ``opnav.navigation.run_frame`` with the
   set's warm context (read, detect, star ID, target ID, fixes), interleaved with sep's detection on the
   same pixels (``sep.Background`` + ``sep.extract`` at 5σ + ``sep.winpos``, as
   benchmarks/bench_centroid_speed.py), CPU time (``time.process_time``) of each; medians and ratios.
2. **The stream through the workflow**: a synthetic set of FRAMES rendered frames (the simulator, the
   ``cruise_earth_moon`` geometry: a heliocentric cruise 0.54 au from the Earth, the Earth and the Moon
   against Hipparcos stars, light time and aberration on) is written into a copy of the project; the
   frames are rendered first by ``snakemake -j2`` (timed apart), then ``snakemake -j2`` runs detection to
   fixes from scratch (results/ empty). Printed: frames per second (wall) from detection to fixes, the CPU
   per frame of each stage (the status table the run writes), and every CPU second of the run
   (``resource.getrusage`` of the snakemake process and its children) that is not a frame's stage work, per
   frame and as a share of the total, split (from the ``job CPU`` line each job logs) into the Snakemake
   overhead — Snakemake's own process (parsing, the DAG, scheduling, its records of every output file) and
   each job's Python start and script preamble — and opnav's work outside the frames (imports, loading the
   warm context, gathering the set's tables); and sep's detection time on the same frames (each frame read,
   then sep timed alone) as the yardstick. A reused work directory (--reuse) first loses Snakemake's records
   of results/ files, so that the run is from scratch as in a fresh copy.

The frames of the stream: epochs spread evenly over the day of the three ``cruise_earth_moon`` images
(2027-10-15 12:00 to 10-16 12:00 UTC); the true state of each is the cubic Hermite interpolant of the
three given truth states and velocities (over 12 h steps its error is metres, and the frames are rendered
from it, so truth and pixels agree exactly); the boresight and roll are interpolated between the three
given pointings, the attitude prior is the pointing plus 7″/5″ and 0.4° of roll (star ID in tracking
mode), the a-priori position the truth plus (3000, −2000, 1500) km (σ 5000 km), the velocity the truth
plus (3, −2, 4) m/s; every other block (camera 1024 × 1024 px over 2°, detection, target ID, fixes,
phase correction, scene) is the base set's.

    python benchmarks/bench_stream.py [--frames 1000] [--chunk-size 500] [--repeats 30] [--workdir DIR [--keep]
                                      [--reuse]]

The load average (``os.getloadavg``) is printed before and after each part: the machine is shared, and
the frames-per-second figure is wall time.

Needs sep (benchmarks/requirements.txt). The work directory (default: a temporary one, removed at the end
unless --keep) receives a copy of Snakefile, workflow/, config/, catalogs/, profiles/ and links to the
repository's resources/catalogs and resources/starid caches (parsed catalogs, pattern databases).
"""

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BASE_SET = "cruise_earth_moon"
STREAM_SET = "bench_stream_cruise"
CACHES = ("resources/catalogs", "resources/starid")
CHAIN_STAGES = ("read", "detect", "starid", "targets", "fixes", "write")


# ----------------------------------------------------------------------------------------- the stream set
def _hermite(t, t0, t1, p0, p1, v0, v1):
    """Cubic Hermite interpolation of position (km) and velocity (km/s) between two states at t0 < t1 (s)."""
    h = t1 - t0
    s = (t - t0) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    position = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    return position, (d00 * p0 + d01 * p1) / h + d10 * v0 + d11 * v1


def stream_spec(base: dict, frames: int) -> dict:
    """The stream image set (module docstring) from the base set's file content."""
    from astropy.time import Time, TimeDelta

    images = base["images"]
    epochs = Time([image["epoch_utc"] for image in images], scale="utc")
    seconds = (epochs - epochs[0]).to_value("s")
    states = [(np.array(i["truth"]["position_km"]), np.array(i["truth"]["velocity_km_s"])) for i in images]
    pointing = np.array([[i["scene"]["attitude"][k] for k in ("ra_deg", "dec_deg", "roll_deg")] for i in images])
    out = []
    for k, t in enumerate(np.linspace(0.0, seconds[-1], frames, endpoint=False)):
        j = min(int(np.searchsorted(seconds, t, side="right")) - 1, len(images) - 2)
        position, velocity = _hermite(t, seconds[j], seconds[j + 1], states[j][0], states[j + 1][0],
                                      states[j][1], states[j + 1][1])
        ra, dec, roll = (np.interp(t, seconds, pointing[:, axis]) for axis in range(3))
        epoch = epochs[0] + TimeDelta(t, format="sec")
        epoch.precision = 3
        truth = {"frame": "ICRF", "origin": "ssb", "position_km": [round(float(x), 3) for x in position],
                 "velocity_km_s": [round(float(x), 6) for x in velocity]}
        prior = {"frame": "ICRF", "origin": "ssb",
                 "position_km": [round(float(x), 3) for x in position + [3000.0, -2000.0, 1500.0]],
                 "velocity_km_s": [round(float(x), 6) for x in velocity + [0.003, -0.002, 0.004]],
                 "sigma_km": 5000.0}
        out.append({"id": f"f{k:04d}", "epoch_utc": epoch.isot,
                    "scene": {"attitude": {"ra_deg": round(float(ra), 6), "dec_deg": round(float(dec), 6),
                                           "roll_deg": round(float(roll), 4)}},
                    "attitude_prior": {"ra_deg": round(float(ra) + 7.0 / 3600.0, 6),
                                       "dec_deg": round(float(dec) - 5.0 / 3600.0, 6),
                                       "roll_deg": round(float(roll) + 0.4, 4), "sigma_deg": 0.01,
                                       "roll_sigma_deg": 1.0},
                    "truth": truth, "prior": prior})
    spec = {key: value for key, value in base.items() if key != "images"}
    spec.update(name=STREAM_SET, images=out,
                description=f"{frames} rendered frames of the {BASE_SET} geometry (benchmarks/bench_stream.py)")
    return spec


def make_project(workdir: Path, frames: int, chunk_size: int, reuse: bool = False) -> Path:
    """A copy of the project whose config runs only the stream set, with the repository's caches linked.

    ``reuse``: ``workdir`` holds such a copy from an earlier run (--keep): its workflow (Snakefile,
    workflow/, profiles/) is replaced by the repository's, the stream set rewritten only if it changed
    (so that its rendered frames stay up to date), and resources/ kept.
    """
    sys.path.insert(0, str(ROOT / "tests"))
    from test_workflow import PROJECT_PARTS, copy_project  # the copy the workflow tests make

    set_file = workdir / "config/imagesets" / f"{STREAM_SET}.yaml"
    if reuse and set_file.exists():
        kept = set_file.read_bytes(), set_file.stat().st_mtime_ns
        for part in PROJECT_PARTS:
            target = workdir / part
            shutil.rmtree(target) if target.is_dir() else target.unlink(missing_ok=True)
        copy_project(ROOT, workdir)
        set_file.write_bytes(kept[0])
        os.utime(set_file, ns=(kept[1], kept[1]))  # older than its frames, as it was
    else:
        copy_project(ROOT, workdir)
    for cache in CACHES:
        if (ROOT / cache).is_dir() and not (workdir / cache).exists():
            (workdir / cache).parent.mkdir(parents=True, exist_ok=True)
            (workdir / cache).symlink_to(ROOT / cache)
    base = yaml.safe_load((ROOT / "config/imagesets" / f"{BASE_SET}.yaml").read_text())
    text = yaml.safe_dump(stream_spec(base, frames), sort_keys=False, width=200)
    if not set_file.exists() or set_file.read_text() != text:
        set_file.write_text(text)
    config = yaml.safe_load((workdir / "config/config.yaml").read_text())
    config.update(imagesets=[STREAM_SET], chunk_size=chunk_size)
    (workdir / "config/config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    return workdir


def snakemake(workdir: Path, *targets: str) -> tuple[float, float]:
    """Run ``snakemake -j2`` on the copy; (wall s, CPU s of snakemake and all its children)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "snakemake", "-j2", "--directory", str(workdir),
                             "--snakefile", str(workdir / "Snakefile"), *targets],
                            capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        sys.exit(f"snakemake failed ({result.returncode}):\n{result.stderr[-4000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def job_cpu(log_path: Path) -> tuple[float, float, float]:
    """(process CPU, frames' stage CPU, Python and Snakemake's script preamble CPU), s, of one chunk or gathering
    job, from the line opnav.navigation.log_job_cpu wrote."""
    import re

    match = re.search(r"job CPU ([0-9.]+) s: frames ([0-9.]+) s, start-up [0-9.]+ s \(Python and Snakemake's "
                      r"script preamble ([0-9.]+) s", log_path.read_text())
    if match is None:
        sys.exit(f"{log_path}: no 'job CPU' line")
    return float(match.group(1)), float(match.group(2)), float(match.group(3))


# ------------------------------------------------------------------------------------------------- sep
def sep_detect(pixels: np.ndarray, psf_sigma_px: float) -> int:
    """sep's detection and centroiding of a frame (the yardstick of benchmarks/bench_centroid_speed.py)."""
    import sep

    background = sep.Background(pixels)
    data = pixels - background
    objects = sep.extract(data, 5.0, err=background.globalrms)
    sep.winpos(data, objects["x"], objects["y"], np.full(len(objects), psf_sigma_px))
    return len(objects)


def native_float32(path: Path) -> np.ndarray:
    """The frame's pixels as native-endian float32 (what sep takes)."""
    from opnav.image import read_image

    return np.ascontiguousarray(read_image(path).pixels, dtype=np.float32)


# ---------------------------------------------------------------------------------------------- part 1
def warm_chain(workdir: Path, repeats: int) -> None:
    """The chain on the stream's first frame, interleaved with sep on the same pixels (CPU ms, medians); then
    also writing the frame's tables and WCS as a chunk job does (into a scratch directory)."""
    from opnav.imageset import load_imageset
    from opnav.navigation import ChainContext, frame_outputs, run_frame
    from opnav.navigation.chunk import TABLE_KINDS, write_frame_tables

    os.chdir(workdir)
    imageset = load_imageset(workdir / "config/imagesets" / f"{STREAM_SET}.yaml")
    context = ChainContext.for_imageset(imageset)
    image_id = imageset.images[0].id
    frame = workdir / "resources" / STREAM_SET / "images" / f"{image_id}.fits"
    pixels = native_float32(frame)
    psf = float(imageset.spec["detection"].get("psf_sigma_px", 1.0))
    scratch = Path(tempfile.mkdtemp(prefix="bench_stream_tables_"))
    outputs = frame_outputs([image_id], wcs=[scratch / "frame.wcs"],
                            **{kind: [scratch / f"{kind}.parquet"] for kind in TABLE_KINDS})[image_id]
    print(f"\n   load average before part 1: {load_average()}")
    for _ in range(3):  # warm-up: first calls load the catalog, compile, fill caches
        run_frame(context, frame, image_id)
        sep_detect(pixels, psf)
    stages: dict[str, list[float]] = {stage: [] for stage in CHAIN_STAGES[:-1]}
    sep_ms, totals, writes = [], [], []
    for _ in range(repeats):
        start = time.process_time()
        sep_detect(pixels, psf)
        sep_ms.append(1e3 * (time.process_time() - start))
        result = run_frame(context, frame, image_id)
        start = time.process_time()
        write_frame_tables(result, outputs, context.camera)
        writes.append(1e3 * (time.process_time() - start))
        for stage in stages:
            stages[stage].append(1e3 * result.cpu_s.get(stage, 0.0))
        totals.append(1e3 * sum(result.cpu_s.values()))
    shutil.rmtree(scratch, ignore_errors=True)
    assert result.status == "ok", result.reason
    sep_median = statistics.median(sep_ms)
    print(f"\n1. Warm chain on one 1024 x 1024 cruise frame ({image_id}: {len(result.detections)} detections, "
          f"{len(result.stars)} stars, {result.matched_targets} targets, {len(result.fixes)} fixes), "
          f"CPU ms, median of {repeats} interleaved runs")
    print("   " + "  ".join(f"{stage} {statistics.median(values):.1f}" for stage, values in stages.items()))
    total = statistics.median(totals)
    without_read = statistics.median([t - r for t, r in zip(totals, stages["read"])])
    detect = statistics.median(stages["detect"])
    print(f"   opnav all stages {total:.1f} ms (without reading the file {without_read:.1f} ms); "
          f"sep detection {sep_median:.1f} ms")
    print(f"   ratios to sep: all stages {total / sep_median:.2f}x, without reading {without_read / sep_median:.2f}x, "
          f"detection {detect / sep_median:.2f}x")
    with_write = statistics.median([t + w for t, w in zip(totals, writes)])
    print(f"   writing the frame's five tables and its WCS {statistics.median(writes):.1f} ms; all stages and writing "
          f"{with_write:.1f} ms = {with_write / sep_median:.2f}x sep")
    print(f"   load average after part 1: {load_average()}")


# ---------------------------------------------------------------------------------------------- part 2
def forget_results(workdir: Path) -> None:
    """Remove Snakemake's records of results/ files (``.snakemake/metadata``, one file per output named by its
    path in URL-safe base64) left by an earlier run in a reused work directory: from scratch means none."""
    import base64

    metadata = workdir / ".snakemake" / "metadata"
    for record in metadata.glob("*") if metadata.is_dir() else []:
        if not record.is_file():  # a path too long for one file name is split into directories: left alone
            continue
        try:
            path = base64.urlsafe_b64decode(record.name + "=" * (-len(record.name) % 4)).decode()
        except ValueError:
            continue
        if path.startswith("results/"):
            record.unlink()


def load_average() -> str:
    """The 1, 5 and 15 minute load averages."""
    return " ".join(f"{value:.2f}" for value in os.getloadavg())


def stream(workdir: Path, frames: int, reused: bool = False) -> None:
    """Render, then detection to fixes by snakemake -j2 from scratch; the figures (module docstring)."""
    from opnav.tables import read_table

    images = [f"resources/{STREAM_SET}/images/f{k:04d}.fits" for k in range(frames)]
    render_wall, render_cpu = snakemake(workdir, *images)
    print(f"\n2. Stream of {frames} rendered frames ({BASE_SET} geometry), snakemake -j2")
    print(f"   rendering{' (reused frames: the up-to-date check)' if reused else ''}: {render_wall:.1f} s wall, "
          f"{render_cpu:.1f} s CPU ({1e3 * render_cpu / frames:.0f} ms per frame)")
    shutil.rmtree(workdir / "results", ignore_errors=True)
    forget_results(workdir)
    print(f"   load average before detection to fixes: {load_average()}")
    wall, cpu = snakemake(workdir, f"results/{STREAM_SET}/fixes.parquet", f"results/{STREAM_SET}/status.parquet")
    print(f"   load average after: {load_average()}")
    status = read_table(workdir / "results" / STREAM_SET / "status.parquet", "status")
    stage_cpu = {stage: status[f"{stage}_cpu_s"].to_numpy() for stage in CHAIN_STAGES}
    work = float(sum(values.sum() for values in stage_cpu.values()))
    ok = int((status["status"] == "ok").sum())
    print(f"   detection to fixes: {wall:.1f} s wall = {frames / wall:.2f} frames per second; "
          f"{ok} of {frames} frames with fixes")
    print("   CPU per frame, ms (mean / median): " + ", ".join(
        f"{stage} {1e3 * values.mean():.1f} / {1e3 * np.median(values):.1f}" for stage, values in stage_cpu.items()))
    jobs = [job_cpu(path) for path in sorted((workdir / "logs" / STREAM_SET / "navigate").glob("c*.log"))]
    gather = job_cpu(workdir / "logs" / STREAM_SET / "gather.log")
    preamble = sum(before for _, _, before in jobs) + gather[2]
    opnav_startup = sum(total - in_frames - before for total, in_frames, before in jobs)
    opnav_gather = gather[0] - gather[2]
    snakemake_main = cpu - sum(total for total, _, _ in jobs) - gather[0]  # the scheduler (Snakemake's process)
    overhead = cpu - work
    print(f"   CPU of the whole run {cpu:.1f} s: frame stages {work:.1f} s, everything else {overhead:.1f} s = "
          f"{1e3 * overhead / frames:.1f} ms per frame = {100 * overhead / cpu:.1f} % of the total:")
    print(f"     Snakemake: its own process {snakemake_main:.1f} s, the {len(jobs) + 1} jobs' Python start and "
          f"script preamble {preamble:.1f} s; together {snakemake_main + preamble:.1f} s = "
          f"{1e3 * (snakemake_main + preamble) / frames:.1f} ms per frame = "
          f"{100 * (snakemake_main + preamble) / cpu:.1f} % of the total")
    print(f"     opnav outside the frames: the chunk jobs' start-up (imports, the warm context) {opnav_startup:.1f} s, "
          f"the gathering job {opnav_gather:.1f} s; together {opnav_startup + opnav_gather:.1f} s = "
          f"{100 * (opnav_startup + opnav_gather) / cpu:.1f} %")
    print(f"   CPU-bound rate on 2 cores: {2 * frames / cpu:.2f} frames per second")
    base = yaml.safe_load((workdir / "config/imagesets" / f"{STREAM_SET}.yaml").read_text())
    psf = float(base["detection"].get("psf_sigma_px", 1.0))
    sep_ms = []
    for path in images:
        pixels = native_float32(workdir / path)
        start = time.process_time()
        sep_detect(pixels, psf)
        sep_ms.append(1e3 * (time.process_time() - start))
    detect = 1e3 * stage_cpu["detect"]
    print(f"   sep on the same {frames} frames: {np.mean(sep_ms):.1f} ms mean / {np.median(sep_ms):.1f} ms median "
          f"per frame; opnav detection / sep {np.mean(detect) / np.mean(sep_ms):.2f}x (means), whole chain "
          f"(all stages but writing) / sep {1e3 * sum(stage_cpu[s].mean() for s in CHAIN_STAGES[:-1]) / np.mean(sep_ms):.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=1000, help="frames of the stream set (default 1000)")
    parser.add_argument("--chunk-size", type=int, default=500, help="frames per workflow job (default 500)")
    parser.add_argument("--repeats", type=int, default=30, help="interleaved runs of part 1 (default 30)")
    parser.add_argument("--workdir", type=Path, help="work directory (default: a temporary one)")
    parser.add_argument("--keep", action="store_true", help="keep the work directory")
    parser.add_argument("--warm-only", action="store_true",
                        help="only part 1, in a work directory a previous run kept (--workdir DIR)")
    parser.add_argument("--reuse", action="store_true",
                        help="reuse the frames a previous run rendered in --workdir DIR (kept with --keep): the "
                             "workflow is copied afresh, the frames stay (their rendering is then up to date)")
    args = parser.parse_args()
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="bench_stream_"))
    workdir.mkdir(parents=True, exist_ok=True)
    try:
        if not args.warm_only:
            make_project(workdir, args.frames, args.chunk_size, reuse=args.reuse)
            print(f"work directory {workdir}; {args.frames} frames, chunk size {args.chunk_size}")
            stream(workdir, args.frames, reused=args.reuse)
        warm_chain(workdir, args.repeats)
    finally:
        if not args.keep and args.workdir is None:
            shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
