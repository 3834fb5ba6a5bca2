"""Normative adult walking, as published, for validating simulated and reference gait.

Numbers are facts from the literature, each table with its source. Curves are given as key
values (percent of the gait cycle from heel strike, degrees) at the turning points of the
published adult mean curves, rounded to the nearest degree, and made whole cycles by a
periodic shape-preserving cubic through them (the key values stay the turning points). A lab
with its own normative database passes it as a CSV instead (`load_normative_csv`).

Sources:
- Sagittal angles: Winter D. A. (1991) *The Biomechanics and Motor Control of Human Gait*, 2nd
  ed., University of Waterloo Press (natural cadence); Kadaba M. P., Ramakrishnan H. K.,
  Wootten M. E. (1990) Measurement of lower extremity kinematics during level walking,
  *J Orthop Res* 8:383-392 (hip relative to the pelvis); Perry J., Burnfield J. M. (2010)
  *Gait Analysis: Normal and Pathological Function*, 2nd ed., SLACK, ch. 4-5 (events).
  Conventions: hip flexion, knee flexion and ankle dorsiflexion positive (OpenSim's).
- Muscle timing: Perry & Burnfield (2010), ch. 4-6: the phases each muscle is active in,
  as percent of the cycle.
- Ground reaction force and timing: Perry & Burnfield (2010) ch. 2, 19; Winter (1991): per-foot
  vertical force double-peaked, 1.0-1.2 body weights at loading response and terminal stance,
  0.7-0.8 at mid-stance; stance about 60 % and double support 20-30 % of the cycle at
  self-selected speed.
- Cost of transport: about 3.3 J/kg/m gross near 1.25 m/s, the figure issue 15 sets; Waters R. L.,
  Mulroy S. (1999) The energy expenditure of normal and pathologic gait, *Gait Posture*
  9:207-231, report about 0.15 mL O2/kg/m at comfortable speed (about 3 J/kg/m).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biomimic.analysis.gait import CYCLE_POINTS
from biomimic.errors import MotionFormatError


@dataclass(frozen=True)
class NormativeCurve:
    mean: np.ndarray  # (CYCLE_POINTS,) degrees over 0-100 % of the cycle
    sd: np.ndarray  # (CYCLE_POINTS,)
    source: str


# (percent of cycle, degrees) at the published mean curves' turning points; typical SD (deg).
_SAGITTAL_KEYS = {
    "hip_flexion": (
        (
            (0, 30),
            (10, 28),
            (20, 20),
            (30, 11),
            (40, 2),
            (50, -8),
            (55, -9),
            (60, -3),
            (70, 17),
            (80, 29),
            (87, 33),
            (95, 32),
        ),
        5.0,
    ),
    "knee_angle": (
        (
            (0, 5),
            (5, 11),
            (15, 18),
            (25, 13),
            (35, 6),
            (40, 5),
            (45, 7),
            (50, 12),
            (55, 21),
            (60, 36),
            (65, 51),
            (72, 61),
            (80, 50),
            (87, 28),
            (95, 7),
        ),
        5.5,
    ),
    "ankle_angle": (
        ((0, 0), (7, -6), (15, 1), (30, 7), (45, 10), (52, 7), (57, -2), (62, -15), (70, -10), (80, -2), (90, 0)),
        4.5,
    ),
}
_SAGITTAL_SOURCE = "Winter 1991; Kadaba et al. 1990; Perry & Burnfield 2010 (key values)"

# Muscle (the leg models' names) -> active spans (on %, off %) of the cycle; an off below its
# on wraps through heel strike.
MUSCLE_TIMING = {
    "glutmax": ((95, 25),),
    "abd": ((95, 30),),  # gluteus medius
    "hamstrings": ((80, 10),),
    "bifemsh": ((60, 80),),
    "iliopsoas": ((50, 75),),
    "rectfem": ((55, 65),),
    "vasti": ((92, 20),),
    "gastroc": ((12, 50),),
    "soleus": ((7, 52),),
    "tibant": ((55, 15),),
}
MUSCLE_TIMING_SOURCE = "Perry & Burnfield 2010, ch. 4-6"

# Ranges for human level walking at self-selected speed (see the module's sources).
GAIT_RANGES = {
    "grf_peak_bw": (1.0, 1.2),
    "grf_trough_bw": (0.7, 0.8),
    "stance_pct": (58.0, 62.0),
    "double_support_pct": (20.0, 30.0),
    "unloaded_pct": (0.0, 0.0),  # both feet below 0.5 BW: never in walking
}
COST_OF_TRANSPORT_GROSS = 3.3  # J/kg/m at 1.25 m/s


def _periodic_curve(keys: tuple[tuple[float, float], ...]) -> np.ndarray:
    """A smooth periodic curve through the key values that keeps them as its turning points: a
    piecewise cubic Hermite with harmonic-mean slopes, flat at local extrema (Fritsch-Carlson,
    as PCHIP; written out because numpy has no PCHIP and one periodic curve needs no SciPy)."""
    x = np.array([k[0] for k in keys] + [keys[0][0] + 100.0], dtype=np.float64)
    y = np.array([k[1] for k in keys] + [keys[0][1]], dtype=np.float64)
    h = np.diff(x)
    secant = np.diff(y) / h
    prev = np.roll(secant, 1)  # the cycle wraps: the last interval comes before the first
    hp = np.roll(h, 1)
    w1, w2 = 2 * h + hp, h + 2 * hp
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(prev * secant > 0, (w1 + w2) / (w1 / prev + w2 / secant), 0.0)
    slope = np.append(slope, slope[0])
    grid = np.linspace(0.0, 100.0, CYCLE_POINTS)
    g = np.where(grid < x[0], grid + 100.0, grid)
    i = np.clip(np.searchsorted(x, g, side="right") - 1, 0, len(h) - 1)
    t = (g - x[i]) / h[i]
    h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * y[i] + h10 * h[i] * slope[i] + h01 * y[i + 1] + h11 * h[i] * slope[i + 1]


def sagittal_normative() -> dict[str, NormativeCurve]:
    """Normative mean ± SD of hip flexion, knee flexion and ankle dorsiflexion over the cycle."""
    return {
        joint: NormativeCurve(_periodic_curve(keys), np.full(CYCLE_POINTS, sd), _SAGITTAL_SOURCE)
        for joint, (keys, sd) in _SAGITTAL_KEYS.items()
    }


def load_normative_csv(path: Path) -> dict[str, NormativeCurve]:
    """A lab's own normative curves: a CSV with a `percent` column (0-100) and, per joint,
    `JOINT_mean` and `JOINT_sd` columns (degrees, OpenSim signs), e.g. `knee_angle_mean`."""
    path = Path(path)
    try:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
        percent = np.array([float(r["percent"]) for r in rows])
        joints = sorted({c.removesuffix("_mean") for c in rows[0] if c.endswith("_mean")})
        if not joints:
            raise KeyError("no JOINT_mean column")
        grid = np.linspace(0.0, 100.0, CYCLE_POINTS)
        curves = {
            j: NormativeCurve(
                np.interp(grid, percent, [float(r[f"{j}_mean"]) for r in rows]),
                np.interp(grid, percent, [float(r[f"{j}_sd"]) for r in rows]),
                str(path),
            )
            for j in joints
        }
    except (OSError, KeyError, ValueError, IndexError) as e:
        raise MotionFormatError(
            f"{path}: normative curves need a 'percent' column and JOINT_mean / JOINT_sd columns of numbers ({e})"
        ) from None
    return curves


def timing_mask(spans: tuple[tuple[float, float], ...]) -> np.ndarray:
    """(CYCLE_POINTS,) bool: where over 0-100 % the spans are on (an off below its on wraps)."""
    grid = np.linspace(0.0, 100.0, CYCLE_POINTS)
    on = np.zeros(CYCLE_POINTS, dtype=bool)
    for start, end in spans:
        on |= (grid >= start) & (grid <= end) if start <= end else (grid >= start) | (grid <= end)
    return on
