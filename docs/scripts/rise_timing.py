"""How fast each get-up rises and how far its pelvis travels meanwhile (docs/assist.md: what sets
the held-out 111_10 apart from the training get-ups).

For each motion file: the time at which the root reaches 90 % of its rise (lowest to highest
height over the clip), the root's horizontal travel from the first frame by then, the heights it
rises between, and the pelvis's pitch at the first frame and its most forward (degrees, forward
positive: how far back the sitter starts reclined, how far forward it leans to rise).

    python docs/scripts/rise_timing.py CLIP.npz [CLIP.npz ...]
"""

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from biomimic.motion.motion import Motion


def pelvis_pitch(motion: Motion) -> np.ndarray:
    """(T,) degrees the pelvis's up axis tilts towards its facing (the humanoid's local +x)."""
    return pitch(motion.qpos[:, 3:7])


def pitch(quat: np.ndarray) -> np.ndarray:
    """(T,) the forward tilt (degrees) of root quaternions (T, 4), w first."""
    turn = Rotation.from_quat(quat, scalar_first=True)
    up, facing = turn.apply([0.0, 0.0, 1.0]), turn.apply([1.0, 0.0, 0.0])
    facing = facing[:, :2] / np.linalg.norm(facing[:, :2], axis=1, keepdims=True)
    return np.degrees(np.arctan2((up[:, :2] * facing).sum(1), up[:, 2]))


def rise(motion: Motion, fraction: float = 0.9) -> dict:
    height = motion.qpos[:, 2]
    target = height.min() + fraction * (height.max() - height.min())
    frame = int(np.argmax(height >= target))
    travel = np.linalg.norm(motion.qpos[frame, :2] - motion.qpos[0, :2])
    tilt = pelvis_pitch(motion)
    return {
        "seconds_to_90_percent_rise": round(frame / motion.fps, 2),
        "pelvis_travel_m": round(float(travel), 2),
        "height_m": [round(float(height[0]), 2), round(float(height[frame]), 2)],
        "pelvis_pitch_deg": [round(float(tilt[0])), round(float(tilt.max()))],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("clips", type=Path, nargs="+")
    for path in parser.parse_args().clips:
        print(path.stem, rise(Motion.load(path)))


if __name__ == "__main__":
    main()
