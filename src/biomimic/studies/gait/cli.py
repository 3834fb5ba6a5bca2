"""The gait study's commands (`train-gait`, `gait`, `gait-study`, `demo`), registered into the
`biomimic` command by `cli.py`."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Literal

import tyro

from biomimic.errors import ConfigError
from biomimic.studies.gait.evaluate import GaitEvalConfig
from biomimic.studies.gait.validate import ValidateConfig


@dataclass
class TrainGait:
    """Train a gait-study preset with one command: 'walk-level' (legs22, level ground) or
    'walk-rough' (rough-ground curriculum to 0.06 m, fine-tuned from a walk-level run)."""

    preset: tyro.conf.Positional[Literal["walk-level", "walk-rough"]]
    recipe: Literal["tracking", "thesis"] = "tracking"
    init_from: str = ""
    """Run folder or shipped policy to fine-tune from (default: walk-level from the shipped
    'legs22-walk', walk-rough from the shipped 'walk-level')."""
    from_scratch: bool = False
    """Train from random weights instead (walk-level: 14 M steps)."""
    motion: str = "walk"
    """The reference walk: 'walk' (the bundled one) or a Motion file, e.g. one `biomimic
    build-walk` wrote; `gait` and `validate` then compare the policy with that file."""
    total_steps: int | None = None
    curriculum: tuple[float, ...] | None = None
    """Rough-terrain heights (m) trained in turn (default: the preset's, walk-rough 0.02 0.04
    0.06); one height, e.g. `--curriculum 0.06`, goes on training a rough policy at that height."""
    effort_weight: float | None = None
    """Override the preset's effort cost (`GaitOptions.effort_weight`; tracking recipe)."""
    angle_weight: float | None = None
    """Override the preset's gait-angle term weight (`GaitOptions.angle_weight`; tracking recipe). The
    goal term (0.2) and this share the reward with tracking: their sum must be <= 1."""
    bounce_weight: float | None = None
    """Weight of the vertical pelvis-acceleration cost (`GaitOptions.bounce_weight`; tracking
    recipe; the presets have none)."""
    max_heading_deg: float | None = None
    """End training episodes when the pelvis turns more than this from the reference's heading
    (`GaitOptions.max_heading_deg`; tracking recipe; the presets have none)."""
    angle_joint_weights: tuple[float, float, float, float] | None = None
    """Override the preset's factors on hip flexion, hip adduction, knee and ankle errors in the
    gait-angle term (`GaitOptions.angle_joint_weights`; tracking recipe)."""
    max_action_std: float | None = None
    """Override the preset's cap on the policy's exploration noise (0: none)."""
    noise_correlation: float | None = None
    """Override the preset's step-to-step correlation of the exploration noise (`PPOConfig.noise_correlation`)."""
    runs_dir: str = "runs"
    run_name: str = ""
    progress: bool = True

    def execute(self) -> None:
        from biomimic.learn.train import train
        from biomimic.studies.gait.presets import preset

        cfg = preset(self.preset, self.recipe, self.from_scratch)
        gait = {
            k: v
            for k, v in (
                ("effort_weight", self.effort_weight),
                ("angle_weight", self.angle_weight),
                ("angle_joint_weights", self.angle_joint_weights),
                ("bounce_weight", self.bounce_weight),
                ("max_heading_deg", self.max_heading_deg),
            )
            if v is not None
        }
        if gait and self.recipe != "tracking":
            raise ConfigError(f"{', '.join(gait)} belong to the tracking recipe, not {self.recipe!r}")
        cfg.task = replace(cfg.task, gait=replace(cfg.task.gait, **gait))
        if self.max_action_std is not None:
            cfg.ppo.max_action_std = self.max_action_std
        if self.noise_correlation is not None:
            cfg.ppo.noise_correlation = self.noise_correlation
        cfg.runs_dir, cfg.progress = self.runs_dir, self.progress
        cfg.run_name = self.run_name or f"{self.preset}-{self.recipe}"
        if self.init_from:
            cfg.init_from = self.init_from
        if self.motion != "walk":
            if not Path(self.motion).is_file():
                raise ConfigError(f"--motion {self.motion!r}: no such file (a Motion .npz, or 'walk')")
            cfg.task = replace(cfg.task, motion=str(Path(self.motion).resolve()))
        if self.total_steps:
            cfg.ppo.total_steps = self.total_steps
        if self.curriculum is not None:
            if cfg.task.terrain != "rough":
                raise ConfigError(f"--curriculum needs a rough-ground preset, not {self.preset!r}")
            cfg.terrain_curriculum = self.curriculum
        print(f"run folder: {train(cfg)}")


@dataclass
class Gait:
    """Gait analysis of a run's policy over seeded long episodes on level and/or rough ground:
    events, joint-angle curves vs the reference, RMSE left/right, activations, work -> report.md."""

    run: tyro.conf.Positional[str]
    """A run folder or a shipped policy's name."""
    terrain: Literal["level", "rough", "both"] = "both"
    config: Annotated[GaitEvalConfig, tyro.conf.arg(name="")] = field(default_factory=GaitEvalConfig)
    out: Path | None = None
    """Report folder (default: RUN/gait; for a shipped policy gait-NAME, not inside the package)."""

    def execute(self) -> None:
        from biomimic.runs import run_and_output
        from biomimic.studies.gait.report import gait_report

        run, out = run_and_output(self.run, self.out, "gait")
        terrains = ("level", "rough") if self.terrain == "both" else (self.terrain,)
        path, results = gait_report(run, terrains, self.config, out)
        _print_gait(results, self.config.seconds)
        print(f"written: {path}")


def _print_gait(results: dict, seconds: float) -> None:
    for terrain, r in results.items():
        causes = [ep.get("failure", "") for ep in r["episodes"]]
        failed = ", ".join(f"{causes.count(c)} {c}" for c in ("fell", "heading", "slow") if c in causes)
        print(
            f"{terrain}: {r['walked_full']}/{len(r['episodes'])} walked {seconds:g} s"
            f"{f' ({failed})' if failed else ''}, mean survival {r['survival_s_mean']:.1f} s, "
            f"speed {r['speed_m_s']:.2f} m/s"
        )


@dataclass
class Validate:
    """Validate a walking policy and its reference walk against normative human gait: per-foot
    ground force, centre of pressure, joint moments and powers (inverse dynamics), sagittal
    angles, muscle timing, temporal-distance figures, metabolic cost -> report.md, plots, JSON."""

    run: tyro.conf.Positional[str]
    """A run folder or a shipped policy's name."""
    config: Annotated[ValidateConfig, tyro.conf.arg(name="")] = field(default_factory=ValidateConfig)
    out: Path | None = None
    """Report folder (default: RUN/validation; for a shipped policy validation-NAME)."""

    def execute(self) -> None:
        from biomimic.runs import run_and_output
        from biomimic.studies.gait.validate import validate

        run, out = run_and_output(self.run, self.out, "validation")
        r = validate(run, out, self.config, label=self.run)["policy"]
        right = r["grf"]["right"]
        print(
            f"{r['episodes']} episodes: stance {r['temporal']['stance_pct']:.1f} %, GRF peaks "
            f"{right['first_peak_bw']:.2f} / {right['second_peak_bw']:.2f} BW, trough {right['trough_bw']:.2f} BW, "
            f"unloaded {r['grf']['unloaded_pct']:.1f} %, knee correlation "
            f"{r['joints']['knee_angle_r'].get('correlation', float('nan')):.2f}"
        )
        print(f"written: {out / 'report.md'}")


@dataclass
class GaitStudy:
    """The gait study in one report: the walk-level, walk-rough and thesis-recipe policies (run
    folders or shipped policy names), each on level and rough ground, with the study's targets."""

    walk_level: str = "walk-level"
    walk_rough: str = "walk-rough"
    thesis: str = ""
    """The thesis recipe's run (left out when empty)."""
    config: Annotated[GaitEvalConfig, tyro.conf.arg(name="")] = field(default_factory=GaitEvalConfig)
    out: Path = Path("gait-study")

    def execute(self) -> None:
        from biomimic.runs import resolve_run
        from biomimic.studies.gait.report import study_report

        named = {"walk-level": self.walk_level, "walk-rough": self.walk_rough, "thesis": self.thesis}
        runs = {name: resolve_run(value) for name, value in named.items() if value}
        path, results = study_report(runs, self.config, self.out)
        _print_gait(results, self.config.seconds)
        print(f"written: {path}")


@dataclass
class Demo:
    """'gait' (the default): walk the shipped gait policies, walk-level and walk-rough, each on
    level and rough ground, with a video of each on its own ground and the gait-study report
    (about a minute on 2 CPU cores). 'assist': the shipped pair policy helping its recipient up
    from the seat of the generated help-up clip, its table and video."""

    which: tyro.conf.Positional[Literal["gait", "assist"]] = "gait"
    out: Path = Path("demo")
    assist_policy: str = "help-up"
    level_policy: str = "walk-level"
    rough_policy: str = "walk-rough"
    episodes: int = 4
    seconds: float = 8.0
    video_seconds: float = 3.0
    assist_episodes: int = 16
    """Episodes per condition of 'assist' (its clip is 5.8 s; a success rate needs more than four)."""
    assist_video_seconds: float = 6.0

    def execute(self) -> None:
        if self.which == "assist":
            from biomimic.analysis.assist_eval import table
            from biomimic.studies.assist.demo import assist_demo

            result, video = assist_demo(self.assist_policy, self.out, self.assist_episodes, self.assist_video_seconds)
            print(table(result))
            print(f"written: {self.out / 'assist.md'}, {video}")
            return
        from biomimic.analysis.render import render
        from biomimic.runs import resolve_run
        from biomimic.studies.gait.evaluate import GaitEvalConfig
        from biomimic.studies.gait.report import study_report

        runs = {"walk-level": resolve_run(self.level_policy), "walk-rough": resolve_run(self.rough_policy)}
        cfg = GaitEvalConfig(episodes=self.episodes, seconds=self.seconds)
        path, results = study_report(runs, cfg, self.out)
        videos = []
        for name, run in runs.items():  # each video replays the report's first episode on its own ground
            first = results[f"{name} on {'rough' if 'rough' in name else 'level'}"]["episodes"][0]
            out = self.out / f"{name}.mp4"
            videos.append(render(run, out, self.video_seconds, 480, 270, fps=25, start_frame=first["start_frame"]))
        _print_gait(results, self.seconds)
        print(f"written: {path}, {', '.join(map(str, videos))}")
