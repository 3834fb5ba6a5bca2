"""The assistive pair task: its reward terms against hand-computed values, reward sharing, the
recipient's impairment in the simulator per environment, dynamic retargeting of the supporter's
hands inside its gate only, and both agents started from one single-person prior."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from biomimic.learn.ppo import PPO, PPOConfig
from biomimic.learn.train import TrainConfig, Trainer, train
from biomimic.runs import load_checkpoint
from biomimic.tasks import ImitationConfig, make_task
from biomimic.tasks.impairment import HHI_ASSIST, PUBLIC, Impairment
from biomimic.tasks.recipes.assist import ROLES, AssistConfig, hand_contact, head_height, low_torque, power
from biomimic.tasks.terms import STEP_FIELDS


@pytest.fixture(scope="module")
def task():
    return make_task(AssistConfig(num_envs=4, nthread=1))


def _ctx(**parts):
    return SimpleNamespace(**{k: SimpleNamespace(**v) if isinstance(v, dict) else v for k, v in parts.items()})


def test_the_contact_term_replaces_hand_tracking_near_the_partner():
    """Hand 0 is 0.2 m from the partner's upper body, pressing with 50 N: 0.5 exp(-2.5 d) + 0.05
    + 0.1 tanh(50 / 100). Hand 1 is 1 m away: it tracks its reference, 0.1 m off (exp(-40 e^2))."""
    hands = torch.tensor([[[0.2, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    partner = torch.tensor([[[5.0, 5.0, 5.0], [0.0, 0.0, 0.0]]])  # row 1 is the upper body's
    rel = torch.zeros(1, 2, 3)
    ref = rel.clone()
    ref[0, 1, 2] = 0.1
    ctx = _ctx(state={"site_pos": hands}, partner={"site_pos": partner}, touch=torch.tensor([[50.0, 0.0]]),
               frame={"rel_sites": rel}, ref={"rel_site_pos": ref})  # fmt: skip
    value = hand_contact(
        ctx, hands=torch.tensor([0, 1]), sensors=torch.tensor([0, 1]), targets=torch.tensor([1]), track_scale=40.0,
        gate=0.4, scale=0.5, decay=2.5, bonus=0.05, force_weight=0.1, force_cap=100.0,
    )  # fmt: skip
    near = 0.5 * math.exp(-2.5 * 0.2) + 0.05 + 0.1 * math.tanh(0.5)
    far = math.exp(-40.0 * 0.01)
    assert value.item() == pytest.approx(0.5 * (near + far), rel=1e-6)


def test_power_head_height_and_torque_terms():
    state = {"muscle_force": torch.tensor([[2.0, -3.0]]), "muscle_velocity": torch.tensor([[1.0, 2.0]])}
    assert power(_ctx(state=state)).item() == pytest.approx(2.0 + 6.0)
    assert power(_ctx(state=state), cap=5.0).item() == pytest.approx(5.0)
    caps = torch.tensor([[4.0, 6.0]])
    assert low_torque(_ctx(state=state, force_caps=caps)).item() == pytest.approx(1 - 0.5 * (0.5 + 0.5))
    sites = torch.zeros(2, 3, 3)
    sites[:, 1, 2] = torch.tensor([0.8, 2.0])
    heights = head_height(_ctx(state={"site_pos": sites}), head=1, standing=1.6)
    torch.testing.assert_close(heights, torch.tensor([0.5, 1.0]))  # capped at standing


def test_each_role_has_its_terms_and_power_weights(task):
    for role, weight in zip(ROLES, (0.0005, 0.001), strict=True):
        terms = {t.name: t for t in task.roles[role].recipe.rewards}
        assert terms["power"].weight == -weight and terms["power"].params["cap"] == 500.0
    assert "hand_contact" in {t.name for t in task.roles["supporter"].recipe.rewards}
    assert {"head_height", "low_torque"} <= {t.name for t in task.roles["recipient"].recipe.rewards}


def test_the_supporter_gets_half_the_recipients_reward():
    """The same states and actions with reward sharing on (0.5) and off: the supporter's reward
    with sharing is half its own and half the recipient's."""
    actions = {r: 0.3 * torch.ones(4, 69) for r in ROLES}
    results = {}
    for share in (0.0, 0.5):
        t = make_task(AssistConfig(num_envs=4, nthread=1, reward_share=share))
        t.reset(starts=torch.tensor([0, 20, 40, 60]))
        results[share] = t.step(actions).reward
    own, shared = results[0.0], results[0.5]
    torch.testing.assert_close(shared["recipient"], own["recipient"])
    torch.testing.assert_close(shared["supporter"], 0.5 * own["supporter"] + 0.5 * own["recipient"])
    assert not torch.allclose(shared["supporter"], own["supporter"])


def test_impairment_reaches_the_simulator_per_environment(task):
    """Environment 0 as built, 1 the public impairment, 2 HHI-Assist's, 3 a recipient 1.5 x as
    heavy: the models the batch runs carry each, the supporter untouched; a full-strength action
    gives at most 80 N m at any recipient joint in 1, 20 N m at its hips in 2."""
    task.set_impairments([Impairment(), PUBLIC, HHI_ASSIST, Impairment(mass=1.5)])
    try:
        m = task.scene.model
        rec, sup = (task.scene.entities[r] for r in ("recipient", "supporter"))
        hip = m.actuator("recipient/l_hip_y").id
        knee = m.actuator("recipient/l_knee_y").id
        models = task.sim._env_models
        assert models[1].actuator_gainprm[knee, 0] == pytest.approx(0.5 * m.actuator_gainprm[knee, 0])
        assert models[1].actuator_forcerange[hip, 1] == pytest.approx(80.0)
        assert models[2].actuator_forcerange[hip, 1] == pytest.approx(20.0)
        assert models[2].actuator_gainprm[knee, 0] == pytest.approx(m.actuator_gainprm[knee, 0])
        pelvis = m.body("recipient/pelvis").id
        assert models[3].body_mass[pelvis] == pytest.approx(1.5 * m.body_mass[pelvis])
        assert models[1].body_mass[pelvis] == pytest.approx(0.7 * m.body_mass[pelvis])
        for model in models:
            np.testing.assert_array_equal(
                model.actuator_forcerange[sup.actuators], m.actuator_forcerange[sup.actuators]
            )
            assert model.body_mass[m.body("supporter/pelvis").id] == m.body_mass[m.body("supporter/pelvis").id]
        task.reset(starts=torch.zeros(4, dtype=torch.long))
        task.step({r: torch.ones(4, 69) for r in ROLES})
        torque = task.sim.state().muscle_force[:, torch.as_tensor(np.r_[rec.actuators])].abs()
        hips = [k for k, a in enumerate(np.r_[rec.actuators]) if "_hip_" in m.actuator(int(a)).name]
        assert torque[0].max() > 80.0
        assert torque[1].max() <= 80.0 + 1e-3
        assert torque[2, hips].max() <= 20.0 + 1e-3 and torque[2].max() > 20.0
        torch.testing.assert_close(task.roles["recipient"].force_caps[2, hips], torch.full((len(hips),), 20.0))
    finally:
        task.set_impairments([task.cfg.impairment] * 4)


def test_dynamic_retargeting_moves_the_hands_by_the_recipients_error_inside_the_gate(task):
    """During the lift (hands held), environment 1's recipient is displaced by delta: the
    supporter's hand references move by delta; environment 2's supporter is 3 m away (outside the
    1.3 m gate): they stay; environment 0 has no error: nothing moves."""
    task.reset(starts=torch.full((4,), 70))
    s = task.sim.state()
    qpos, qvel = s.qpos.clone(), s.qvel.clone()
    rec, sup = task.roles["recipient"], task.roles["supporter"]
    delta = torch.tensor([0.06, -0.04, 0.02])
    qpos[1, rec.qpos[:3]] += delta
    qpos[2, rec.qpos[:3]] += delta
    qpos[2, sup.qpos[1]] += 3.0
    task.sim.reset(torch.ones(4, dtype=torch.bool), qpos, qvel)
    states = {r: task.sim.state().entity(task.roles[r].entity) for r in ROLES}
    gap = (states["supporter"].root_pos[:, :2] - states["recipient"].root_pos[:, :2]).norm(dim=1)
    assert gap[1] < 1.3 < gap[2]
    shift = task.hand_shift(states)
    torch.testing.assert_close(shift[0], torch.zeros(4, 3), atol=1e-4, rtol=0)
    torch.testing.assert_close(shift[1], delta.expand(4, 3), atol=1e-4, rtol=0)
    torch.testing.assert_close(shift[2], torch.zeros(4, 3))
    # What the supporter's terms read: its hand sites moved (in its reference's heading frame, by
    # |delta|), every other site where the mocap has it.
    moved = task._contexts()["supporter"].ref.rel_site_pos
    plain = sup.ref.at(task.start + task.t, task.clip, STEP_FIELDS).rel_site_pos
    offset = (moved - plain).norm(dim=-1)
    hands = task.moved_sites
    torch.testing.assert_close(offset[1, hands], delta.norm().expand(4), atol=1e-4, rtol=0)
    others = torch.ones(offset.shape[1], dtype=torch.bool)
    others[hands] = False
    assert offset[:, others].max() == 0 and offset[2].max() == 0


def test_both_agents_start_from_one_prior_acting_as_it_did(tmp_path):
    """A single-person tracking run on the humanoid starts both pair agents: the partner,
    contact and role inputs it never saw come in at zero weight, so at step 0 each agent's
    action is the prior's on the prior's own observation terms."""
    ppo = PPOConfig(total_steps=64, rollout_steps=16, width=32, blocks=1)
    prior = train(TrainConfig(task=ImitationConfig(body="humanoid", num_envs=4, nthread=1), runs_dir=str(tmp_path),
                              run_name="prior", ppo=ppo, progress=False))  # fmt: skip
    cfg = TrainConfig(task=AssistConfig(num_envs=4, nthread=1), runs_dir=str(tmp_path), run_name="pair", ppo=ppo,
                      progress=False, init_from=str(prior))  # fmt: skip
    trainer = Trainer(cfg, tmp_path / "pair")
    saved = load_checkpoint(prior)["groups"]["humanoid"]
    single = PPO(saved["obs_dim"], 69, ppo)
    single.load_state_dict(saved["ppo"])
    obs = trainer.task.reset()
    for role in ROLES:
        layout = trainer.task.obs_layouts[role]
        assert layout.names[: len(layout.names) - 5] == [n for n, _ in saved["obs_layout"]]  # its terms lead
        mine = trainer.groups[role].ppo.act_deterministic(obs[role])
        theirs = single.act_deterministic(obs[role][:, : saved["obs_dim"]])
        torch.testing.assert_close(mine, theirs)


def test_physical_state_initialization_restarts_from_kept_simulated_states():
    """Well-tracked states are kept as the pair plays; a new episode then starts from one (with
    its clip frame), not from the mocap."""
    t = make_task(AssistConfig(num_envs=4, nthread=1, psi_share=1.0, psi_buffer=1))
    t.reset(starts=torch.full((4,), 30))
    t.step({r: torch.zeros(4, 69) for r in ROLES})
    assert t.psi_filled[:1].all()  # one step after a reference start, both track within half the threshold
    s = t.sim.state()
    kept = s.qpos.clone()
    kept[0, t.roles["supporter"].qpos[0]] += 0.2  # a state no mocap frame has
    t._psi_keep(torch.tensor([True, False, False, False]), kept, s.qvel)
    t._reset_where(torch.ones(4, dtype=torch.bool))
    torch.testing.assert_close(t.sim.state().qpos, kept[:1].expand(4, -1), atol=1e-5, rtol=0)
    assert (t.start == 31).all() and (t.t == 0).all()


def test_reset_puts_each_environment_on_its_own_pair_clip(tmp_path):
    """Two help-up variants of different tempo: `clips` starts environment i on clip clips[i]
    (its recipient at that clip's frame), and a clip or start outside the clips is refused."""
    from biomimic.errors import ConfigError
    from biomimic.motion.help_up import help_up_pair

    for tempo, name in ((1.0, "a"), (1.2, "b")):
        help_up_pair(tempo=tempo, name=name)[0].save(tmp_path / f"{name}.npz")
    t = make_task(AssistConfig(num_envs=4, nthread=1, motion=str(tmp_path)))
    lengths = t.lengths.tolist()
    assert t.clip_names == ["a", "b"] and lengths[1] > lengths[0]
    starts = torch.tensor([0, 0, lengths[0] + 5, 70])
    t.reset(starts=starts, clips=torch.tensor([0, 1, 1, 0]))
    assert t.clip.tolist() == [0, 1, 1, 0]
    rec = t.roles["recipient"]
    want = rec.ref.at(starts, t.clip, ("qpos",)).qpos
    torch.testing.assert_close(t.reference_qpos()[:, rec.qpos], want)
    slower = rec.ref.at(starts[3:], torch.ones(1, dtype=torch.long), ("qpos",)).qpos[0]
    assert (want[3] - slower).abs().max() > 0.01  # frame 70 of the other tempo is another pose
    with pytest.raises(ConfigError, match="clips must be 4 indices"):
        t.reset(starts=torch.zeros(4, dtype=torch.long), clips=torch.tensor([0, 1, 2, 0]))
    with pytest.raises(ConfigError, match="within their clips"):
        t.reset(starts=starts, clips=torch.tensor([0, 1, 0, 0]))  # frame lengths[0] + 5 is past clip a


def test_the_command_line_sets_any_joint_groups_impairment():
    """Per-group tables are one GROUP=VALUE,... argument, so the HHI-Assist setting (hips and
    trunk capped, nothing else) is reachable from `train-assist`, not only the default's keys."""
    import tyro

    from biomimic.studies.assist.cli import AssistTrainConfig
    from biomimic.tasks.impairment import group_table

    hhi = ["--task.impairment.mass", "1", "--task.impairment.gain.groups", "",
           "--task.impairment.torque-limit.groups", "hips=20, trunk=40"]  # fmt: skip
    assert tyro.cli(AssistTrainConfig, args=hhi).task.impairment == HHI_ASSIST
    assert tyro.cli(AssistTrainConfig, args=[]).task.impairment == PUBLIC
    for bad in ("hips:20", "hips=strong", "hips=nan"):
        with pytest.raises(ValueError, match="is not GROUP=NUMBER"):
            group_table(bad)
