"""Retargeting at dataset scale: a file or a folder tree of clips, several worker processes,
a cache that survives interruption, and a summary table.

Each clip is written as `OUT/<relative path>.npz` and then recorded in `OUT/.cache/` under a
key of the source file's content and the settings; a rerun skips clips whose record and output
both exist with the same key. Outputs and records are written atomically, so a run killed at
any moment loses at most the clips in flight.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import dataclasses
import fnmatch
import functools
import hashlib
import io
import json
import multiprocessing
import os
import signal
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

import biomimic
from biomimic.atomic import TEMP_SUFFIX, remove_temp_files, write_atomic
from biomimic.errors import BioMimicError, MotionFormatError
from biomimic.motion.library import write_library
from biomimic.motion.markers import MarkerSet
from biomimic.motion.motion import Motion
from biomimic.motion.quality import QualityThresholds
from biomimic.motion.retarget import RetargetConfig, Retargeter, map_to_sites
from biomimic.motion.scoot import seated_recline, seated_scoot
from biomimic.motion.site_maps import SiteMap, default_map, load_site_map

SOURCE_SUFFIXES = (".npz", ".bvh", ".amc", ".c3d", ".trc", ".pkl", ".mot", ".sto", ".csv")
SUMMARY_FIELDS = (
    "clip", "status", "file", "frames", "seconds", "flagged", "joint_limit_violation_rate", "tendon_jump_rate",
    "site_rmse_m", "ground_shift_m", "max_penetration_m", "max_self_penetration_m", "max_floating_m", "flight_frames",
    "foot_skate_m_s", "foot_skate_samples", "max_joint_velocity_rad_s", "pelvis_tilt_deg", "reasons", "error",
)  # fmt: skip


@dataclass
class SourceOptions:
    """How to read source files: conventions the files themselves may not state."""

    smpl_model: str | None = None
    """SMPL-family model file or folder (else $BIOMIMIC_SMPL_MODEL); needed for AMASS/SMPL-X."""
    site_map: str | None = None
    """JSON {site: [point names]}; default: by format (SMPL joints, CMU BVH, Plug-in Gait C3D),
    or the points' own names when they are the body's mimic sites."""
    up_axis: str | None = None
    """Source up axis ('z' or 'y'); default per format: AMASS/C3D z, BVH y."""
    unit: str | None = None
    """Length unit of BVH/C3D points (default: BVH cm, C3D from its header)."""
    fps: float | None = None
    """Frame rate for files that do not state one (CSV without a time column)."""
    angle_unit: str = "deg"
    """Angle unit of CSV joint-angle tables."""
    knee_flexion: str = "auto"
    """Sign of knee flexion in .mot/.sto tables: 'positive' (Rajagopal, MyoSuite), 'negative'
    (gait2392 family, OpenSim tutorial data) or 'auto' (read from the data)."""
    strict_columns: bool | None = None
    """Fail on table columns the body has no joint for. Default: CSV fails (likely a typo),
    .mot/.sto drop and record them (OpenSim results list the subject model's every coordinate)."""
    trust_pickle: bool = False
    """Allow SMPL-family model files in `.pkl` form. Unpickling runs whatever code a file names,
    so BioMimic reads only `.npz` unless you trust the file and say so here."""
    c3d_timeout_s: float = 60.0
    """Time one C3D file may take to parse before it counts as damaged (the parser runs in a
    child process, so a file that hangs or crashes it fails alone)."""
    frames: tuple[int, ...] = ()
    """(first, end): retarget only these source frames of a point-based file (end exclusive);
    empty: all."""
    belt_speed: float = 0.0
    """A treadmill's belt speed (m/s): added as forward travel along `belt_axis` (world, z up),
    so a treadmill walk becomes the overground walk it stands for; 0: none."""
    belt_axis: str = "x"
    """The walking direction on the treadmill: 'x', '-x', 'y' or '-y' (after the up-axis turn)."""
    scoot_back: float = 0.0
    """A seated start moved this many thigh lengths back on its seat, sliding forward to the
    recorded pose over `scoot_seconds` with the feet planted (`motion/scoot.py`): a get-up that
    scoots to the seat's edge before rising, made from one that does not; 0: none."""
    scoot_seconds: float = 1.0
    """How long the scoot takes, from the first frame; the clip must be seated that long."""
    scoot_swing_deg: float = 0.0
    """With a scoot, a hip walk on the way: the pelvis turns about one hip while the other is
    lifted and swung forward, up to this much yaw (degrees; > 0 the left hip first, < 0 the
    right); 0: a slide."""
    scoot_swings: int = 1
    """The hip walk's turns each way."""
    scoot_roll_per_yaw: float = 0.6
    """The hip walk's roll (the swung side lifted) per degree of yaw: above 1, a side-to-side rock."""
    recline_deg: float = 0.0
    """A seated start reclined this much further back against the chair's back (degrees, about the
    hip line), the trunk coming up to the recorded pose over `recline_seconds` (`motion/scoot.py`);
    after a scoot when both are given; 0: none."""
    recline_seconds: float = 1.0
    """How long the trunk takes to come up, from the first frame; the clip must be seated that long."""
    static_trial: str | None = None
    """The subject's static (standing) trial, a point file read like the clips: scale and site
    offsets are fitted on it with the body held at its standing pose, as gait labs calibrate
    (a folder of several subjects gives each its own in the manifest)."""


@dataclass
class DatasetConfig:
    body: str = "legs22"
    workers: int = 2
    """Clips converted at once: processes on this machine, or CPUs of a local Ray instance."""
    backend: Literal["processes", "ray"] = "processes"
    """Where clips are converted: a process pool here, or Ray tasks (`biomimic[ray]`) on a local
    instance or a cluster (`ray_address`); the same files, cache and summary either way."""
    ray_address: str | None = None
    """A running Ray cluster to join ('auto', or 'ray://HEAD:10001'); None: start a local instance
    of `workers` CPUs. Every node needs BioMimic installed and the source and output folders at
    the same paths (a shared filesystem)."""
    test_fraction: float = 0.1
    source: SourceOptions = field(default_factory=SourceOptions)
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    thresholds: QualityThresholds = field(default_factory=QualityThresholds)

    def key(self) -> str:
        """What a cached result depends on besides the source file."""
        return json.dumps(asdict(self) | {"workers": None, "backend": None, "ray_address": None}, sort_keys=True)


def site_map_for(markers: MarkerSet, site_names: list[str], fmt: str, opts: SourceOptions) -> SiteMap:
    if opts.site_map:
        return load_site_map(opts.site_map)
    own = [n for n in site_names if n in markers.names]
    if len(own) >= 3:  # points already named by the body's sites (e.g. a marker set made from a body)
        return {n.removeprefix("mimic_"): [n] for n in own}
    keys = {n.removeprefix("mimic_") for n in site_names}  # a leg body has no arms
    return default_map(fmt, keys, markers.names)


def read_markers(path: Path, opts: SourceOptions) -> tuple[list[tuple[str, MarkerSet]], str] | None:
    """The point sets of a point-based source, each with a clip-name suffix ('' for a one-person
    file, '_p0', '_p1', ... for each person of a multi-person SMPL-X file), and the format
    family; None for joint-angle tables."""
    from biomimic.motion import asf, bvh, c3d, phc, smpl, trc

    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return [("", bvh.load_bvh(path, unit=opts.unit or "cm", up_axis=opts.up_axis or "y"))], "bvh"
    if suffix == ".amc":
        return [("", asf.load_asf_amc(asf.skeleton_for(path), path, fps=opts.fps or 120.0))], "asf"
    if suffix == ".c3d":
        return [
            ("", c3d.load_c3d(path, up_axis=opts.up_axis or "z", unit=opts.unit, timeout=opts.c3d_timeout_s))
        ], "c3d"
    if suffix == ".trc":  # OpenSim markers: y up, the file's units; gait-lab marker names as in C3D
        return [("", trc.load_trc(path, up_axis=opts.up_axis or "y", unit=opts.unit))], "c3d"
    if suffix == ".pkl":  # PHC / AssistMimic motion files: one clip per sequence
        seqs = phc.load_phc(path, opts.smpl_model, opts.up_axis or "z", opts.fps, opts.trust_pickle)
        return [("" if len(seqs) == 1 else f"_{name}", markers) for name, markers in seqs], "smpl"
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as f:
                keys = set(f.files)
        except Exception as exc:
            raise MotionFormatError(f"{path}: not a readable .npz file ({exc})") from exc
        if {"poses", "trans"} <= keys:
            return [
                ("", smpl.load_amass(path, opts.smpl_model, opts.up_axis or "z", opts.fps, opts.trust_pickle))
            ], "smpl"
        if {"root_orient", "pose_body"} <= keys:
            people = smpl.smplx_people(path)
            sets = [
                (
                    "" if people == 1 else f"_p{p}",
                    smpl.load_smplx(
                        path,
                        opts.smpl_model,
                        opts.up_axis or "z",
                        opts.fps,
                        p if people > 1 else None,
                        opts.trust_pickle,
                    ),
                )
                for p in range(people)
            ]
            return sets, "smpl"
        raise MotionFormatError(
            f"{path}: .npz is neither AMASS SMPL-H (poses, trans) nor SMPL-X (root_orient, pose_body); "
            f"it has {', '.join(sorted(keys)[:8])}"
        )
    return None


BELT_AXES = {"x": (1.0, 0.0), "-x": (-1.0, 0.0), "y": (0.0, 1.0), "-y": (0.0, -1.0)}


def source_window(markers: MarkerSet, opts: SourceOptions) -> MarkerSet:
    """The source frames asked for (`--source.frames`), a treadmill's belt travel added
    (`--source.belt-speed`); each recorded in the metadata."""
    pos, rot, meta = markers.positions, markers.rotations, dict(markers.metadata)
    if opts.frames:
        if len(opts.frames) != 2 or not 0 <= opts.frames[0] < opts.frames[1] <= markers.num_frames:
            raise MotionFormatError(
                f"{markers.source}: --source.frames must be FIRST END within its {markers.num_frames} frames, "
                f"got {list(opts.frames)}"
            )
        first, end = opts.frames
        pos, rot = pos[first:end], None if rot is None else rot[first:end]
        meta["source_frames"] = [first, end]
    if opts.belt_speed:
        if opts.belt_axis not in BELT_AXES:
            raise MotionFormatError(f"--source.belt-axis must be one of {', '.join(BELT_AXES)}, got {opts.belt_axis!r}")
        travel = opts.belt_speed * np.arange(len(pos)) / markers.fps
        pos = pos + travel[:, None, None] * np.array([*BELT_AXES[opts.belt_axis], 0.0])
        meta["belt_speed_m_s"], meta["belt_axis"] = opts.belt_speed, opts.belt_axis
    if pos is markers.positions:
        return markers
    return MarkerSet(markers.fps, list(markers.names), pos, rot, markers.source, meta)


class ClipConverter:
    """Converts one source file to a Motion for one body; reused across a worker's clips."""

    def __init__(self, cfg: DatasetConfig):
        from biomimic.bodies import load_body

        self.cfg = cfg
        self.body = load_body(cfg.body)
        self.retargeter = Retargeter(self.body, cfg.retarget, cfg.thresholds)

    def convert(self, path: Path, name: str) -> list[tuple[str, Motion]]:
        """(clip name, Motion) for each person in the file (one, except multi-person SMPL-X)."""
        opts = self.cfg.source
        found = read_markers(path, opts)
        if found is None:
            return [(name, self._from_joint_table(path, name))]
        sets, fmt = found
        static = self._static_trial(opts)
        out = []
        for suffix, markers in sets:
            markers = source_window(markers, opts)
            site_map = site_map_for(markers, self.retargeter.site_names, fmt, opts)
            if opts.scoot_back or opts.recline_deg:
                markers, site_map = map_to_sites(markers, self.body, site_map), None
            if opts.scoot_back:
                markers = seated_scoot(
                    markers,
                    opts.scoot_back,
                    opts.scoot_seconds,
                    swing_deg=opts.scoot_swing_deg,
                    swings=opts.scoot_swings,
                    roll_per_yaw=opts.scoot_roll_per_yaw,
                )
            if opts.recline_deg:
                markers = seated_recline(markers, opts.recline_deg, opts.recline_seconds)
            motion = self.retargeter.retarget(markers, site_map, name=name + suffix, static=static)
            out.append((name + suffix, motion))
        return out

    def _static_trial(self, opts: SourceOptions) -> MarkerSet | None:
        if opts.static_trial is None:
            return None
        found = read_markers(Path(opts.static_trial), opts)
        if found is None or len(found[0]) != 1:
            raise MotionFormatError(f"--source.static-trial {opts.static_trial}: give one person's point file")
        return found[0][0][1]

    def _from_joint_table(self, path: Path, name: str) -> Motion:
        from biomimic.motion import joint_angles

        opts = self.cfg.source
        suffix = path.suffix.lower()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # dropped columns are recorded in the metadata
            strict = {} if opts.strict_columns is None else {"strict": opts.strict_columns}
            if suffix in (".mot", ".sto"):
                motion = joint_angles.load_opensim(path, self.body, opts.fps, knee_flexion=opts.knee_flexion, **strict)
            elif suffix == ".csv":
                motion = joint_angles.load_angle_csv(path, self.body, opts.angle_unit, opts.fps, **strict)
            else:
                raise MotionFormatError(
                    f"{path}: unknown motion format {suffix!r}; known: {', '.join(SOURCE_SUFFIXES)}"
                )
        rt = self.retargeter
        motion = motion.resample(rt.fps, self.body.model)
        qpos = rt.fix_ground(motion.qpos) if rt.has_feet and rt.cfg.fix_ground else motion.qpos
        # The table's own poses are the targets: the report measures what the ground fix moved.
        targets = MarkerSet(rt.fps, list(rt.site_names), motion.site_pos, None, str(path))
        return rt.make_motion(qpos, targets, dict(motion.metadata, name=name))


MANIFEST = "biomimic-sources.json"
PATH_OPTIONS = ("site_map", "smpl_model", "static_trial")  # relative to the manifest's folder


def file_options(base: SourceOptions, manifest: dict, clip_path: str, where: Path) -> SourceOptions:
    """`base` with the settings of the first manifest entry whose `match` glob fits the file's
    path under the source folder (e.g. one lab's C3D files y up, another's with their own map)."""
    known = {f.name for f in dataclasses.fields(SourceOptions)}
    for k, entry in enumerate(manifest.get("files", [])):
        if not isinstance(entry, dict) or not isinstance(entry.get("match"), str):
            raise MotionFormatError(f"{where}: files[{k}] needs a 'match' glob (e.g. \"lab_a/*.c3d\")")
        if not fnmatch.fnmatch(clip_path, entry["match"]):
            continue
        settings = {key: v for key, v in entry.items() if key != "match"}
        unknown = sorted(set(settings) - known)
        if unknown:
            raise MotionFormatError(f"{where}: files[{k}] sets {unknown}; source options: {', '.join(sorted(known))}")
        for key in PATH_OPTIONS:
            if key in settings:
                settings[key] = str(where.parent / settings[key])
        if "frames" in settings:
            settings["frames"] = tuple(settings["frames"])
        return dataclasses.replace(base, **settings)
    return base


def read_manifest(src: Path) -> tuple[dict, Path]:
    path = src / MANIFEST
    if not (src.is_dir() and path.is_file()):
        return {}, path
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise MotionFormatError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise MotionFormatError(f"{path}: a manifest is an object with a 'files' list")
    return data, path


def find_sources(src: Path, out: Path | None = None) -> list[Path]:
    """Motion files under `src`, without hidden ones and without those under `out` (an output
    folder inside the source tree holds this job's own Motions, not sources)."""
    if src.is_file():
        return [src]
    if not src.is_dir():
        raise MotionFormatError(f"{src}: no such file or folder")
    found = sorted(p for p in src.rglob("*") if p.is_file() and p.suffix.lower() in SOURCE_SUFFIXES)
    found = [p for p in found if not any(part.startswith(".") for part in p.relative_to(src).parts)]
    if out is not None:
        found = [p for p in found if not p.resolve().is_relative_to(Path(out).resolve())]
    return found


def _file_hash(path: Path) -> str:
    stat = path.stat()
    return _content_hash(path.resolve(), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=64)  # a folder's clips share one site map, SMPL model or static trial
def _content_hash(path: Path, mtime_ns: int, size: int) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _cache_record(out: Path, clip: str) -> Path:
    return out / ".cache" / f"{clip}.json"


def summary_row(clip: str, status: str, file: str = "", motion: Motion | None = None, error: str = "") -> dict:
    row = {k: "" for k in SUMMARY_FIELDS} | {"clip": clip, "status": status, "file": file, "error": error}
    if motion is not None:
        q = motion.metadata.get("quality", {})
        row |= {k: q[k] for k in SUMMARY_FIELDS if k in q}
        row |= {"frames": motion.num_frames, "seconds": round(motion.duration, 3), "flagged": bool(q.get("flagged"))}
        row["reasons"] = "; ".join(q.get("reasons", []))
    else:
        row["flagged"] = True
    return row


_WORKER: ClipConverter | None = None


def convert_job(cfg: DatasetConfig, src: str, out: str, clip: str, key: str) -> list[dict]:
    """Worker entry point: convert, write the Motion(s), then the cache record (in that order)."""
    global _WORKER
    if _WORKER is None or _WORKER.cfg != cfg:
        _WORKER = ClipConverter(cfg)
    out_dir = Path(out)
    try:
        motions = _WORKER.convert(Path(src), clip)
    except BioMimicError as exc:
        return [summary_row(clip, "error", error=str(exc))]
    except Exception as exc:  # an IK or physics failure on one clip must not stop the dataset
        return [summary_row(clip, "error", error=f"{type(exc).__name__}: {exc}")]
    rows = []
    for name, motion in motions:
        motion.save(out_dir / f"{name}.npz")
        rows.append(summary_row(name, "done", f"{name}.npz", motion))
    record = _cache_record(out_dir, clip)
    record.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(record, json.dumps({"key": key, "rows": rows}), crash_label="cache_record")
    return rows


def _cached(out: Path, clip: str, key: str) -> list[dict] | None:
    record = _cache_record(out, clip)
    try:
        data = json.loads(record.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if data.get("key") != key or not all((out / r["file"]).is_file() for r in data.get("rows", [])):
        return None
    return [r | {"status": "cached"} for r in data["rows"]]


def retarget_dataset(src: Path, out: Path, cfg: DatasetConfig, progress: bool = True) -> list[dict]:
    """Convert every clip under `src` into `out`; returns the summary rows (also written as
    `summary.csv`/`summary.json`) and writes the motion library manifest and split lists."""
    from tqdm import tqdm

    src, out = Path(src), Path(out)
    sources = find_sources(src, out)
    if not sources:
        raise MotionFormatError(f"{src}: no motion files ({', '.join(SOURCE_SUFFIXES)})")
    out.mkdir(parents=True, exist_ok=True)
    for folder in {p.parent for p in out.rglob(f"*{TEMP_SUFFIX}")}:
        remove_temp_files(folder)  # what writers killed mid-write left
    base = src if src.is_dir() else src.parent
    manifest, manifest_path = read_manifest(src)
    rows, jobs = [], []
    for path in sources:
        clip = path.relative_to(base).with_suffix("").as_posix()
        own = dataclasses.replace(
            cfg, source=file_options(cfg.source, manifest, path.relative_to(base).as_posix(), manifest_path)
        )
        named = [_file_hash(Path(f)) for f in (getattr(own.source, k) for k in PATH_OPTIONS) if f and Path(f).is_file()]
        # A new BioMimic may retarget differently (another IK, another body file): its results are new.
        key = hashlib.sha256("".join([_file_hash(path), own.key(), *named, biomimic.__version__]).encode()).hexdigest()
        hit = _cached(out, clip, key)
        if hit is not None:
            rows.extend(hit)
        else:
            jobs.append((own, str(path), clip, key))
    bar = tqdm(
        total=len(sources),
        initial=len(sources) - len(jobs),
        desc=f"retarget -> {cfg.body}",
        unit="clip",
        disable=not progress,
    )
    start = time.perf_counter()
    if jobs and cfg.backend == "ray":
        _convert_on_ray(jobs, str(out), cfg, rows, bar)
    elif jobs and cfg.workers > 1:
        _convert_in_processes(jobs, str(out), cfg.workers, rows, bar)
    else:
        for own, s, c, k in jobs:
            rows.extend(convert_job(own, s, str(out), c, k))
            bar.update(1)
    bar.close()
    rows.sort(key=lambda r: r["clip"])
    write_summary(out, rows, time.perf_counter() - start)
    write_library(out, cfg.body, rows, cfg.test_fraction)
    return rows


# What a clip whose worker died reports (the clip is retried on the next run: no cache record).
WORKER_DIED = "a worker process died before this clip was done (killed, or a crash); rerun to retry it"


def _convert_in_processes(jobs: list[tuple], out: str, workers: int, rows: list[dict], bar) -> None:
    # Spawned workers (a forked copy of a process holding torch/MuJoCo threads can deadlock),
    # one BLAS thread each: the workers are the parallelism.
    ctx = multiprocessing.get_context("spawn")
    workers = min(workers, len(jobs))
    with (
        _single_threaded_children(),
        ProcessPoolExecutor(workers, mp_context=ctx, initializer=_die_with_parent, initargs=(os.getpid(),)) as pool,
    ):
        futures = {pool.submit(convert_job, own, s, out, c, k): c for own, s, c, k in jobs}
        for fut in as_completed(futures):
            try:
                rows.extend(fut.result())
            except BrokenProcessPool:  # a worker was killed or crashed: the job still reports
                rows.append(summary_row(futures[fut], "error", error=WORKER_DIED))
            bar.update(1)


def _convert_on_ray(jobs: list[tuple], out: str, cfg: DatasetConfig, rows: list[dict], bar) -> None:
    from biomimic.motion.ray_backend import run_on_ray

    tasks = [(own, s, out, c, k) for own, s, c, k in jobs]
    for (_, _, _, clip, _), result in run_on_ray(convert_job, tasks, cfg.workers, cfg.ray_address, SINGLE_THREADED):
        if isinstance(result, BaseException):  # the worker or its node died
            rows.append(summary_row(clip, "error", error=f"{WORKER_DIED} ({type(result).__name__})"))
        else:
            rows.extend(result)
        bar.update(1)


def _die_with_parent(parent: int) -> None:
    """Pool worker start-up: a killed `retarget` takes its workers (and their memory) with it."""
    try:
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG (Linux)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before the line above took effect
        os._exit(1)


SINGLE_THREADED = {n: "1" for n in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


@contextlib.contextmanager
def _single_threaded_children():
    saved = {n: os.environ.get(n) for n in SINGLE_THREADED}
    os.environ.update(SINGLE_THREADED)
    try:
        yield
    finally:
        for n, v in saved.items():
            if v is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = v


def write_summary(out: Path, rows: list[dict], seconds: float) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=SUMMARY_FIELDS)
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(out / "summary.csv", buf.getvalue(), crash_label="summary")
    counts = {s: sum(r["status"] == s for r in rows) for s in ("done", "cached", "error")}
    flagged = sum(bool(r["flagged"]) and r["status"] != "error" for r in rows)
    write_atomic(
        out / "summary.json",
        json.dumps(
            {"clips": len(rows), **counts, "flagged": flagged, "seconds": round(seconds, 2), "rows": rows}, indent=1
        ),
    )


def format_summary(rows: list[dict]) -> str:
    """A fixed-width table for the terminal."""
    cols = [
        ("clip", 28),
        ("status", 7),
        ("frames", 6),
        ("site_rmse_m", 11),
        ("joint_limit_violation_rate", 9),
        ("tendon_jump_rate", 9),
        ("foot_skate_m_s", 9),
        ("flagged", 7),
    ]
    heads = {"joint_limit_violation_rate": "limits", "tendon_jump_rate": "tendon", "foot_skate_m_s": "skate"}
    lines = [" ".join(heads.get(c, c)[:w].ljust(w) for c, w in cols)]
    for r in rows:
        cells = []
        for c, w in cols:
            v = r.get(c, "")
            text = f"{v:.4f}" if isinstance(v, float) else str(v)
            cells.append(text[-w:].ljust(w) if c == "clip" else text[:w].ljust(w))
        lines.append(" ".join(cells) + (f"  {r['error'][:80]}" if r.get("error") else ""))
    return "\n".join(lines)
