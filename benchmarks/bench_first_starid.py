"""The first star identification after a fresh installation, compilation included (issue 13: ≤ 60 s).

A new user clones the repository, installs it and runs ``opnav starid`` on a frame. What that first run pays
beyond a warm one: Python compiling opnav's modules to bytecode, numba compiling opnav's detection and
star-ID loops (``cache=True``: nothing is cached yet), the star catalog parsed (``resources/catalogs``) and the
pattern database of the camera's field of view built (``resources/starid``: lost in space, no prior).

Measured here: the committed tree (``git archive HEAD``) unpacked into a new directory, so that no
``__pycache__`` (bytecode, numba's ``.nbi``/``.nbc``) and no ``resources/`` exist; this environment's Python and
dependencies (what ``pip install -r environment.txt`` installs), with ``PYTHONPATH`` pointing at the copy's
``src/`` (the ``pip install -e .`` of the copy, without touching this environment) and ``NUMBA_CACHE_DIR``
unset. In the copy's directory, RUNS times ``opnav starid FRAME --camera camera.yaml`` (detection, then lost
in space), in a new process each time: the first run is the fresh installation's, the later ones are warm
(caches on disk). Printed for each: wall time and CPU time (``resource.getrusage`` of the child and the
processes it waited for: opnav.compile_ahead's second process included), the exit status, the solved
boresight, and opnav's WARNING lines (the compile messages). The peer, in the same run on a second fresh
copy: the same with ``OPNAV_COMPILE_AHEAD=0``, one process compiling detection and star ID in turn (what the
first run did before opnav.compile_ahead). The load average is printed: wall times on a shared machine
follow it.

    python benchmarks/bench_first_starid.py [--frame tests/data/realframes/creusot_16mm_north_centered.png]
        [--fov-x-deg 14.25] [--runs 2] [--keep] [--log] [--worktree] [--no-peer]

The default frame is a real 808 × 608 star-tracker frame shipped in tests/data/realframes (its field of view
from tests/data/realframes/README.md).
"""

import argparse
import io
import os
import resource
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FRAME = "tests/data/realframes/creusot_16mm_north_centered.png"


def fresh_copy(destination: Path, worktree: bool = False) -> None:
    """The committed tree of the repository (HEAD) unpacked into ``destination``: no caches, no resources/;
    ``worktree``: the files git tracks or would track as they are in the working tree (uncommitted edits
    included)."""
    if worktree:
        tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard"], check=True, capture_output=True,
                                 text=True).stdout.split("\0")
        for name in filter(None, tracked):
            if (ROOT / name).is_file():
                (destination / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(ROOT / name, destination / name, follow_symlinks=False)
    else:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "HEAD"], check=True,
                                 capture_output=True).stdout
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(destination, filter="data")
    leftovers = [p for p in destination.rglob("*") if p.suffix in (".nbi", ".nbc", ".pyc")]
    leftovers += list((destination / "resources").glob("*"))
    if leftovers:
        sys.exit(f"{destination}: the fresh copy already holds caches: {leftovers[:3]}")


def timed_run(command: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float, subprocess.CompletedProcess]:
    """Run ``command``; (wall s, CPU s of the child and its children, the completed process)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), result


def install(frame: Path, fov_x_deg: float, worktree: bool, compile_ahead: bool) -> tuple[Path, dict[str, str]]:
    """A fresh copy with a camera file for ``frame``, and the environment that runs it."""
    import cv2  # the frame's size for the camera file

    pixels = cv2.imread(str(frame), cv2.IMREAD_UNCHANGED)
    if pixels is None:
        sys.exit(f"{frame}: cannot read the frame")
    height, width = pixels.shape[:2]
    workdir = Path(tempfile.mkdtemp(prefix="opnav_fresh_"))
    fresh_copy(workdir, worktree)
    (workdir / "camera.yaml").write_text(f"width_px: {width}\nheight_px: {height}\nfov_x_deg: {fov_x_deg}\n")
    env = {key: value for key, value in os.environ.items()
           if key not in ("NUMBA_CACHE_DIR", "PYTHONPATH", "OPNAV_COMPILE_AHEAD")}
    env["PYTHONPATH"] = str(workdir / "src")
    if not compile_ahead:
        env["OPNAV_COMPILE_AHEAD"] = "0"
    check = subprocess.run([sys.executable, "-c", "import opnav; print(opnav.__file__)"], cwd=workdir, env=env,
                           capture_output=True, text=True, check=True).stdout.strip()
    if not check.startswith(str(workdir)):
        sys.exit(f"the fresh copy is not the opnav imported ({check})")
    return workdir, env


def load_average() -> str:
    """The 1, 5 and 15 minute load averages."""
    return " ".join(f"{value:.2f}" for value in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frame", default=DEFAULT_FRAME, help=f"frame, relative to the repository (default "
                                                                 f"{DEFAULT_FRAME})")
    parser.add_argument("--fov-x-deg", type=float, default=14.25, help="horizontal field of view, deg (default "
                                                                       "14.25: the default frame's)")
    parser.add_argument("--runs", type=int, default=2, help="runs in new processes: the first fresh, then warm")
    parser.add_argument("--keep", action="store_true", help="keep the fresh copies (their paths are printed)")
    parser.add_argument("--log", action="store_true", help="print every log line of the first run")
    parser.add_argument("--worktree", action="store_true",
                        help="copy the working tree's files (uncommitted edits included) instead of HEAD")
    parser.add_argument("--no-peer", action="store_true",
                        help="only the default installation, not also the one with OPNAV_COMPILE_AHEAD=0")
    args = parser.parse_args()
    frame = (ROOT / args.frame).resolve()
    command = [sys.executable, "-c", "from opnav.cli import main; main()", "starid", str(frame),
               "--camera", "camera.yaml", "-o", "stars.parquet", "--attitude", "attitude.parquet"]
    print(f"frame {args.frame} (FOV {args.fov_x_deg} deg); a fresh copy of "
          f"{'the working tree' if args.worktree else 'HEAD'} per installation; in it, PYTHONPATH=<copy>/src:")
    print("    opnav " + " ".join(command[3:]))
    kinds = [("default (star ID compiled in a second process)", True)]
    if not args.no_peer:
        kinds.append(("OPNAV_COMPILE_AHEAD=0 (one process compiles all)", False))
    copies = []
    try:
        for label, ahead in kinds:
            workdir, env = install(frame, args.fov_x_deg, args.worktree, ahead)
            copies.append(workdir)
            print(f"{label}: load average {load_average()}")
            for run in range(args.runs):
                wall, cpu, result = timed_run(command, workdir, env)
                solved = ""
                if result.returncode == 0:
                    import pandas as pd

                    row = pd.read_parquet(workdir / "attitude.parquet").iloc[0]
                    solved = f"; boresight RA {row['ra_deg']:.3f} Dec {row['dec_deg']:.3f} deg"
                print(f"  run {run + 1} ({'fresh installation' if run == 0 else 'warm: caches on disk'}): {wall:.1f} s "
                      f"wall, {cpu:.1f} s CPU, exit {result.returncode}{solved}")
                for line in result.stderr.splitlines():
                    if "WARNING" in line or "error" in line.lower() or (args.log and run == 0):
                        print(f"      {line.strip()[:160]}")
        print(f"load average at the end {load_average()}")
    finally:
        for workdir in copies:
            if args.keep:
                print(f"kept {workdir}")
            else:
                shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
