"""``opnav starid FRAME|detections.parquet --camera camera.yaml``: identify stars and solve the attitude.

Writes the ``stars`` and one-row ``attitude`` tables (opnav.tables), and with
``--wcs OUT.wcs`` the frame's TAN-SIP WCS (opnav.starid.wcs). The camera file
may state how well its field of view is known (``fov_tolerance_frac``) or give
only a range (``fov_search_deg``, then ``fov_x_deg`` may be left out;
opnav.starid.camera_spec); ``--fov-tolerance`` and ``--fov-range`` say the same
on the command line. Exit 3 (no solution) when no star pattern verifies; exit 2
for bad input (unreadable file, unknown catalog, a pattern database built for
another field of view).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from opnav.commands import output_file
from opnav.errors import InputError

log = logging.getLogger(__name__)

FRAME_SUFFIXES = {".fits", ".fit", ".fts", ".png", ".tif", ".tiff", ".jpg", ".jpeg"}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``starid`` subcommand."""
    parser = subparsers.add_parser("starid", help="identify stars (lost in space or from a prior) and solve the "
                                                  "attitude (docs/starid.md)")
    parser.add_argument("input", help="a frame (FITS/PNG/TIFF/JPEG, detected first with DetectionOptions.star_id()) "
                                      "or a detections Parquet table")
    parser.add_argument("--camera", required=True, help="camera YAML (docs/camera.md; fov_tolerance_frac, "
                                                         "fov_search_deg allowed, docs/starid.md)")
    parser.add_argument("--fov-tolerance", type=float, metavar="FRACTION",
                        help="relative error of the camera's field of view (default 0.01; 0.05 for 5 %%)")
    parser.add_argument("--fov-range", metavar="LO,HI", help="horizontal field of view unknown within LO-HI "
                                                             "degrees (the camera file's is ignored)")
    parser.add_argument("--catalog", default="hipparcos", help="hipparcos (default), gaia, or a table-catalog file")
    parser.add_argument("--mag-limit", type=float, help="faintest catalog magnitude used (default: from the field)")
    parser.add_argument("--prior", metavar="RA,DEC,ROLL", help="a-priori boresight RA, Dec and roll, degrees: "
                                                               "tracking mode")
    parser.add_argument("--prior-sigma", type=float, default=0.1, metavar="DEG",
                        help="1-sigma a-priori pointing error, degrees (default 0.1)")
    parser.add_argument("--prior-roll-sigma", type=float, metavar="DEG",
                        help="1-sigma a-priori roll error, degrees (default max(3 x prior sigma, 1))")
    parser.add_argument("--no-header-prior", action="store_true",
                        help="ignore a frame's celestial WCS (otherwise it is the prior, with --prior-sigma)")
    parser.add_argument("--epoch", metavar="UTC", help="image epoch, UTC ISO (default: the frame's DATE-OBS)")
    parser.add_argument("-o", "--output", required=True, type=output_file, help="stars Parquet table to write")
    parser.add_argument("--attitude", required=True, type=output_file, help="attitude Parquet table (one row) to write")
    parser.add_argument("--wcs", type=output_file, metavar="OUT.wcs",
                        help="also write the frame's TAN-SIP WCS (a header-only FITS file, as astrometry.net)")
    parser.set_defaults(handler=run)


def _parse_prior(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise InputError(f"--prior must be RA,DEC,ROLL in degrees, got {text!r}")
    return values  # type: ignore[return-value]


def _detections(path: Path, camera) -> tuple[object, str | None, object]:
    """The detections table of ``path``, the epoch its metadata or header gives (or None), and a frame's WCS;
    InputError when the frame (or the frame a table was detected on, as its metadata says) is not ``camera``'s
    size."""
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.suffix.lower() in {".parquet", ".pq"}:
        import pyarrow.parquet as pq

        from opnav.tables import read_table

        table = read_table(path, "detections")
        try:
            meta = pq.read_schema(path).metadata or {}
        except OSError:
            meta = {}
        epoch = meta.get(b"opnav.date_obs", b"").decode() or None
        width, height = meta.get(b"opnav.image_width_px"), meta.get(b"opnav.image_height_px")
        if width and height:
            camera.check_image_size(int(width), int(height), f"{path} (detected on {width.decode()}×"
                                    f"{height.decode()} px)")
        return table, epoch, None
    if path.suffix.lower() not in FRAME_SUFFIXES:
        raise InputError(f"{path}: neither a frame ({', '.join(sorted(FRAME_SUFFIXES))}) nor a .parquet table")
    try:
        from opnav.image import DetectionOptions, read_image
        from opnav.image.run import detect_image
    except ImportError:
        raise InputError(f"{path}: frames need opnav.image, which is not installed; give a detections table") from None
    from opnav.compile_ahead import compile_star_id_ahead

    image = read_image(path)
    height, width = image.shape
    camera.check_image_size(width, height, str(path))
    compile_star_id_ahead()  # a fresh installation: star ID's loops compile in a second process beside detection's
    result = detect_image(image, DetectionOptions.star_id())  # the brightest objects that can be stars (docs/image.md)
    return result.table, result.metadata.get("opnav.date_obs") or None, image.metadata.wcs


def run(args: argparse.Namespace) -> None:
    """Identify the stars, write both tables, print a one-line summary."""
    from opnav.commands.starid_db import parse_range
    from opnav.starid import attitude_table, identify_stars
    from opnav.starid.camera_spec import load_starid_camera
    from opnav.tables import write_table

    search = parse_range(args.fov_range, "--fov-range") if args.fov_range else None
    camera, camera_options = load_starid_camera(args.camera, search)
    if args.fov_tolerance is not None:
        if not 0.0 <= args.fov_tolerance < 1.0:
            raise InputError(f"--fov-tolerance must be a fraction in [0, 1), got {args.fov_tolerance}")
        camera_options["fov_tolerance_frac"] = args.fov_tolerance
    detections, epoch, wcs = _detections(Path(args.input), camera)
    options = {"catalog": args.catalog, "epoch_utc": args.epoch or epoch, "mag_limit": args.mag_limit,
               **camera_options}
    prior = _parse_prior(args.prior)
    if prior is not None:
        options.update(mode="tracking", prior_radec_roll_deg=prior)
    elif wcs is not None and not args.no_header_prior:
        from opnav.starid.prior import prior_from_wcs
        options.update(mode="tracking", prior_matrix=prior_from_wcs(wcs, camera, source=args.input))
        log.info("%s: prior attitude from the frame's WCS", args.input)
    if options.get("mode") == "tracking":
        options.update(prior_sigma_deg=args.prior_sigma, prior_roll_sigma_deg=args.prior_roll_sigma)
    if args.prior_sigma is not None and not args.prior_sigma > 0:
        raise InputError(f"--prior-sigma must be positive, got {args.prior_sigma}")
    stars, attitude = identify_stars(detections, camera, **options)
    if args.wcs and attitude.mirrored:
        raise InputError(f"{args.input}: the frame matches the sky only mirrored left-right; a WCS for the "
                         "mirrored frame is not written (flip the frame or the camera's x axis, then solve again)")
    write_table(stars, args.output, "stars", frame="ICRF")
    write_table(attitude_table(attitude), args.attitude, "attitude", frame="ICRF")
    solved = attitude.camera
    if args.wcs:
        from opnav.starid.wcs import write_wcs
        write_wcs(args.wcs, attitude.matrix, solved.camera, options["epoch_utc"])
    print(f"{args.output}: {len(stars)} stars; attitude RA {attitude.ra_deg:.6f} Dec {attitude.dec_deg:.6f} "
          f"roll {attitude.roll_deg:.4f} deg, sigma {attitude.sigma_arcsec:.2f} arcsec ({attitude.method}); "
          f"field of view {solved.fov_x_deg:.4f} ± {solved.fov_x_sigma_deg:.4f} deg, k1 {solved.k1:.4g}"
          + ("; the frame is MIRRORED left-right against the camera model" if attitude.mirrored else ""))
