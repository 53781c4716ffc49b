"""The `comfort-coach` model kind: the 50-DOF coach of thesis ch. 6 as configuration.

The coach of `jaxrail.presets.chapter6` on straight track with FRA random irregularity on
the left rail (thesis §6.2.1, cases 1 vertical, 2 lateral, 3 combined). The fields name
the running speed, the track input and the suspension parameters the design study tunes
(`jaxrail.studies._optimise.PARAMETERS`), plus the primary vertical spring and damper:

- springs in kN/m per element, as `ComfortVehicle` counts them;
- dampers by their zero-velocity slope in kN s/m: the preset's force–velocity table is
  scaled by `c / c_0` (knee and blow-off ratio kept), as `jaxrail.analysis.DesignSpace`
  scales it; the dampers' series bushes keep their preset stiffness, as in the studies.

Sections `comfort.*` (method, time-domain duration and sampling) and `design.*` (what
`jaxrail optimise` tunes, and its limits) are read by the `jaxrail comfort` and
`jaxrail optimise` commands (`_comfort_commands.py`).

`build(values)` is the system of a time-domain run (`jaxrail run`, `jaxrail sweep`): the
coach on `presets.chapter6.sampled_track(case, V, run.duration_ms)`, a realisation sized
to the run, so the track's length (and with it its harmonics) follows the speed and
duration. That is why `run.speed_kmh` is static here: each speed of a `jaxrail sweep`
builds its own track, as one `jaxrail run` at that speed does. `run.duration_ms` is at
most 10 s (the common field's bound): one 5-s block after the 5-s run-in; EN 12299's
sixty blocks need `jaxrail comfort` with `comfort.method = "time"` (default 305 s).

Preset values are read from `presets.chapter6` and the comfort and design studies;
nothing is repeated here except unit conversion and the track seed (below).
"""

import functools
from collections.abc import Mapping
from typing import Any

import jax
import numpy as np

from ..analysis import RailSpectra
from ..irregularities import FRAClass, SampledTrackIrregularity
from ..metrics import BLOCK_DURATION_S
from ..presets import chapter6 as c6
from ..studies import _comfort as comfort_study
from ..studies import _optimise as design_study
from ..system import FLOOR_POSITIONS, MIN_SAMPLE_RATE, ComfortVehicleOnTrack, floor_mean_comfort
from ..vehicle import ComfortVehicle, DamperTable
from ._fields import ConfigError, Field
from ._models import _clean
from ._registry import Metric, ModelKind, register_model

RUN_IN_S = comfort_study.RUN_IN  # s, discarded before N_MV (the start from rest)
SAMPLE_RATE_HZ = comfort_study.SAMPLE_RATE
# EN 12299 §6.7.2: sixty 5-s blocks after the run-in (the comfort study's full runs, 305 s)
DEFAULT_DURATION_S = RUN_IN_S + 60 * BLOCK_DURATION_S
MIN_DURATION_S = RUN_IN_S + BLOCK_DURATION_S  # one block after the run-in
# The key of `presets.chapter6.sampled_track` and `random_irregularity` when none is given
# (`jax.random.PRNGKey(6)`); tests check that the preset reproduces that default track.
THESIS_SEED = 6
RUN_DURATION_MS = 1e4  # `jaxrail run`: 10 s, the common field's upper bound (one block)
OBJECTIVES = {"worst": "max", "mean": "mean"}  # design.objective → positions reduction

# field path → ComfortVehicle leaf (springs, N/m = 1e3 × kN/m)
SPRINGS = {
    "vehicle.k_primary_z_kN_per_m": "k_primary_z",
    "vehicle.k_secondary_x_kN_per_m": "k_secondary_x",
    "vehicle.k_secondary_y_kN_per_m": "k_secondary_y",
    "vehicle.k_secondary_z_kN_per_m": "k_secondary_z",
}
# field path → (ComfortVehicle damper table, its preset zero-velocity slope c_0 in N s/m:
# the slopes `presets.chapter6.damper_tables` builds the tables from)
DAMPERS = {
    "vehicle.c_primary_z_kNs_per_m": ("primary_damper", c6.C_PRIMARY_Z),
    "vehicle.c_secondary_y_kNs_per_m": ("secondary_lateral_damper", c6.C_SECONDARY_Y),
    "vehicle.c_secondary_z_kNs_per_m": ("secondary_vertical_damper", c6.C_SECONDARY_Z),
    "vehicle.c_yaw_kNs_per_m": ("yaw_damper", c6.YAW_DAMPING),
}
VEHICLE_FIELDS = (*SPRINGS, *DAMPERS)
_LEAF_FIELD = {leaf: path for path, leaf in SPRINGS.items()} | {
    table: path for path, (table, _) in DAMPERS.items()
}
# design parameter name (`studies._optimise.PARAMETERS`) → its field
DESIGN_FIELDS = {
    name: _LEAF_FIELD[path.removeprefix("vehicle.")]
    for name, (path, *_) in design_study.PARAMETERS.items()
}
BAND_FIELDS = ("irregularity.shortest_wavelength_m", "irregularity.longest_wavelength_m")

_POS = dict(low=0.0, low_open=True)


def _spring(path: str, text: str) -> Field:
    return Field(path, "kN/m", text, high=1e6, **_POS)


def _damper(path: str, text: str) -> Field:
    # positive: a zero slope would scale the table to zero force (not a damper table)
    return Field(
        path, "kN s/m", f"zero-velocity slope of the {text} (its table scaled)", high=1e6, **_POS
    )


COMFORT_COACH_FIELDS = (
    # static: the time-domain track is sampled over what the run covers (module docstring)
    Field("run.speed_kmh", "km/h", "running speed V", high=1000.0, static=True, **_POS),
    Field(
        "irregularity.case",
        "-",
        "track input: thesis case 1 'vertical' (profile), 2 'lateral' (alignment), "
        "3 'combined' (both), on the left rail",
        kind="choice",
        choices=c6.CASES,
    ),
    Field(
        "irregularity.fra_class",
        "-",
        "FRA track class of both spectra, 1 roughest to 6 smoothest (thesis Table 6.1: 6)",
        kind="int",
        low=1,
        high=6,
    ),
    Field(
        "irregularity.seed",
        "-",
        "jax.random key of the time-domain track realisation",
        kind="int",
        low=0,
        high=2**31 - 1,
    ),
    Field(
        BAND_FIELDS[0],
        "m",
        "shortest wavelength of the track input",
        high=1e3,
        static=True,
        **_POS,
    ),
    Field(
        BAND_FIELDS[1],
        "m",
        "longest wavelength of the track input",
        high=1e4,
        static=True,
        **_POS,
    ),
    _spring("vehicle.k_primary_z_kN_per_m", "primary vertical stiffness K_pz per axle box"),
    _damper("vehicle.c_primary_z_kNs_per_m", "primary vertical damper R_pz, one per axle box"),
    _spring(
        "vehicle.k_secondary_x_kN_per_m", "secondary longitudinal stiffness K_sx per air spring"
    ),
    _spring("vehicle.k_secondary_y_kN_per_m", "secondary lateral stiffness K_sy per air spring"),
    _spring("vehicle.k_secondary_z_kN_per_m", "secondary vertical stiffness K_sz per air spring"),
    _damper("vehicle.c_secondary_y_kNs_per_m", "secondary lateral damper, two per bogie"),
    _damper("vehicle.c_secondary_z_kNs_per_m", "secondary vertical damper, two per bogie"),
    _damper("vehicle.c_yaw_kNs_per_m", "yaw damper, two per bogie"),
    Field(
        "comfort.method",
        "-",
        "how `jaxrail comfort` computes N_MV: 'frequency' (linearised coach, track PSDs) "
        "or 'time' (nonlinear runs on sampled tracks)",
        kind="choice",
        choices=("frequency", "time"),
    ),
    Field(
        "comfort.duration_s",
        "s",
        f"simulated time of a time-domain `jaxrail comfort` run, the first {RUN_IN_S:g} s "
        f"discarded (EN 12299: sixty 5-s blocks, {DEFAULT_DURATION_S:g} s)",
        low=MIN_DURATION_S,
        high=3600.0,
        static=True,
    ),
    Field(
        "comfort.sample_rate_hz",
        "Hz",
        "sampling of the floor accelerations in the time domain (EN 12299: >= 200 Hz)",
        low=MIN_SAMPLE_RATE,
        high=1e4,
        static=True,
    ),
    Field(
        "design.parameters",
        "-",
        "suspension parameters `jaxrail optimise` tunes (k_sz K_sz, k_sy K_sy, k_sx K_sx, "
        "c_sz, c_sy, c_yaw the damper slopes)",
        kind="str_list",
        choices=tuple(design_study.PARAMETERS),
    ),
    Field("design.steps", "-", "Adam steps of `jaxrail optimise`", kind="int", low=1, high=100_000),
    Field(
        "design.learning_rate",
        "-",
        "Adam learning rate in the unconstrained parameters z",
        high=10.0,
        static=True,
        **_POS,
    ),
    Field(
        "design.decay",
        "-",
        "learning rate factor per step",
        low=0.0,
        low_open=True,
        high=1.0,
        static=True,
    ),
    Field(
        "design.highest_speed_kmh",
        "km/h",
        "highest operating speed, the reference of the hunting margin",
        high=1000.0,
        static=True,
        **_POS,
    ),
    Field(
        "design.hunting_margin",
        "-",
        "V_cr >= margin x design.highest_speed_kmh; 0 switches the constraint off",
        low=0.0,
        high=3.0,
        static=True,
    ),
    Field(
        "design.deflection_limit_mm",
        "mm",
        "largest static compression of the air springs; 0 switches the constraint off",
        low=0.0,
        high=1e4,
        static=True,
    ),
    Field(
        "design.objective",
        "-",
        "N_MV over the six floor points: 'worst' point or 'mean', then the mean over the "
        "speeds x cases",
        kind="choice",
        choices=tuple(OBJECTIVES),
    ),
)


# --- presets -------------------------------------------------------------------------------


def comfort_coach_thesis() -> dict[str, Any]:
    """The chapter-6 coach (`presets.chapter6`), 300 km/h (the design study's time-domain
    check speed), case 3 (combined), FRA class 6 over the preset band; the comfort study's
    sampling and solver; the design study's full settings (six parameters, 100 steps, the
    1.1 hunting margin over 350 km/h, 0.3 m static deflection)."""
    k_p, k_s = c6.K_PRIMARY, c6.K_SECONDARY
    springs = {"k_primary_z": k_p[2], "k_secondary_x": k_s[0], "k_secondary_y": k_s[1]}
    springs["k_secondary_z"] = k_s[2]
    vehicle = {
        path.removeprefix("vehicle."): _clean(springs[leaf] / 1e3) for path, leaf in SPRINGS.items()
    }
    vehicle |= {
        path.removeprefix("vehicle."): _clean(c0 / 1e3) for path, (_, c0) in DAMPERS.items()
    }
    solver = comfort_study.SOLVER
    return {
        "vehicle": vehicle,
        "irregularity": {
            "case": "combined",
            "fra_class": c6.FRA_CLASS,
            "seed": THESIS_SEED,
            "shortest_wavelength_m": float(c6.WAVELENGTH_BAND[0]),
            "longest_wavelength_m": float(c6.WAVELENGTH_BAND[1]),
        },
        "run": {
            "speed_kmh": design_study.TIME_DOMAIN_SPEED,
            "duration_ms": RUN_DURATION_MS,
            "save_interval_us": 1e6 / SAMPLE_RATE_HZ,
        },
        "comfort": {
            "method": "frequency",
            "duration_s": DEFAULT_DURATION_S,
            "sample_rate_hz": SAMPLE_RATE_HZ,
        },
        "design": {
            "parameters": list(design_study.FULL_PARAMETERS),
            "steps": design_study.FULL_STEPS,
            "learning_rate": design_study.LEARNING_RATE,
            "decay": design_study.DECAY,
            "highest_speed_kmh": design_study.HIGHEST_SPEED_KMH,
            "hunting_margin": design_study.HUNTING_MARGIN,
            "deflection_limit_mm": _clean(design_study.DEFLECTION_LIMIT * 1e3),
            "objective": "worst",
        },
        "solver": {
            "rtol": solver["rtol"],
            "atol": solver["atol"],
            "dt0_us": _clean(solver["dt0"] * 1e6),
            # as the comfort study's time domain: a 305-s run takes ~1e5 steps
            "max_steps": 2_000_000,
        },
    }


# --- builders ------------------------------------------------------------------------------


def coach_vehicle(v: Mapping[str, Any]) -> ComfortVehicle:
    """`presets.chapter6.comfort_vehicle` with the configured springs and damper slopes
    (traceable in them)."""
    tables = c6.damper_tables()
    changes = {leaf: v[path] * 1e3 for path, leaf in SPRINGS.items()}
    for path, (name, c0) in DAMPERS.items():
        table = tables[name]
        changes[name] = DamperTable(table.velocity, table.force * (v[path] * 1e3 / c0))
    return c6.comfort_vehicle(**changes)


def rail_spectra(v: Mapping[str, Any]) -> RailSpectra:
    """Both components (vertical profile, alignment) of the configured FRA class and band
    on the left rail: `presets.chapter6.rail_spectra("combined")` for the preset."""
    fra = v["irregularity.fra_class"]
    band = (v[BAND_FIELDS[0]], v[BAND_FIELDS[1]])
    return RailSpectra.left_rail(FRAClass(fra, "vertical"), FRAClass(fra, "alignment"), band)


def time_domain_problems(v: Mapping[str, Any]) -> list[str]:
    """Why a case cannot run in the time domain: its track comes from
    `presets.chapter6.sampled_track`, which realises FRA class 6 over the preset band only."""
    problems = []
    band = tuple(float(x) for x in c6.WAVELENGTH_BAND)
    if v["irregularity.fra_class"] != c6.FRA_CLASS:
        problems.append(
            f"irregularity.fra_class = {v['irregularity.fra_class']}: time-domain runs "
            f"(jaxrail run/sweep, comfort.method = 'time') use presets.chapter6.sampled_track, "
            f"which realises FRA class {c6.FRA_CLASS} only; use comfort.method = 'frequency'"
        )
    if (v[BAND_FIELDS[0]], v[BAND_FIELDS[1]]) != band:
        problems.append(
            f"{BAND_FIELDS[0]} = {v[BAND_FIELDS[0]]:g} m, {BAND_FIELDS[1]} = "
            f"{v[BAND_FIELDS[1]]:g} m: time-domain runs use presets.chapter6.sampled_track, "
            f"whose band is {band[0]:g}-{band[1]:g} m; use comfort.method = 'frequency'"
        )
    return problems


@functools.lru_cache(maxsize=8)  # a 305-s track at 350 km/h holds 7.6 MB
def _track(case: str, speed: float, duration: float, seed: int) -> SampledTrackIrregularity:
    # called with concrete values only (never inside a jit trace), so the numbers are
    # those of a plain `sampled_track` call, bit for bit
    return c6.sampled_track(case, speed, duration, key=jax.random.PRNGKey(seed))[0]


def coach_track(v: Mapping[str, Any], duration: float) -> SampledTrackIrregularity:
    """`presets.chapter6.sampled_track(case, V, duration, PRNGKey(seed))` of a concrete case
    (`duration` in s); raises `ConfigError` for a class or band it cannot realise."""
    problems = time_domain_problems(v)
    if problems:
        raise ConfigError(problems)
    speed = float(v["run.speed_kmh"]) / 3.6
    return _track(v["irregularity.case"], speed, float(duration), int(v["irregularity.seed"]))


def coach_system(v: Mapping[str, Any], irregularity=None) -> ComfortVehicleOnTrack:
    """`presets.chapter6.comfort_system` at the configured speed and suspension, on
    `irregularity` (default: perfect track, as the frequency-domain path linearises)."""
    return c6.comfort_system(v["run.speed_kmh"] / 3.6, irregularity, coach_vehicle(v))


def build_comfort_coach(v: Mapping[str, Any]) -> ComfortVehicleOnTrack:
    """The coach of a time-domain run of `run.duration_ms` (module docstring)."""
    return coach_system(v, coach_track(v, v["run.duration_ms"] / 1e3))


# --- checks and metrics --------------------------------------------------------------------


def check_comfort_coach(v: Mapping[str, Any]) -> list[str]:
    """Problems of one concrete case that no single field shows."""
    problems = []
    lo, hi = v[BAND_FIELDS[0]], v[BAND_FIELDS[1]]
    if not lo < hi:
        problems.append(f"{BAND_FIELDS[0]} = {lo:g} m must be below {BAND_FIELDS[1]} = {hi:g} m")
    if v["comfort.method"] == "time":
        problems += time_domain_problems(v)
    return problems


def comfort_coach_metrics(outputs, ts, values) -> dict[str, Metric]:
    """Per floor point: the largest |floor acceleration| and, when the record holds a 5-s
    block after the run-in at >= 200 Hz, the EN 12299 N_MV of the blocks after it."""
    out: dict[str, Metric] = {}
    if "floor_acceleration" not in outputs:
        return out
    coords = {"position": FLOOR_POSITIONS}
    floor = np.asarray(outputs["floor_acceleration"])  # (case, time, 6, 3)
    out["peak_floor_acceleration_ms2"] = Metric(
        np.abs(floor).max(axis=(1, 3)),
        "m/s^2",
        "largest |floor acceleration|",
        ("position",),
        coords,
    )
    rate = 1e6 / float(values["run.save_interval_us"])
    first = int(round(RUN_IN_S * rate))
    if rate >= MIN_SAMPLE_RATE and floor.shape[1] - first >= round(BLOCK_DURATION_S * rate):
        nmv = np.asarray(floor_mean_comfort(floor[:, first:], rate))
        blocks = (floor.shape[1] - first) // round(BLOCK_DURATION_S * rate)
        out["nmv"] = Metric(
            nmv,
            "-",
            f"EN 12299 mean comfort N_MV of {blocks} 5-s blocks after a {RUN_IN_S:g}-s run-in",
            ("position",),
            coords,
        )
    return out


COMFORT_COACH_OUTPUTS = {
    "floor_acceleration": "m/s^2",
    "car_body_acceleration": "m/s^2 or rad/s^2",
    "position": "m",
    "wheel_lateral_force": "N",
    "wheel_vertical_force": "N",
    "wheel_unloading": "-",
    "primary_vertical_damper_force": "N",
    "yaw_damper_force": "N",
    "secondary_lateral_damper_force": "N",
    "secondary_vertical_damper_force": "N",
    "bump_stop_force": "N",
    "displacement": "m or rad (ComfortVehicle coordinates)",
    "velocity": "m/s or rad/s (ComfortVehicle coordinates)",
    "damper_stroke": "m",
}
COMFORT_COACH_DIMS = {
    "floor_acceleration": ("position", "axis"),
    "car_body_acceleration": ("coordinate",),
    "wheel_lateral_force": ("wheelset", "side"),
    "wheel_vertical_force": ("wheelset", "side"),
    "wheel_unloading": ("wheelset", "side"),
    "primary_vertical_damper_force": ("damper",),
    "yaw_damper_force": ("damper",),
    "secondary_lateral_damper_force": ("damper",),
    "secondary_vertical_damper_force": ("damper",),
    "bump_stop_force": ("bogie",),
    "displacement": ("coordinate",),
    "velocity": ("coordinate",),
    "damper_stroke": ("damper",),
}

COMFORT_COACH = register_model(
    ModelKind(
        name="comfort-coach",
        description="50-DOF coach on FRA random track for EN 12299 ride comfort (thesis ch. 6)",
        fields=COMFORT_COACH_FIELDS,
        presets={"thesis": comfort_coach_thesis},
        build=build_comfort_coach,
        output_units=COMFORT_COACH_OUTPUTS,
        output_dims=COMFORT_COACH_DIMS,
        default_outputs=("floor_acceleration",),
        metrics=comfort_coach_metrics,
        check=check_comfort_coach,
    )
)
