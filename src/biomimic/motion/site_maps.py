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

SMPL: SiteMap = {
    "pelvis": ["pelvis"],
    "torso": ["spine3"],
    "head": ["head"],
    **{
        f"{part}_{s}": [f"{side}_{joint}"]
        for s, side in (("r", "right"), ("l", "left"))
        for part, joint in (
            ("hip", "hip"),
            ("knee", "knee"),
            ("ankle", "ankle"),
            ("toe", "foot"),
            ("shoulder", "shoulder"),
            ("elbow", "elbow"),
            ("hand", "wrist"),
        )
    },
}

# CMU / Motionbuilder naming, the most common in public BVH collections.
BVH: SiteMap = {
    "pelvis": ["Hips"],
    "torso": ["Spine1"],
    "head": ["Head"],
    **{
        f"{part}_{s}": [f"{side}{joint}"]
        for s, side in (("r", "Right"), ("l", "Left"))
        for part, joint in (
            ("hip", "UpLeg"),
            ("knee", "Leg"),
            ("ankle", "Foot"),
            ("toe", "ToeBase"),
            ("shoulder", "Arm"),
            ("elbow", "ForeArm"),
            ("hand", "Hand"),
        )
    },
}

# Vicon Plug-in Gait marker names. Surface markers sit off the joint centres; the per-site
# offsets fitted on the calibration frame take up that difference.
PLUG_IN_GAIT: SiteMap = {
    "pelvis": ["LASI", "RASI", "LPSI", "RPSI"],
    "torso": ["C7", "T10", "CLAV", "STRN"],
    "head": ["LFHD", "RFHD", "LBHD", "RBHD"],
    **{
        f"{part}_{s}": [f"{S}{m}" for m in markers]
        for s, S in (("r", "R"), ("l", "L"))
        for part, markers in (
            ("hip", ("ASI", "THI")),
            ("knee", ("KNE",)),
            ("ankle", ("ANK",)),
            ("toe", ("TOE",)),
            ("shoulder", ("SHO",)),
            ("elbow", ("ELB",)),
            ("hand", ("WRA", "WRB")),
        )
    },
}

DEFAULT_MAPS = {"smpl": SMPL, "bvh": BVH, "c3d": PLUG_IN_GAIT}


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
