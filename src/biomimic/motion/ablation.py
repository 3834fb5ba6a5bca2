"""The retargeting ablation of the MuscleMimic digest (GMR-Fit vs plain IK), as a command.

The same clips are retargeted with and without the model's joint limits and joint-equality
couplings; each variant reports joint-limit violation rate, tendon jump rate and site RMSE.
Clips come from a folder of sources, or are generated: random smooth motions of the body whose
sites are distorted as another subject's would be (segment lengths off by up to
`proportion`, plus marker noise), so that the targets cannot all be met within the limits,
which is the situation real motion capture puts a retargeter in.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from biomimic.errors import ConfigError
from biomimic.motion.dataset import SourceOptions
from biomimic.motion.markers import MarkerSet
from biomimic.motion.retarget import RetargetConfig

# Kinematic chain of mimic site keys: each site's parent (distortion scales parent -> child).
SITE_PARENTS = {
    "hip_r": "pelvis", "knee_r": "hip_r", "ankle_r": "knee_r", "toe_r": "ankle_r",
    "hip_l": "pelvis", "knee_l": "hip_l", "ankle_l": "knee_l", "toe_l": "ankle_l",
    "torso": "pelvis", "head": "torso",
    "shoulder_r": "torso", "elbow_r": "shoulder_r", "hand_r": "elbow_r",
    "shoulder_l": "torso", "elbow_l": "shoulder_l", "hand_l": "elbow_l",
}  # fmt: skip

VARIANTS = {
    "limits+equality": {"joint_limits": True, "equality_constraints": True},
    "limits only": {"joint_limits": True, "equality_constraints": False},
    "equality only": {"joint_limits": False, "equality_constraints": True},
    "neither": {"joint_limits": False, "equality_constraints": False},
}
METRICS = ("joint_limit_violation_rate", "tendon_jump_rate", "site_rmse_m")


@dataclass
class AblationConfig:
    body: str = "myofullbody"
    src: Path | None = None
    """Folder of source clips (as `biomimic retarget` reads); default: generated clips."""
    source: SourceOptions = field(default_factory=SourceOptions)
    clips: int = 3
    seconds: float = 2.0
    proportion: float = 0.1
    """Generated clips: each segment's length is scaled by a factor in 1 +- this."""
    noise_m: float = 0.005
    seed: int = 0
    out: Path | None = None
    """Write the per-clip results and means here as JSON."""


def distort_markers(markers: MarkerSet, proportion: float, noise_m: float, rng: np.random.Generator) -> MarkerSet:
    """Another subject's proportions: scale every parent -> child site offset by a random
    per-segment factor (top-down, so children follow their parents), then add noise."""
    keys = [n.removeprefix("mimic_") for n in markers.names]
    pos = markers.positions.copy()
    out = pos.copy()
    for k, key in enumerate(keys):  # mimic sites are listed parents first
        parent = SITE_PARENTS.get(key)
        if parent in keys:
            p = keys.index(parent)
            out[:, k] = out[:, p] + rng.uniform(1 - proportion, 1 + proportion) * (pos[:, k] - pos[:, p])
    out += rng.normal(scale=noise_m, size=out.shape)
    meta = dict(markers.metadata, frame="distorted")
    return MarkerSet(markers.fps, list(markers.names), out, None, markers.source, meta)


def _clips(cfg: AblationConfig, body) -> list[tuple[str, MarkerSet]]:
    if cfg.src is not None:
        from biomimic.motion.dataset import find_sources, read_markers, site_map_for
        from biomimic.motion.retarget import map_to_sites

        site_names = [n for n, _ in body.info.mimic_sites]
        out = []
        for path in find_sources(Path(cfg.src)):
            found = read_markers(path, cfg.source)
            if found is None:
                continue  # joint-angle tables involve no IK
            sets, fmt = found
            for suffix, markers in sets:
                site_map = site_map_for(markers, site_names, fmt, cfg.source)
                out.append((path.stem + suffix, map_to_sites(markers, body, site_map)))
        return out
    from biomimic.motion.synthetic import random_motion, site_markers

    rng = np.random.default_rng(cfg.seed)
    return [
        (
            f"generated_{cfg.seed + k}",
            distort_markers(
                site_markers(body, random_motion(body, cfg.seconds, 100.0, seed=cfg.seed + k), False),
                cfg.proportion,
                cfg.noise_m,
                rng,
            ),
        )
        for k in range(cfg.clips)
    ]


def run_ablation(cfg: AblationConfig) -> dict:
    from tqdm import tqdm

    from biomimic.bodies import load_body
    from biomimic.motion.retarget import Retargeter

    body = load_body(cfg.body)
    clips = _clips(cfg, body)
    if not clips:
        raise ConfigError(f"{cfg.src}: no point-based clips (BVH, C3D, SMPL) to retarget")
    per_clip = {name: {} for name in VARIANTS}
    with tqdm(total=len(VARIANTS) * len(clips), desc="ablation", unit="clip") as bar:
        for variant, flags in VARIANTS.items():
            retargeter = Retargeter(body, replace(RetargetConfig(), **flags))
            for clip, markers in clips:
                q = retargeter.retarget(markers, name=clip).metadata["quality"]
                per_clip[variant][clip] = {k: q[k] for k in METRICS}
                bar.update(1)
    means = {v: {k: float(np.mean([c[k] for c in rows.values()])) for k in METRICS} for v, rows in per_clip.items()}
    result = {"config": {k: str(v) for k, v in asdict(cfg).items()}, "mean": means, "per_clip": per_clip}
    if cfg.out:
        Path(cfg.out).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.out).write_text(json.dumps(result, indent=1))
    return result


def format_ablation(result: dict) -> str:
    lines = [f"{'variant':18s} {'joint-limit viol.':>18s} {'tendon jumps':>13s} {'site RMSE (m)':>14s}"]
    for variant, m in result["mean"].items():
        lines.append(
            f"{variant:18s} {100 * m['joint_limit_violation_rate']:17.2f}% {100 * m['tendon_jump_rate']:12.3f}% "
            f"{m['site_rmse_m']:14.4f}"
        )
    return "\n".join(lines)
