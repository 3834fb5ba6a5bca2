import mujoco
import numpy as np

from biomimic.bodies import RoughTerrain, load_body
from biomimic.motion.library import load_motion


def test_heights_are_seeded_bounded_and_flat_at_the_start():
    t = RoughTerrain(seed=3)
    h = t.heights()
    assert h.min() >= 0.0 and h.max() == 1.0
    np.testing.assert_array_equal(h, RoughTerrain(seed=3).heights())
    assert not np.array_equal(h, RoughTerrain(seed=4).heights())
    x = np.linspace(0, t.length, h.shape[1])
    assert np.all(h[:, x <= t.flat_start] == 0.0)
    assert np.abs(np.diff(h, axis=1)).max() * t.max_height < 0.01  # bumps, not steps (per 5 cm)


def test_feet_collide_with_the_height_field():
    terrain = RoughTerrain(flat_start=0.0, max_height=0.06, seed=1)
    body = load_body("legs22", terrain)
    m = body.model
    hfield = m.geom("terrain").id
    assert m.hfield_size[0][2] == 0.06
    d = mujoco.MjData(m)
    walk = load_motion("walk", "legs22")
    d.qpos[:] = walk.qpos[0]
    d.qpos[0] = 5.0  # over the bumps
    d.qpos[2] += 0.1
    for _ in range(300):
        mujoco.mj_step(m, d)
    feet = {m.body(n).id for n in ("calcn_r", "calcn_l", "toes_r", "toes_l")}
    touching = [
        c
        for c in d.contact[: d.ncon]
        if hfield in (c.geom1, c.geom2) and {m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]} & feet
    ]
    assert touching


def test_optional_slope_rises_after_the_flat_start():
    t = RoughTerrain(max_height=0.0, slope=0.05, length=10.0, flat_start=2.0, seed=0)
    h = t.heights() * t.top
    x = np.linspace(0, t.length, h.shape[1])
    np.testing.assert_allclose(h[0], 0.05 * np.clip(x - 2.0, 0, None), atol=1e-9)
    assert load_body("legs22", t).model.hfield_size[0][2] == np.float64(t.top) == 0.4


def test_a_ground_variant_is_the_model_compiled_on_that_ground():
    import pytest
    import torch

    from biomimic.bodies import terrain_heights
    from biomimic.sim import MujocoCPUSimulator
    from biomimic.sim.base import GroundVariants

    body = load_body("legs22", RoughTerrain(seed=0))
    base = body.model
    compiled = load_body("legs22", RoughTerrain(seed=5)).model
    variants = GroundVariants(terrain_heights(base, RoughTerrain(seed=5))[None], np.array([0.7]))
    sim = MujocoCPUSimulator(base, 2, body.control_substeps, body.mimic_site_ids, nthread=1)
    sim.set_ground_variants(variants)
    sim.assign_variants(torch.tensor([False, True]), torch.tensor([0, 0]))
    variant = sim.batch.get_model(1)
    np.testing.assert_array_equal(variant.hfield_data, compiled.hfield_data)
    assert not np.array_equal(base.hfield_data, compiled.hfield_data)  # the base is left as it was
    assert (variant.geom_friction[:, 0] == 0.7).all() and (base.geom_friction[:, 0] == 1.0).all()
    with pytest.raises(ValueError, match="high"):
        terrain_heights(base, RoughTerrain(seed=5, max_height=0.04))
    with pytest.raises(ValueError, match="height field"):
        terrain_heights(load_body("legs22").model, RoughTerrain(seed=5))
