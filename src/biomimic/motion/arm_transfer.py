"""Arms of a whole-body motion onto a body whose trunk is fixed (`bimanual`).

A captured person walks, bends and turns; a fixed-thorax arm model cannot. What it can take is
the arms as the trunk sees them: each arm site (position and segment orientation) expressed in
the source trunk's frame (the body both shoulders hang from), scaled by the ratio of arm lengths
about the shoulders' midpoint, and placed on the target's trunk at rest. The retargeter then
fits the target's joints to those as to any marker set (without its own global scale: the
placement already sized them).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from biomimic.bodies import load_body
from biomimic.bodies.scene import Body
from biomimic.errors import MotionFormatError
from biomimic.motion.kinematics import site_poses
from biomimic.motion.markers import MarkerSet
from biomimic.motion.motion import Motion
from biomimic.motion.retarget import RetargetConfig, Retargeter

# Segment orientations weigh less than for a full-body source (0.05): they keep the forearm's roll
# and the wrist from flipping without pulling the sites off (2.6 cm on the CMU pick-up, 3.7 at 0.05).
ARM_ORIENTATION_COST = 0.02
# Ten times the full-body damping of frame-to-frame change: with the arm held out of the thorax,
# the IK otherwise turned the forearm over in one frame where the limit let go (68 rad/s on the
# CMU pick-up; 17 rad/s with this).
ARM_SMOOTHING_COST = 0.5
ARM_SITES = tuple(f"mimic_{part}_{side}" for side in ("r", "l") for part in ("shoulder", "elbow", "hand"))


def _trunk(model: mujoco.MjModel, site_ids: dict[str, int]) -> int:
    """The nearest body both shoulders hang from."""

    def chain(body: int) -> list[int]:
        out = [body]
        while body:
            body = int(model.body_parentid[body])
            out.append(body)
        return out

    right = chain(int(model.site_bodyid[site_ids["mimic_shoulder_r"]]))
    left = set(chain(int(model.site_bodyid[site_ids["mimic_shoulder_l"]])))
    return next(b for b in right if b in left)


def _yaw(forward: np.ndarray) -> float:
    return float(np.arctan2(forward[1], forward[0]))


def _arm_sites(body: Body) -> dict[str, int]:
    names = [n for n, _ in body.info.mimic_sites]
    missing = [s for s in ARM_SITES if s not in names]
    if missing:
        raise MotionFormatError(f"body {body.info.name!r} has no {', '.join(missing)}: no arms to transfer")
    return {n: body.mimic_site_ids[names.index(n)] for n in ARM_SITES}


def arms_onto_fixed_trunk(motion: Motion, target: Body) -> MarkerSet:
    """The arm sites of `motion` (a body with a free root) as seen from its trunk, placed on the
    trunk of `target` at rest: a marker set named by the target's arm sites, at the motion's rate."""
    source = load_body(motion.body)
    if not source.free_root:
        raise MotionFormatError(f"{motion.body!r} has a fixed trunk already; retarget its sites directly")
    src_sites, dst_sites = _arm_sites(source), _arm_sites(target)
    src_trunk, dst_trunk = _trunk(source.model, src_sites), _trunk(target.model, dst_sites)
    ids = np.array([src_sites[n] for n in ARM_SITES])
    pos, mat = site_poses(source.model, motion.qpos, ids)
    data = mujoco.MjData(source.model)
    trunk_pos, trunk_mat = np.empty((motion.num_frames, 3)), np.empty((motion.num_frames, 3, 3))
    for t, q in enumerate(motion.qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(source.model, data)
        trunk_pos[t], trunk_mat[t] = data.xpos[src_trunk], data.xmat[src_trunk].reshape(3, 3)
    rest_pos, rest_mat, rest_sites = _rest(source.model, src_trunk, ids)
    # Each site in the trunk's frame, expressed as if the trunk stood as it does at rest.
    local = np.einsum("tji,tsj->tsi", trunk_mat, pos - trunk_pos[:, None])
    rest_frame = rest_mat @ local.transpose(0, 2, 1)  # (T, 3, S)
    seen = rest_frame.transpose(0, 2, 1)
    src_mid = (rest_sites[0] + rest_sites[3]) / 2 - rest_pos  # shoulders' midpoint from the trunk, at rest
    dst_ids = np.array([dst_sites[n] for n in ARM_SITES])
    _, _, dst_rest = _rest(target.model, dst_trunk, dst_ids)
    dst_mid = (dst_rest[0] + dst_rest[3]) / 2
    scale = _arm_length(dst_rest) / _arm_length(rest_sites)
    turn = _yaw(np.asarray(target.info.forward_axis)) - _yaw(np.asarray(source.info.forward_axis))
    c, s = np.cos(turn), np.sin(turn)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    placed = dst_mid + scale * (seen - src_mid) @ Rz.T
    # The segments' orientations too: three points per arm leave the forearm's roll and the wrist
    # free, and IK would flip them; the retargeter fits the fixed turn from these segment frames to
    # the target's site frames on its calibration frame.
    turned = Rz @ rest_mat @ np.swapaxes(trunk_mat, -1, -2)[:, None] @ mat
    meta = {"format": "arm_transfer", "source_motion": motion.metadata.get("name", ""), "arm_scale": float(scale)}
    return MarkerSet(motion.fps, list(ARM_SITES), placed, turned, f"arms of {motion.metadata.get('source', '')}", meta)


def _rest(model: mujoco.MjModel, trunk: int, site_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return data.xpos[trunk].copy(), data.xmat[trunk].reshape(3, 3).copy(), data.site_xpos[site_ids].copy()


def _arm_length(sites: np.ndarray) -> float:
    """Mean shoulder-to-hand length over both arms (sites in ARM_SITES order), through the elbow."""
    r = np.linalg.norm(sites[1] - sites[0]) + np.linalg.norm(sites[2] - sites[1])
    left = np.linalg.norm(sites[4] - sites[3]) + np.linalg.norm(sites[5] - sites[4])
    return float((r + left) / 2)


def transfer_arms(sources: list[Path], body: str, out: Path, cfg: RetargetConfig | None = None) -> list[dict]:
    """Each whole-body Motion in `sources` onto `body`'s arms, written to `out` as Motions with a
    quality report and a motion library over them (flagged clips listed, in no split)."""
    from biomimic.motion.dataset import summary_row
    from biomimic.motion.library import write_library

    cfg = cfg or RetargetConfig(
        fit_scale=False,
        orientation_cost=ARM_ORIENTATION_COST,
        smoothing_cost=ARM_SMOOTHING_COST,
        avoid_self_collision=True,
    )
    target = load_body(body)
    retargeter = Retargeter(target, cfg)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for path in sources:
        motion = Motion.load(path)
        name = path.stem
        result = retargeter.retarget(arms_onto_fixed_trunk(motion, target), name=name)
        result.metadata["source"] = str(motion.metadata.get("source", path))
        result.save(out / f"{name}.npz")
        rows.append(summary_row(name, "done", f"{name}.npz", result))
    write_library(out, body, rows, test_fraction=0.0)
    return rows
