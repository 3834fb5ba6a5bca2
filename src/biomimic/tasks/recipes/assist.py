"""AssistMimic's two-agent help-up task as terms (`../shared/reference.md` section 2): each
agent tracks its own role of a `PairMotion` and sees its partner and its contacts; the
supporter's hand tracking gives way to a contact-promoting term near the recipient's upper body;
the recipient is rewarded for getting its head up on less torque of its own; both pay for power.
Reward sharing (the supporter's reward half its own, half the recipient's) is the task's, since
it needs both agents' rewards (`tasks/assist.py`)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import ClassVar

import torch

from biomimic.errors import ConfigError
from biomimic.tasks.config import ImitationConfig
from biomimic.tasks.geometry import to_frame
from biomimic.tasks.impairment import PUBLIC, Impairment
from biomimic.tasks.recipes.tracking import deviation_terminations, tracking_observations, tracking_rewards
from biomimic.tasks.terms import Frame, ObsTerm, Recipe, RewardTerm, StepContext, mean_sq_norm

ROLES = ("supporter", "recipient")
# Touch sensors an agent feels its partner through (hands, wrists, elbows), as the humanoid names them.
CONTACT_SENSORS = ("l_hand_touch", "r_hand_touch", "l_wrist_touch", "r_wrist_touch", "l_elbow_touch", "r_elbow_touch")
HAND_SITES = ("mimic_fingers_l", "mimic_fingers_r")  # where a hand grips (the palm's knuckle line)
HAND_SENSORS = ("l_hand_touch", "r_hand_touch")
MOVED_SITES = ("mimic_hand_l", "mimic_fingers_l", "mimic_hand_r", "mimic_fingers_r")  # by dynamic retargeting
UPPER_BODY = (
    "mimic_spine2", "mimic_torso", "mimic_neck", "mimic_head", "mimic_collar_l", "mimic_collar_r",
    "mimic_shoulder_l", "mimic_shoulder_r", "mimic_elbow_l", "mimic_elbow_r", "mimic_hand_l", "mimic_hand_r",
    "mimic_fingers_l", "mimic_fingers_r",
)  # fmt: skip


@dataclass
class ContactReward:
    """The supporter's contact-promoting hand term: within `gate` of the recipient's upper body
    a hand earns `scale exp(-decay d) + bonus + force_weight tanh(F / force_cap)` (d the hand's
    distance to the nearest upper-body site, F its touch force: soft-capped) instead of tracking
    its reference. Gate, scale, decay and bonus: the public AssistMimic configuration; the force
    part's weight and cap are BioMimic's (the public text gives no usable figure)."""

    weight: float = 0.3
    gate: float = 0.4
    scale: float = 0.5
    decay: float = 2.5
    bonus: float = 0.05
    force_weight: float = 0.1
    force_cap: float = 100.0  # N


@dataclass
class AssistReward:
    """The recipient's assistive term: its head up (height over its standing reference head
    height, capped at 1) and its own joint torque low (1 - mean |torque| / cap). Weights are
    BioMimic's choice."""

    head_weight: float = 0.1
    torque_weight: float = 0.05


@dataclass
class AssistConfig(ImitationConfig):
    """Two humanoids, a supporter and an impaired recipient, reproducing a `PairMotion`
    together. `motion`: 'help_up' (the generated pair, `motion/help_up.py`) or a pair `.npz`;
    the bodies are the pair's own (each role's Motion names its sized humanoid), `body` is
    only the run's label."""

    RECIPES: ClassVar[tuple[str, ...]] = ("assist",)

    recipe: str = "assist"
    body: str = "humanoid"
    motion: str = "help_up"
    site_deviation_threshold: float = 0.25  # m, mean joint deviation (the public config)
    impairment: Impairment = field(default_factory=lambda: copy.deepcopy(PUBLIC))
    """The recipient's weakness (kappa): by default the public configuration's (mass 0.7, gains
    hips=0.5,knees=0.5,ankles=0.5,toes=0.5, torque limit all=80); the HHI-Assist setting is
    `--task.impairment.mass 1 --task.impairment.gain.groups '' --task.impairment.torque-limit.groups
    hips=20,trunk=40`."""
    contact: ContactReward = field(default_factory=ContactReward)
    assist: AssistReward = field(default_factory=AssistReward)
    power_weights: tuple[float, float] = (0.0005, 0.001)
    """Power penalty per agent (supporter, recipient): the public configuration's."""
    power_cap: float = 500.0
    """The power (W) the penalty saturates at: BioMimic's. A policy fresh from its prior jitters
    at thousands of watts, which at the public weights makes every step's reward negative, and a
    policy paid less than nothing per step learns to end its episodes early."""
    reward_share: float = 0.5
    """The share of the recipient's reward in the supporter's (0: each its own)."""
    retarget_gate: float = 1.3
    """Dynamic reference retargeting: while the two roots are within this (m, horizontally), the
    supporter's hand references move with the recipient's tracking error; 0: off."""
    psi_share: float = 0.2
    """Physical state initialization: the share of new episodes started from a recent simulated
    state both agents tracked well (not a mocap frame); 0: off (evaluation turns it off)."""
    psi_buffer: int = 256
    """How many recent good simulated states physical state initialization keeps."""
    supporter_mode: str = "policy"
    """How the supporter moves: 'policy' (its actions), 'replay' (its reference, played
    kinematically: a baseline) or 'passive' (no joint torque: a baseline). Only a person in
    'policy' mode ends an episode by deviating from its reference."""
    recipient_mode: str = "policy"
    """As `supporter_mode`, for the recipient."""

    def check(self) -> None:
        modes = ("policy", "replay", "passive")
        for role in ROLES:
            mode = getattr(self, f"{role}_mode")
            if mode not in modes:
                raise ConfigError(f"--task.{role}-mode must be one of {', '.join(modes)}, got {mode!r}")
        bad = {
            "psi_share": not 0 <= self.psi_share <= 1,
            "psi_buffer": self.psi_buffer < 1,
            "reward_share": not 0 <= self.reward_share <= 1,
        }
        for name, wrong in bad.items():
            if wrong:
                raise ConfigError(f"--task.{name.replace('_', '-')} out of range: {getattr(self, name)}")
        self.impairment.check()


@dataclass(frozen=True, eq=False)
class PairContext(StepContext):
    """One agent's step context with its partner: the partner's state and root frame, the
    agent's contact sensors, its actuators' torque caps (per environment, after impairment)."""

    partner: object = None  # EntityState
    partner_frame: Frame | None = None
    touch: torch.Tensor | None = None  # (N, len(CONTACT_SENSORS)) touch forces (N)
    force_caps: torch.Tensor | None = None  # (N, act) the agent's torque caps (N m)
    role: int = 0  # index in ROLES


# --- observations ----------------------------------------------------------------------------


def partner_sites_h(ctx: PairContext) -> torch.Tensor:
    """The partner's sites from the agent's root, in the agent's heading frame."""
    return to_frame(ctx.frame.heading, ctx.partner.site_pos - ctx.frame.root.unsqueeze(1)).flatten(1)


def partner_root_vel_h(ctx: PairContext) -> torch.Tensor:
    return to_frame(ctx.frame.heading, ctx.partner.root_lin_vel)


def contact_force(ctx: PairContext, unit: float = 100.0) -> torch.Tensor:
    return torch.log1p(ctx.touch.clamp_min(0.0) / unit)


def contact_flag(ctx: PairContext, threshold: float = 1.0) -> torch.Tensor:
    return (ctx.touch > threshold).float()


def role_label(ctx: PairContext) -> torch.Tensor:
    label = torch.zeros(ctx.state.qpos.shape[0], len(ROLES), device=ctx.state.qpos.device)
    label[:, ctx.role] = 1.0
    return label


def pair_observations(foot_sensors: int) -> list[ObsTerm]:
    """The single-person tracking observation first (so a tracking prior's columns keep their
    names), then the partner, the contacts and the role."""
    return tracking_observations(True, foot_sensors) + [
        ObsTerm("partner_sites_h", partner_sites_h, "sites"),
        ObsTerm("partner_root_vel_h", partner_root_vel_h, "heading_vectors"),
        ObsTerm("contact_force", contact_force),
        ObsTerm("contact_flag", contact_flag),
        ObsTerm("role", role_label),
    ]


# --- rewards ---------------------------------------------------------------------------------


def site_tracking(ctx: StepContext, rows: torch.Tensor, scale: float) -> torch.Tensor:
    """exp(-scale * mean squared site error) over some of the sites (relative to the root)."""
    return torch.exp(-scale * mean_sq_norm(ctx.frame.rel_sites[:, rows], ctx.ref.rel_site_pos[:, rows]))


def hand_contact(
    ctx: PairContext,
    hands: torch.Tensor,
    sensors: torch.Tensor,
    targets: torch.Tensor,
    track_scale: float,
    gate: float,
    scale: float,
    decay: float,
    bonus: float,
    force_weight: float,
    force_cap: float,
) -> torch.Tensor:
    """Mean over the supporter's hands of the contact term where the hand is within `gate` of the
    partner's upper body (`targets` rows), of its tracking term elsewhere (`ContactReward`)."""
    hand = ctx.state.site_pos[:, hands]  # (N, H, 3)
    d = (hand.unsqueeze(2) - ctx.partner.site_pos[:, targets].unsqueeze(1)).norm(dim=-1).amin(dim=2)  # (N, H)
    force = ctx.touch[:, sensors].clamp_min(0.0)
    contact = scale * torch.exp(-decay * d) + bonus + force_weight * torch.tanh(force / force_cap)
    track = torch.exp(-track_scale * (ctx.frame.rel_sites[:, hands] - ctx.ref.rel_site_pos[:, hands]).square().sum(-1))
    return torch.where(d < gate, contact, track).mean(dim=1)


def power(ctx: StepContext, cap: float = float("inf")) -> torch.Tensor:
    """Sum over actuators of |torque x joint velocity| (W), saturating at `cap`."""
    return (ctx.state.muscle_force * ctx.state.muscle_velocity).abs().sum(dim=1).clamp_max(cap)


def head_height(ctx: StepContext, head: int, standing: float) -> torch.Tensor:
    return (ctx.state.site_pos[:, head, 2] / standing).clamp(0.0, 1.0)


def low_torque(ctx: PairContext) -> torch.Tensor:
    return 1.0 - (ctx.state.muscle_force.abs() / ctx.force_caps).clamp_max(1.0).mean(dim=1)


def _rows(names: list[str], wanted, device) -> torch.Tensor:
    return torch.as_tensor([names.index(s) for s in wanted], device=device)


def assist_recipe(cfg: AssistConfig, setup) -> Recipe:
    """One role's terms. `setup`: the role's body, reference and role (`tasks.recipes.RecipeSetup`)."""
    names, device, role = setup.site_names, setup.device, setup.role
    rewards = tracking_rewards(cfg)
    if role == "supporter":
        # Its sites are tracked without the gripping hands; those are scored by the contact term.
        site = next(t for t in rewards if t.name == "site_pos")
        others = _rows(names, [s for s in names if s not in HAND_SITES], device)
        c = cfg.contact
        contact = {
            "hands": _rows(names, HAND_SITES, device),
            "sensors": _rows(list(CONTACT_SENSORS), HAND_SENSORS, device),
            "targets": _rows(names, UPPER_BODY, device),
            "track_scale": cfg.scales.site_pos,
            **{k: getattr(c, k) for k in ("gate", "scale", "decay", "bonus", "force_weight", "force_cap")},
        }
        rewards = [t for t in rewards if t.name != "site_pos"] + [
            RewardTerm("site_pos", site_tracking, site.weight, {"rows": others, "scale": site.params["scale"]}),
            RewardTerm("hand_contact", hand_contact, c.weight, contact),
        ]
    else:
        a, head = cfg.assist, names.index("mimic_head")
        standing = float(setup.ref.every_frame(("site_pos",)).site_pos[:, head, 2].max())
        rewards += [
            RewardTerm("head_height", head_height, a.head_weight, {"head": head, "standing": standing}),
            RewardTerm("low_torque", low_torque, a.torque_weight),
        ]
    rewards.append(RewardTerm("power", power, -cfg.power_weights[ROLES.index(role)], {"cap": cfg.power_cap}))
    return Recipe(
        observations=tuple(pair_observations(setup.foot_sensors)),
        rewards=tuple(rewards),
        terminations=tuple(deviation_terminations(cfg)),
    )
