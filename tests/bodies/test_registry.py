import mujoco
import pytest

from biomimic.bodies import BODIES, load_body
from biomimic.errors import UnknownBodyError

EXPECTED = {  # name: (DoF, muscles, mimic sites)
    "legs22": (14, 22, 9),
    "myolegs": (20, 80, 9),
    "myofullbody": (77, 416, 17),
    "bimanual": (54, 126, 6),
    "humanoid": (75, 0, 24),  # PD: 69 position actuators, no muscles
}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_body_counts(name):
    body = load_body(name)
    dof, muscles, sites = EXPECTED[name]
    assert body.dof == dof
    assert len(body.muscles) == muscles
    assert body.model.nu == (muscles or 69)
    assert len(body.mimic_site_ids) == sites
    assert body.model.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE


def test_registry_lists_the_five_bodies():
    assert set(BODIES) == set(EXPECTED)


def test_legs22_is_the_thesis_model(legs22):
    names = legs22.muscle_names
    per_side = sorted(n[:-2] for n in names if n.endswith("_r"))
    assert per_side == sorted(
        [
            "abd",
            "add",
            "hamstrings",
            "bifemsh",
            "glutmax",
            "iliopsoas",
            "rectfem",
            "vasti",
            "gastroc",
            "soleus",
            "tibant",
        ]
    )
    assert sorted(n[:-2] for n in names if n.endswith("_l")) == per_side
    joints = {legs22.model.joint(j).name for j in legs22.joints}
    assert joints == {"root"} | {
        f"{j}_{s}" for j in ("hip_flexion", "hip_adduction", "knee_angle", "ankle_angle") for s in "rl"
    }
    for locked in ("hip_rotation_r", "mtp_angle_l", "subtalar_angle_r"):
        assert mujoco.mj_name2id(legs22.model, mujoco.mjtObj.mjOBJ_JOINT, locked) == -1
    assert 60 < legs22.mass < 90


def test_unknown_body_names_the_choices():
    with pytest.raises(UnknownBodyError, match="legs22.*myolegs"):
        load_body("legs99")
