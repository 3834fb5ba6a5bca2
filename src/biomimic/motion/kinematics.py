"""Kinematic helpers over a model and a batch of poses: coupled joints, sites, foot contact points."""

from __future__ import annotations

import mujoco
import numpy as np

# Hinge and slide joints: one qpos value each. (Compare as int: a numpy int32 is not `in` a tuple of enums.)
SCALAR_JOINTS = (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE))


def axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations by `angle` (rad) about coordinate axis `axis` (0: x, 1: y, 2: z)."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(np.shape(angle) + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j], R[..., j, i], R[..., j, j] = c, -s, s, c
    return R


class JointCouplings:
    """Every joint driven by an active joint-equality constraint, evaluated for a batch of poses.

    MuJoCo's joint coupling is `y - y0 = a0 + a1 (x - x0) + ... + a4 (x - x0)^4` with y0, x0
    the joints' qpos0. Knee translations and moving muscle via-points are coupled this way, so a
    pose that sets only the anatomical angles must complete them to be consistent. Built once
    per model: the retargeter applies it after every IK step.
    """

    def __init__(self, model: mujoco.MjModel):
        eqs = [i for i in range(model.neq) if model.eq_type[i] == mujoco.mjtEq.mjEQ_JOINT and model.eq_active0[i]]
        self.y_adr = np.array([model.jnt_qposadr[model.eq_obj1id[i]] for i in eqs], dtype=np.int64)
        driver = [model.eq_obj2id[i] for i in eqs]
        self.has_driver = np.array([d >= 0 for d in driver], dtype=bool)
        self.x_adr = np.array([model.jnt_qposadr[d] if d >= 0 else 0 for d in driver], dtype=np.int64)
        self.coef = np.array([model.eq_data[i, :5] for i in eqs]).reshape(-1, 5)
        self.y0 = model.qpos0[self.y_adr]
        self.x0 = model.qpos0[self.x_adr]

    def apply(self, qpos: np.ndarray) -> np.ndarray:
        """Set the driven joints of `qpos` (..., nq) in place, in constraint order (a driven joint
        may drive another)."""
        if not len(self.y_adr):
            return qpos
        if qpos.ndim == 1 and len(set(self.y_adr.tolist()) & set(self.x_adr[self.has_driver].tolist())) == 0:
            dx = np.where(self.has_driver, qpos[self.x_adr] - self.x0, 0.0)
            poly = self.coef[:, 4]
            for k in (3, 2, 1, 0):
                poly = poly * dx + self.coef[:, k]
            qpos[self.y_adr] = self.y0 + np.where(self.has_driver, poly, self.coef[:, 0])
            return qpos
        for e in range(len(self.y_adr)):
            if not self.has_driver[e]:
                qpos[..., self.y_adr[e]] = self.y0[e] + self.coef[e, 0]
                continue
            dx = qpos[..., self.x_adr[e]] - self.x0[e]
            qpos[..., self.y_adr[e]] = self.y0[e] + np.polyval(self.coef[e, ::-1], dx)
        return qpos


def apply_joint_equalities(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """Set every joint driven by a joint-equality constraint from its driver, in place."""
    return JointCouplings(model).apply(qpos)


def site_poses(model: mujoco.MjModel, qpos: np.ndarray, site_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T, S, 3) and rotation matrices (T, S, 3, 3) of `site_ids` per pose."""
    data = mujoco.MjData(model)
    pos = np.empty((qpos.shape[0], len(site_ids), 3))
    mat = np.empty((qpos.shape[0], len(site_ids), 3, 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[t] = data.site_xpos[site_ids]
        mat[t] = data.site_xmat[site_ids].reshape(-1, 3, 3)
    return pos, mat


def site_positions(model: mujoco.MjModel, qpos: np.ndarray, site_ids: np.ndarray) -> np.ndarray:
    """World positions (T, S, 3) of `site_ids` for each pose in `qpos` (T, nq)."""
    return site_poses(model, qpos, site_ids)[0]


def collision_geoms(model: mujoco.MjModel, body_prefixes: tuple[str, ...]) -> np.ndarray:
    """Colliding geoms on bodies whose names start with one of `body_prefixes`."""
    ids = [
        g
        for g in range(model.ngeom)
        if (model.geom_contype[g] or model.geom_conaffinity[g])
        and model.body(model.geom_bodyid[g]).name.startswith(body_prefixes)
    ]
    return np.array(ids, dtype=np.int64)


def _dof_chain(model: mujoco.MjModel, body: int) -> frozenset[int]:
    dofs: set[int] = set()
    while body > 0:
        dofs.update(range(model.body_dofadr[body], model.body_dofadr[body] + model.body_dofnum[body]))
        body = model.body_parentid[body]
    return frozenset(dofs)


def self_collision_pairs(model: mujoco.MjModel) -> list[tuple[int, int, float]]:
    """(geom, geom, allowed depth) for each pair of a body's parts that its simulation collides
    (explicit `<pair>`s, and contype/conaffinity under MuJoCo's parent and exclude filters) and
    that a pose can move against each other (not welded together), the floor aside. The allowed
    depth is how far the pair overlaps in the default pose (MyoSuite's humerus sits 2 cm into the
    thorax by design), 0 for pairs apart there. Written here because mink's collision limit takes
    pairs but does not say which of a model's are real."""
    filter_parent = not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    excluded = set(model.exclude_signature.tolist())
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    chains = {b: _dof_chain(model, b) for b in set(model.geom_bodyid[geoms].tolist())}

    def filtered(a: int, b: int) -> bool:
        ba, bb = int(model.geom_bodyid[a]), int(model.geom_bodyid[b])
        return (
            not (model.geom_contype[a] & model.geom_conaffinity[b] or model.geom_contype[b] & model.geom_conaffinity[a])
            or (filter_parent and (model.body_parentid[ba] == bb or model.body_parentid[bb] == ba))
            or ((min(ba, bb) << 16) + max(ba, bb)) in excluded
        )

    candidates = {tuple(sorted((int(a), int(b)))) for a, b in zip(model.pair_geom1, model.pair_geom2, strict=True)}
    candidates |= {(a, b) for i, a in enumerate(geoms) for b in geoms[i + 1 :] if not filtered(a, b)}
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    pairs = []
    for a, b in sorted(candidates):
        ba, bb = int(model.geom_bodyid[a]), int(model.geom_bodyid[b])
        if ba and bb and chains[ba] != chains[bb]:
            rest = mujoco.mj_geomDistance(model, data, a, b, 0.0, None)
            pairs.append((a, b, max(0.0, -rest)))
    return pairs


def deepest_self_penetration(model: mujoco.MjModel, qpos: np.ndarray, pairs: list[tuple[int, int, float]]) -> float:
    """How far (m) one part of the body goes into another over the poses `qpos`, beyond each
    pair's allowed depth (`self_collision_pairs`); 0 when none does."""
    if not pairs:
        return 0.0
    a, b, allowed = (np.array(c) for c in zip(*pairs, strict=True))
    a, b = a.astype(int), b.astype(int)
    reach = model.geom_rbound[a] + model.geom_rbound[b]
    data = mujoco.MjData(model)
    deepest = 0.0
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        near = np.flatnonzero(np.linalg.norm(data.geom_xpos[a] - data.geom_xpos[b], axis=1) < reach)
        for k in near:
            depth = -mujoco.mj_geomDistance(model, data, int(a[k]), int(b[k]), 0.0, None) - allowed[k]
            deepest = max(deepest, depth)
    return deepest


def lowest_local_point(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """The point of `geom`'s surface lowest in the world, in the geom's own frame."""
    R = data.geom_xmat[geom].reshape(3, 3)
    down_local = R.T @ np.array([0.0, 0.0, -1.0])
    size = model.geom_size[geom]
    gtype = int(model.geom_type[geom])
    if gtype == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[geom]
        adr, num = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        verts = model.mesh_vert[adr : adr + num]
        return verts[np.argmax(verts @ down_local)].astype(np.float64)
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        return size[0] * down_local
    if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
        end = np.array([0.0, 0.0, size[1] * np.sign(down_local[2] or 1.0)])
        return end + size[0] * down_local
    if gtype == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        s2 = size**2
        return s2 * down_local / np.sqrt(np.sum(s2 * down_local**2))
    if gtype == mujoco.mjtGeom.mjGEOM_BOX:
        return size * np.sign(down_local)
    raise ValueError(f"geom type {gtype} not supported as a foot contact geom")


def sole_samples(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """World points covering the underside of a foot geom: mesh vertices, or surface samples of a
    primitive (the lowest point of each sphere along a capsule, a grid over an ellipsoid)."""
    R, c = data.geom_xmat[geom].reshape(3, 3), data.geom_xpos[geom]
    gtype, size = int(model.geom_type[geom]), model.geom_size[geom]
    if gtype == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[geom]
        verts = model.mesh_vert[model.mesh_vertadr[mesh] : model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
        return c + verts @ R.T
    if gtype in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE):
        half = size[1] if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        axis = np.stack([np.zeros(5), np.zeros(5), np.linspace(-half, half, 5)], axis=1)
        return c + axis @ R.T - np.array([0.0, 0.0, size[0]])
    if gtype == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        theta, phi = np.meshgrid(np.linspace(0, np.pi, 13), np.linspace(0, 2 * np.pi, 24, endpoint=False))
        local = np.stack(
            [size[0] * np.sin(theta) * np.cos(phi), size[1] * np.sin(theta) * np.sin(phi), size[2] * np.cos(theta)],
            axis=-1,
        ).reshape(-1, 3)
        return c + local @ R.T
    if gtype == mujoco.mjtGeom.mjGEOM_BOX:
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size
        return c + corners @ R.T
    raise ValueError(f"geom type {gtype} not supported as a foot contact geom")


def finite_difference_qvel(model: mujoco.MjModel, qpos: np.ndarray, fps: float) -> np.ndarray:
    """(T, nv) velocities of a pose sequence on the configuration manifold: central differences
    inside, one-sided at the ends."""
    T = qpos.shape[0]
    qvel = np.empty((T, model.nv))
    for t in range(T):
        a, b = max(t - 1, 0), min(t + 1, T - 1)
        mujoco.mj_differentiatePos(model, qvel[t], (b - a) / fps, qpos[a], qpos[b])
    return qvel
