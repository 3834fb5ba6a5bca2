"""Which source points drive which mimic site, for the common motion-capture skeletons.

A map is `{site key: [source point names]}`; the site key is the mimic site's name without its
`mimic_` prefix (`knee_r`), and several names are averaged (a joint centre from two markers).
Maps are JSON-serializable, so a lab with its own marker set passes its own file.
"""

from __future__ import annotations

import json
from pathlib import Path

from biomimic.errors import MotionFormatError

SiteMap = dict[str, list[str]]

LIMBS = ("hip", "knee", "ankle", "toe", "shoulder", "elbow", "hand")


def _one_each(names: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    return {limb: (name,) for limb, name in zip(LIMBS, names, strict=True)}


def _bilateral(right: str, left: str, names: dict[str, tuple[str, ...]]) -> SiteMap:
    """`{limb}_r` / `{limb}_l` sites from the source's side prefix and its names per limb."""
    return {
        f"{limb}_{s}": [f"{prefix}{n}" for n in names[limb]]
        for s, prefix in (("r", right), ("l", left))
        for limb in LIMBS
    }


SMPL: SiteMap = {
    "pelvis": ["pelvis"],
    "torso": ["spine3"],
    "head": ["head"],
    **_bilateral(
        "right_",
        "left_",
        _one_each(("hip", "knee", "ankle", "foot", "shoulder", "elbow", "wrist")),
    ),
}

# CMU / Motionbuilder naming, the most common in public BVH collections.
BVH: SiteMap = {
    "pelvis": ["Hips"],
    "torso": ["Spine1"],
    "head": ["Head"],
    **_bilateral("Right", "Left", _one_each(("UpLeg", "Leg", "Foot", "ToeBase", "Arm", "ForeArm", "Hand"))),
}

# Vicon Plug-in Gait marker names. Surface markers sit off the joint centres; the per-site
# offsets fitted on the calibration frame take up that difference.
PLUG_IN_GAIT: SiteMap = {
    "pelvis": ["LASI", "RASI", "LPSI", "RPSI"],
    "torso": ["C7", "T10", "CLAV", "STRN"],
    "head": ["LFHD", "RFHD", "LBHD", "RBHD"],
    **_bilateral(
        "R",
        "L",
        {
            "hip": ("ASI", "THI"),
            "knee": ("KNE",),
            "ankle": ("ANK",),
            "toe": ("TOE",),
            "shoulder": ("SHO",),
            "elbow": ("ELB",),
            "hand": ("WRA", "WRB"),
        },
    ),  # fmt: skip
}

# CMU ASF/AMC bone names; a bone's point is its end, so each joint centre is the end of the bone
# before it (the knee: the end of the femur).
ASF: SiteMap = {
    "pelvis": ["root"],
    "torso": ["lowerback"],
    "head": ["upperneck"],
    **_bilateral("r", "l", _one_each(("hipjoint", "femur", "tibia", "foot", "clavicle", "humerus", "radius"))),
}

DEFAULT_MAPS = {"smpl": SMPL, "bvh": BVH, "c3d": PLUG_IN_GAIT, "asf": ASF}


def _opensim_side(side: str) -> dict[str, list[list[str]]]:
    s = side.upper()
    return {
        f"hip_{side}": [[f"{s}.ASIS", f"{s}.Thigh.Upper"]],
        f"knee_{side}": [[f"{s}.Knee.Lat", f"{s}.Knee.Med"], [f"{s}.Knee.Lat"]],
        f"ankle_{side}": [[f"{s}.Ankle.Lat", f"{s}.Ankle.Med"], [f"{s}.Ankle.Lat"]],
        f"toe_{side}": [[f"{s}.Toe.Tip"]],
        f"shoulder_{side}": [[f"{s}.Acromium"]],
    }


# Other names of a default map's sites, tried in order where a file lacks a point of the default
# group: Plug-in Gait with one sacrum marker instead of the two posterior iliac spines, and the
# marker names of OpenSim's gait2354 / gait2392 example data (`R.ASIS`, `V.Sacral`, ...).
ALTERNATIVES: dict[str, dict[str, list[list[str]]]] = {
    "c3d": {
        "pelvis": [
            ["LASI", "RASI", "SACR"],
            ["R.ASIS", "L.ASIS", "V.Sacral"],
            ["R.ASIS", "L.ASIS", "R.PSIS", "L.PSIS"],
        ],
        "torso": [["Sternum"]],
        "head": [["Top.Head"]],
        **_opensim_side("r"),
        **_opensim_side("l"),
    },
}


def default_map(fmt: str, keys: set[str], points: list[str]) -> SiteMap:
    """The default map of a format family for the sites `keys`, each group the default one or,
    where the file's `points` lack one of its names, the first alternative they hold in full."""
    present = set(points)
    out = {}
    for key, group in DEFAULT_MAPS[fmt].items():
        if key not in keys:
            continue
        if not present.issuperset(group):
            group = next((alt for alt in ALTERNATIVES.get(fmt, {}).get(key, ()) if present.issuperset(alt)), group)
        out[key] = list(group)
    return out


def load_site_map(path: str | Path) -> SiteMap:
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise MotionFormatError(f"{path}: not a readable JSON site map ({exc})") from exc
    if not isinstance(raw, dict) or not raw:
        raise MotionFormatError(f"{path}: a site map is a JSON object {{site: [point names]}}")
    out = {}
    for key, value in raw.items():
        names = [value] if isinstance(value, str) else value
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise MotionFormatError(f"{path}: site {key!r} must map to a point name or a list of them")
        out[key.removeprefix("mimic_")] = names
    return out
