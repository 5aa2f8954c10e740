"""The ``aster_cruise_synth`` scenario: ASTER's 2025 opportunity, a cruise arc of NAVCAM frames (docs/scenario.md).

The paper (Brum & Schuindt 2021, §1, after Brum et al. 2021) gives the
opportunity: launch in June 2025, **insertion into a heliocentric orbit in
February 2026**, **arrival at 2001 SN263 in September 2027**. This module
designs a trajectory with those dates, plans a navigation window of NAVCAM
frames on it, and writes the image set; every number is a constant below,
chosen once and documented, and the build is deterministic.

**Trajectory** (:func:`truth_departure`). Insertion on 2026-02-28 (the
February date with the smallest ballistic v∞ towards a September-2027 arrival:
4.62 km/s for arrival on 2027-09-13, :func:`departure_scan`); the
spacecraft starts at the Earth's sphere of influence along v∞
(:mod:`opnav.scenario.trajectory`) and is integrated by the OD's own dynamics
(:mod:`opnav.od.dynamics`: DE421 point masses, cannonball SRP, the known thrust
arc), its departure velocity aimed (Newton on the STM) at the position of 2001
SN263 on the arrival date. The asteroid is propagated by the same point-mass
dynamics from its bundled osculating elements (catalogs/aster_cruise/).

**Thrust.** ASTER flies solar electric propulsion; its thrust plan is not
published. One known arc stands in for it: 40 mN on a 500 kg probe (8·10⁻⁸
km/s²) along the heliocentric velocity of the ballistic arc, 2026-08-20 to
2026-09-19, tabulated every 6 h in ``catalogs/aster_cruise/sep_thrust.csv``
(the format of :func:`opnav.od.forces.thrust_arcs_from_csv`), inside the
navigation window so that the OD must use it.

**Window** (:func:`frame_schedule`). From the Sun-exclusion and brightness
survey (docs/scenario.md): early in the cruise the Earth is 0.03–0.2 au away,
−9 to −3.5 mag, and floods this NAVCAM's columns (thousands of full wells: no
centroid); from July 2026 on it is 0.55–1.9 au away, 32–39° from the Sun, and
saturates moderately (like the paper's Jupiter) beside an unsaturated Moon.
Jupiter, Mars and Venus stay within 30° of the Sun then; Saturn is 70–120° from
it. From late July the Earth's phase falls below 120°: its saturated crescent,
once phase-corrected, is measured to 0.005 px rms (earlier, 0.02 px and more).
So: 89 days from 2026-07-25, Earth–Moon frames at 06:00 and 18:00 UTC every
day (none while the Moon is within 9 px of the Earth) and a Saturn frame every
third day at 12:00 UTC.

**A priori** (:func:`a_priori`). What a navigator has: a state at the window's
start off the truth by 10⁵ km and 10 m/s (fixed directions), with a
covariance of 10⁵ km and 10 m/s per axis, propagated by the same dynamics to
every image epoch (the images' ``prior`` blocks, with the propagated σ).

**Pointing** (:mod:`opnav.scenario.pointing`): planned from the a priori, so the
targets fall off their planned pixels by the a-priori error; the true attitude
is the planned one plus a control error (0.02° per axis, 0.05° of roll), and
the planned attitude is each image's star-ID prior (tracking mode).

**Faults** (:mod:`opnav.scenario.aster_faults`): a hot pixel and a cosmic ray
in the wing of the saturated Earth and a 10-minute time-tag error, in three
frames named in ``catalogs/aster_cruise/faults.csv``.

Frame ICRF, origin the SSB everywhere; TDB seconds past J2000 inside, UTC ISO
in the image set.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from opnav.frames import Frame, convert
from opnav.od.dynamics import propagate
from opnav.od.forces import GM_KM3_S2, ForceModel, SolarRadiationPressure, thrust_arcs_from_csv
from opnav.od.timescale import tdb_seconds, tdb_seconds_many, utc_iso
from opnav.scenario.elements import load_elements
from opnav.scenario.survey import BodyModel
from opnav.scenario.trajectory import AimedArc, Departure, aim_velocity, departure_state, lambert

log = logging.getLogger(__name__)

NAME = "aster_cruise_synth"
IMAGESET_PATH = Path("config/imagesets") / f"{NAME}.yaml"
ELEMENTS_PATH = Path("catalogs/aster_cruise/sn263_elements.csv")
THRUST_PATH = Path("catalogs/aster_cruise/sep_thrust.csv")
FAULTS_PATH = Path("catalogs/aster_cruise/faults.csv")
ASTEROID = "2001 SN263"

INSERTION_UTC = "2026-02-28T00:00:00"
"""Insertion into the heliocentric orbit (start of the propagation), UTC."""
ARRIVAL_UTC = "2027-09-13T00:00:00"
"""Arrival at 2001 SN263 (the aim point's epoch), UTC."""

THRUST_START_UTC = "2026-08-20T00:00:00"
THRUST_DAYS = 30
THRUST_STEP_HOURS = 6
THRUST_ACCELERATION_KM_S2 = 8.0e-8
"""40 mN on 500 kg, km/s²."""
SRP = SolarRadiationPressure(area_to_mass_m2_kg=0.01, reflectivity_cr=1.3)
"""Cannonball SRP: 5 m² on 500 kg, C_r 1.3 (truth and OD a-priori value)."""

WINDOW_START_UTC = "2026-07-25T00:00:00"
"""Start of the navigation window and epoch of the a-priori state, UTC."""
WINDOW_DAYS = 89
PAIR_HOURS_UTC = (6, 18)
"""Hours (UTC) of the two daily Earth–Moon frames."""
SINGLE_HOUR_UTC = 12
SINGLE_EVERY_DAYS = 3
SUN_EXCLUSION_DEG = 30.0
"""No target and no boresight closer than this to the Sun (a typical star-tracker/NAVCAM baffle), degrees."""
MIN_PAIR_SEPARATION_PX = 9.0
"""Below this predicted Earth–Moon separation the Moon's detection merges with the saturated Earth's (a 6.9 px
pair came out ambiguous to target ID): no Earth–Moon frame is taken then, px."""

A_PRIORI_POSITION_ERROR_KM = 1.0e5
A_PRIORI_VELOCITY_ERROR_KM_S = 0.010
A_PRIORI_SIGMA_KM = 1.0e5
"""A-priori 1σ per axis of the position, km."""
A_PRIORI_SIGMA_KM_S = 0.010
"""A-priori 1σ per axis of the velocity, km/s."""
POINTING_CONTROL_SIGMA_DEG = 0.02
ROLL_CONTROL_SIGMA_DEG = 0.05
ATTITUDE_PRIOR_SIGMA_DEG = 0.1
ATTITUDE_PRIOR_ROLL_SIGMA_DEG = 0.5
SEED = 20260710
"""Seed of the a-priori error directions, the control errors and the rendering noise."""

CAMERA = {"width_px": 800, "height_px": 800, "fov_x_deg": 5.0, "fov_y_deg": 5.0}
"""The paper's NAVCAM (§4: 800 × 800 px, 5°)."""
PHOTOMETRY = {"exposure_s": 0.5, "zero_point_e_s": 2.4e6, "sky_e_s_px": 40.0}
"""As config/imagesets/paper_sim_image.yaml (tests/test_aster_cruise.py checks they agree)."""
DETECTOR = {"psf_sigma_px": 0.7, "full_well_e": 1.5e5, "bleed_axis": "column", "bleed_direction": "both",
            "gain_e_per_dn": 3.0, "bias_dn": 100.0, "read_noise_e": 10.0, "dark_e_s": 1.0}
"""As config/imagesets/paper_sim_image.yaml."""
STAR_RENDER_MAG_LIMIT = 9.5
STARID_MAG_LIMIT = 9.0

EARTH = BodyModel("Earth", 6371.0, 0.367)
MOON = BodyModel("Moon", 1737.4, 0.12)
SATURN = BodyModel("Saturn", 58232.0, 0.499)
"""Saturn as a Lambert sphere of its mean radius and V geometric albedo (NASA planetary fact sheet); the rings
are not drawn."""
BODIES = (EARTH, MOON, SATURN)


def force_model(root: Path = Path(".")) -> ForceModel:
    """The truth's (and the OD's) force model: DE421 point masses, :data:`SRP`, the bundled thrust arc."""
    return ForceModel(srp=SRP, thrust=thrust_arcs_from_csv(Path(root) / THRUST_PATH))


def asteroid_state(model: ForceModel, t_tdb_s: float, root: Path = Path(".")) -> NDArray[np.float64]:
    """(6,) state of 2001 SN263 (ICRF from the SSB) at ``t_tdb_s``: its elements propagated by point masses."""
    elements = load_elements(Path(root) / ELEMENTS_PATH, ASTEROID)
    start = elements.heliocentric_state_icrf(GM_KM3_S2["sun"]) + np.asarray(
        model.ephemeris.states("sun", elements.epoch_tdb_s), float)
    ballistic = ForceModel(ephemeris=model.ephemeris)
    return propagate(ballistic, elements.epoch_tdb_s, start, [t_tdb_s]).states[0]


def lambert_v_inf(model: ForceModel, root: Path = Path(".")) -> NDArray[np.float64]:
    """Ballistic (Sun-only) v∞ from the Earth at insertion to the asteroid at arrival, ICRF km/s."""
    t0, t1 = tdb_seconds(INSERTION_UTC), tdb_seconds(ARRIVAL_UTC)
    earth = np.asarray(model.ephemeris.states("earth", t0), float)
    sun0 = np.asarray(model.ephemeris.states("sun", t0), float)
    sun1 = np.asarray(model.ephemeris.states("sun", t1), float)
    target = asteroid_state(model, t1, root)
    ecliptic_pole = convert(np.array([0.0, 0.0, 1.0]), Frame.ECLIPJ2000, Frame.ICRF)
    v1, _ = lambert(earth[:3] - sun0[:3], target[:3] - sun1[:3], t1 - t0, GM_KM3_S2["sun"], ecliptic_pole)
    return v1 - (earth[3:] - sun0[3:])


def departure_scan(root: Path = Path("."), insertion_days: range = range(1, 29),
                   arrival_days: range = range(1, 31)) -> pd.DataFrame:
    """Ballistic (Sun-only) Lambert v∞ for insertion on each February-2026 day and arrival on each
    September-2027 day (00:00 UTC): ``insertion_utc, arrival_utc, v_inf_km_s, arrival_speed_km_s`` (relative to
    the asteroid), smallest v∞ first. How :data:`INSERTION_UTC` and :data:`ARRIVAL_UTC` were chosen."""
    model = ForceModel()
    pole = convert(np.array([0.0, 0.0, 1.0]), Frame.ECLIPJ2000, Frame.ICRF)
    arrivals = [f"2027-09-{day:02d}T00:00:00" for day in arrival_days]
    t_arrivals = tdb_seconds_many(arrivals)
    elements = load_elements(Path(root) / ELEMENTS_PATH, ASTEROID)
    start = elements.heliocentric_state_icrf(GM_KM3_S2["sun"]) + np.asarray(
        model.ephemeris.states("sun", elements.epoch_tdb_s), float)
    asteroid = propagate(model, elements.epoch_tdb_s, start, t_arrivals).states
    sun_at_arrival = np.asarray(model.ephemeris.states("sun", t_arrivals), float)
    rows = []
    for day in insertion_days:
        insertion = f"2026-02-{day:02d}T00:00:00"
        t0 = tdb_seconds(insertion)
        earth = np.asarray(model.ephemeris.states("earth", t0), float) - np.asarray(model.ephemeris.states("sun", t0))
        for arrival, t1, target, sun in zip(arrivals, t_arrivals, asteroid, sun_at_arrival):
            v1, v2 = lambert(earth[:3], target[:3] - sun[:3], t1 - t0, GM_KM3_S2["sun"], pole)
            rows.append({"insertion_utc": insertion, "arrival_utc": arrival,
                         "v_inf_km_s": float(np.linalg.norm(v1 - earth[3:])),
                         "arrival_speed_km_s": float(np.linalg.norm(v2 - (target[3:] - sun[3:])))})
    return pd.DataFrame(rows).sort_values("v_inf_km_s", ignore_index=True)


def aimed_departure(model: ForceModel, root: Path = Path(".")) -> AimedArc:
    """The departure state aimed at the asteroid under ``model`` (the Lambert v∞ as first guess)."""
    t0, t1 = tdb_seconds(INSERTION_UTC), tdb_seconds(ARRIVAL_UTC)
    start = departure_state(model, Departure("earth", t0, lambert_v_inf(model, root)))
    return aim_velocity(model, t0, start, t1, asteroid_state(model, t1, root)[:3], tolerance_km=1.0)


def design_thrust_table(root: Path = Path(".")) -> pd.DataFrame:
    """The thrust arc's table (``arc, epoch_utc, frame, ax_km_s2, ay_km_s2, az_km_s2``): the acceleration
    :data:`THRUST_ACCELERATION_KM_S2` along the heliocentric velocity of the aimed ballistic arc (SRP on, no thrust),
    every :data:`THRUST_STEP_HOURS` h."""
    ballistic = ForceModel(srp=SRP)
    aimed = aimed_departure(ballistic, root)
    start = pd.Timestamp(THRUST_START_UTC)
    epochs = [(start + pd.Timedelta(hours=h)).strftime("%Y-%m-%dT%H:%M:%S")
              for h in range(0, THRUST_DAYS * 24 + 1, THRUST_STEP_HOURS)]
    t = tdb_seconds_many(epochs)
    states = propagate(ballistic, tdb_seconds(INSERTION_UTC), aimed.state0, t).states
    sun = np.asarray(ballistic.ephemeris.states("sun", t), float)
    heliocentric = states[:, 3:] - sun[:, 3:]
    acceleration = THRUST_ACCELERATION_KM_S2 * heliocentric / np.linalg.norm(heliocentric, axis=1, keepdims=True)
    return pd.DataFrame({"arc": "sep1", "epoch_utc": epochs, "frame": "ICRF", "ax_km_s2": acceleration[:, 0],
                         "ay_km_s2": acceleration[:, 1], "az_km_s2": acceleration[:, 2]})


@dataclass(frozen=True)
class TruthDeparture:
    """The truth trajectory's start."""

    t_tdb_s: float
    """Insertion epoch, TDB s past J2000."""
    state: NDArray[np.float64]
    """(6,) ICRF from the SSB, km, km/s."""
    v_inf_km_s: NDArray[np.float64]
    """Velocity relative to the Earth at the start (ICRF, km/s)."""
    lambert_v_inf_km_s: NDArray[np.float64]
    """The ballistic two-body v∞ that started the aiming."""
    miss_km: float
    """Distance from the asteroid at arrival, km."""


@lru_cache(maxsize=4)
def truth_departure(root: str = ".") -> TruthDeparture:
    """The aimed powered departure (cached per project root: the inputs are committed files)."""
    model = force_model(Path(root))
    aimed = aimed_departure(model, Path(root))
    t0 = tdb_seconds(INSERTION_UTC)
    earth = np.asarray(model.ephemeris.states("earth", t0), float)
    arrays = [aimed.state0.copy(), aimed.state0[3:] - earth[3:], lambert_v_inf(model, Path(root))]
    for array in arrays:  # memoized: read-only
        array.flags.writeable = False
    return TruthDeparture(t0, *arrays, aimed.miss_km)


@dataclass(frozen=True)
class ScheduledFrame:
    """An image of the plan before pointing: id, epoch and targets."""

    image_id: str
    epoch_utc: str
    targets: tuple[str, ...]


def frame_schedule() -> list[ScheduledFrame]:
    """Earth–Moon at 06:00 and 18:00 UTC every day, Saturn at 12:00 UTC every third day, in time order.

    Pair frames whose Moon is predicted within :data:`MIN_PAIR_SEPARATION_PX` of the Earth are left out later
    (:mod:`opnav.scenario.aster_frames`), when the prediction is made.
    """
    start = pd.Timestamp(WINDOW_START_UTC)
    frames = []
    for day in range(WINDOW_DAYS):
        date = start + pd.Timedelta(days=day)
        slots = [(date + pd.Timedelta(hours=h), ("Earth", "Moon"), "em") for h in PAIR_HOURS_UTC]
        if day % SINGLE_EVERY_DAYS == SINGLE_EVERY_DAYS - 1:
            slots.append((date + pd.Timedelta(hours=SINGLE_HOUR_UTC), (SATURN.name,), "sa"))
        for when, targets, prefix in sorted(slots):
            frames.append(ScheduledFrame(f"{prefix}_{when:%Y%m%dT%H}", when.strftime("%Y-%m-%dT%H:%M:%S"), targets))
    return frames


@dataclass(frozen=True)
class APriori:
    """The navigator's a-priori state at the window's start (module docstring)."""

    epoch_utc: str
    t_tdb_s: float
    state: NDArray[np.float64]
    """(6,) ICRF from the SSB, km, km/s."""
    covariance: NDArray[np.float64]
    """6×6, km², km²/s, km²/s²."""
    error: NDArray[np.float64]
    """(6,) a priori − truth at the epoch, km, km/s."""


def a_priori(root: str = ".") -> APriori:
    """Truth at :data:`WINDOW_START_UTC` plus fixed offsets of 10⁵ km and 10 m/s in seeded random directions."""
    departure = truth_departure(root)
    model = force_model(Path(root))
    t = tdb_seconds(WINDOW_START_UTC)
    truth = propagate(model, departure.t_tdb_s, departure.state, [t]).states[0]
    rng = np.random.Generator(np.random.PCG64(SEED))
    directions = rng.normal(size=(2, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    error = np.concatenate([A_PRIORI_POSITION_ERROR_KM * directions[0], A_PRIORI_VELOCITY_ERROR_KM_S * directions[1]])
    covariance = np.diag([A_PRIORI_SIGMA_KM**2] * 3 + [A_PRIORI_SIGMA_KM_S**2] * 3)
    return APriori(WINDOW_START_UTC, t, truth + error, covariance, error)


def a_priori_at(model: ForceModel, prior: APriori, epochs_tdb_s: NDArray) -> tuple[NDArray, NDArray]:
    """The a-priori state propagated to ``epochs_tdb_s`` and its per-axis position σ, km (√(trace P_rr / 3))."""
    result = propagate(model, prior.t_tdb_s, prior.state, epochs_tdb_s, stm=True)
    sigma = np.array([math.sqrt(np.trace((phi @ prior.covariance @ phi.T)[:3, :3]) / 3.0) for phi in result.stm])
    return result.states, sigma


def utc_of(t_tdb_s: float) -> str:
    """UTC ISO to the millisecond."""
    return utc_iso(t_tdb_s, 3)


def od_block(prior: APriori) -> dict:
    """The set's ``od:`` block (docs/od.md): the a priori of :func:`a_priori`, the truth's dynamics."""
    return {
        "estimators": ["batch", "ekf"],
        "epoch": "last",
        "a_priori": {"epoch_utc": prior.epoch_utc, "frame": "ICRF", "origin": "ssb",
                     "position_km": [round(float(v), 3) for v in prior.state[:3]],
                     "velocity_km_s": [round(float(v), 9) for v in prior.state[3:]],
                     "sigma_position_km": A_PRIORI_SIGMA_KM, "sigma_velocity_km_s": A_PRIORI_SIGMA_KM_S},
        "dynamics": {"srp": {"area_to_mass_m2_kg": SRP.area_to_mass_m2_kg, "reflectivity_cr": SRP.reflectivity_cr},
                     "thrust": str(THRUST_PATH)},
        "centroid_sigma_floor_px": CENTROID_SIGMA_FLOOR_PX,
    }


CENTROID_SIGMA_FLOOR_PX = 0.0
"""Smallest centroid σ the OD assumes, px: none. The targets' σ of the chain is honest on these frames (the
saturated Earth's phase correction and σ from the forward model of its Gaussian fit, opnav.image.body_model;
benchmarks/bench_target_sigma.py: error/σ RMS 0.96 Earth, 0.94 Moon over 20 frames × 6 seeds); a floor would only
down-weight them (0.01 px made the OD's post-fit normalized RMS 0.52; docs/scenario.md)."""

THRUST_HEADER = """# Known solar-electric thrust arc of the aster_cruise_synth scenario (NOT ASTER's real thrust plan, which is
# not published): 40 mN on a 500 kg probe (8e-8 km/s^2) along the heliocentric velocity of the aimed ballistic arc,
# {start} to {end} UTC, every {step} h; linear between rows, zero outside. Written by
# `python -m opnav.scenario.aster_cruise --thrust` (opnav.scenario.aster_cruise.design_thrust_table); the format
# of opnav.od.forces.thrust_arcs_from_csv. Provenance: catalogs/README.md.
"""


def write_thrust_table(root: Path = Path(".")) -> Path:
    """Design the thrust arc and write it to :data:`THRUST_PATH` under ``root``."""
    table = design_thrust_table(root)
    path = Path(root) / THRUST_PATH
    header = THRUST_HEADER.format(start=table["epoch_utc"].iloc[0], end=table["epoch_utc"].iloc[-1],
                                  step=THRUST_STEP_HOURS)
    path.write_text(header + table.to_csv(index=False, float_format="%.12e"))
    return path


def header_text(frames, departure: TruthDeparture, prior: APriori) -> str:
    """The explanatory comment at the top of the image-set file (paragraphs wrapped to 110 characters)."""
    import textwrap

    from opnav.scenario.aster_imageset import separation_summary

    paragraphs = [
        "GENERATED by `python -m opnav.scenario.aster_cruise` (opnav.scenario.aster_cruise): do not edit; change "
        "the generator and rerun it. Design, survey, faults and results: docs/scenario.md.",
        f"ASTER's 2025 opportunity (Brum & Schuindt 2021, section 1): insertion into a heliocentric orbit on "
        f"{INSERTION_UTC[:10]}, arrival at 2001 SN263 on {ARRIVAL_UTC[:10]}. Truth integrated by opnav.od.dynamics "
        f"(DE421 point masses, cannonball SRP {SRP.area_to_mass_m2_kg} m2/kg with C_r {SRP.reflectivity_cr}, the "
        f"known thrust arc {THRUST_PATH}) from the Earth's sphere of influence with v_inf "
        f"{np.linalg.norm(departure.v_inf_km_s):.3f} km/s (ballistic Lambert guess "
        f"{np.linalg.norm(departure.lambert_v_inf_km_s):.3f} km/s), aimed by Newton on the STM at the asteroid "
        f"({ELEMENTS_PATH} propagated by the same point masses): miss {departure.miss_km:.3f} km.",
        f"Window {frames[0].epoch_utc[:10]} to {frames[-1].epoch_utc[:10]}: {len(frames)} frames of the paper's "
        f"NAVCAM (800 x 800 px, 5 deg; photometry and detector of paper_sim_image): {separation_summary(frames)}. "
        "The Earth (0.7-1.7 au, 34-39 deg from the Sun) saturates with a column bleed; the roll lays the Moon on "
        "the Earth's row. Jupiter, Mars and Venus are within 30 deg of the Sun throughout. Light time and "
        "aberration on everywhere; every vector ICRF from the solar-system barycentre. Bodies drawn as shaded "
        "disks and phase-corrected by the chain.",
        f"Priors: the a-priori state of {prior.epoch_utc[:10]} (the od: block), off the truth by "
        f"{A_PRIORI_POSITION_ERROR_KM:.0f} km and {A_PRIORI_VELOCITY_ERROR_KM_S * 1e3:.0f} m/s (sigma "
        f"{A_PRIORI_SIGMA_KM:.0f} km and {A_PRIORI_SIGMA_KM_S * 1e3:.0f} m/s per axis), propagated by the same "
        "dynamics to each image (prior: with the propagated sigma). Pointing planned from that prior; the true "
        f"attitude adds a control error ({POINTING_CONTROL_SIGMA_DEG} deg per axis, {ROLL_CONTROL_SIGMA_DEG} deg "
        "of roll); the planned attitude is each image's star-ID prior (tracking).",
    ]
    lines = []
    for paragraph in paragraphs:
        lines += textwrap.wrap(paragraph, 110, break_on_hyphens=False) + [""]
    lines.append(f"Injected faults ({FAULTS_PATH}):")
    for frame in frames:
        if frame.fault is not None:
            lines += textwrap.wrap(f"{frame.image_id}: {frame.fault.kind} ({frame.fault.target}): {frame.fault.detail}",
                                   110, initial_indent="  ", subsequent_indent="    ", break_on_hyphens=False)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m opnav.scenario.aster_cruise [--root DIR] [--thrust] [--check] [--scan]``: write (or check) the set."""
    import argparse

    from opnav.imageset import validate_imageset
    from opnav.scenario.aster_faults import apply_faults
    from opnav.scenario.aster_frames import build_frames
    from opnav.scenario.aster_imageset import faults_table, imageset_spec, yaml_text

    parser = argparse.ArgumentParser(prog="python -m opnav.scenario.aster_cruise", description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=".", help="project root (default: the current directory)")
    parser.add_argument("--thrust", action="store_true", help="also redesign and rewrite the thrust table")
    parser.add_argument("--scan", action="store_true",
                        help="print the Lambert scan of insertion and arrival dates (departure_scan) and stop")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if the committed set or faults table differ from a fresh build")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    root = Path(args.root)
    if args.scan:
        log.info("smallest ballistic v_inf first:\n%s", departure_scan(root).head(10).to_string(index=False))
        return 0
    if args.thrust and not args.check:
        log.info("wrote %s", write_thrust_table(root))
    frames = apply_faults(build_frames(str(root)), str(root))
    departure, prior = truth_departure(str(root)), a_priori(str(root))
    spec = imageset_spec(frames, od_block(prior))
    validate_imageset(spec, str(IMAGESET_PATH))
    text = yaml_text(spec, header_text(frames, departure, prior))
    faults = faults_table(frames).to_csv(index=False)
    outputs = {root / IMAGESET_PATH: text, root / FAULTS_PATH: "# Faults injected into aster_cruise_synth " \
               "(written by python -m opnav.scenario.aster_cruise; docs/scenario.md)\n" + faults}
    if args.check:
        stale = [str(p) for p, content in outputs.items() if not p.exists() or p.read_text() != content]
        for path in stale:
            log.error("%s differs from a fresh build: rerun python -m opnav.scenario.aster_cruise", path)
        return 1 if stale else 0
    for path, content in outputs.items():
        path.write_text(content)
        log.info("wrote %s", path)
    log.info("%d frames, %d faults; v_inf %.3f km/s, miss %.3f km", len(frames),
             sum(f.fault is not None for f in frames), float(np.linalg.norm(departure.v_inf_km_s)), departure.miss_km)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
