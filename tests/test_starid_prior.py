"""A-priori attitudes from quaternions: conventions explicit, alignment the right way round, LORRI SPCQ*.

The attitude truth is always :func:`opnav.attitude.attitude_from_radec_roll` (the camera's boresight,
image-left and image-up axes), never a quaternion routine checked against itself, and every rotation used
has all four quaternion components well away from 0 so that a wrong order or direction cannot pass.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from astropy.io import fits
from scipy.spatial.transform import Rotation

from opnav.attitude import attitude_from_radec_roll, matrix_to_quaternion, radec_roll_from_attitude
from opnav.camera import PinholeCamera
from opnav.catalog import load_catalog
from opnav.errors import InputError, NoSolutionError
from opnav.fetch import lorri
from opnav.imageset import load_imageset
from opnav.starid import identify_stars
from opnav.starid.job import starid_options
from opnav.starid.prior import prior_difference_arcsec, prior_from_quaternion
from starid_sim import centroid_list

REPO_ROOT = Path(__file__).resolve().parent.parent
ARCSEC = np.radians(1.0 / 3600.0)
TRUTH = attitude_from_radec_roll(237.575, -33.776, 275.24)  # the pointing of a real LORRI header
NH_LORRI = np.array(lorri.NH_LORRI_TO_CAMERA)
LORRI = PinholeCamera.from_fov(256, 256, 0.29)
EPOCH = "2015-01-25T02:05:59.714"


def angle_arcsec(a, b) -> float:
    return float(Rotation.from_matrix(np.asarray(a) @ np.asarray(b).T).magnitude() / ARCSEC)


def spellings(matrix: np.ndarray) -> dict[tuple[str, str], np.ndarray]:
    """The quaternion of ``matrix`` (ICRF → frame) in each (order, direction) convention."""
    w, x, y, z = matrix_to_quaternion(matrix)
    return {("scalar_first", "icrf_to_instrument"): np.array([w, x, y, z]),
            ("scalar_last", "icrf_to_instrument"): np.array([x, y, z, w]),
            ("scalar_first", "instrument_to_icrf"): np.array([w, -x, -y, -z]),
            ("scalar_last", "instrument_to_icrf"): np.array([-x, -y, -z, w])}


def test_the_truth_rotation_separates_every_convention():
    q = matrix_to_quaternion(TRUTH)
    assert np.all(np.abs(q) > 0.15), q  # no zero component: order and conjugation both change the rotation


def test_hand_made_quaternion_means_icrf_to_camera():
    """Boresight at RA 90°, Dec 0, north up: u = +Y, v = −X, w = +Z of ICRF, a −90° turn about Z.

    In the SPICE / scipy sense that rotation's quaternion is (cos 45°, 0, 0, −sin 45°); read as
    icrf_to_instrument it must give this camera, read the other way the opposite turn.
    """
    expected = attitude_from_radec_roll(90.0, 0.0, 0.0)
    assert expected == pytest.approx(np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]), abs=1e-12)
    q = [np.sqrt(0.5), 0.0, 0.0, -np.sqrt(0.5)]
    assert prior_from_quaternion(q, "scalar_first", "icrf_to_instrument") == pytest.approx(expected, abs=1e-12)
    assert prior_from_quaternion(q, "scalar_first", "instrument_to_icrf") == pytest.approx(expected.T, abs=1e-12)


@pytest.mark.parametrize("convention", list(spellings(TRUTH)))
def test_round_trip_in_each_convention_and_only_in_it(convention):
    forms = spellings(TRUTH)
    order, direction = convention
    assert angle_arcsec(prior_from_quaternion(forms[convention], order, direction), TRUTH) < 1e-6
    ra, dec, roll = radec_roll_from_attitude(prior_from_quaternion(forms[convention], order, direction))
    assert (ra, dec, roll) == pytest.approx((237.575, -33.776, 275.24), abs=1e-9)
    for other_order in ("scalar_first", "scalar_last"):
        for other_direction in ("icrf_to_instrument", "instrument_to_icrf"):
            if (other_order, other_direction) != convention:  # the same numbers read another way: far off
                wrong = prior_from_quaternion(forms[convention], other_order, other_direction)
                assert angle_arcsec(wrong, TRUTH) > 3600.0 * 10


def test_alignment_is_applied_instrument_to_camera():
    """The instrument frame's −Z is the camera boresight (row 0 of M); Mᵀ (the transpose) is caught."""
    icrf_to_instrument = NH_LORRI.T @ TRUTH
    q = matrix_to_quaternion(icrf_to_instrument)
    prior = prior_from_quaternion(q, "scalar_first", "icrf_to_instrument", NH_LORRI.tolist())
    assert angle_arcsec(prior, TRUTH) < 1e-6
    minus_z_instrument_in_icrf = icrf_to_instrument.T @ np.array([0.0, 0.0, -1.0])
    assert prior @ minus_z_instrument_in_icrf == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)
    transposed = prior_from_quaternion(q, "scalar_first", "icrf_to_instrument", NH_LORRI.T)
    assert angle_arcsec(transposed, TRUTH) > 3600.0 * 10
    # a general (non-axis) alignment, nearly orthonormal as read from a file, is snapped to a rotation
    general = Rotation.from_euler("zyx", [20.0, -35.0, 110.0], degrees=True).as_matrix()
    prior = prior_from_quaternion(matrix_to_quaternion(general.T @ TRUTH), "scalar_first", "icrf_to_instrument",
                                  np.round(general, 8))
    assert angle_arcsec(prior, TRUTH) < 0.01 and np.linalg.det(prior) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("quaternion,order,direction,message", [
    ([np.nan, 0, 0, 1], "scalar_first", "icrf_to_instrument", "non-finite"),
    ([np.inf, 0, 0, 1], "scalar_first", "icrf_to_instrument", "non-finite"),
    ([1.002, 0, 0, 0], "scalar_first", "icrf_to_instrument", "norm 1.002"),
    ([0.0, 0.0, 0.0, 0.0], "scalar_last", "icrf_to_instrument", "norm 0"),
    ([1.0, 0.0, 0.0], "scalar_first", "icrf_to_instrument", "4 numbers"),
    (["a", 0, 0, 1], "scalar_first", "icrf_to_instrument", "4 numbers"),
    ([1.0, 0, 0, 0], "wxyz", "icrf_to_instrument", "order"),
    ([1.0, 0, 0, 0], "scalar_first", "j2000_to_lorri", "direction"),
])
def test_bad_quaternions_are_refused_with_the_source(quaternion, order, direction, message):
    with pytest.raises(InputError, match=message) as info:
        prior_from_quaternion(quaternion, order, direction, source="frame.fits: SPCQA-SPCQZ")
    assert "frame.fits" in str(info.value)


def test_nearly_unit_quaternion_is_accepted_and_normalised():
    q = 1.0009 * matrix_to_quaternion(TRUTH)
    assert angle_arcsec(prior_from_quaternion(q, "scalar_first", "icrf_to_instrument"), TRUTH) < 1e-6


@pytest.mark.parametrize("alignment,message", [
    (1.01 * np.eye(3), "not orthonormal"),
    (np.diag([1.0, 1.0, -1.0]), "determinant -1"),
    ([[0, 0, 1], [1, 0, 0], [0, 1, 0], [0, 0, 0]], "3x3"),
    ([[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]], "non-finite"),
    ([[0, 0, 1], [1, 0, "x"], [0, 1, 0]], "3x3"),
])
def test_bad_alignments_are_refused(alignment, message):
    with pytest.raises(InputError, match=message) as info:
        prior_from_quaternion([1.0, 0, 0, 0], "scalar_first", "icrf_to_instrument", alignment, source="set.yaml")
    assert "set.yaml" in str(info.value)


# ----------------------------------------------------------------- image sets
def _lorri_set(repo_root, tmp_path, prior, where="image"):
    """paper_lorri_synth with ``prior`` as test2's attitude_prior (or the set's starid.prior), via the schema."""
    spec = yaml.safe_load((repo_root / "config/imagesets/paper_lorri_synth.yaml").read_text())
    for image in spec["images"]:
        image.pop("attitude_prior", None)
    if where == "image":
        next(i for i in spec["images"] if i["id"] == "test2")["attitude_prior"] = prior
    else:
        spec["starid"] = {"prior": prior}
    path = tmp_path / "paper_lorri_synth.yaml"
    path.write_text(yaml.safe_dump(spec))
    return load_imageset(path, root=repo_root), path


def _quaternion_block(matrix: np.ndarray) -> dict:
    """An SPCQ*-like prior block: NH_LORRI frame, instrument_to_icrf, scalar last (to exercise the order)."""
    w, x, y, z = matrix_to_quaternion(NH_LORRI.T @ matrix)
    return {"quaternion": [float(-x), float(-y), float(-z), float(w)], "quaternion_order": "scalar_last",
            "quaternion_direction": "instrument_to_icrf", "instrument_to_camera": NH_LORRI.tolist(),
            "sigma_deg": 0.02, "roll_sigma_deg": 1.5}


@pytest.mark.parametrize("where", ["image", "set"])
def test_quaternion_prior_reaches_identify_stars_options(repo_root, tmp_path, where):
    truth = attitude_from_radec_roll(270.706, -14.577, 0.0)
    imageset, _ = _lorri_set(repo_root, tmp_path, _quaternion_block(truth), where)
    options = starid_options(imageset, "test2")
    assert angle_arcsec(options["prior_matrix"], truth) < 1e-6
    assert options["prior_sigma_deg"] == 0.02 and options["prior_roll_sigma_deg"] == 1.5
    assert "prior_radec_roll_deg" not in options


@pytest.mark.parametrize("edit,message,schema_refuses", [
    (lambda b: b.update(ra_deg=270.7, dec_deg=-14.5, roll_deg=0.0), "not both", True),
    (lambda b: b.update(ra_deg=270.7), "not both", True),
    (lambda b: b.pop("quaternion_order"), "quaternion_order", True),
    (lambda b: b.pop("quaternion_direction"), "quaternion_direction", True),
    (lambda b: b.pop("quaternion"), "quaternion", True),
    (lambda b: b.update(quaternion_order="wxyz"), "order", True),
    (lambda b: b.update(quaternion=[1.0, 0.5, 0.0, 0.0]), "norm", False),
    (lambda b: b.update(quaternion=[1.0, 0.0, 0.0]), "4 numbers", True),
    (lambda b: b.update(instrument_to_camera=[[1, 0, 0], [0, 1, 0], [0, 0, -1]]), "determinant", False),
    (lambda b: b.update(instrument_to_camera=[[1, 0, 0], [0, 1, 0], [0, 0, 2]]), "orthonormal", False),
    (lambda b: b.update(sigma_deg=-1.0), "sigma_deg", True),
    (lambda b: b.update(spin_axis=[0, 0, 1]), "unknown", True),
])
def test_bad_prior_blocks_name_the_file_and_image(repo_root, tmp_path, edit, message, schema_refuses):
    """job.py's own checks (priors added without the schema, as header priors are) and the schema's."""
    block = _quaternion_block(attitude_from_radec_roll(270.706, -14.577, 0.0))
    edit(block)
    imageset, path = _lorri_set(repo_root, tmp_path, {"ra_deg": 270.7, "dec_deg": -14.5, "roll_deg": 0.0})
    with pytest.raises(InputError, match=message) as info:
        starid_options(imageset.with_image_fields("test2", attitude_prior=block), "test2")
    assert str(path) in str(info.value) and "image test2" in str(info.value)
    if schema_refuses:  # the schema refuses the same file when it is loaded
        with pytest.raises(InputError, match="attitude_prior") as info:
            _lorri_set(repo_root, tmp_path, block)
        assert str(path) in str(info.value)
    else:  # what the schema cannot check, job.py does on the loaded file
        with pytest.raises(InputError, match=message):
            starid_options(_lorri_set(repo_root, tmp_path, block)[0], "test2")


def test_radec_prior_still_works_and_needs_all_three(repo_root, tmp_path):
    imageset, path = _lorri_set(repo_root, tmp_path, {"ra_deg": 270.7, "dec_deg": -14.5, "roll_deg": 3.0})
    assert starid_options(imageset, "test2")["prior_radec_roll_deg"] == (270.7, -14.5, 3.0)
    with pytest.raises(InputError, match="missing"):
        starid_options(imageset.with_image_fields("test2", attitude_prior={"ra_deg": 1.0, "dec_deg": 2.0}), "test2")
    with pytest.raises(InputError, match="needs ra_deg"):
        starid_options(imageset.with_image_fields("test2", attitude_prior={"sigma_deg": 0.1}), "test2")


# ------------------------------------------------------------------- tracking
def _perturbed(matrix: np.ndarray, pointing_deg: float, roll_deg: float, rng: np.random.Generator) -> np.ndarray:
    angle = rng.uniform(0, 2 * np.pi)
    cross = np.radians(pointing_deg) * np.array([0.0, np.cos(angle), np.sin(angle)])
    delta = Rotation.from_rotvec(np.radians(roll_deg) * np.array([1.0, 0.0, 0.0])) * Rotation.from_rotvec(cross)
    return delta.as_matrix() @ matrix


@pytest.fixture(scope="module")
def table5(tmp_path_factory):
    return load_catalog(REPO_ROOT / "catalogs/paper_lorri/table5_stars.csv", cache_dir=tmp_path_factory.mktemp("cat"))


@pytest.mark.parametrize("seed", range(3))
def test_tracking_from_a_perturbed_quaternion_prior(repo_root, tmp_path, table5, seed):
    """LORRI Table 5 frame; the prior is an SPCQ*-style quaternion 60″ and ~1° of roll off the truth."""
    rng = np.random.default_rng(seed)
    truth = attitude_from_radec_roll(270.705 + rng.uniform(-0.002, 0.002), -14.578, rng.uniform(-2, 2))
    detections, index = centroid_list(table5, LORRI, truth, EPOCH, rng, noise_px=0.1, n_false=2)
    assert (index >= 0).sum() == 3
    prior = _perturbed(truth, 60.0 / 3600.0, 1.0 if seed % 2 else -1.0, rng)
    imageset, _ = _lorri_set(repo_root, tmp_path, _quaternion_block(prior))
    options = starid_options(imageset, "test2")
    assert angle_arcsec(options["prior_matrix"], prior) < 1e-6
    options.update(catalog_dir=tmp_path, prior_sigma_deg=60.0 / 3600.0)
    stars, attitude = identify_stars(detections, LORRI, **options)
    assert sorted(stars["star_id"]) == sorted(table5.star_id)
    assert sorted(stars["det_id"]) == sorted(np.flatnonzero(index >= 0))
    error = Rotation.from_matrix(attitude.matrix @ truth.T).as_rotvec()
    assert np.hypot(error[1], error[2]) / ARCSEC < 1.0


def test_a_prior_read_in_the_wrong_direction_gives_no_solution(repo_root, tmp_path, table5):
    rng = np.random.default_rng(11)
    truth = attitude_from_radec_roll(270.705, -14.578, 0.0)
    detections, _ = centroid_list(table5, LORRI, truth, EPOCH, rng, noise_px=0.1)
    block = _quaternion_block(truth)
    block["quaternion_direction"] = "icrf_to_instrument"
    imageset, _ = _lorri_set(repo_root, tmp_path, block)
    with pytest.raises(NoSolutionError):
        identify_stars(detections, LORRI, catalog_dir=tmp_path, **starid_options(imageset, "test2"))


# ---------------------------------------------------------------------- LORRI
def _card(key: str, value, comment: str) -> str:
    """One 80-character FITS card as the NH pipeline writes it (numbers right-aligned to column 30)."""
    if isinstance(value, str):
        text = f"{chr(39) + value.ljust(8) + chr(39):<20}"
    elif isinstance(value, bool):
        text = f"{'T' if value else 'F':>20}"
    else:
        text = f"{value!r:>20}"
    return f"{key:<8}= {text} / {comment}"[:80].ljust(80)


def synthetic_lorri_header(camera_attitude: np.ndarray, size: int = 256, crpix_offset_px: float = 0.0) -> str:
    """A Level-2-like LORRI primary header (real keywords, 80-character cards) whose WCS and SPCQ*
    quaternion describe ``camera_attitude`` (ICRF → uvw of the opnav orientation).

    The WCS is in the stored FITS orientation (first row at the bottom, LINE_DISPLAY_DIRECTION UP): a
    step +x along pixel axis 1 moves the sky by −1 px along v (v points left), +1 along pixel axis 2
    moves it by +1 px along w (stored rows run upwards). SPCQ* is the quaternion of NH_LORRI → J2000,
    with the NH_LORRI axes written here from what the real header shows, not from opnav's constant:
    +X along increasing FITS column (image right), +Y along increasing FITS row (image up when
    displayed with the first row at the bottom), +Z = X × Y pointing back out of the boresight.
    """
    scale_deg = 0.29 / size
    ra, dec, _ = radec_roll_from_attitude(camera_attitude)
    a, d = np.radians([ra, dec])
    east = np.array([-np.sin(a), np.cos(a), 0.0])
    north = np.array([-np.sin(d) * np.cos(a), -np.sin(d) * np.sin(a), np.cos(d)])
    v, w = camera_attitude[1], camera_attitude[2]
    cd = scale_deg * np.array([[-(v @ east), w @ east], [-(v @ north), w @ north]])
    u = camera_attitude[0]
    lorri_axes_in_icrf = np.vstack([-v, w, np.cross(-v, w)])  # rows X, Y, Z: ICRF → NH_LORRI
    assert lorri_axes_in_icrf[2] @ u == pytest.approx(-1.0)
    q = matrix_to_quaternion(lorri_axes_in_icrf.T)  # NH_LORRI → J2000
    cards = [
        _card("SIMPLE", True, "Written by a test"),
        _card("BITPIX", -32, "IEEE single precision floating point"),
        _card("NAXIS", 2, "number of array dimensions"),
        _card("NAXIS1", size, "Number of positions along axis 1"),
        _card("NAXIS2", size, "Number of positions along axis 2"),
        _card("INSTRU", "lor", "Instrument"),
        _card("SPCINSTR", "NH_LORRI", "Final SPICE Instrument or FRAME"),
        _card("SPCSCET", 475423626.8981, "[s past J2000] Spacecraft mid-obs time, TDB"),
        _card("SPCUTCAL", EPOCH, "[Cal d] Spacecraft mid-obs time, UTC"),
        _card("SPCBRRA", float(ra), "[degrees] Boresight RA, EME J2000"),
        _card("SPCBRDEC", float(dec), "[degrees] Boresight DEC, EME J2000"),
        _card("SPCQA", float(q[0]), "cos(theta/2)     - Quaternion to transform"),
        _card("SPCQX", float(q[1]), "sin(theta/2) * X -   instrument vectors"),
        _card("SPCQY", float(q[2]), "sin(theta/2) * Y -   to EME J2000 vectors"),
        _card("SPCQZ", float(q[3]), "sin(theta/2) * Z -   ***N.B. SPICE FORMAT"),
        _card("CRPIX1", size / 2 + 0.5 + crpix_offset_px, "[WCS PIXEL] x-coordinate of reference pixel"),
        _card("CRPIX2", size / 2 + 0.5 + crpix_offset_px, "[WCS PIXEL] y-coordinate of reference pixel"),
        _card("CD1_1", float(cd[0, 0]), " dRA/dNAXIS1 linear transform. paramam."),
        _card("CD1_2", float(cd[0, 1]), " dRA/dNAXIS2 linear transform. paramam."),
        _card("CD2_1", float(cd[1, 0]), "dDEC/dNAXIS1 linear transform. paramam."),
        _card("CD2_2", float(cd[1, 1]), "dDEC/dNAXIS2 linear transform. paramam."),
        _card("CTYPE1", "RA---TAN", "Coordinate type for the first axis"),
        _card("CTYPE2", "DEC--TAN", "Coordinate type for the second axis"),
        _card("RADESYS", "ICRS", "Coordinate system definition"),
        _card("EQUINOX", 2000.0, "Epoch of mean equator and equinox"),
        _card("CRVAL1", float(ra), "[deg] Right Ascension at reference pixel"),
        _card("CRVAL2", float(dec), "[deg] Declination at reference pixel"),
        _card("SFORMAT", "4X4", "Image format"),
        "END".ljust(80),
    ]
    text = "".join(cards)
    return text + " " * (-len(text) % 2880)


@pytest.mark.parametrize("roll_deg", [27.8, 275.24, 140.0])
def test_lorri_header_quaternion_and_wcs_give_the_same_prior(roll_deg):
    truth = attitude_from_radec_roll(270.637, -14.644, roll_deg)
    header = fits.Header.fromstring(synthetic_lorri_header(truth))
    assert header["SPCQA"] > 0 and len(synthetic_lorri_header(truth)) % 2880 == 0
    oriented = lorri.to_opnav_orientation(np.zeros((256, 256), np.float32), header, "UP", "RIGHT")
    from_wcs = lorri.prior_attitude_from_wcs(oriented.header)
    metadata = lorri.lorri_metadata(header, "synthetic.fit")
    from_q = lorri.prior_attitude_from_quaternion(metadata.header_quaternion_j2000_to_lorri_wxyz,
                                                  oriented.flipped_rows, oriented.flipped_columns)
    assert angle_arcsec(from_wcs.matrix, truth) < 0.05  # the header is self-consistent
    total, boresight, roll = prior_difference_arcsec(from_q.matrix, from_wcs.matrix)
    assert total < 0.05 and boresight < 0.05 and abs(roll) < 0.05
    assert from_q.roll_deg == pytest.approx(roll_deg % 360.0, abs=1e-6)
    # the alignment transposed, or the quaternion read as J2000 → NH_LORRI, are far off
    q = metadata.header_quaternion_j2000_to_lorri_wxyz
    for order, direction, alignment in (("scalar_first", "instrument_to_icrf", NH_LORRI.T),
                                        ("scalar_first", "icrf_to_instrument", NH_LORRI)):
        assert angle_arcsec(prior_from_quaternion(q, order, direction, alignment), from_wcs.matrix) > 3600.0 * 10


def test_lorri_wcs_reference_pixel_offset_shows_as_one_pixel():
    """As on the real header checked (CRPIX one binned pixel off the centre), the priors then differ by ~1 px
    along each image axis, and the quaternion's boresight sits at CRPIX."""
    truth = attitude_from_radec_roll(270.637, -14.644, 27.8)
    header = fits.Header.fromstring(synthetic_lorri_header(truth, crpix_offset_px=-1.0))
    oriented = lorri.to_opnav_orientation(np.zeros((256, 256), np.float32), header)
    from_wcs = lorri.prior_attitude_from_wcs(oriented.header)
    from_q = lorri.prior_attitude_from_quaternion(lorri.lorri_metadata(header).header_quaternion_j2000_to_lorri_wxyz)
    total, boresight, roll = prior_difference_arcsec(from_q.matrix, from_wcs.matrix)
    assert total == pytest.approx(np.sqrt(2) * 0.29 * 3600 / 256, rel=0.01) and abs(roll) < 0.1
    x, y = (c[0] + 0.5 for c in lorri.celestial_wcs(oriented.header).all_world2pix([from_q.ra_deg], [from_q.dec_deg], 0))
    assert (x, y) == pytest.approx((oriented.header["CRPIX1"] - 0.5, oriented.header["CRPIX2"] - 0.5), abs=1e-6)


def test_lorri_quaternion_prior_refuses_what_it_cannot_vouch_for():
    q = matrix_to_quaternion(TRUTH)
    with pytest.raises(InputError, match="SAMPLE_DISPLAY_DIRECTION"):
        lorri.prior_attitude_from_quaternion(q, flipped_rows=True, flipped_columns=True)
    with pytest.raises(InputError, match="rows reversed"):  # the stored (FITS-wise) layout would mirror the sky
        lorri.prior_attitude_from_quaternion(q, flipped_rows=False, flipped_columns=False)
    with pytest.raises(InputError, match="no header quaternion"):
        lorri.prior_attitude_from_quaternion((np.nan,) * 4, source="x.fit")
    with pytest.raises(InputError, match="x.fit: SPCQA-SPCQZ.*norm"):
        lorri.prior_attitude_from_quaternion((0.5, 0.5, 0.5, 0.0), source="x.fit")


def test_fetched_frame_metadata_and_header_prior_in_quaternion_form(tmp_path, repo_root):
    """make_image records the quaternion prior beside the WCS one; header_attitude_prior gives either form."""
    import fetch_fixtures as fx
    from opnav.fetch import products

    truth = attitude_from_radec_roll(270.705, -14.578, 12.0)
    header = fits.Header.fromstring(synthetic_lorri_header(truth))
    header["EXPTIME"] = (0.1, "Exposure time")
    buffer = io.BytesIO()
    fits.PrimaryHDU(np.full((256, 256), 10.0, np.float32), header=header).writeto(buffer)
    (tmp_path / "p.fit").write_bytes(buffer.getvalue())
    (tmp_path / "p.lbl").write_text(fx.product_label(fx.product_for(EPOCH, "0x633"), 256, 24))
    out = {k: tmp_path / f"out.{k}" for k in ("fits", "lbl", "json")}
    record = products.make_image(tmp_path / "p.fit", tmp_path / "p.lbl", "test2", out["fits"], out["lbl"],
                                 out["json"])
    block = record["prior_attitude_quaternion"]
    assert block["quaternion_direction"] == "instrument_to_icrf" and block["instrument_frame"] == "NH_LORRI"
    assert block["header_quaternion"] == pytest.approx(list(record["header_quaternion_j2000_to_lorri_wxyz"]))
    assert block["minus_wcs_prior_arcsec"]["total"] < 0.05
    assert json.loads(out["json"].read_text())["prior_attitude_quaternion"] == block

    wcs_form = products.header_attitude_prior(out["json"])
    assert set(wcs_form) == {"ra_deg", "dec_deg", "roll_deg", "sigma_deg", "roll_sigma_deg"}
    q_form = products.header_attitude_prior(out["json"], form="quaternion")
    imageset, _ = _lorri_set(repo_root, tmp_path, {"ra_deg": 0.0, "dec_deg": 0.0, "roll_deg": 0.0})
    matrix = starid_options(imageset.with_image_fields("test2", attitude_prior=q_form), "test2")["prior_matrix"]
    assert angle_arcsec(matrix, truth) < 0.05
    with pytest.raises(InputError, match="form"):
        products.header_attitude_prior(out["json"], form="spice")
    broken = json.loads(out["json"].read_text())
    broken["header_quaternion_j2000_to_lorri_wxyz"] = [None] * 4
    (tmp_path / "no_q.json").write_text(json.dumps(broken))
    with pytest.raises(InputError, match="no_q.json.*SPCQA"):
        products.header_attitude_prior(tmp_path / "no_q.json", form="quaternion")
