import numpy as np
import pytest
import torch

from biomimic.sim import MujocoCPUSimulator


def _sim(body, n=4):
    return MujocoCPUSimulator(body.model, n, body.control_substeps, body.mimic_site_ids, nthread=2)


def _rollout(body, seed):
    sim = _sim(body)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(10):
        sim.step(torch.rand(sim.num_envs, body.model.nu, generator=gen))
    return sim.state()


def test_deterministic_for_a_seed(legs22):
    a, b = _rollout(legs22, 3), _rollout(legs22, 3)
    torch.testing.assert_close(a.qpos, b.qpos, rtol=0, atol=0)
    torch.testing.assert_close(a.muscle_force, b.muscle_force, rtol=0, atol=0)
    c = _rollout(legs22, 4)
    assert not torch.equal(a.qpos, c.qpos)


def test_batched_state_shapes(legs22):
    sim = _sim(legs22, 3)
    s = sim.state()
    m = legs22.model
    assert s.qpos.shape == (3, m.nq) and s.qvel.shape == (3, m.nv) and s.act.shape == (3, m.na)
    assert s.site_pos.shape == (3, 9, 3) and s.site_mat.shape == (3, 9, 3, 3)
    assert s.muscle_length.shape == s.muscle_force.shape == (3, m.nu)
    assert s.sensordata.shape == (3, m.nsensordata)


def test_reset_sets_given_states(legs22, walk):
    sim = _sim(legs22)
    ids = torch.tensor([1, 3])
    q = torch.as_tensor(walk.qpos[[10, 50]], dtype=torch.float32)
    v = torch.as_tensor(walk.qvel[[10, 50]], dtype=torch.float32)
    sim.reset(ids, q, v)
    s = sim.state()
    torch.testing.assert_close(s.qpos[ids], q, atol=1e-6, rtol=0)
    torch.testing.assert_close(s.qvel[ids], v, atol=1e-5, rtol=0)
    # Site positions are recomputed for the new pose.
    assert abs(float(s.site_pos[1, 0, 0]) - walk.site_pos[10, 0, 0]) < 1e-5


def test_unstable_simulation_is_flagged_not_raised(legs22):
    sim = _sim(legs22)
    sim.step(torch.zeros(4, legs22.model.nu))
    sim._qvel[2, 8] = np.nan  # what a diverging integration leaves behind
    unstable = sim.step(torch.zeros(4, legs22.model.nu))
    assert unstable.tolist() == [False, False, True, False]
    assert sim.step(torch.zeros(4, legs22.model.nu)).sum() == 0  # MuJoCo reset it; it runs again


def test_reset_rejects_nan_state(legs22):
    sim = _sim(legs22)
    q = torch.as_tensor(legs22.model.qpos0, dtype=torch.float32)[None].clone()
    q[0, 5] = float("nan")
    with pytest.raises(ValueError, match=r"environments \[0\]"):
        sim.reset(torch.tensor([0]), q, torch.zeros(1, legs22.model.nv))


def test_site_velocity_matches_mujoco(legs22, walk):
    import mujoco

    sim = _sim(legs22, 2)
    q = torch.as_tensor(walk.qpos[[100, 300]], dtype=torch.float32)
    v = torch.as_tensor(walk.qvel[[100, 300]], dtype=torch.float32)
    sim.reset(torch.tensor([0, 1]), q, v)
    sim.step(torch.full((2, legs22.model.nu), 0.3))
    state = sim.state()
    data = sim.batch.get_data(1)
    vel = np.zeros(6)
    for k, site in enumerate(legs22.mimic_site_ids):
        mujoco.mj_objectVelocity(legs22.model, data, mujoco.mjtObj.mjOBJ_SITE, int(site), vel, 0)
        np.testing.assert_allclose(state.site_vel[1, k].numpy(), vel[3:], atol=1e-4)
    assert state.site_vel.norm(dim=-1).max() > 0.5  # the walk moves


def test_foot_forces_from_touch_sensors(legs22, walk):
    sim = MujocoCPUSimulator(
        legs22.model,
        1,
        legs22.control_substeps,
        legs22.mimic_site_ids,
        nthread=1,
        foot_sensor_adr=legs22.foot_sensor_adr,
    )
    q = torch.as_tensor(walk.qpos[[0]], dtype=torch.float32)
    sim.reset(torch.tensor([0]), q, torch.zeros(1, legs22.model.nv))
    for _ in range(5):
        sim.step(torch.full((1, legs22.model.nu), 0.2))
    force = sim.state().foot_force
    assert force.shape == (1, 4)
    assert 100.0 < float(force.sum()) < 5000.0  # standing on the floor carries body weight, roughly
