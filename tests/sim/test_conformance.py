"""The backend conformance suite: what every simulator backend must do, run on each one the
factory makes (`sim/factory.py` BACKENDS). A new backend is done when this file passes on it."""

import mujoco
import numpy as np
import pytest
import torch

from biomimic.errors import ConfigError
from biomimic.sim.factory import BACKENDS, SolverConfig, make_simulator


def _poison_cpu(sim, env: int) -> None:
    sim._qvel[env, 8] = np.nan  # what a diverging integration leaves behind


def _poison_warp(sim, env: int) -> None:
    sim._qvel[env, 8] = float("nan")


# Each backend's way to make one environment's state diverge (its arrays are its own).
POISON = {"mujoco_cpu": _poison_cpu, "mujoco_warp": _poison_warp}
# Whether a backend gives each world its own terrain heights (MuJoCo Warp shares height fields).
HEIGHT_VARIANTS = {"mujoco_cpu": True, "mujoco_warp": False}


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param


def _make(backend, body, n=4, nthread=2):
    return make_simulator(backend, body.model, n, body.control_substeps, body.mimic_site_ids, body.foot_sensor_adr,
                          nthread=nthread)  # fmt: skip


def test_solver_settings_reach_the_simulated_model(backend, legs22):
    """Solver, iterations and line-search iterations are the simulated model's, on every backend;
    the body's own model (shared by every task) keeps its settings."""
    before = (int(legs22.model.opt.solver), int(legs22.model.opt.iterations))
    solver = SolverConfig(solver="cg", iterations=7, ls_iterations=3)
    sim = make_simulator(backend, legs22.model, 2, legs22.control_substeps, legs22.mimic_site_ids,
                         legs22.foot_sensor_adr, nthread=2, solver=solver)  # fmt: skip
    opt = sim.mw.opt if backend == "mujoco_warp" else sim.model.opt
    assert (int(opt.solver), int(opt.iterations), int(opt.ls_iterations)) == (int(mujoco.mjtSolver.mjSOL_CG), 7, 3)
    assert (int(legs22.model.opt.solver), int(legs22.model.opt.iterations)) == before
    sim.step(torch.zeros(2, legs22.model.nu))
    assert torch.isfinite(sim.state().qpos).all()
    with pytest.raises(ConfigError, match="unknown solver 'pgs'"):
        SolverConfig(solver="pgs").apply(legs22.model)


def _rollout(backend, body, seed):
    sim = _make(backend, body)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(10):
        sim.step(torch.rand(sim.num_envs, body.model.nu, generator=gen))
    return sim.state()


def test_deterministic_for_a_seed(backend, legs22):
    a, b = _rollout(backend, legs22, 3), _rollout(backend, legs22, 3)
    torch.testing.assert_close(a.qpos, b.qpos, rtol=0, atol=0)
    torch.testing.assert_close(a.muscle_force, b.muscle_force, rtol=0, atol=0)
    c = _rollout(backend, legs22, 4)
    assert not torch.equal(a.qpos, c.qpos)


def test_batched_state_shapes(backend, legs22):
    sim = _make(backend, legs22, 3)
    s = sim.state()
    m = legs22.model
    assert s.qpos.shape == (3, m.nq) and s.qvel.shape == (3, m.nv) and s.act.shape == (3, m.na)
    assert s.site_pos.shape == (3, 9, 3) and s.site_mat.shape == (3, 9, 3, 3)
    assert s.muscle_length.shape == s.muscle_force.shape == (3, m.nu)
    assert s.sensordata.shape == (3, m.nsensordata)


def _mask(n: int, ids) -> torch.Tensor:
    mask = torch.zeros(n, dtype=torch.bool)
    mask[torch.as_tensor(list(ids), dtype=torch.long)] = True
    return mask


def test_reset_sets_given_states(backend, legs22, walk):
    """Rows of the mask take their states; the others keep theirs, whatever their rows hold."""
    sim = _make(backend, legs22)
    before = sim.state().qpos.clone()
    ids = torch.tensor([1, 3])
    q = torch.full((4, legs22.model.nq), float("nan"))  # unmasked rows are never read
    v = torch.full((4, legs22.model.nv), float("nan"))
    q[ids] = torch.as_tensor(walk.qpos[[10, 50]], dtype=torch.float32)
    v[ids] = torch.as_tensor(walk.qvel[[10, 50]], dtype=torch.float32)
    sim.reset(_mask(4, ids), q, v)
    s = sim.state()
    torch.testing.assert_close(s.qpos[ids], q[ids], atol=1e-6, rtol=0)
    torch.testing.assert_close(s.qvel[ids], v[ids], atol=1e-5, rtol=0)
    torch.testing.assert_close(s.qpos[[0, 2]], before[[0, 2]], atol=0, rtol=0)
    # Site positions are recomputed for the new pose.
    assert abs(float(s.site_pos[1, 0, 0]) - walk.site_pos[10, 0, 0]) < 1e-5


def test_reset_takes_a_mask_over_the_batch(backend, legs22):
    sim = _make(backend, legs22)
    q = torch.as_tensor(legs22.model.qpos0, dtype=torch.float32).expand(4, -1)
    with pytest.raises(ValueError, match=r"\(4,\) bool mask"):
        sim.reset(torch.tensor([0, 1]), q, torch.zeros(4, legs22.model.nv))


def test_unstable_simulation_is_flagged_not_raised(backend, legs22):
    sim = _make(backend, legs22)
    sim.step(torch.zeros(4, legs22.model.nu))
    POISON[backend](sim, 2)
    unstable = sim.step(torch.zeros(4, legs22.model.nu))
    assert unstable.tolist() == [False, False, True, False]
    assert sim.step(torch.zeros(4, legs22.model.nu)).sum() == 0  # MuJoCo reset it; it runs again


def test_reset_rejects_nan_state(backend, legs22):
    sim = _make(backend, legs22)
    q = torch.as_tensor(legs22.model.qpos0, dtype=torch.float32)[None].clone()
    q[0, 5] = float("nan")
    with pytest.raises(ValueError, match=r"environments \[0\]"):
        sim.reset(_mask(4, [0]), q.expand(4, -1), torch.zeros(4, legs22.model.nv))


def test_site_velocity_matches_mujoco(backend, legs22, walk):
    """Against MuJoCo's own `mj_objectVelocity` on the state the backend reports."""
    sim = _make(backend, legs22, 2)
    q = torch.as_tensor(walk.qpos[[100, 300]], dtype=torch.float32)
    v = torch.as_tensor(walk.qvel[[100, 300]], dtype=torch.float32)
    sim.reset(_mask(2, [0, 1]), q, v)
    sim.step(torch.full((2, legs22.model.nu), 0.3))
    state = sim.state()
    data = mujoco.MjData(legs22.model)
    data.qpos[:], data.qvel[:] = state.qpos[1].double().numpy(), state.qvel[1].double().numpy()
    mujoco.mj_forward(legs22.model, data)
    vel = np.zeros(6)
    for k, site in enumerate(legs22.mimic_site_ids):
        mujoco.mj_objectVelocity(legs22.model, data, mujoco.mjtObj.mjOBJ_SITE, int(site), vel, 0)
        np.testing.assert_allclose(state.site_vel[1, k].numpy(), vel[3:], atol=1e-3)
        np.testing.assert_allclose(state.site_pos[1, k].numpy(), data.site_xpos[site], atol=1e-5)
        root = legs22.model.body_rootid[legs22.model.site_bodyid[site]]
        np.testing.assert_allclose(state.tree_com[1, k].numpy(), data.subtree_com[root], atol=1e-5)
    assert state.site_vel.norm(dim=-1).max() > 0.5  # the walk moves


def test_foot_forces_from_touch_sensors(backend, legs22, walk):
    sim = _make(backend, legs22, 1, nthread=1)
    q = torch.as_tensor(walk.qpos[[0]], dtype=torch.float32)
    sim.reset(_mask(1, [0]), q, torch.zeros(1, legs22.model.nv))
    for _ in range(5):
        sim.step(torch.full((1, legs22.model.nu), 0.2))
    force = sim.state().foot_force
    assert force.shape == (1, 4)
    assert 100.0 < float(force.sum()) < 5000.0  # standing on the floor carries body weight, roughly


def test_ground_variants_change_only_their_environments(backend):
    """Environments on a rough or slippery variant move differently from the same start; those
    on the same variant move alike."""
    from biomimic.bodies import RoughTerrain, load_body, terrain_heights
    from biomimic.motion.library import load_motion
    from biomimic.sim.base import GroundVariants

    body = load_body("legs22", RoughTerrain(seed=0, flat_start=0.0))
    heights = np.stack([np.zeros_like(terrain_heights(body.model, RoughTerrain(seed=0, flat_start=0.0))),
                        terrain_heights(body.model, RoughTerrain(seed=3, flat_start=0.0))])  # fmt: skip
    sim = _make(backend, body, 4)
    if not HEIGHT_VARIANTS[backend]:
        with pytest.raises(ConfigError, match="one terrain for every world"):
            sim.set_ground_variants(GroundVariants(heights, np.array([1.0, 0.3])))
        heights = None  # friction variants only
    sim.set_ground_variants(GroundVariants(heights, np.array([1.0, 0.3])))
    sim.assign_variants(_mask(4, [0, 1, 2, 3]), torch.tensor([0, 0, 1, 1]))
    q = torch.as_tensor(load_motion("walk", "legs22").qpos[[0, 0, 0, 0]], dtype=torch.float32)
    q[:, 0] = 3.0  # over the bumps
    sim.reset(_mask(4, [0, 1, 2, 3]), q, torch.zeros(4, body.model.nv))
    for _ in range(30):
        sim.step(torch.full((4, body.model.nu), 0.3))
    s = sim.state()
    torch.testing.assert_close(s.qpos[0], s.qpos[1], rtol=0, atol=0)
    torch.testing.assert_close(s.qpos[2], s.qpos[3], rtol=0, atol=0)
    assert (s.qpos[0] - s.qpos[2]).abs().max() > 1e-3


@pytest.mark.parametrize("name", ["legs22", "humanoid"])
def test_warp_tracks_mujoco_c_over_a_few_control_steps(name):
    """MuJoCo Warp (float32, on Warp's CPU device here) against MuJoCo C (float64) from the same
    state under the same controls: joint positions within 1e-3 after 5 control steps. Random
    excitations for the muscles; PD targets near the start pose for the humanoid (full-range
    random targets throw it about)."""
    from biomimic.bodies import load_body
    from biomimic.motion.library import load_motion

    body = load_body(name)
    m = body.model
    gen = torch.Generator().manual_seed(0)
    if body.info.actuation == "pd":
        # Its T-pose, joints a little off: the bundled walk's frames have the elbow 8 cm into the
        # trunk, and a penetration resolved explosively parts the two in any float precision.
        start = torch.as_tensor(m.qpos0, dtype=torch.float32).repeat(2, 1)
        start[:, 7:] += 0.1 * (torch.rand(2, m.nq - 7, generator=gen) - 0.5)
        targets = start[:, m.jnt_qposadr[m.actuator_trnid[:, 0]]]
        ctrl = [targets + 0.1 * (torch.rand(2, m.nu, generator=gen) - 0.5) for _ in range(5)]
    else:
        start = torch.as_tensor(load_motion("walk", name).qpos[[5, 25]], dtype=torch.float32)
        ctrl = [torch.rand(2, m.nu, generator=gen) for _ in range(5)]
    states = {}
    for backend in ("mujoco_cpu", "mujoco_warp"):
        sim = _make(backend, body, 2, nthread=1)
        sim.reset(_mask(2, [0, 1]), start, torch.zeros(2, body.model.nv))
        for c in ctrl:
            assert not sim.step(c).any()
        states[backend] = sim.state()
    cpu, warp = states["mujoco_cpu"], states["mujoco_warp"]
    assert (cpu.qpos - start).abs().max() > 1e-2  # it moved
    torch.testing.assert_close(warp.qpos, cpu.qpos, atol=1e-3, rtol=0)
    torch.testing.assert_close(warp.site_pos, cpu.site_pos, atol=1e-3, rtol=0)
