"""How far a retargeted CMU clip's hip line rolls off the capture's (docs/retargeting.md).

For each BVH in ../shared/data/cmu and each `--retarget.joint-centres-on-parent` setting: the
roll (degrees, about the forward axis) of the humanoid's hip-site line (left minus right) less the
BVH's `LeftUpLeg`-`RightUpLeg` line, frame by frame at the output rate, over the first second (the
seated part of a get-up) and the whole clip, with the site RMSE.

    python docs/scripts/bvh_hip_roll.py [--out docs/results/humanoid-prior/hip_roll.json]
"""

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

from biomimic.motion.bvh import load_bvh
from biomimic.motion.dataset import ClipConverter, DatasetConfig
from biomimic.motion.retarget import RetargetConfig

CMU = Path(__file__).resolve().parents[3] / "shared" / "data" / "cmu"


def roll_deg(line: np.ndarray) -> np.ndarray:
    return np.degrees(np.arcsin(line[..., 2] / np.linalg.norm(line, axis=-1)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--cmu", type=Path, default=CMU)
    args = parser.parse_args()
    warnings.filterwarnings("ignore")  # the CMU rest-pose frame, left out
    rows = []
    for which in ("none", "hips", "all"):
        conv = ClipConverter(DatasetConfig(body="humanoid", retarget=RetargetConfig(joint_centres_on_parent=which)))
        names = conv.retargeter.site_names
        left, right = names.index("mimic_hip_l"), names.index("mimic_hip_r")
        for path in sorted(args.cmu.glob("*.bvh")):
            motion = conv.convert(path, path.stem)[0][1]
            source = load_bvh(path)  # frame 0 (the rest pose) left out, as the retargeter does
            step = source.fps / motion.fps
            frames = np.minimum(np.round(np.arange(motion.num_frames) * step).astype(int), source.num_frames - 1)
            hips = source.positions[frames]
            err = roll_deg(motion.site_pos[:, left] - motion.site_pos[:, right]) - roll_deg(
                hips[:, source.names.index("LeftUpLeg")] - hips[:, source.names.index("RightUpLeg")]
            )
            first = err[: int(round(motion.fps)) + 1]
            rows.append({
                "joint_centres_on_parent": which, "clip": path.stem,
                "site_rmse_m": round(motion.metadata["quality"]["site_rmse_m"], 4),
                "roll_error_first_second_mean_deg": round(float(first.mean()), 1),
                "roll_error_first_second_max_deg": round(float(np.abs(first).max()), 1),
                "roll_error_max_deg": round(float(np.abs(err).max()), 1),
            })  # fmt: skip
            print(*(f"{k}={v}" for k, v in rows[-1].items()))
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
