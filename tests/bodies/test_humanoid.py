"""The generated PD humanoid: sizes and masses against de Leva's tables, topology, contacts at
rest, and PD control (rise time, torque caps, per-environment gain scaling) in real physics."""

import math

import mujoco
import numpy as np
import pytest
import torch

from biomimic.bodies import load_body
from biomimic.bodies.humanoid import (
    DAMPING_RATIO,
    DE_LEVA,
    JOINT_GROUPS,
    REFERENCE_STATURE_M,
    SMPL_BODIES,
    HumanoidSize,
    build_humanoid,
)
from biomimic.bodies.registry import body_info
from biomimic.bodies.scene import compile_spec
from biomimic.errors import ConfigError
from biomimic.sim import MujocoCPUSimulator
from biomimic.sim.base import DynamicsScales


def _joint_pos(model, data, body):
    return data.xpos[model.body(body).id]


@pytest.mark.parametrize(
    "size", [HumanoidSize(1.55, 48.0, "female"), HumanoidSize(1.75, 70.0, "male"), HumanoidSize(1.92, 105.0, "male")]
)
def test_segments_and_masses_follow_de_leva(size):
    model = compile_spec(build_humanoid(size))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    table, scale = DE_LEVA[size.sex], size.height / REFERENCE_STATURE_M[size.sex]
    assert model.body_subtreemass[0] == pytest.approx(size.mass, rel=1e-9)
    pos = {b: _joint_pos(model, data, b) for b in SMPL_BODIES}
    # Arm segments are the table's lengths scaled by stature; the vertical chain is fitted onto
    # the stature (de Leva's endpoints are not collinear), within 2 %.
    for seg, a, b in (
        ("upper_arm", "l_shoulder", "l_elbow"),
        ("forearm", "r_elbow", "r_wrist"),
        ("hand", "l_wrist", "l_hand"),
    ):
        assert np.linalg.norm(pos[b] - pos[a]) == pytest.approx(table[seg].length_mm / 1000 * scale, rel=1e-6)
    for seg, a, b in (("thigh", "l_hip", "l_knee"), ("shank", "r_knee", "r_ankle")):
        assert np.linalg.norm(pos[b] - pos[a]) == pytest.approx(table[seg].length_mm / 1000 * scale, rel=0.02)
    for seg, body in (("thigh", "l_hip"), ("shank", "r_knee"), ("upper_arm", "l_shoulder"), ("forearm", "r_elbow")):
        # The table's rounded percentages are normalized to the asked mass (at most 0.01 % off).
        assert model.body_mass[model.body(body).id] == pytest.approx(table[seg].mass_pct / 100 * size.mass, rel=2e-4)
    # Thigh centre of mass at de Leva's fraction of its length below the hip joint (chain fit applied).
    thigh = model.body("l_hip").id
    hip_to_knee = np.linalg.norm(pos["l_knee"] - pos["l_hip"])
    assert -model.body_ipos[thigh][2] == pytest.approx(table["thigh"].com_pct / 100 * hip_to_knee, rel=1e-6)
    top = max(data.geom_xpos[g][2] + model.geom_size[g][0] for g in range(model.ngeom) if model.geom_type[g] == 2)
    assert top == pytest.approx(size.height, abs=0.01)  # the head's sphere reaches the stature
    assert data.geom_xpos[model.geom("l_ankle_geom").id][2] - model.geom_size[model.geom("l_ankle_geom").id][2] == (
        pytest.approx(0.0, abs=1e-9)
    )  # soles on the ground


def test_topology_actuators_and_sensors():
    body = load_body("humanoid")
    m = body.model
    assert sorted(m.body(i).name for i in range(1, m.nbody)) == sorted(SMPL_BODIES) and len(SMPL_BODIES) == 24
    assert m.nv == 6 + 69 and m.nu == 69 and body.dof == 75
    for name in SMPL_BODIES[1:]:
        for axis in "xyz":
            j = m.joint(f"{name}_{axis}")
            assert m.jnt_limited[j.id] and m.jnt_range[j.id][0] < m.jnt_range[j.id][1]
    sensors = {m.sensor(i).name for i in range(m.nsensor)}
    for side in "lr":
        assert {f"{side}_{k}_touch" for k in ("foot", "toe", "hand", "wrist", "elbow", "forearm")} <= sensors
    assert body.control_substeps * m.opt.timestep == pytest.approx(1 / 30)
    # The right side mirrors the left: hip abduction ranges swap sign.
    lo, hi = m.jnt_range[m.joint("l_hip_x").id]
    np.testing.assert_allclose(m.jnt_range[m.joint("r_hip_x").id], [-hi, -lo])


def test_no_self_contact_at_rest_but_limbs_collide():
    m = load_body("humanoid").model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    touching = [(m.geom(c.geom1).name, m.geom(c.geom2).name) for c in d.contact[: d.ncon] if c.dist < 0]
    assert touching == []
    d.qpos[m.jnt_qposadr[m.joint("l_hip_x").id]] = math.radians(-30)  # the left thigh across the right
    d.qpos[m.jnt_qposadr[m.joint("r_hip_x").id]] = math.radians(30)
    mujoco.mj_forward(m, d)
    pairs = {
        frozenset((m.body(m.geom_bodyid[c.geom1]).name, m.body(m.geom_bodyid[c.geom2]).name))
        for c in d.contact[: d.ncon]
    }
    assert frozenset(("l_hip", "r_hip")) in pairs or frozenset(("l_knee", "r_knee")) in pairs


def test_sized_humanoids_by_name_and_bad_sizes():
    info = body_info("humanoid:height=1.6,mass=52,sex=female")
    model = compile_spec(info.build())
    assert model.body_subtreemass[0] == pytest.approx(52.0)
    for bad in ("humanoid:height=3", "humanoid:weight=70", "humanoid:sex=other"):
        with pytest.raises(ConfigError):
            body_info(bad)


def _elbow_sim(num_envs=1, scales=None):
    body = load_body("humanoid")
    model = body.model  # a shared cached model: copy before changing options
    import copy

    model = copy.copy(model)
    model.opt.gravity[:] = 0.0  # the arm alone against its PD, not against its weight
    sim = MujocoCPUSimulator(model, num_envs, body.control_substeps, body.mimic_site_ids, nthread=1)
    if scales is not None:
        sim.set_dynamics_scales(scales)
    return model, sim


def _rise_time(trace: np.ndarray, dt: float, target: float) -> float:
    """10 % to 90 % of the step."""
    t10 = np.argmax(trace >= 0.1 * target) * dt
    t90 = np.argmax(trace >= 0.9 * target) * dt
    return t90 - t10


def test_a_joint_tracks_a_step_target_with_its_gains_rise_time():
    """The left elbow steps to -0.8 rad (flexion); its rise time is that of the second-order
    system I q'' = kp (q* - q) - (kv + b) q' with I the joint's mass-matrix entry (armature
    included): PD applied at every physics step by MuJoCo's position actuators."""
    model, sim = _elbow_sim()
    j = model.joint("l_elbow_z").id
    dof, act = model.jnt_dofadr[j], model.actuator("l_elbow_z").id
    target = -0.8
    ctrl = torch.zeros(1, model.nu)
    ctrl[0, act] = target
    trace = []
    for _ in range(60):  # 2 s at 30 Hz, read every control step
        sim.step(ctrl)
        trace.append(float(sim.state().qpos[0, model.jnt_qposadr[j]]))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    inertia, kp = full[dof, dof], JOINT_GROUPS["elbows"].gain
    kv, b = DAMPING_RATIO * kp, model.dof_damping[dof]
    q = v = 0.0
    dt, ode = 1e-4, []
    for k in range(int(2.0 / dt)):
        v += dt * (kp * (target - q) - (kv + b) * v) / inertia
        q += dt * v
        if (k + 1) % round(sim.control_dt / dt) == 0:
            ode.append(q)
    measured = _rise_time(-np.array(trace), sim.control_dt, -target)
    expected = _rise_time(-np.array(ode), sim.control_dt, -target)
    assert measured == pytest.approx(expected, rel=0.2)
    assert trace[-1] == pytest.approx(target, abs=0.02)


def test_torque_caps_and_per_environment_scaling():
    """One physics step from rest. Environment 0 as built, 1 with gains halved, 2 with torque caps
    halved: a 1.5 rad shoulder error (750 N m at full gain) is capped at 150 N m, at 75 N m in
    environment 2; a small wrist error (15 N m, under its cap) pushes half as hard in 1."""
    nu = 69
    gain, force = np.ones((3, nu)), np.ones((3, nu))
    gain[1], force[2] = 0.5, 0.5
    model, sim = _elbow_sim(3, DynamicsScales(gain, force))
    shoulder, wrist = model.actuator("l_shoulder_x").id, model.actuator("l_wrist_x").id
    sim._ctrl[:, shoulder] = 1.5
    sim._ctrl[:, wrist] = 0.05
    sim.batch.step(nstep=1)
    applied = sim._outputs["actuator_force"]
    cap, kp = JOINT_GROUPS["shoulders"].torque, JOINT_GROUPS["wrists"].gain
    np.testing.assert_allclose(applied[:, shoulder], [cap, cap, 0.5 * cap], rtol=1e-9)
    np.testing.assert_allclose(applied[:, wrist], [kp * 0.05, 0.5 * kp * 0.05, kp * 0.05], rtol=1e-9)
    with pytest.raises(ValueError, match="positive"):
        sim.set_dynamics_scales(DynamicsScales(-gain, force))


def test_standing_on_its_own_pd_for_a_second():
    """PD targets at the T-pose hold the body up on its feet for a second of real physics."""
    body = load_body("humanoid")
    sim = MujocoCPUSimulator(body.model, 1, body.control_substeps, body.mimic_site_ids, nthread=1)
    start = float(sim.state().qpos[0, 2])
    for _ in range(30):
        assert not sim.step(torch.zeros(1, body.model.nu)).any()
    assert float(sim.state().qpos[0, 2]) > 0.9 * start


def test_the_bundled_cmu_clips_load_on_the_humanoid():
    """CMU motion capture retargeted onto the default humanoid ships with its acknowledgement;
    one get-up (111_10) is held out as the test split, the prior's unseen clip (the other is in
    train). No clip's calibration fitted a marker offset the size of a segment (the pick up's
    first version had 43 cm, and its feet off the floor), and the pick up stands on its feet. The
    pelvis is tilted as the capture measured it: subject 111 stands alike at the end of both
    get-ups and the pick up (their versions calibrated on the sites alone stood 40 degrees
    forward in one get-up and 40 back in the other)."""
    from biomimic.motion.library import load_motion, load_motions
    from biomimic.motion.quality import pelvis_tilt

    clips = load_motions("cmu", "humanoid", "train")
    test = load_motions("cmu", "humanoid", "test")
    assert sorted(m.metadata["name"] for m in clips) == ["02_02", "111_11", "111_18"]
    assert [m.metadata["name"] for m in test] == ["111_10"]
    body = load_body("humanoid")
    standing = {}
    for m in clips + test:
        quality, calibration = m.metadata["quality"], m.metadata["calibration"]
        assert m.body == "humanoid" and "mocap.cs.cmu.edu" in m.metadata["acknowledgement"]
        assert m.fps == 30.0 and quality["site_rmse_m"] < 0.05 and calibration["max_offset_m"] < 0.2
        assert all(r.startswith("max_self_penetration_m") for r in quality["reasons"])  # arms by the thighs
        assert "source_pelvis_tilt_deg" in calibration
        standing[m.metadata["name"]] = float(np.median(pelvis_tilt(body.model, m.qpos[-20:], body.info.forward_axis)))
    subject_111 = [standing[c] for c in ("111_10", "111_11", "111_18")]
    assert max(subject_111) - min(subject_111) < 15.0 and min(subject_111) > 0
    pick_up = next(m for m in clips if m.metadata["name"] == "111_18")
    ankles = [pick_up.site_names.index(f"mimic_ankle_{side}") for side in "lr"]
    assert np.median(pick_up.site_pos[:, ankles, 2].min(axis=1)) < 0.06
    assert load_motion("walk", "humanoid").metadata["name"] == "02_02"


def test_libraries_joined_by_commas_are_one_training_set():
    """The prior trains on `cmu,help_up_roles`: every clip of each, in order; a part that is no
    motion is named, as it would be alone."""
    from biomimic.errors import MotionFormatError
    from biomimic.motion.library import load_motions

    names = [m.metadata["name"] for m in load_motions("cmu, help_up_roles", "humanoid")]
    assert names == ["02_02", "111_11", "111_18", "help_up_recipient_alone", "help_up_supporter_alone"]
    with pytest.raises(MotionFormatError, match="no_such_clips"):
        load_motions("cmu,no_such_clips", "humanoid")
