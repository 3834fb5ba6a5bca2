"""`biomimic view`: a motion, a pair or a run's policy in the browser, served by viser.

The server holds the geometry once (one mesh per visible geom, under a frame per body) and sends
only body poses and tendon paths per frame, so a remote machine with no display or GL shows
a full body at the clip's rate. What is shown is a `Playback`: poses over time of one or more
copies of a scene side by side, with activations (muscle paths coloured from blue at rest to
red at full activation) and, for a policy, its reference as a translucent ghost on each copy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import torch

from biomimic.analysis.muscle_colors import activation_rgb, muscle_tendons
from biomimic.errors import ConfigError

GHOST_RGB = (90, 150, 255)
GHOST_OPACITY = 0.35
DISPLAY_FPS = 40
CAMERA_OFFSET = np.array([2.5, -3.0, 1.2])  # from what the camera looks at, metres
VISIBLE_GROUPS = 3  # MuJoCo shows geom groups 0-2 by default; the myo models keep collision shapes in 3+


@dataclass
class Playback:
    """What the viewer plays: `qpos` (T, E, nq) of E copies of `model`'s scene at `fps`, their
    actuator activations (T, E, na) if the model has any, their reference poses as ghosts."""

    model: mujoco.MjModel
    fps: float
    qpos: np.ndarray
    act: np.ndarray | None = None
    ghost: np.ndarray | None = None
    label: str = ""

    @property
    def num_frames(self) -> int:
        return self.qpos.shape[0]

    @property
    def num_copies(self) -> int:
        return self.qpos.shape[1]


def motion_playback(source: str, body: str | None = None) -> Playback:
    """A Motion file, a bundled motion of `body`, a PairMotion file or 'help_up' (both people and
    the seat in one scene), played as recorded."""
    from biomimic.bodies import load_body
    from biomimic.motion.library import load_motion
    from biomimic.motion.motion import Motion
    from biomimic.motion.pair import PairMotion
    from biomimic.tasks.assist import load_pairs, pair_scene

    path = Path(source)
    pair = None
    if source == "help_up":
        pair = load_pairs(source)[0]
    elif path.suffix == ".npz" and path.is_file():
        with np.load(path, allow_pickle=False) as data:
            is_pair = any(k.startswith("roles") for k in data.files)
        if is_pair:
            pair = PairMotion.load(path)
    if pair is not None:
        scene = pair_scene([pair])
        qpos = np.tile(scene.model.qpos0, (pair.num_frames, 1))
        for role, entity in scene.entities.items():
            qpos[:, entity.qpos] = pair.motions[role].qpos
        return Playback(scene.model, pair.fps, qpos[:, None], label=f"{path.name or source} (pair)")
    if path.suffix == ".npz" and path.is_file():
        motion = Motion.load(path)
    elif body is not None:
        motion = load_motion(source, body)
    else:
        raise ConfigError(f"{source}: no such motion file; a bundled motion needs --body (e.g. --body legs22)")
    model = load_body(motion.body).model
    return Playback(model, motion.fps, motion.qpos[:, None], label=f"{source} on {motion.body}")


def run_playback(run: Path, copies: int = 1, seconds: float = 10.0, seed: int = 0) -> Playback:
    """A run's policy (deterministic) on `copies` environments for `seconds`, with the reference."""
    from biomimic.analysis.playback import play
    from biomimic.analysis.policy import control_hz, load_policy

    steps = max(1, int(round(seconds * control_hz(run))))
    _, task, policies = load_policy(run, copies, steps, seed)
    obs = task.reset(torch.zeros(copies, dtype=torch.long)) if len(task.agents) > 1 else task.reset()
    qpos, act, ghost = [], [], []

    def record() -> None:
        state = task.sim.state()
        qpos.append(state.qpos.double().cpu().numpy())
        act.append(state.act.double().cpu().numpy() if task.model.na else np.zeros((copies, 0)))
        ghost.append(task.reference_qpos().double().cpu().numpy())

    record()
    for _ in play(task, policies, obs, steps - 1, progress=True, desc="rollout"):
        record()
    return Playback(task.model, 1.0 / task.dt, np.stack(qpos), np.stack(act), np.stack(ghost), label=Path(run).name)


def _trimesh(model: mujoco.MjModel, g: int):
    """The geom's surface in its own frame, or None for a plane (the floor is drawn as a grid)."""
    import trimesh

    kind, size = int(model.geom_type[g]), model.geom_size[g]
    T = mujoco.mjtGeom
    if kind == T.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if kind == T.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size)
        return mesh
    if kind == T.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 12])
    if kind == T.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=16)
    if kind == T.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if kind == T.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        return trimesh.Trimesh(model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf], process=False)
    if kind == T.mjGEOM_HFIELD:
        h = int(model.geom_dataid[g])
        rows, cols = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
        sx, sy, sz, _ = model.hfield_size[h]
        heights = model.hfield_data[model.hfield_adr[h] : model.hfield_adr[h] + rows * cols].reshape(rows, cols)
        x, y = np.meshgrid(np.linspace(-sx, sx, cols), np.linspace(-sy, sy, rows))
        vertices = np.stack([x.ravel(), y.ravel(), sz * heights.ravel()], axis=1)
        i = np.arange(rows * cols).reshape(rows, cols)
        a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
        return trimesh.Trimesh(
            vertices, np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]), process=False
        )
    return None


def visible_geoms(model: mujoco.MjModel) -> list[int]:
    """Geoms MuJoCo's own viewer shows by default (groups 0-2, not fully transparent), planes aside."""
    rgba = _rgba(model)
    return [
        g
        for g in range(model.ngeom)
        if model.geom_group[g] < VISIBLE_GROUPS
        and rgba[g, 3] > 0
        and int(model.geom_type[g]) != mujoco.mjtGeom.mjGEOM_PLANE
    ]


def _rgba(model: mujoco.MjModel) -> np.ndarray:
    rgba = model.geom_rgba.copy()
    with_material = model.geom_matid >= 0
    rgba[with_material] = model.mat_rgba[model.geom_matid[with_material]]
    return rgba


def _tendon_paths(model: mujoco.MjModel, data: mujoco.MjData, tendons: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S, 2, 3) segments of the tendons' current paths and the tendon of each (pulleys break a path)."""
    obj, xpos = data.wrap_obj.reshape(-1), data.wrap_xpos.reshape(-1, 3)  # the points of every path, in order
    segments, owner = [], []
    for t in tendons:
        start, count = data.ten_wrapadr[t], data.ten_wrapnum[t]
        for k in range(start, start + count - 1):
            if obj[k] != -2 and obj[k + 1] != -2:
                segments.append(xpos[k : k + 2])
                owner.append(t)
    if not segments:
        return np.zeros((0, 2, 3)), np.zeros(0, dtype=int)
    return np.stack(segments), np.asarray(owner)


class WebViewer:
    """A viser server showing a `Playback`: play / pause, a frame slider and the playback speed;
    copies side by side `spacing` metres apart."""

    def __init__(self, playback: Playback, port: int = 8080, host: str = "0.0.0.0", spacing: float = 1.5):
        try:
            import viser
        except ImportError:
            raise ConfigError("the web viewer needs viser: pip install 'biomimic[viewer]'") from None
        self.playback = pb = playback
        self.model = model = pb.model
        self.data = mujoco.MjData(model)
        self.server = viser.ViserServer(host=host, port=port, label=f"BioMimic: {pb.label}")
        self.server.scene.set_up_direction("+z")
        self.offsets = np.array([[0.0, k * spacing, 0.0] for k in range(pb.num_copies)])
        self.meshes = {g: mesh for g in visible_geoms(model) if (mesh := _trimesh(model, g)) is not None}
        self.muscle_tendons, self.tendon_act = muscle_tendons(model)
        self.server.scene.add_grid("/floor", width=20.0, height=20.0, position=(0.0, 0.0, 0.0))
        self.bodies: dict[str, dict[int, object]] = {}  # copy root -> body id -> its frame handle
        self.mesh_count = 0
        for k in range(pb.num_copies):
            self._add_copy(f"/copy{k}", self.offsets[k], None)
            if pb.ghost is not None:
                self._add_copy(f"/copy{k}/ghost", np.zeros(3), GHOST_RGB)
        self.frame = 0
        self.clients = 0
        self.server.on_client_connect(self._connected)
        gui = self.server.gui
        self.playing = gui.add_checkbox("Play", initial_value=True)
        self.follow = gui.add_checkbox("Follow", initial_value=True)
        self.slider = gui.add_slider("Frame", min=0, max=max(pb.num_frames - 1, 1), step=1, initial_value=0)
        self.speed = gui.add_dropdown("Speed", options=("0.25", "0.5", "1", "2"), initial_value="1")
        self.slider.on_update(lambda _: self.show(int(self.slider.value)))
        self.show(0)
        target = self._target()
        self.server.initial_camera.look_at = tuple(target)
        self.server.initial_camera.position = tuple(target + CAMERA_OFFSET)

    def _connected(self, client) -> None:
        self.clients += 1
        print(f"client {client.client_id} connected ({self.clients} so far)", flush=True)

    def _target(self) -> np.ndarray:
        """What the camera looks at: the middle of the copies' free roots now (else the origin)."""
        m, pb = self.model, self.playback
        roots = [int(m.jnt_qposadr[j]) for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if not roots:
            return self.offsets.mean(axis=0) + [0.0, 0.0, 1.0]
        at = np.mean([pb.qpos[self.frame, :, r : r + 3] for r in roots], axis=(0, 1))
        return at + self.offsets.mean(axis=0)

    def _add_copy(self, root: str, offset: np.ndarray, tint: tuple[int, int, int] | None) -> None:
        """One copy of the scene's geoms under `root`: the world body's (the seat, terrain) in
        place, the rest under a frame per body; `tint` draws the bodies as a translucent ghost."""
        scene, m = self.server.scene, self.model
        scene.add_frame(root, show_axes=False, position=tuple(offset))
        rgba = _rgba(m)
        frames: dict[int, object] = {}
        for g, mesh in self.meshes.items():
            b = int(m.geom_bodyid[g])
            if tint and b == 0:  # a ghost of the people, not of the seat
                continue
            if b != 0 and b not in frames:
                frames[b] = scene.add_frame(f"{root}/body{b}", show_axes=False)
            parent = root if b == 0 else f"{root}/body{b}"
            color = tint or tuple(int(255 * c) for c in rgba[g, :3])
            opacity = GHOST_OPACITY if tint else float(rgba[g, 3])
            scene.add_mesh_simple(f"{parent}/geom{g}", mesh.vertices, mesh.faces, color=color, opacity=opacity,
                                  position=tuple(m.geom_pos[g]), wxyz=tuple(m.geom_quat[g]))  # fmt: skip
            self.mesh_count += 1
        self.bodies[root] = frames

    def show(self, frame: int) -> None:
        """Every copy (and ghost) at `frame`: body poses, and muscle paths coloured by activation."""
        pb, m, d = self.playback, self.model, self.data
        frame = int(np.clip(frame, 0, pb.num_frames - 1))
        self.frame = frame
        with self.server.atomic():
            for k in range(pb.num_copies):
                for root, poses in ((f"/copy{k}", pb.qpos), (f"/copy{k}/ghost", pb.ghost)):
                    if poses is None:
                        continue
                    d.qpos[:] = poses[frame, k]
                    mujoco.mj_kinematics(m, d)
                    for b, handle in self.bodies[root].items():
                        handle.position, handle.wxyz = tuple(d.xpos[b]), tuple(d.xquat[b])
                    if root == f"/copy{k}" and len(self.muscle_tendons):
                        self._show_tendons(root, pb.act[frame, k] if pb.act is not None else None)
            if self.follow.value:
                target = self._target()
                for client in self.server.get_clients().values():
                    shift = target - np.asarray(client.camera.look_at)
                    client.camera.look_at = tuple(target)
                    client.camera.position = tuple(np.asarray(client.camera.position) + shift)

    def _show_tendons(self, root: str, act: np.ndarray | None) -> None:
        m, d = self.model, self.data
        mujoco.mj_comPos(m, d)
        mujoco.mj_tendon(m, d)
        segments, owner = _tendon_paths(m, d, self.muscle_tendons)
        if not len(segments):
            return
        column = dict(zip(self.muscle_tendons.tolist(), self.tendon_act.tolist(), strict=True))
        level = np.zeros(len(owner)) if act is None else act[[column[int(t)] for t in owner]]
        colors = np.repeat((255 * activation_rgb(level)).astype(np.uint8)[:, None], 2, axis=1)
        self.server.scene.add_line_segments(f"{root}/muscles", segments, colors, thickness=0.004)

    def serve(self, seconds: float = 0.0) -> None:
        """Play until interrupted (or for `seconds` when > 0)."""
        end = time.monotonic() + seconds if seconds > 0 else float("inf")
        stride = max(1, int(np.ceil(self.playback.fps / DISPLAY_FPS)))  # a 200 Hz clip is shown at 40 Hz
        while time.monotonic() < end:
            start = time.monotonic()
            if self.playing.value:
                self.slider.value = (self.frame + stride) % self.playback.num_frames  # its callback shows it
            wait = stride / (self.playback.fps * float(self.speed.value)) - (time.monotonic() - start)
            time.sleep(max(0.0, wait))

    def close(self) -> None:
        self.server.stop()
