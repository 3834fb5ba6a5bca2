"""The `biomimic` command. Every subcommand takes --help."""

from __future__ import annotations

import json
import signal
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import tyro

from biomimic.benchmark import BenchConfig
from biomimic.errors import BioMimicError, ConfigError
from biomimic.learn.stop_signal import TrainingStopped
from biomimic.learn.train import TrainConfig
from biomimic.motion.ablation import AblationConfig
from biomimic.motion.benchmark import RetargetBenchConfig
from biomimic.motion.dataset import DatasetConfig, SourceOptions
from biomimic.studies.assist.cli import AssistAblation, AssistTrainConfig, Distill
from biomimic.studies.gait.cli import Demo, Gait, GaitStudy, TrainGait, Validate


@dataclass
class Train:
    """Train a muscle-driven tracking policy with PPO (default: legs22 tracking the bundled walk on the CPU)."""

    config: Annotated[TrainConfig, tyro.conf.arg(name="")] = field(default_factory=TrainConfig)
    resume: Path | None = None
    """Continue a killed or finished run from its last checkpoint (its own config is used)."""
    total_steps: int | None = None
    """The total step count to train up to: the same as --ppo.total-steps for a new run; with
    --resume, a new total for the resumed run."""

    def execute(self) -> None:
        from biomimic.learn.train import resume, train

        if self.resume:
            run_dir = resume(self.resume, self.total_steps)
        else:
            if self.total_steps is not None:
                self.config.ppo.total_steps = self.total_steps
            run_dir = train(self.config)
        print(f"run folder: {run_dir}")


@dataclass
class TrainAssist(Train):
    """Train a supporter and an impaired recipient together on a pair motion (default: the
    generated help-up with its seat): two policy groups on shared steps; --init-from a
    single-person tracking run starts both from that prior."""

    config: Annotated[AssistTrainConfig, tyro.conf.arg(name="")] = field(default_factory=AssistTrainConfig)


@dataclass
class Eval:
    """Evaluate a run's policy (its mean actions); print and write eval.json in the run folder
    (for a shipped policy: eval-NAME.json in the working folder)."""

    run: tyro.conf.Positional[str]
    """A run folder or a shipped policy's name."""
    num_envs: int = 16
    """Episodes, one per environment."""
    episode_steps: int = 500
    """Control steps per evaluation episode (100 per second for the muscle bodies); a pair run
    plays its whole clip."""
    seed: int = 1234
    checkpoint: str = "latest.pt"
    out: Path | None = None

    whole_clips: bool = False
    """Environment i plays clip i mod K from its first frame (PHC's protocol) instead of from a
    random phase; either way an episode succeeds when it tracks episode_steps or to its clip's end."""
    motion: str | None = None
    """Evaluate on other clips than the run trained on (held-out ones): a motion file, a library
    folder or bundled library, several joined by commas; e.g. a clip of `cmu` left out of its split.
    A pair run: a pair file or a folder of pair files (episode i plays clip i mod K)."""
    split: str | None = None
    """The split of --motion's libraries (train, test, all); default: the run's."""
    start_noise: float = 0.0
    """A random offset (rad, std) on every hinge at each episode's start, so that with
    --whole-clips a clip's episodes differ (a pair run always uses 0.02)."""
    pair_conditions: bool = True
    """A pair run: also evaluate under unseen recipient dynamics and the baselines."""
    sample_actions: bool = False
    """A pair run: play actions drawn from the policies' distributions, as training does, instead
    of their means (what the training noise does to the figures)."""

    def execute(self) -> None:
        from biomimic.analysis.evaluate import evaluate, write_eval
        from biomimic.learn.train import load_run_config
        from biomimic.runs import run_and_output
        from biomimic.tasks.recipes import AssistConfig

        run, out = run_and_output(self.run, self.out, "eval.json")
        if isinstance(load_run_config(run).task, AssistConfig):  # a pair: one episode per environment, whole clip
            from biomimic.analysis.assist_eval import evaluate_pair, table

            if self.split is not None or self.start_noise:
                raise ConfigError(
                    f"{run} is a pair run: it evaluates whole pair clips with its own start noise "
                    "(no --split, --start-noise; --motion takes a pair file or a folder of them)"
                )
            c = self.pair_conditions
            result = evaluate_pair(
                run,
                self.num_envs,
                self.seed,
                self.checkpoint,
                robustness=c,
                baselines=c,
                sample_actions=self.sample_actions,
                motion=self.motion,
            )
            print(table(result))
        else:
            result = evaluate(
                run,
                self.num_envs,
                self.episode_steps,
                self.seed,
                self.checkpoint,
                whole_clips=self.whole_clips,
                motion=self.motion,
                split=self.split,
                start_noise=self.start_noise,
            )
            print(json.dumps(result, indent=2))
        path = write_eval(result, out)
        print(f"written: {path}")


@dataclass
class PickCheckpoint:
    """Evaluate each of a run's checkpoints the same way and rank them (success, then MPJPE);
    print the table and write checkpoints.json. Ship the best with `export-policy --checkpoint`,
    and report it from another seed: the pick favours this evaluation's episodes."""

    run: tyro.conf.Positional[str]
    pattern: str = "*.pt"
    """Which files of the run's checkpoints/ folder (latest.pt is left out): e.g. 'kept_*'
    (those `train --keep-every` keeps)."""
    num_envs: int = 100
    """Episodes per checkpoint, one per environment."""
    episode_steps: int = 300
    seed: int = 1234
    whole_clips: bool = True
    """Each clip from its first frame (see `eval --whole-clips`); false: random phases."""
    start_noise: float = 0.02
    """Hinge offsets (rad) at the start, so that a clip's episodes differ."""
    out: Path | None = None

    def execute(self) -> None:
        from biomimic.analysis.evaluate import write_eval
        from biomimic.analysis.pick import pick_checkpoint, table
        from biomimic.runs import run_and_output

        run, out = run_and_output(self.run, self.out, "checkpoints.json")
        evaluation = {"num_envs": self.num_envs, "episode_steps": self.episode_steps, "seed": self.seed,
                      "whole_clips": self.whole_clips, "start_noise": self.start_noise}  # fmt: skip
        result = pick_checkpoint(run, self.pattern, **evaluation)
        print(table(result))
        print(f"best: {result['best']}; written: {write_eval(result, out)}")


@dataclass
class Render:
    """Write an MP4 of a run's policy with its reference motion as a ghost beside it."""

    run: tyro.conf.Positional[str]
    """A run folder or a shipped policy's name (its video: policy-NAME.mp4 in the working folder)."""
    out: Path | None = None
    seconds: float = 6.0
    width: int = 640
    height: int = 360
    fps: int = 50
    seed: int = 0
    checkpoint: str = "latest.pt"
    start_frame: int | None = None
    """The reference frame the episode starts at (default: a pair from its clip's start, one body
    from a seeded phase), e.g. a start the gait study's sweep reports as failed."""

    def execute(self) -> None:
        from biomimic.analysis.render import render
        from biomimic.runs import run_and_output

        run, out = run_and_output(self.run, self.out, "policy.mp4")
        path = render(
            run,
            out,
            self.seconds,
            self.width,
            self.height,
            fps=self.fps,
            seed=self.seed,
            checkpoint=self.checkpoint,
            start_frame=self.start_frame,
        )
        print(f"written: {path}")


@dataclass
class View:
    """Watch in the browser (viser; no display or GL needed on this machine): a run's policy or a
    shipped one on several environments side by side with its reference as a ghost, a motion
    file or bundled motion (--body), or a pair (a PairMotion file, or help_up). Muscle paths are
    coloured by activation. Open the printed address, or forward the port from a remote machine."""

    source: tyro.conf.Positional[str]
    """A run folder or shipped policy; a Motion or PairMotion .npz; a bundled motion with --body; help_up."""
    body: str | None = None
    """The body of a bundled motion (e.g. walk on legs22)."""
    envs: int = 2
    """A policy: environments side by side."""
    seconds: float = 10.0
    """A policy: how long a rollout to play (looped)."""
    seed: int = 0
    port: int = 8080
    host: str = "0.0.0.0"
    serve_seconds: float = 0.0
    """Stop after this long (0: until Ctrl+C)."""

    def execute(self) -> None:
        from biomimic.analysis.web_viewer import WebViewer, motion_playback, run_playback
        from biomimic.runs import CONFIG, resolve_run, shipped_policies

        if (Path(self.source) / CONFIG).is_file() or self.source in shipped_policies():
            playback = run_playback(resolve_run(self.source), self.envs, self.seconds, self.seed)
        else:
            playback = motion_playback(self.source, self.body)
        viewer = WebViewer(playback, self.port, self.host)
        print(f"{playback.label}: {playback.num_copies} x {viewer.mesh_count // max(playback.num_copies, 1)} meshes, "
              f"{playback.num_frames} frames at {playback.fps:g} fps", flush=True)  # fmt: skip
        print(f"serving at http://localhost:{self.port} (Ctrl+C stops)", flush=True)
        try:
            viewer.serve(self.serve_seconds)
        except KeyboardInterrupt:
            pass
        finally:
            viewer.close()


@dataclass
class TransferArms:
    """The arms of whole-body Motions (e.g. the bundled CMU clips on the humanoid) onto a body
    with a fixed trunk (bimanual), as the trunk sees them: Motions, a quality summary and a
    motion library in OUT."""

    sources: tyro.conf.Positional[tuple[Path, ...]]
    body: str = "bimanual"
    out: Path = Path("arms")

    def execute(self) -> None:
        from biomimic.motion.arm_transfer import transfer_arms
        from biomimic.motion.dataset import format_summary

        rows = transfer_arms(list(self.sources), self.body, self.out)
        print(format_summary(rows))
        print(f"written: {self.out / 'library.json'}")


@dataclass
class ExportPolicy:
    """Copy a run's config and latest policy (no optimizer state) into a small folder that every
    run command reads, e.g. to ship it with the package."""

    run: tyro.conf.Positional[str]
    """A run folder or a shipped policy's name."""
    out: tyro.conf.Positional[Path]
    note: str = ""
    checkpoint: str = "latest.pt"
    """The checkpoint to ship (a file of the run's checkpoints/, e.g. one chosen by evaluation)."""

    def execute(self) -> None:
        from biomimic.runs import export_policy, resolve_run

        print(f"written: {export_policy(resolve_run(self.run), self.out, self.note, self.checkpoint)}")


@dataclass
class Plot:
    """Plot a run's learning curves (episode length, reward, tracking errors) to PNG."""

    run: tyro.conf.Positional[str]
    """A run folder or a shipped policy's name."""
    out: Path | None = None
    """Default: learning_curves.png in the run folder (learning_curves-NAME.png for a shipped policy)."""

    def execute(self) -> None:
        from biomimic.analysis.plots import plot_learning_curves
        from biomimic.runs import run_and_output

        run, out = run_and_output(self.run, self.out, "learning_curves.png")
        print(f"written: {plot_learning_curves(run, out)}")


@dataclass
class Bodies:
    """List the registered bodies with their DoF, joints, muscles, actuators, mass and mimic sites."""

    json: bool = False

    def execute(self) -> None:
        from biomimic.bodies import BODIES, load_body

        rows = [load_body(name).summary() for name in BODIES]
        if self.json:
            print(json.dumps(rows, indent=2))
            return
        print(
            f"{'body':12s} {'DoF':>4s} {'joints':>6s} {'nq':>4s} {'nv':>4s} {'muscles':>7s} {'actuators':>9s} "
            f"{'mass kg':>7s}  mimic sites"
        )
        for r in rows:
            print(
                f"{r['name']:12s} {r['dof']:4d} {r['joints']:6d} {r['nq']:4d} {r['nv']:4d} {r['muscles']:7d} "
                f"{r['actuators']:9d} {r['mass_kg']:7.1f}  {len(r['mimic_sites'])}: {', '.join(r['mimic_sites'])}"
            )
        print(
            "DoF counts independent coordinates (a free joint is 6); joints driven by equality "
            "constraints (knee translations, moving muscle via-points) are not counted."
        )


def _write_csv(path: str, rows: list[dict]) -> None:
    import csv

    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


@dataclass
class Bench:
    """Throughput: raw MuJoCo batched stepping vs BioMimic environment vs training, with ratios."""

    config: Annotated[BenchConfig, tyro.conf.arg(name="")] = field(default_factory=BenchConfig)

    def execute(self) -> None:
        from biomimic.benchmark import run_benchmark

        rows = run_benchmark(self.config)
        if self.config.out:
            _write_csv(self.config.out, rows)


@dataclass
class BenchRetarget:
    """Retargeting throughput: IK frames/s on one core (ratio to raw MuJoCo kinematics) and dataset
    frames/s with 1 and 2 worker processes (ratio to 1 worker), measured in one run."""

    config: Annotated[RetargetBenchConfig, tyro.conf.arg(name="")] = field(default_factory=RetargetBenchConfig)

    def execute(self) -> None:
        from biomimic.motion.benchmark import run_retarget_benchmark

        rows = run_retarget_benchmark(self.config)
        if self.config.out:
            _write_csv(self.config.out, rows)


@dataclass
class AddSeat:
    """Give a motion that starts seated (a get-up from a chair) the seat it sits on, inferred
    from its seated frames (`motion/seat.py`), so tracking it simulates the chair. Writes the
    motion with the seat in its metadata (in place unless --out)."""

    path: tyro.conf.Positional[Path]
    out: Path | None = None
    backrest: bool = True
    """A chair's back behind the seat, where the trunk is furthest back (and the head, where it
    reaches below the back's top; off: a stool or a box)."""

    def execute(self) -> None:
        import dataclasses as dc

        from biomimic.bodies import load_body
        from biomimic.motion import Motion
        from biomimic.motion.seat import infer_seat

        motion = Motion.load(self.path)
        body = load_body(motion.body)
        motion.check_body(body.model)
        seat = infer_seat(motion, body.model, forward_axis=body.info.forward_axis if self.backrest else None)
        dc.replace(motion, metadata={**motion.metadata, "seat": seat.as_metadata()}).save(self.out or self.path)
        print(json.dumps({"motion": str(self.out or self.path), "seat": seat.as_metadata()}))


@dataclass
class Retime:
    """Write a motion played faster or slower at the same frame rate (training data for a
    performer of another tempo: a quicker get-up, a slower walk); its scene (a seat) is kept."""

    path: tyro.conf.Positional[Path]
    out: tyro.conf.Positional[Path]
    speed: float = 1.5
    """How many times as fast (0.5: half speed)."""

    def execute(self) -> None:
        from biomimic.bodies import load_body
        from biomimic.motion import Motion

        motion = Motion.load(self.path)
        body = load_body(motion.body)
        motion.check_body(body.model)
        retimed = motion.retimed(self.speed, body.model)
        retimed.save(self.out)
        print(json.dumps({"motion": str(self.out), "name": retimed.metadata["name"], "frames": retimed.num_frames}))


@dataclass
class MotionInfo:
    """Validate a motion file (against its body) and print its summary and contact quality."""

    path: tyro.conf.Positional[Path]

    def execute(self) -> None:
        from biomimic.bodies import load_body
        from biomimic.motion import Motion
        from biomimic.motion.quality import contact_quality

        motion = Motion.load(self.path)
        body = load_body(motion.body)
        motion.check_body(body.model)
        summary = {
            "body": motion.body,
            "fps": motion.fps,
            "frames": motion.num_frames,
            "duration_s": round(motion.duration, 3),
            "cyclic": motion.cyclic,
        }
        if body.free_root:
            quality = contact_quality(body.model, motion.qpos, body.info.forward_axis, stance=motion.stance)
            summary["contact_quality"] = quality.as_dict()
            summary["stance_from"] = (
                "the motion's own stance labels" if motion.stance is not None else "foot height (no stance labels)"
            )
        summary["metadata"] = motion.metadata
        print(json.dumps(summary, indent=2))


@dataclass
class BuildWalk:
    """Rebuild the bundled level-walking reference for a body from the measured gait cycle."""

    out: tyro.conf.Positional[Path]
    """Where to write the Motion (.npz). To replace a bundled walk, name its file in the package
    (src/biomimic/motion/data/<body>_walk.npz)."""
    body: str = "legs22"
    duration: float = 6.0
    speed: float = 1.25
    smoothness: float | None = None
    """Weight on every coordinate's acceleration in the IK's whole-trajectory pass (default:
    `gait_reference.SMOOTHNESS`; 0: frame by frame only, which jumps where stance pins change)."""
    com_weight: float | None = None
    """Weight on the centre of mass's squared acceleration (in g) in the same pass, for the
    implied ground force's peaks and trough (default: the body's `gait_reference.COM_OPTIONS`)."""
    swing_lift: float | None = None
    """How much higher (m) than the 4 mm clearance a swinging foot's lowest point is held at
    mid-swing, a sine over the swing (default: the body's `gait_reference.COM_OPTIONS`)."""

    def execute(self) -> None:
        from biomimic.motion.gait_reference import build_walk
        from biomimic.runs import check_writable

        check_writable(self.out)
        options = {
            k: v
            for k, v in (
                ("smoothness", self.smoothness),
                ("com_weight", self.com_weight),
                ("swing_lift", self.swing_lift),
            )
            if v is not None
        }
        motion = build_walk(self.body, duration=self.duration, speed=self.speed, **options)
        path = motion.save(self.out)
        print(json.dumps({k: v for k, v in motion.metadata.items() if k != "source"}, indent=2))
        print(f"written: {path}")


@dataclass
class Retarget:
    """Retarget a motion-capture file or folder tree (AMASS/SMPL-X .npz, BVH, C3D, OpenSim .mot/.sto,
    CSV) onto a body: Motions, a quality summary, a resumable cache and a motion library."""

    src: tyro.conf.Positional[Path]
    out: Path = Path("motions")
    config: Annotated[DatasetConfig, tyro.conf.arg(name="")] = field(default_factory=DatasetConfig)

    def execute(self) -> int:
        from biomimic.motion.dataset import format_summary, retarget_dataset

        rows = retarget_dataset(self.src, self.out, self.config)
        print(format_summary(rows))
        errors = sum(r["status"] == "error" for r in rows)
        flagged = sum(bool(r["flagged"]) and r["status"] != "error" for r in rows)
        print(f"{len(rows)} clips: {len(rows) - errors} converted ({flagged} flagged), {errors} failed")
        print(f"written: {self.out / 'summary.csv'}, {self.out / 'library.json'}")
        return 1 if errors else 0  # a script or CI job must see that clips failed


@dataclass
class PairSources:
    """How a two-person capture is read and onto which bodies."""

    supporter_body: str = "humanoid"
    """The supporter's body, sized to the subject: humanoid:height=M,mass=KG,sex=male|female."""
    recipient_body: str = "humanoid"
    contact_distance: float = 0.1
    """A supporter hand this close (m) to a recipient hand in the source is in contact."""
    source: SourceOptions = field(default_factory=SourceOptions)

    def bodies(self) -> dict[str, str]:
        return {"supporter": self.supporter_body, "recipient": self.recipient_body}


@dataclass
class RetargetPair:
    """Retarget a two-person capture (two files on one clock in one lab frame, e.g. CMU 22_01.amc
    and 23_01.amc, or Inter-X's two SMPL-X files) onto two humanoids sized to the subjects: a
    PairMotion with hand contacts where the source's hands meet, and the pair's quality report."""

    supporter: tyro.conf.Positional[Path]
    recipient: tyro.conf.Positional[Path]
    out: Path = Path("pair.npz")
    pair: Annotated[PairSources, tyro.conf.arg(name="")] = field(default_factory=PairSources)

    def execute(self) -> None:
        from biomimic.atomic import write_atomic
        from biomimic.motion.pair_retarget import retarget_pair_files

        bodies = self.pair.bodies()
        sources = {
            "supporter": (self.supporter, bodies["supporter"]),
            "recipient": (self.recipient, bodies["recipient"]),
        }
        pair, report = retarget_pair_files(sources, self.pair.source, self.pair.contact_distance)
        pair.save(self.out)
        write_atomic(self.out.with_suffix(".quality.json"), json.dumps(report, indent=1))
        both = report["pair"]
        print(
            f"{pair.num_frames} frames at {pair.fps:g} fps; interpenetration {both['max_interpenetration_m']:.3f} m, "
            f"root-distance drift {both['max_root_distance_drift_m']:.3f} m; "
            + ", ".join(f"{r} site RMSE {report[r]['site_rmse_m']:.3f} m" for r in pair.roles)
        )
        print(f"written: {self.out}, {self.out.with_suffix('.quality.json')}")


@dataclass
class ImportHhiAssist:
    """Convert HHI-Assist captures (a pair folder such as AA-RM/, or a folder of them; per trial a
    caregiver (CG) and a care-receiver (CR) CSV or BVH) into PairMotions: the caregiver as the
    supporter, the care receiver as the recipient, each on a humanoid sized to them, with the
    pair's quality report. A trial that fails is reported; the others are still written."""

    src: tyro.conf.Positional[Path]
    out: Path = Path("hhi_assist")
    pair: Annotated[PairSources, tyro.conf.arg(name="")] = field(default_factory=PairSources)
    """The supporter is the caregiver, the recipient the care receiver."""

    def execute(self) -> int:
        from tqdm import tqdm

        from biomimic.atomic import write_atomic
        from biomimic.motion.hhi_assist import find_trials, retarget_trial

        trials = find_trials(self.src)  # a folder without complete trials fails before anything is written
        self.out.mkdir(parents=True, exist_ok=True)
        rows = []
        for trial in tqdm(trials, desc="trials", unit="trial"):
            try:
                pair, report = retarget_trial(trial, self.pair.source, self.pair.bodies(), self.pair.contact_distance)
            except BioMimicError as err:
                rows.append({"trial": trial.name, "status": "error", "error": str(err)})
                continue
            pair.save(self.out / f"{trial.name}.npz")
            write_atomic(self.out / f"{trial.name}.quality.json", json.dumps(report, indent=1))
            rows.append({"trial": trial.name, "status": "ok", "frames": pair.num_frames, **report["pair"]})
        write_atomic(self.out / "summary.json", json.dumps(rows, indent=1))
        failed = [r for r in rows if r["status"] == "error"]
        for row in failed:
            print(f"failed: {row['trial']}: {row['error']}", file=sys.stderr)
        print(f"{len(rows) - len(failed)} of {len(rows)} trials written under {self.out} (summary.json)")
        return 1 if failed else 0


@dataclass
class MakeHelpUp:
    """Write the help-up pair the code generates (a recipient rising from a box, a supporter
    holding and pulling, then stepping back) as a PairMotion, its seat in the metadata."""

    out: tyro.conf.Positional[Path] = Path("help_up.npz")
    """The pair's file; with --variants, a folder for them (a pair task's `--task.motion`)."""
    variants: int = 0
    """Write this many variants instead (the supporter 0.55-0.65 m away, phases 0.85-1.2 x as long)."""
    seed: int = 0
    roles_alone: str = ""
    """Write each role alone on this body instead (e.g. humanoid), as a motion library at OUT: the
    recipient rising from its box by itself, the supporter without a partner (a prior's clips;
    bundled for the humanoid as --task.motion help_up_roles); with --variants, the variants' roles."""

    def execute(self) -> None:
        from biomimic.motion.help_up import help_up_pair, help_up_variants, write_roles_library

        if self.roles_alone:
            write_roles_library(self.out, self.roles_alone, self.variants, self.seed)
            print(f"written: the help-up's two roles alone on {self.roles_alone} under {self.out}")
            return
        if self.variants:
            for pair in help_up_variants(self.variants, self.seed):
                pair.save(self.out / f"{pair.metadata['name']}.npz")
            print(f"written: {self.variants} help-up variants under {self.out}")
            return
        pair, seat = help_up_pair()
        pair.save(self.out)
        print(f"{pair.num_frames} frames at {pair.fps:g} fps, seat {seat.height:.2f} m high; written: {self.out}")


@dataclass
class MakeClips:
    """Write generated clips (variations of a body's bundled walk, or random joint motions) as C3D
    markers at its mimic sites: data with a known answer for `retarget` and benchmarks."""

    out: tyro.conf.Positional[Path]
    body: str = "legs22"
    kind: Literal["walk", "random"] = "walk"
    """'walk': the bundled walk at other phases, tempos and headings; 'random': smooth random
    joint motions (feet slide, so the quality report flags them)."""
    count: int = 20
    seconds: float = 1.0
    fps: float = 100.0
    seed: int = 0

    def execute(self) -> None:
        from biomimic.motion.synthetic import write_clips

        paths = write_clips(self.out, self.body, self.count, self.seconds, self.fps, self.seed, self.kind)
        print(f"written: {len(paths)} clips under {self.out}")


@dataclass
class RetargetAblation:
    """The retargeting ablation: IK with joint limits and equality constraints vs without, on the
    same clips; reports joint-limit violations, tendon jump rate and site RMSE."""

    config: Annotated[AblationConfig, tyro.conf.arg(name="")] = field(default_factory=AblationConfig)

    def execute(self) -> None:
        from biomimic.motion.ablation import format_ablation, run_ablation

        result = run_ablation(self.config)
        print(format_ablation(result))


COMMANDS = {
    "train": Train,
    "train-gait": TrainGait,
    "train-assist": TrainAssist,
    "eval": Eval,
    "pick-checkpoint": PickCheckpoint,
    "render": Render,
    "view": View,
    "plot": Plot,
    "gait": Gait,
    "gait-study": GaitStudy,
    "validate": Validate,
    "demo": Demo,
    "export-policy": ExportPolicy,
    "bodies": Bodies,
    "bench": Bench,
    "bench-retarget": BenchRetarget,
    "motion-info": MotionInfo,
    "add-seat": AddSeat,
    "retime": Retime,
    "build-walk": BuildWalk,
    "retarget": Retarget,
    "retarget-pair": RetargetPair,
    "import-hhi-assist": ImportHhiAssist,
    "transfer-arms": TransferArms,
    "make-help-up": MakeHelpUp,
    "make-clips": MakeClips,
    "retarget-ablation": RetargetAblation,
    "assist-ablation": AssistAblation,
    "distill": Distill,
}


def main(argv: list[str] | None = None) -> int:
    command = tyro.extras.subcommand_cli_from_dict(
        COMMANDS, args=argv, description="BioMimic: muscle-driven motion imitation."
    )
    try:
        code = command.execute()
    except TrainingStopped as err:
        print(f"stopped: {err}", file=sys.stderr)
        return 128 + signal.SIGTERM  # what a shell reports for a process SIGTERM ended
    except BioMimicError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a full disk, a read-only folder, a missing file: the OS names it
        where = f"{err.filename}: " if err.filename else ""
        print(f"error: {where}{err.strerror or err} (free space, permissions or the path are the fix)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C is how a long run is stopped: checkpoints are written atomically
        print("interrupted (a training run goes on from its last checkpoint with --resume RUN)", file=sys.stderr)
        return 130
    return code or 0


if __name__ == "__main__":
    sys.exit(main())
