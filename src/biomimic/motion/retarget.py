"""Retargeting: point trajectories from motion capture onto a body's mimic sites, with `mink` IK.

Per clip: (1) map source points onto site keys and resample to the output rate; (2) fit the
subject: one global scale from segment lengths, then per-site offsets (where each marker sits on
its segment, and how the source's segment frames turn from the sites') on a calibration frame or a
static trial; (3) solve IK frame by frame, warm-started, with position/orientation
tasks at the sites, a posture prior, a damping task for frame-to-frame smoothness, the
model's joint limits and its joint-equality couplings; (4) post-process contact: stance feet
pinned in place (skating) and the root height corrected so stance feet touch the floor and no
foot goes through it. The result is a `Motion` at the control rate with a quality report.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import mink
import mujoco
import numpy as np

from biomimic.bodies.registry import independent_joints
from biomimic.bodies.scene import Body, build_spec, compile_spec
from biomimic.errors import MotionFormatError
from biomimic.motion.kinematics import SCALAR_JOINTS, JointCouplings, self_collision_pairs, site_poses
from biomimic.motion.markers import REST_ROTATION, MarkerSet
from biomimic.motion.motion import Motion
from biomimic.motion.quality import QualityThresholds, foot_heights, has_feet, pelvis_tilt, retarget_quality
from biomimic.motion.signals import resample_grid, smooth, true_runs
from biomimic.motion.site_maps import SiteMap
from biomimic.motion.stance_ik import ik_model as sole_site_model

# MarkerSet.metadata['frame'] of points that are a body's own sites (their rotations need no offset).
SITE_FRAMES = "body_sites"

# Segments whose length fixes the subject's scale (pairs of site keys; those present are used).
SCALE_SEGMENTS = (
    ("hip_r", "knee_r"),
    ("knee_r", "ankle_r"),
    ("hip_l", "knee_l"),
    ("knee_l", "ankle_l"),
    ("hip_r", "hip_l"),
    ("shoulder_r", "elbow_r"),
    ("elbow_r", "hand_r"),
    ("shoulder_l", "elbow_l"),
    ("elbow_l", "hand_l"),
)  # fmt: skip  (each within one rigid segment or across a single joint: pose does not change it)


@dataclass
class RetargetConfig:
    """IK and post-processing settings (defaults: the GMR-Fit style pipeline)."""

    fps: float | None = None
    """Output frame rate; None: the body's control rate."""
    position_cost: float = 1.0
    orientation_cost: float = 0.05
    """Used only when the source gives segment orientations (SMPL, BVH)."""
    posture_cost: float = 1e-3
    """Pull towards the model's default pose: resolves redundancy, never dominates the sites."""
    smoothing_cost: float = 0.05
    """Damping of the per-frame change: frame-to-frame smoothness."""
    joint_limits: bool = True
    avoid_self_collision: bool = False
    """Keep the body's parts from moving into each other (mink's collision limit over the pairs
    its simulation collides, `self_collision_pairs`): a reference pose with an arm inside the
    trunk is one no simulated body can reach, and its tracking error stays that deep."""
    equality_constraints: bool = True
    """Keep the model's coupled joints (knee translations, moving via-points) on their couplings."""
    iterations: int = 20
    """Most IK iterations per frame (warm-started frames converge in a few)."""
    calibration_iterations: int = 200
    tolerance: float = 1e-3
    """Stop a frame when the largest joint step is below this (rad or m)."""
    fit_scale: bool = True
    fit_offsets: bool = True
    joint_centres_on_parent: Literal["all", "hips", "none"] = "all"
    """Which joint-centre sites' markers ride on the segment above their joint ('hips': only the
    hips'; 'none': each on its site's own segment): a marker at a joint centre (a BVH joint, a hip
    centre computed from pelvis markers) is a point of that segment, so its fitted offset must
    turn with it. Carried by the thigh instead, a hip offset fitted with the hips flexed turns
    with a seated thigh into height, and the seated pelvis rolls (CMU 111_10)."""
    calibration_frame: int | None = None
    """Frame (at the output rate) the per-site offsets are fitted on; None: the clip's most
    standing-like fully observed frame (legs straightest and most vertical), so a clip that
    starts seated, crouched or mid-stride is calibrated where its pose is known best. A static
    trial (`Retargeter.retarget(static=...)`, `--source.static-trial`) replaces it."""
    level_pelvis: bool = True
    """While the offsets are fitted, hold the pelvis at its standing tilt and obliquity (the
    heading free): left free, pelvis markers that sit off the body's sites tilt the fitted pelvis,
    and the offsets then carry that tilt, and the hips' with it, through the whole clip. Applied
    on a static trial, and on a clip's frame where a free fit finds the pelvis within
    `max_pelvis_tilt_deg` of level (a subject tilted further is left tilted, and flagged). A
    source with segment orientations and a rest pose (BVH, SMPL) says how its pelvis is tilted at
    that frame: the pelvis is held at that tilt instead, whatever the free fit finds."""
    fix_skate: bool = True
    fix_ground: bool = True
    stance_height: float = 0.05
    """Ground fix: the lower foot is in support when within this of its low (m)."""
    contact_height: float = 0.01
    """Skate fix: a heel/toe sole point this close to the floor (m) and ..."""
    contact_speed: float = 0.3
    """... slower than this (m/s) is in contact, and is pinned there."""
    contact_cost: float = 4.0
    """Weight of a pinned sole point relative to a site target."""


# How strongly calibration holds the pelvis level: a 1 degree tilt costs as much as 17 cm of
# site error, so the markers cannot tilt it.
LEVEL_PELVIS_COST = 10.0
# How strongly a static trial holds the joints at the standing pose (the subject's, by protocol).
STANDING_POSTURE_COST = 1.0


@dataclass
class Calibration:
    scale: float
    position_offsets: np.ndarray  # (S, 3) marker minus site, in the frame of the segment the marker rides on
    rotation_offsets: np.ndarray | None  # (S, 3, 3)
    frame: int | None = None  # the clip's calibration frame; None: a static trial
    level_pelvis: bool = False
    source_pelvis_tilt_deg: float | None = None  # the source's forward tilt the pelvis was held at, not level

    def as_dict(self) -> dict:
        return {
            "scale": float(self.scale),
            "max_offset_m": float(np.linalg.norm(self.position_offsets, axis=1).max(initial=0.0)),
            "frame": "static trial" if self.frame is None else int(self.frame),
            "level_pelvis": self.level_pelvis,
            **({} if self.source_pelvis_tilt_deg is None else {"source_pelvis_tilt_deg": self.source_pelvis_tilt_deg}),
        }


def minimal_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) that turns unit vector `a` onto the direction of `b`.
    (MuJoCo's `mju_quatZ2Vec` agrees to rounding for `a` = z, but the IK's redundant spine turns
    rounding into tenths of a radian: the bundled clips were made with this one.)"""
    b = b / np.linalg.norm(b)
    axis, c = np.cross(a, b), float(a @ b)
    if c < -1 + 1e-9:  # opposite: a half turn about any axis normal to a
        n = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        n /= np.linalg.norm(n)
        return 2 * np.outer(n, n) - np.eye(3)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def standing_frame(targets: MarkerSet) -> int:
    """The frame whose legs are straightest and most vertical (hip over ankle), among the frames
    where every target is seen: the one closest to the standing pose; 0 without leg sites."""
    score = np.zeros(targets.num_frames)
    legs = [[f"mimic_{j}_{side}" for j in ("hip", "knee", "ankle")] for side in ("r", "l")]
    legs = [leg for leg in legs if all(n in targets.names for n in leg)]
    if not legs:
        return 0
    for leg in legs:
        hip, knee, ankle = (targets.positions[:, targets.index(n)] for n in leg)
        length = np.linalg.norm(hip - ankle, axis=1)
        straight = length / np.maximum(np.linalg.norm(hip - knee, axis=1) + np.linalg.norm(knee - ankle, axis=1), 1e-9)
        score += straight * (hip - ankle)[:, 2] / np.maximum(length, 1e-9)
    score[~np.isfinite(targets.positions).all(axis=(1, 2))] = -np.inf
    return int(np.argmax(score))


def map_to_sites(markers: MarkerSet, body: Body, site_map: SiteMap, trim_ends: bool = True) -> MarkerSet:
    """Points named by the body's mimic sites, each the mean of its mapped source points seen;
    with `trim_ends` (not for a pair, whose two people share one clock) the frames at either end
    where a mapped site is not seen are cut off (`MarkerSet.combine`)."""
    site_names = [n for n, _ in body.info.mimic_sites]
    groups = {}
    for name in site_names:
        key = name.removeprefix("mimic_")
        if key in site_map:
            groups[name] = site_map[key]
    unknown = [k for k in site_map if f"mimic_{k}" not in site_names]
    if unknown:
        raise MotionFormatError(
            f"site map names sites body {body.info.name!r} does not have: {unknown}; "
            f"its sites: {', '.join(n.removeprefix('mimic_') for n in site_names)}"
        )
    if len(groups) < 3:
        raise MotionFormatError(
            f"only {len(groups)} of {body.info.name!r}'s mimic sites are mapped; IK needs at least 3"
        )
    try:
        return markers.combine(groups, trim_ends=trim_ends)
    except MotionFormatError as exc:
        if "no point named" not in str(exc):
            raise
        raise MotionFormatError(
            f"{exc}. The site map does not fit this file's point names: give one that does with "
            "--source.site-map FILE.json ({site: [point names]}; docs/retargeting.md, "
            "'Which source point drives which site')"
        ) from None


def resample_markers(markers: MarkerSet, fps: float) -> MarkerSet:
    """Linear interpolation of positions; rotations interpolated and re-orthonormalized."""
    if abs(fps - markers.fps) < 1e-9:
        return markers
    i0, w, _ = resample_grid(markers.num_frames, markers.fps, fps)
    w = w[:, None, None]
    pos = (1 - w) * markers.positions[i0] + w * markers.positions[i0 + 1]
    rot = None
    if markers.rotations is not None:
        blend = (1 - w[..., None]) * markers.rotations[i0] + w[..., None] * markers.rotations[i0 + 1]
        u, _, vt = np.linalg.svd(blend)
        rot = u @ vt
    return MarkerSet(fps, list(markers.names), pos, rot, markers.source, dict(markers.metadata))


def self_collision_limits(ik_model: mujoco.MjModel) -> list[mink.CollisionAvoidanceLimit]:
    """mink collision limits over the body's colliding pairs, one per allowed depth (pairs that
    overlap in the default pose may overlap that much). mink keeps only pairs that pass the
    contype/conaffinity test, and models such as MyoSuite's collide through explicit `<pair>`s
    instead, so the IK's own copy of the model is given the bits its pairs need."""
    by_depth: dict[float, list] = {}
    for a, b, depth in self_collision_pairs(ik_model):
        for g in (a, b):
            ik_model.geom_contype[g] |= 1
            ik_model.geom_conaffinity[g] |= 1
        by_depth.setdefault(round(depth, 3), []).append(([a], [b]))
    return [
        mink.CollisionAvoidanceLimit(
            ik_model, pairs, minimum_distance_from_collisions=-depth, collision_detection_distance=0.03
        )
        for depth, pairs in by_depth.items()
    ]


JOINT_CENTRE_TOLERANCE_M = 2e-3


def joint_centre_sites(body: Body, which: str) -> list[str]:
    """The mimic sites whose markers ride on the parent segment (`RetargetConfig.joint_centres_on_parent`):
    sites at a joint of their body (within 2 mm), below the root; 'hips': of those, the hips."""
    if which not in ("hips", "all", "none"):
        raise ValueError(f"joint_centres_on_parent must be 'hips', 'all' or 'none', got {which!r}")
    if which == "none":
        return []
    m, out = body.model, []
    for (name, _), sid in zip(body.info.mimic_sites, body.mimic_site_ids, strict=True):
        b = int(m.site_bodyid[sid])
        j = int(m.body_jntadr[b])
        below_root = j >= 0 and int(m.body_parentid[b]) != 0 and int(m.jnt_type[j]) != mujoco.mjtJoint.mjJNT_FREE
        if below_root and np.linalg.norm(m.site_pos[sid] - m.jnt_pos[j]) < JOINT_CENTRE_TOLERANCE_M:
            out.append(name)
    if which == "hips":
        out = [n for n in out if n.removeprefix("mimic_").startswith("hip")]
    return out


def add_parent_markers(spec: mujoco.MjSpec, body: Body, names: list[str]) -> dict[str, str]:
    """A marker site (`ik_marker_<site>`) on the parent body of each named site, where the site
    is and turned as it is at the model's rest pose; {site: marker}."""
    m, out = body.model, {}
    for name in names:
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
        b = int(m.site_bodyid[sid])
        pos, quat = np.empty(3), np.empty(4)
        mujoco.mju_rotVecQuat(pos, m.site_pos[sid], m.body_quat[b])
        mujoco.mju_mulQuat(quat, m.body_quat[b], m.site_quat[sid])
        marker = f"ik_marker_{name}"
        parent = spec.body(m.body(int(m.body_parentid[b])).name)
        parent.add_site(name=marker, pos=(pos + m.body_pos[b]).tolist(), quat=quat.tolist(), size=[0.005, 0, 0])
        out[name] = marker
    return out


@dataclass
class FrameTasks:
    """The IK's site tasks for one set of targets: `position[k]` tracks target k's point (and,
    for a site tracked at itself, its orientation); `orientation` (k, task) turns the sites whose
    markers ride on the parent segment; `markers`, those markers' position tasks (k)."""

    position: list[mink.FrameTask]
    orientation: list[tuple[int, mink.FrameTask]]
    markers: list[int]


class Retargeter:
    """IK for one body; reusable across clips (the model and tasks are built once)."""

    def __init__(self, body: Body, cfg: RetargetConfig | None = None, thresholds: QualityThresholds | None = None):
        self.body = body
        self.cfg = cfg or RetargetConfig()
        self.thresholds = thresholds or QualityThresholds()
        self.model = body.model
        self.has_feet = has_feet(body)
        self.site_names = [n for n, _ in body.info.mimic_sites]
        self.site_ids = body.mimic_site_ids
        spec = build_spec(body.name)
        self._marker_of = add_parent_markers(spec, body, joint_centre_sites(body, self.cfg.joint_centres_on_parent))
        # Bodies with feet get heel/toe sites on the soles, the contact points the skate fix pins.
        if self.has_feet:
            ik_model, soles = sole_site_model(body, spec)
            self.sole_sites = [n for names in soles.values() for n in names]
        else:
            ik_model, self.sole_sites = compile_spec(spec), []
        # Coupled joints are set by their couplings; their declared ranges are not limits for IK.
        dependent = sorted(set(range(ik_model.njnt)) - set(independent_joints(ik_model)))
        ik_model.jnt_limited[dependent] = 0
        self.ik_model = ik_model
        limited = [j for j in np.flatnonzero(ik_model.jnt_limited) if int(ik_model.jnt_type[j]) in SCALAR_JOINTS]
        self._limited_adr = ik_model.jnt_qposadr[limited]
        self._limited_lo, self._limited_hi = ik_model.jnt_range[limited, 0], ik_model.jnt_range[limited, 1]
        self.configuration = mink.Configuration(ik_model)
        self.limits = [mink.ConfigurationLimit(ik_model)] if self.cfg.joint_limits else []
        if self.cfg.avoid_self_collision:
            self.limits += self_collision_limits(ik_model)
        self.equality = (
            mink.EqualityConstraintTask(ik_model, cost=100.0)
            if self.cfg.equality_constraints and ik_model.neq
            else None
        )
        self.couplings = JointCouplings(ik_model)
        # Where each site's marker is placed and tracked (itself, or its parent-segment marker).
        self._ik_site_ids = [
            mujoco.mj_name2id(ik_model, mujoco.mjtObj.mjOBJ_SITE, self._marker_of.get(n, n)) for n in self.site_names
        ]
        self._site_pos0 = ik_model.site_pos.copy()
        self._site_quat0 = ik_model.site_quat.copy()
        self.posture = mink.PostureTask(ik_model, cost=self.cfg.posture_cost)
        self.posture.set_target(ik_model.qpos0)
        self.damping = mink.DampingTask(ik_model, cost=self.cfg.smoothing_cost)
        self.fps = self.cfg.fps or body.control_hz
        self.self_pairs = self_collision_pairs(self.model)  # for each clip's quality report
        self.forward_axis = np.asarray(body.info.forward_axis, dtype=np.float64)

    # --- IK ------------------------------------------------------------------------------
    def _frame_tasks(self, names: list[str], weights: np.ndarray, with_rotation: bool) -> FrameTasks:
        """One position task per target, at its marker; orientation only for the body's own
        sites (sole pins are points), on the site itself where its marker rides on the parent."""
        ori = self.cfg.orientation_cost if with_rotation else 0.0
        position, orientation, markers = [], [], []
        for k, (n, w) in enumerate(zip(names, weights, strict=True)):
            marker = self._marker_of.get(n, n)
            own = ori if n in self.site_names and marker == n else 0.0
            cost = self.cfg.position_cost * w
            position.append(mink.FrameTask(marker, "site", position_cost=cost, orientation_cost=own))
            if marker != n:
                markers.append(k)
                if ori:
                    orientation.append((k, mink.FrameTask(n, "site", position_cost=0.0, orientation_cost=ori)))
        return FrameTasks(position, orientation, markers)

    def _solve_frame(self, tasks: FrameTasks, pos, rot, iterations: int, smooth: bool, priors: tuple = ()) -> None:
        for k, task in enumerate(tasks.position):
            R = mink.SO3.from_matrix(rot[k]) if rot is not None else mink.SO3.identity()
            task.set_target(mink.SE3.from_rotation_and_translation(R, pos[k]))
        for k, task in tasks.orientation:
            task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rot[k]), pos[k]))
        active = tasks.position + [t for _, t in tasks.orientation] + [self.posture, *priors]
        if smooth:
            active.append(self.damping)
        if self.equality is not None:
            active.append(self.equality)
        q = self.configuration.q
        for _ in range(iterations):
            for k in tasks.markers:  # a point: its target turned as it is, so the error is a pure translation
                task = tasks.position[k]
                R = self.configuration.get_transform_frame_to_world(task.frame_name, "site").rotation()
                task.set_target(mink.SE3.from_rotation_and_translation(R, pos[k]))
            v = mink.solve_ik(self.configuration, active, 1.0, "daqp", damping=1e-4, limits=self.limits)
            q_new = q.copy()
            mujoco.mj_integratePos(self.ik_model, q_new, v, 1.0)
            if self.equality is not None:
                self.couplings.apply(q_new)
            if self.cfg.joint_limits:  # the QP keeps steps inside limits up to round-off; clip that
                q_new = self._clip_limits(q_new)
            step = np.abs(v).max()
            self.configuration.update(q_new)
            q = q_new
            if step < self.cfg.tolerance:
                break

    def _clip_limits(self, q: np.ndarray) -> np.ndarray:
        q[self._limited_adr] = np.clip(q[self._limited_adr], self._limited_lo, self._limited_hi)
        return q

    def _initial_pose(self, names: list[str], pos: np.ndarray) -> np.ndarray:
        """qpos0 moved to the target pelvis and turned to face the targets' heading (from the
        hips, else the shoulders), so the first solve starts in the right basin."""
        q = self.ik_model.qpos0.copy()
        if not self.body.free_root:
            return q
        data = mujoco.MjData(self.model)  # the body's own sites (`site_ids` index the body's model, not the IK's)
        mujoco.mj_kinematics(self.model, data)
        for left, right in (("mimic_hip_l", "mimic_hip_r"), ("mimic_shoulder_l", "mimic_shoulder_r")):
            if left in names and right in names and left in self.site_names:
                src = pos[names.index(left)] - pos[names.index(right)]
                mdl = (
                    data.site_xpos[self.site_ids[self.site_names.index(left)]]
                    - data.site_xpos[self.site_ids[self.site_names.index(right)]]
                )
                yaw = np.arctan2(src[1], src[0]) - np.arctan2(mdl[1], mdl[0])
                mujoco.mju_mulQuat(q[3:7], np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]), q[3:7].copy())
                break
        if "mimic_pelvis" in names:
            q[:3] = pos[names.index("mimic_pelvis")]
        return q

    def solve(
        self,
        targets: MarkerSet,
        weights: np.ndarray | None = None,
        init: np.ndarray | None = None,
        start_frame: int | None = None,
    ) -> np.ndarray:
        """(T, nq) poses tracking `targets` (named by mimic sites), warm-started frame to frame
        forwards from `start_frame` (the calibration frame) and then backwards from it. With
        `init`, each frame starts from `init[t]` instead (a second, refining pass)."""
        c = (self.cfg.calibration_frame or 0) if start_frame is None else start_frame
        names = targets.names
        weights = np.ones(len(names)) if weights is None else weights
        with_rot = targets.rotations is not None and self.cfg.orientation_cost > 0
        tasks = self._frame_tasks(names, weights if weights.ndim == 1 else weights[0], with_rot)
        T = targets.num_frames
        out = np.empty((T, self.model.nq))
        for t in list(range(c, T)) + list(range(c - 1, -1, -1)):
            if t == c:
                start = init[t] if init is not None else self._initial_pose(names, targets.positions[t])
                self.configuration.update(start)
                iters, smooth = self.cfg.calibration_iterations, False
            else:
                if t == c - 1:  # turning back: continue from the calibration frame
                    self.configuration.update(out[c])
                if init is not None:
                    self.configuration.update(init[t])
                iters, smooth = self.cfg.iterations, True
            if weights.ndim == 2:
                for task, w in zip(tasks.position, weights[t], strict=True):
                    task.set_position_cost(self.cfg.position_cost * w)
            rot = targets.rotations[t] if with_rot else None
            self._solve_frame(tasks, targets.positions[t], rot, iters, smooth)
            out[t] = self.configuration.q
        return out

    # --- calibration ---------------------------------------------------------------------
    def fit_scale(self, targets: MarkerSet) -> float:
        data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, data)
        model_len = source_len = 0.0
        for a, b in SCALE_SEGMENTS:
            na, nb = f"mimic_{a}", f"mimic_{b}"
            if na in targets.names and nb in targets.names:
                ia, ib = self.site_names.index(na), self.site_names.index(nb)
                model_len += np.linalg.norm(data.site_xpos[self.site_ids[ia]] - data.site_xpos[self.site_ids[ib]])
                seg = targets.positions[:, targets.index(na)] - targets.positions[:, targets.index(nb)]
                source_len += float(np.median(np.linalg.norm(seg, axis=1)))
        if source_len <= 0:
            return 1.0
        return model_len / source_len

    def calibrate(
        self, targets: MarkerSet, frame: int = 0, static: MarkerSet | None = None
    ) -> tuple[MarkerSet, Calibration]:
        """Scale the targets to the body, then fit per-site offsets: what the body's sites cannot
        reach is a systematic difference of skeletons (and of marker placement). Fitted on the
        clip's `frame` with the pelvis held level, or on a `static` trial (the same sites, the
        subject standing) with every joint held at the standing pose, as gait labs calibrate."""
        names = targets.names
        self.ik_model.site_pos[:] = self._site_pos0  # the body's own sites, not the last clip's markers
        scale = self.fit_scale(static if static is not None else targets) if self.cfg.fit_scale else 1.0
        scaled = MarkerSet(
            targets.fps, names, targets.positions * scale, targets.rotations, targets.source, targets.metadata
        )
        offsets = np.zeros((len(names), 3))
        rot_offsets, source_tilt = None, None
        level = self.cfg.level_pelvis and self.body.free_root
        if self.cfg.fit_offsets:
            if static is not None:
                if list(static.names) != list(names):
                    raise MotionFormatError(
                        f"the static trial sees sites {static.names}, the clip {names}: give both the same site map"
                    )
                source_pos = np.nanmean(static.positions, axis=0) * scale
                source_rot = None if static.rotations is None else static.rotations[static.num_frames // 2]
            else:
                source_pos = scaled.positions[frame]
                source_rot = None if targets.rotations is None else targets.rotations[frame]
            one = MarkerSet(targets.fps, names, np.stack([source_pos, source_pos]), None, targets.source)
            H = self._marker_heading(one)[0]
            standing = static is not None
            swing = None if static is not None else self._source_pelvis_swing(targets, frame)
            if level and swing is not None:
                # The source measured the pelvis's tilt (its orientation against its rest pose):
                # site positions alone hardly constrain it (a pelvis turned about the hip axis
                # moves no hip site, the lumbar joints make up the rest), so a free fit may tilt
                # it tens of degrees either way, and the orientation offsets then carry that tilt
                # through the whole clip.
                q = self._calibration_pose(names, source_pos, swing @ H, standing)
                source_tilt = float(pelvis_tilt(self.model, q[None], self.forward_axis)[0])
            else:
                q = self._calibration_pose(names, source_pos, None, standing)
                # Levelled only where the free fit finds the pelvis near level (marker placement);
                # a subject tilted further is tilted, and its report says so.
                tilt = pelvis_tilt(self.model, q[None], self.forward_axis)
                level = level and (standing or abs(float(tilt[0])) <= self.thresholds.max_pelvis_tilt_deg)
                if level:
                    q = self._calibration_pose(names, source_pos, H, standing)
            ids = [self.site_ids[self.site_names.index(n)] for n in names]
            pos, mat = site_poses(self.model, q[None], np.array(ids))
            carrier = self._carrier_frames(names, q[None])[0]
            offsets = np.einsum("sji,sj->si", carrier, source_pos - pos[0])  # world -> each marker's frame
            if source_rot is not None and targets.metadata.get("frame") != SITE_FRAMES:
                # Source segment frames differ from the body's site frames by a fixed rotation.
                rot_offsets = np.swapaxes(source_rot, -1, -2) @ mat[0]
        calib = Calibration(scale, offsets, rot_offsets, None if static is not None else frame, level, source_tilt)
        self._place_markers(names, offsets)
        if rot_offsets is not None:
            scaled = MarkerSet(targets.fps, names, scaled.positions, scaled.rotations @ rot_offsets, targets.source,
                               targets.metadata)  # fmt: skip
        return scaled, calib

    def _source_pelvis_swing(self, targets: MarkerSet, frame: int) -> np.ndarray | None:
        """The rotation (3, 3, world) that tilts the vertical to where the source's pelvis
        segment has its rest pose's vertical at `frame`: the pelvis tilt and obliquity the source
        measured, its heading left out. None where the source has no orientations, no rest pose
        (`REST_ROTATION`) or no point on the body's root segment."""
        rest = targets.metadata.get(REST_ROTATION)
        if targets.rotations is None or rest is None or not self.body.free_root:
            return None
        root = int(self.model.jnt_bodyid[0])
        bodies = [self.model.site_bodyid[self.site_ids[self.site_names.index(n)]] for n in targets.names]
        on_root = [k for k, b in enumerate(bodies) if b == root]
        if not on_root:
            return None
        up = targets.rotations[frame, on_root[0]] @ np.asarray(rest).T @ np.array([0.0, 0.0, 1.0])
        return minimal_rotation(np.array([0.0, 0.0, 1.0]), up)

    def _calibration_pose(self, names: list[str], pos: np.ndarray, heading: np.ndarray | None, standing: bool):
        """The pose fitted to one frame's sites by position, with the pelvis held at `heading`
        times its standing orientation (a yaw, or a yaw then the source's tilt; None: free) and,
        for a static trial, the joints at the standing pose."""
        priors = []
        if heading is not None:
            root = int(self.ik_model.jnt_bodyid[0])
            data = mujoco.MjData(self.ik_model)
            mujoco.mj_kinematics(self.ik_model, data)
            level = mink.FrameTask(self.ik_model.body(root).name, "body", position_cost=0.0,
                                   orientation_cost=LEVEL_PELVIS_COST)  # fmt: skip
            level.set_target(mink.SE3.from_rotation(mink.SO3.from_matrix(heading @ data.xmat[root].reshape(3, 3))))
            priors.append(level)
        if standing:
            posture = mink.PostureTask(self.ik_model, cost=STANDING_POSTURE_COST)
            posture.set_target(self.ik_model.qpos0)
            priors.append(posture)
        tasks = self._frame_tasks(names, np.ones(len(names)), False)
        self.configuration.update(self._initial_pose(names, pos))
        self._solve_frame(tasks, pos, None, self.cfg.calibration_iterations, False, tuple(priors))
        return self.configuration.q.copy()

    def _carrier_frames(self, names: list[str], qpos: np.ndarray) -> np.ndarray:
        """(T, S, 3, 3) frames of the segments each named site's marker rides on (its offset's frame)."""
        ids = np.array([self._ik_site_ids[self.site_names.index(n)] for n in names])
        return site_poses(self.ik_model, qpos, ids)[1]

    def _place_markers(self, names: list[str], offsets: np.ndarray) -> None:
        """Move the IK model's sites named by `names` to where the markers sit on their segments
        (`offsets` in each marker's frame), as a lab places model markers when it scales a model;
        IK then tracks the markers with them, and the body's own sites follow the segments."""
        for name, offset in zip(names, offsets, strict=True):
            k = self._ik_site_ids[self.site_names.index(name)]
            shift = np.empty(3)
            mujoco.mju_rotVecQuat(shift, offset, self._site_quat0[k])
            self.ik_model.site_pos[k] += shift
            self.ik_model.site_sameframe[k] = 0  # else MuJoCo keeps a site that sat on its body's frame there

    def site_targets(self, targets: MarkerSet, qpos: np.ndarray, calibration: Calibration) -> MarkerSet:
        """Where the body's own sites are meant to be at `qpos`: each marker less its offset on
        the segment, turned with the segment (what the quality report measures against)."""
        if not calibration.position_offsets.any():
            return targets
        mat = self._carrier_frames(targets.names, qpos)
        pos = targets.positions - np.einsum("tsij,sj->tsi", mat, calibration.position_offsets)
        return MarkerSet(targets.fps, targets.names, pos, targets.rotations, targets.source, targets.metadata)

    def _marker_heading(self, targets: MarkerSet) -> np.ndarray:
        """(T, 3, 3) yaw rotations of the subject, from its left-right hip (else shoulder) line:
        the heading the level pelvis of the calibration keeps."""
        T = targets.num_frames
        left0 = np.cross(np.array([0.0, 0.0, 1.0]), self.forward_axis)  # the body's left at qpos0
        for left, right in (("mimic_hip_l", "mimic_hip_r"), ("mimic_shoulder_l", "mimic_shoulder_r")):
            if left in targets.names and right in targets.names:
                lateral = targets.positions[:, targets.index(left)] - targets.positions[:, targets.index(right)]
                yaw = np.arctan2(lateral[:, 1], lateral[:, 0]) - np.arctan2(left0[1], left0[0])
                c, s = np.cos(yaw), np.sin(yaw)
                H = np.zeros((T, 3, 3))
                H[:, 0, 0], H[:, 0, 1], H[:, 1, 0], H[:, 1, 1], H[:, 2, 2] = c, -s, s, c, 1.0
                return H
        return np.broadcast_to(np.eye(3), (T, 3, 3))

    # --- contact post-processing ----------------------------------------------------------
    def sole_positions(self, qpos: np.ndarray) -> np.ndarray:
        """(T, P, 3) world positions of the heel/toe sole points along `qpos`."""
        ids = [mujoco.mj_name2id(self.ik_model, mujoco.mjtObj.mjOBJ_SITE, n) for n in self.sole_sites]
        return site_poses(self.ik_model, qpos, np.array(ids))[0]

    def pin_contacts(self, targets: MarkerSet, qpos: np.ndarray) -> tuple[MarkerSet, np.ndarray]:
        """Targets extended by the sole points: a point that is low and slow for a few frames is in
        contact, and is held at its mean floor position over that contact; per-frame weights switch
        each pin on only during its contacts."""
        soles = self.sole_positions(qpos)
        T, P = soles.shape[:2]
        speed = np.zeros((T, P))
        speed[1:] = np.linalg.norm(np.diff(soles[..., :2], axis=0), axis=-1) * self.fps
        speed[0] = speed[1]
        contact = (soles[..., 2] < self.cfg.contact_height) & (speed < self.cfg.contact_speed)
        pins = soles.copy()
        pins[..., 2] = 0.0
        weights = np.zeros((T, P))
        for k in range(P):
            for a, b in true_runs(contact[:, k]):
                if b - a >= 3:
                    pins[a:b, k, :2] = soles[a:b, k, :2].mean(axis=0)
                    weights[a:b, k] = self.cfg.contact_cost
        names = list(targets.names) + self.sole_sites
        pos = np.concatenate([targets.positions, pins], axis=1)
        rot = None
        if targets.rotations is not None:
            rot = np.concatenate([targets.rotations, np.broadcast_to(np.eye(3), (T, P, 3, 3))], axis=1)
        all_weights = np.concatenate([np.ones((T, len(targets.names))), weights], axis=1)
        return MarkerSet(targets.fps, names, pos, rot, targets.source, targets.metadata), all_weights

    def fix_ground(self, qpos: np.ndarray) -> np.ndarray:
        """Move the root vertically: the lower foot touches z = 0 in stance, no foot goes below."""
        heights = foot_heights(self.model, qpos).min(axis=1)  # lowest point of either foot
        support = heights < np.percentile(heights, 20) + self.cfg.stance_height
        dz = np.where(support, -heights, np.nan)
        t = np.arange(len(dz))
        ok = np.isfinite(dz)
        dz = np.interp(t, t[ok], dz[ok]) if ok.any() else -heights
        dz = smooth(dz, 2.0)
        dz = np.maximum(dz, -heights)  # never through the floor
        out = qpos.copy()
        out[:, 2] += dz
        return out

    # --- the pipeline ------------------------------------------------------------------------
    def retarget(
        self, markers: MarkerSet, site_map: SiteMap | None = None, name: str = "", static: MarkerSet | None = None
    ) -> Motion:
        """A Motion for this body from source `markers` (already named by mimic site when
        `site_map` is None), with calibration and quality in its metadata; `static`, the same
        subject's standing trial with the same points, calibrates instead of a frame of the clip."""
        sites = map_to_sites(markers, self.body, site_map) if site_map is not None else markers
        sites = resample_markers(sites, self.fps)
        frame = self.cfg.calibration_frame
        if frame is None:
            frame = standing_frame(sites)
        elif not 0 <= frame < sites.num_frames:
            raise MotionFormatError(
                f"calibration frame {frame} is outside the clip's {sites.num_frames} frames (at {self.fps:g} fps)"
            )
        if static is not None:
            static = map_to_sites(static, self.body, site_map) if site_map is not None else static
        targets, calib = self.calibrate(sites, frame, static)
        qpos = self.solve(targets, start_frame=frame)
        pin_to = targets
        if self.has_feet and self.cfg.fix_ground:
            grounded = self.fix_ground(qpos)
            # The pinned solve tracks the targets where the ground fix moved the body to: pulled
            # back to the unmoved targets, the legs would bend against the pinned soles.
            lift = (grounded[:, 2] - qpos[:, 2])[:, None, None] * np.array([0.0, 0.0, 1.0])
            pin_to = MarkerSet(targets.fps, targets.names, targets.positions + lift, targets.rotations,
                               targets.source, targets.metadata)  # fmt: skip
            qpos = grounded
        if self.has_feet and self.cfg.fix_skate:
            pinned, weights = self.pin_contacts(pin_to, qpos)
            qpos = self.solve(pinned, weights, init=qpos, start_frame=frame)
            if self.cfg.fix_ground:
                qpos = self.fix_ground(qpos)
        metadata = {
            "name": name,
            "source": markers.source,
            "source_format": markers.metadata.get("format", ""),
            "source_fps": markers.fps,
            "retarget": asdict(self.cfg),
            "calibration": calib.as_dict(),
        }
        if "trimmed_frames" in sites.metadata:  # source frames kept: the ends not every site was seen in
            metadata["source_frames_kept"] = sites.metadata["trimmed_frames"]
        changed_by_source_options = ("source_frames", "belt_speed_m_s", "belt_axis", "scoot", "recline")
        for key in changed_by_source_options:
            if key in markers.metadata:
                metadata[key] = markers.metadata[key]
        return self.make_motion(qpos, self.site_targets(targets, qpos, calib), metadata)

    def make_motion(self, qpos: np.ndarray, targets: MarkerSet, metadata: dict) -> Motion:
        """A Motion at the output rate from solved poses, with the quality report (measured
        against `targets`, the sites the poses should reach) added to `metadata`."""
        motion = Motion.from_poses(self.body, qpos, self.fps, metadata)
        motion.metadata["quality"] = retarget_quality(
            self.model, qpos, self.fps, motion.site_pos, targets, self.site_names, self.thresholds,
            self.has_feet, self.forward_axis, motion.qvel, self.self_pairs,
        ).as_dict()  # fmt: skip
        return motion
