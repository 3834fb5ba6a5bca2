"""Inverse kinematics that makes a walking pose sequence consistent with a body on a floor.

Stance heel and toe markers are pinned where they touch down (heel, then flat foot, then
forefoot rocker), swinging feet are kept above the floor, the data pose is tracked as closely
as that allows, and coupled joints stay exactly on their constraints: frame by frame, then all
frames at once with their accelerations penalized, so the pose does not jump where pins change.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from biomimic.bodies import build_spec, compile_spec
from biomimic.bodies.registry import independent_joints
from biomimic.motion.kinematics import apply_joint_equalities, collision_geoms, sole_samples
from biomimic.motion.quality import foot_bodies, sole_markers


def ik_model(body, spec: mujoco.MjSpec | None = None) -> tuple[mujoco.MjModel, dict[str, tuple[str, ...]]]:
    """The body's scene (or `spec`, a scene of it) with heel and toe marker sites on each sole,
    for the contact tasks."""
    spec = build_spec(body.name) if spec is None else spec
    sites = {}
    for side, markers in sole_markers(body.model, body.info.forward_axis).items():
        names = []
        for label, (b, local) in zip(("heel", "toe", "toe2"), markers, strict=True):
            name = f"ik_{label}_{side[0]}"
            spec.body(body.model.body(b).name).add_site(name=name, pos=local.tolist(), size=[0.005, 0, 0])
            names.append(name)
        sites[side[0]] = tuple(names)
    return compile_spec(spec), sites


# Rocker phases as fractions of stance: the heel carries from heel strike to heel rise, the toe
# from foot flat to toe off (Perry's heel, ankle and forefoot rockers).
HEEL_CONTACT = (0.0, 0.6)
TOE_CONTACT = (0.12, 1.0)
# For this share of stance after heel rise the heel is still held horizontally: with one toe
# point pinned, the foot could otherwise swivel about it as the heel leaves the floor.
HEEL_HOLD = 0.08


def _coupling_matrix(model: mujoco.MjModel, qpos: np.ndarray, free: list[int]) -> np.ndarray:
    """d(qvel)/d(free dofs): coupled joints move with their driver (derivative of the polynomial)."""
    C = np.zeros((model.nv, len(free)))
    column = {dof: i for i, dof in enumerate(free)}
    for dof, i in column.items():
        C[dof, i] = 1.0
    for e in range(model.neq):
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or model.eq_obj2id[e] < 0:
            continue
        y, x = model.eq_obj1id[e], model.eq_obj2id[e]
        dx = qpos[model.jnt_qposadr[x]] - model.qpos0[model.jnt_qposadr[x]]
        a = model.eq_data[e, :5]
        slope = a[1] + 2 * a[2] * dx + 3 * a[3] * dx**2 + 4 * a[4] * dx**3
        C[model.jnt_dofadr[y], column[model.jnt_dofadr[x]]] = slope
    return C


# How high a swinging foot's lowest point is held (m): a penalty that starts above the floor
# settles there instead of chattering across it.
CLEARANCE = 0.004


class StanceIK:
    """Gauss-Newton IK over the body's independent coordinates, couplings kept exact.

    Written here rather than with mink because walking needs two things mink's limits do not
    give: feet that are pushed back out of the floor (its collision limit only stops deeper
    penetration) and coupled knee joints that stay exactly on their constraint.
    """

    def __init__(self, model: mujoco.MjModel, sites: dict, feet: list[np.ndarray], floor_when_pinned: bool):
        self.model, self.data = model, mujoco.MjData(model)
        self.free = [
            d
            for j in independent_joints(model)
            for d in range(model.jnt_dofadr[j], model.jnt_dofadr[j] + (6 if model.jnt_type[j] == 0 else 1))
        ]
        self.hinge_q = np.array([model.jnt_qposadr[j] for j in independent_joints(model) if model.jnt_type[j] != 0])
        self.hinge_col = np.array(
            [self.free.index(model.jnt_dofadr[j]) for j in independent_joints(model) if model.jnt_type[j] != 0]
        )
        chain = {int(model.geom_bodyid[g]) for geoms in feet for g in geoms}
        for b in list(chain):
            while b > 0:
                chain.add(b)
                b = int(model.body_parentid[b])
        self.leg_columns = np.array([float(model.jnt_bodyid[model.dof_jntid[d]] in chain) for d in self.free])
        self.sites = sites
        self.feet = feet
        self.floor_when_pinned = floor_when_pinned
        self.jacp = np.zeros((3, model.nv))

    def _point_jacobian(self, point: np.ndarray, body: int) -> np.ndarray:
        mujoco.mj_jac(self.model, self.data, self.jacp, None, point, body)
        return self.jacp.copy()

    def residuals(
        self,
        q: np.ndarray,
        target: np.ndarray,
        anchors: dict[str, np.ndarray],
        lifted: set[int],
        w_posture: float = 1.0,
        w_root: float = 10.0,
        w_contact: float = 1e5,
        w_floor: float = 1e4,
        clearance: tuple[float, float] = (CLEARANCE, CLEARANCE),
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Weighted residuals of one frame and their Jacobian over the independent coordinates,
        with the coupling matrix that maps a step in those onto qvel; `clearance`: how high
        above the floor each swinging foot (right, left) is held."""
        m, d = self.model, self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        C = _coupling_matrix(m, q, self.free)
        rows, res = [], []
        # Posture of the anatomical joints.
        J = np.zeros((len(self.hinge_q), len(self.free)))
        J[np.arange(len(self.hinge_q)), self.hinge_col] = 1.0
        rows.append(np.sqrt(w_posture) * J)
        res.append(np.sqrt(w_posture) * (q[self.hinge_q] - target[self.hinge_q]))
        # Root orientation (local-frame error) and lateral position.
        err = np.zeros(3)
        mujoco.mju_subQuat(err, q[3:7], target[3:7])
        J = np.zeros((4, len(self.free)))
        J[:3, 3:6] = np.eye(3)
        J[3, 1] = 1.0
        rows.append(np.sqrt(w_root) * J)
        res.append(np.sqrt(w_root) * np.append(err, q[1] - target[1]))
        # Stance contact points pinned to their anchors (a 2-vector: horizontally only).
        for name, anchor in anchors.items():
            sid = m.site(name).id
            axes = len(anchor)
            Jp = self._point_jacobian(d.site_xpos[sid], m.site_bodyid[sid])[:axes] @ C
            rows.append(np.sqrt(w_contact) * Jp)
            res.append(np.sqrt(w_contact) * (d.site_xpos[sid][:axes] - anchor))
        # No foot goes through the floor: a penalty that starts `clearance` above it for a
        # swinging foot (so Gauss-Newton settles above zero instead of chattering across it)
        # and at the floor itself for a foot in contact (its pinned markers lie on it).
        for side, geoms, lift in zip(("r", "l"), self.feet, clearance, strict=True):
            pinned = any(name in anchors for name in self.sites[side])
            if pinned and not self.floor_when_pinned:
                continue
            level = 0.0 if pinned else lift
            for g in geoms:
                pts = sole_samples(m, d, g)
                low = pts[int(np.argmin(pts[:, 2]))]
                if low[2] < level or g in lifted:
                    lifted.add(g)  # floor rows stay on once used: switching them off makes GN chatter
                    Jz = (self._point_jacobian(low, int(m.geom_bodyid[g])) @ C)[2:3]
                    rows.append(np.sqrt(w_floor) * Jz)
                    res.append(np.sqrt(w_floor) * (low[2:3] - level))
        return np.vstack(rows), np.concatenate(res), C

    def step(self, q: np.ndarray, C: np.ndarray, step: np.ndarray) -> np.ndarray:
        """`q` moved by `step` in the independent coordinates, limits and couplings kept."""
        m = self.model
        q = q.copy()
        mujoco.mj_integratePos(m, q, C @ step, 1.0)
        for j in range(m.njnt):
            if m.jnt_limited[j] and m.jnt_type[j] in (2, 3):
                a = m.jnt_qposadr[j]
                q[a] = np.clip(q[a], *m.jnt_range[j])
        apply_joint_equalities(m, q)
        return q

    def solve(
        self,
        q: np.ndarray,
        target: np.ndarray,
        anchors: dict[str, np.ndarray],
        clearance: tuple[float, float] = (CLEARANCE, CLEARANCE),
        iterations: int = 6,
    ) -> np.ndarray:
        lifted: set[int] = set()
        for _ in range(iterations):
            A, r, C = self.residuals(q, target, anchors, lifted, clearance=clearance)
            q = self.step(q, C, -np.linalg.solve(A.T @ A + 1e-4 * np.eye(A.shape[1]), A.T @ r))
        return q

    def com(self, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The whole body's centre of mass at the pose `residuals` last set, and its Jacobian
        over the independent coordinates of the root and the legs only: a trunk or arms left
        free to smooth it would sway (the full body's lumbar spine swung 10 degrees)."""
        jac = np.zeros((3, self.model.nv))
        mujoco.mj_jacSubtreeCom(self.model, self.data, jac, 0)
        return self.data.subtree_com[0].copy(), (jac @ C) * self.leg_columns

    def free_difference(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """b - a in the independent coordinates (root: local-frame rotation and translation)."""
        v = np.zeros(self.model.nv)
        mujoco.mj_differentiatePos(self.model, v, 1.0, a, b)
        return v[self.free]


def _stance_fraction(stance: np.ndarray) -> np.ndarray:
    n = stance.shape[0]
    frac = np.zeros(stance.shape)
    for f in range(stance.shape[1]):
        starts = np.flatnonzero(stance[:, f] & ~np.roll(stance[:, f], 1))
        stops = np.flatnonzero(stance[:, f] & ~np.roll(stance[:, f], -1))
        for a in starts:
            later = stops[stops >= a]
            b = later[0] if len(later) else n - 1
            frac[a : b + 1, f] = np.linspace(0.0, 1.0, b - a + 1)
    return frac


@dataclass(frozen=True)
class IKVariant:
    """How stance is pinned. Mesh feet (legs22) do best on one toe point with the floor term off
    for the pinned foot; ellipsoid soles (myolegs) need two toe points, or a foot on its toes
    turns about that one point, and the floor term, or their curved sole sinks in."""

    toe_points: int
    floor_when_pinned: bool


IK_VARIANTS = (IKVariant(toe_points=1, floor_when_pinned=False), IKVariant(toe_points=2, floor_when_pinned=True))


def _update_pins(anchors: dict, data: mujoco.MjData, sites: dict, stance: np.ndarray, frac: np.ndarray) -> None:
    """One frame's pin set from the pose before it (`data`): a heel or toe point is pinned where
    it first touches in its rocker window and released after it (a heel horizontally only, for
    `HEEL_HOLD` more)."""
    for f, side in enumerate(("r", "l")):
        windows = (HEEL_CONTACT, TOE_CONTACT, TOE_CONTACT)[: len(sites[side])]
        for name, (lo, hi) in zip(sites[side], windows, strict=True):
            low = data.site(name).xpos[2] < 0.01
            if stance[f] and frac[f] <= hi and (frac[f] >= lo or low):
                if name not in anchors:
                    anchors[name] = np.append(data.site(name).xpos[:2], 0.0)
            elif stance[f] and name == sites[side][0] and frac[f] <= hi + HEEL_HOLD and name in anchors:
                anchors[name] = anchors[name][:2]  # a rising heel goes up, not sideways
            else:
                anchors.pop(name, None)


def solve_stance_ik(
    model: mujoco.MjModel,
    sites: dict,
    targets: np.ndarray,
    stance: np.ndarray,
    variant: IKVariant,
    smoothness: float = 0.0,
    com_weight: float = 0.0,
    fps: float = 200.0,
    swing_lift: float = 0.0,
) -> np.ndarray:
    """Track the data pose while stance heel/toe points stay fixed on the floor and no foot goes
    through it, frame by frame, each frame warm-started from the last; with `smoothness`, the
    frames are then solved again all at once with that weight on every coordinate's second
    difference (see `refine_trajectory`), the pins as the first pass set them. A swinging
    foot's lowest point is held `CLEARANCE` above the floor, `swing_lift` more at mid-swing."""
    feet = [collision_geoms(model, prefixes) for prefixes in foot_bodies(model).values()]
    sites = {side: names[: 1 + variant.toe_points] for side, names in sites.items()}
    ik = StanceIK(model, sites, feet, variant.floor_when_pinned)
    frac = _stance_fraction(stance)
    levels = CLEARANCE + swing_lift * np.sin(np.pi * _stance_fraction(~stance))  # (T, 2): no lift in stance
    anchors: dict[str, np.ndarray] = {}
    pins = []
    data = mujoco.MjData(model)
    q = targets[0].copy()
    out = np.empty_like(targets)
    for t in range(targets.shape[0]):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        _update_pins(anchors, data, sites, stance[t], frac[t])
        q = ik.solve(q, targets[t], anchors, tuple(levels[t]))
        out[t] = q
        pins.append(dict(anchors))
    if smoothness > 0:
        out = refine_trajectory(ik, out, targets, pins, smoothness, levels, com_weight=com_weight, fps=fps)
    return out


def refine_trajectory(
    ik: StanceIK,
    frames: np.ndarray,
    targets: np.ndarray,
    pins: list[dict[str, np.ndarray]],
    smoothness: float,
    clearance: np.ndarray | None = None,
    iterations: int = 10,
    com_weight: float = 0.0,
    fps: float = 200.0,
) -> np.ndarray:
    """Gauss-Newton over all frames at once: each frame's IK residuals (data pose, pins, floor)
    plus `smoothness` times the squared second difference of every independent coordinate,
    plus `com_weight` times the squared acceleration of the centre of mass in g (frames `fps`
    apart).

    Why: frame by frame, the best pose jumps whenever the set of pinned points changes (a toe
    off, a heel strike): the data's angles do not fit this skeleton's two planted feet, so the
    root snaps by centimetres in one frame. Solved together, the change is spread over the
    frames around it, where the pins allow it. The centre-of-mass term is for the ground force
    the walk implies (mass times gravity plus the centre of mass's acceleration): the data's
    angles on this skeleton's planted feet make the pelvis surge and stall within each step.
    """
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    n, k = frames.shape[0], len(ik.free)
    second = sparse.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n))
    S = sparse.kron(second, sparse.identity(k), format="csr")
    smooth_normal = smoothness * (S.T @ S)
    lifted: list[set[int]] = [set() for _ in range(n)]
    q = frames.copy()
    for _ in range(iterations):
        blocks, grad, couplings = [], np.empty(n * k), []
        com, com_jac = np.empty((n, 3)), []
        for t in range(n):
            level = (CLEARANCE, CLEARANCE) if clearance is None else tuple(clearance[t])
            A, r, C = ik.residuals(q[t], targets[t], pins[t], lifted[t], clearance=level)
            blocks.append(A.T @ A + 1e-6 * np.eye(k))
            grad[t * k : (t + 1) * k] = A.T @ r
            couplings.append(C)
            if com_weight > 0:
                com[t], J = ik.com(C)
                com_jac.append(sparse.csr_matrix(J))
        steps = np.stack([ik.free_difference(q[t], q[t + 1]) for t in range(n - 1)])
        accel = (steps[1:] - steps[:-1]).reshape(-1)
        H = sparse.block_diag(blocks, format="csr") + smooth_normal
        rhs = grad + smoothness * (S.T @ accel)
        if com_weight > 0:  # rows (c[t+1] - 2 c[t] + c[t-1]) fps^2 / g, linearized in each frame's step
            G = sparse.kron(second, sparse.identity(3), format="csr") @ sparse.block_diag(com_jac, format="csr")
            scale = fps**2 / 9.81
            a = scale * (com[2:] - 2 * com[1:-1] + com[:-2]).reshape(-1)
            H = H + com_weight * scale**2 * (G.T @ G)
            rhs = rhs + com_weight * scale * (G.T @ a)
        delta = -spsolve(H.tocsc(), rhs).reshape(n, k)
        q = np.stack([ik.step(q[t], couplings[t], delta[t]) for t in range(n)])
    return q
