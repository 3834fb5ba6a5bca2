"""The run folder, in one place: layout, config, metrics, lock, checkpoints, and the shipped
policies that stand in for run folders.

    runs/<name>/
        config.json     the resolved training config
        metrics.csv     one row per PPO iteration, steps strictly increasing
        tb/             TensorBoard event files
        checkpoints/    step_<n>.pt (the last few) and latest.pt
        .lock           held by the one process that writes the run

Every file is written atomically (`atomic.atomic_open`), so a run killed at any moment keeps its
last complete checkpoint, and the next writer removes the temporary files a kill left. A
checkpoint is read with `torch.load(weights_only=True)`: tensors, numbers, strings and
containers only, so a crafted `latest.pt` cannot run code.
"""

from __future__ import annotations

import csv
import dataclasses
import fcntl
import json
import os
import pickle
import random
import re
import shutil
import tempfile
import typing
from importlib.resources import files
from pathlib import Path

import numpy as np
import torch

from biomimic.atomic import TEMP_SUFFIX, atomic_open, remove_temp_files, write_atomic
from biomimic.errors import CheckpointError

LATEST = "latest.pt"
CONFIG = "config.json"
METRICS = "metrics.csv"
LOCK = ".lock"

# Checkpoints written before numpy's random state was stored as a tensor hold it as a numpy
# array; these rebuild exactly that (a uint32 array) and nothing callable.
_LEGACY_NUMPY = [np.ndarray, np.dtype, np.dtypes.UInt32DType]
try:
    from numpy._core.multiarray import _reconstruct

    _LEGACY_NUMPY.append(_reconstruct)
except ImportError:  # numpy < 2
    from numpy.core.multiarray import _reconstruct

    _LEGACY_NUMPY.append(_reconstruct)


# --- checkpoints ----------------------------------------------------------------------------
def rng_state() -> dict:
    """Every random generator's state as tensors and numbers (loadable with weights_only)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    numpy_state = {"kind": kind, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos)}
    numpy_state |= {"has_gauss": int(has_gauss), "cached_gaussian": float(gauss)}
    return {"torch": torch.get_rng_state(), "numpy": numpy_state, "python": random.getstate()}


def restore_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    numpy_state = state["numpy"]
    if isinstance(numpy_state, dict):
        n = numpy_state
        n = (n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached_gaussian"])
        numpy_state = n
    np.random.set_state(numpy_state)
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


def safe_load(path: Path) -> dict:
    """A checkpoint's content, refusing anything but data (no code can run on load)."""
    try:
        with torch.serialization.safe_globals(_LEGACY_NUMPY):
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if re.search(r"\bglobal\b", str(exc), re.IGNORECASE):  # the unpickler met a class or function
            reason = "it names code or objects other than tensors and numbers, which BioMimic never writes; refused"
        elif isinstance(exc, pickle.UnpicklingError):
            reason = "not a checkpoint file, or a damaged one"
        raise CheckpointError(f"{path}: unreadable checkpoint ({reason})") from exc
    if not isinstance(state, dict) or not ("ppo" in state or "groups" in state) or "global_step" not in state:
        raise CheckpointError(f"{path}: unreadable checkpoint (not a BioMimic checkpoint: no policy or 'global_step')")
    return state


def _step_files(run_dir: Path) -> list[Path]:
    return sorted((Path(run_dir) / "checkpoints").glob("step_*.pt"), reverse=True)


def _save_state(path: Path, state: dict, crash_label: str) -> None:
    """torch.save through an atomic file. Ctrl-C inside torch.save can surface as the
    RuntimeError its zip writer raises while closing, the interrupt only its context: that is
    raised as the interrupt, so a stopped run reports as stopped (the partial file is dropped)."""
    try:
        with atomic_open(path, "wb", crash_label=crash_label) as f:
            torch.save(state, f)
    except RuntimeError as exc:
        if isinstance(exc.__context__, KeyboardInterrupt):
            raise exc.__context__ from None
        raise


def save_checkpoint(run_dir: Path, state: dict, step: int, keep: int = 3, keep_every: int = 0) -> Path:
    """Write `checkpoints/step_<step>.pt`, then `latest.pt` with the same content; only the
    newest `keep` step files stay. With `keep_every`, the first checkpoint at or past each
    multiple of it is also written as `kept_step_<step>.pt`, never removed: candidates to pick
    from when a policy's quality swings between checkpoints (`biomimic pick-checkpoint`)."""
    ckpt_dir = Path(run_dir) / "checkpoints"
    path = ckpt_dir / f"step_{step:010d}.pt"
    _save_state(path, state, "checkpoint")
    if keep_every > 0 and step // keep_every not in {s // keep_every for s in kept_steps(run_dir)}:
        _save_state(ckpt_dir / f"kept_step_{step:010d}.pt", state, "kept checkpoint")
    _save_state(ckpt_dir / LATEST, state, "latest")
    for old in _step_files(run_dir)[keep:]:
        old.unlink()
    return path


def kept_steps(run_dir: Path) -> list[int]:
    files = (Path(run_dir) / "checkpoints").glob("kept_step_*.pt")
    return sorted(int(p.stem.removeprefix("kept_step_")) for p in files)


def load_checkpoint(run_dir: Path, name: str | None = None) -> dict:
    """The checkpoint `name`, or by default the newest complete one (a kill between a step
    file and `latest.pt`, or a damaged `latest.pt`, still leaves the step file)."""
    ckpt_dir = Path(run_dir) / "checkpoints"
    if name is not None and name != LATEST:
        path = ckpt_dir / name
        if not path.is_file():
            raise CheckpointError(f"{run_dir}: no checkpoint {name!r} (has this run written one yet?)")
        return safe_load(path)
    state = newest_checkpoint(run_dir)
    if state is None:
        raise CheckpointError(f"{run_dir}: no checkpoint {LATEST!r} (has this run written one yet?)")
    return state


def newest_checkpoint(run_dir: Path) -> dict | None:
    """The complete checkpoint with the most steps; None when the run has none yet. `latest.pt`
    is read first; a step file is read only when it is newer than that (a kill between the two
    writes) or `latest.pt` is missing or damaged."""
    latest = Path(run_dir) / "checkpoints" / LATEST
    best, errors = None, []
    if latest.is_file():
        try:
            best = safe_load(latest)
        except CheckpointError as exc:
            errors.append(str(exc))
    for path in _step_files(run_dir):  # newest first
        if best is not None and int(path.stem.removeprefix("step_")) <= best["global_step"]:
            break
        try:
            return safe_load(path)
        except CheckpointError as exc:
            errors.append(str(exc))
    if best is None and errors:
        raise CheckpointError(errors[0] if len(errors) == 1 else f"{errors[0]} (and {len(errors) - 1} more)")
    return best


def has_checkpoint(run_dir: Path) -> bool:
    try:
        return newest_checkpoint(run_dir) is not None
    except CheckpointError:
        return True  # files are there, only damaged: not a folder to start a new run in


# --- config -----------------------------------------------------------------------------------
def config_from_dict(cls, data: dict):
    """Rebuild a (nested) dataclass config from its `asdict` form, e.g. a run's config.json."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        value, hint = data[f.name], hints[f.name]
        if dataclasses.is_dataclass(hint):
            if not isinstance(value, dict):
                raise TypeError(f"{f.name!r} must be a table of settings, got {value!r}")
            if hasattr(hint, "config_class"):  # a family of configs: the table names its member
                value = dict(value)
                hint = hint.config_class(value)
            value = config_from_dict(hint, value)
        elif typing.get_origin(hint) is tuple:
            value = tuple(value)
        kwargs[f.name] = value
    return cls(**kwargs)


def read_config(run_dir: Path, cls):
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        raise CheckpointError(f"{run_dir}: not a run folder (no {CONFIG})")
    try:
        return config_from_dict(cls, json.loads(path.read_text()))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: not valid JSON ({exc}); restore it or start another run") from exc
    except (TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"{path}: settings do not fit this BioMimic's config ({exc})") from exc


def write_config(run_dir: Path, cfg) -> None:
    with atomic_open(Path(run_dir) / CONFIG, crash_label="config") as f:
        f.write(json.dumps(dataclasses.asdict(cfg), indent=2))


# --- metrics ----------------------------------------------------------------------------------
def metrics_path(run_dir: Path) -> Path:
    return Path(run_dir) / METRICS


def append_metrics(run_dir: Path, row: dict) -> None:
    """One row; a file begun by another BioMimic version keeps its own columns (a resumed run's
    rows must line up with its header)."""
    path = metrics_path(run_dir)
    header = None
    if path.is_file():
        with path.open(newline="") as f:
            header = next(csv.reader(f), None)
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=header or list(row.keys()), extrasaction="ignore", restval="")
        if not header:
            writer.writeheader()
        writer.writerow(row)


def trim_metrics(run_dir: Path, max_step: int) -> None:
    """Keep the rows up to the checkpoint a run goes on from (a kill can also leave a torn last
    row, or rows of iterations after the last checkpoint), rewriting the file atomically."""
    path = metrics_path(run_dir)
    if not path.is_file():
        return
    if max_step <= 0:
        path.unlink()
        return
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        fields = reader.fieldnames or []
        rows = [r for r in reader if None not in r.values() and r.get("step", "").isdigit()]
    kept = [r for r in rows if int(r["step"]) <= max_step]
    with atomic_open(path, crash_label="metrics_trim") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(kept)


def read_metrics(run_dir: Path) -> list[dict]:
    path = metrics_path(run_dir)
    if not path.is_file():
        raise CheckpointError(f"{run_dir}: no {METRICS} (is this a run folder, and has it finished an iteration?)")
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


# --- the writer's lock ---------------------------------------------------------------------
class RunLock:
    """Exclusive right to write a run folder, for as long as the `with` block (or the process)
    lives: a second `train` under the same name, or `--resume` on a run still training, is
    refused instead of interleaving metrics and overwriting checkpoints. The OS releases it
    when the holder dies, so a killed run never leaves a stale lock."""

    def __init__(self, run_dir: Path):
        self.run_dir = Path(run_dir)
        self._file = None
        self._created = False

    def __enter__(self) -> RunLock:
        self._created = not self.run_dir.exists()
        self.run_dir.mkdir(parents=True, exist_ok=True)
        f = (self.run_dir / LOCK).open("a+")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "unknown"
            f.close()
            raise CheckpointError(
                f"{self.run_dir} is being written by another process (pid {holder}); wait for it to end, "
                "or train under another --run-name"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        self._file = f
        for folder in (self.run_dir, self.run_dir / "checkpoints"):
            remove_temp_files(folder)  # left by a writer that was killed
        return self

    def __exit__(self, *exc) -> None:
        if self._file is not None:
            fcntl.flock(self._file, fcntl.LOCK_UN)
            self._file.close()
            self._file = None
        if self._created and [p.name for p in self.run_dir.iterdir()] == [LOCK]:
            shutil.rmtree(self.run_dir)  # a run that failed before writing anything leaves no folder


def check_writable(path: Path) -> None:
    """Fail now, before the work, when an output cannot be written where it is to go (a test
    write, not permission bits: root passes those on a read-only filesystem)."""
    folder = Path(path).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".biomimic-write-test", suffix=TEMP_SUFFIX)
    except OSError as exc:
        reason = exc.strerror or exc
        raise CheckpointError(f"{folder}: cannot write here ({reason}); choose another place with --out") from None
    os.close(fd)
    os.unlink(probe)


# --- shipped policies ------------------------------------------------------------------------
def _shipped_root() -> Path:
    return Path(str(files("biomimic.policies")))


def shipped_policies() -> list[str]:
    return sorted(p.name for p in _shipped_root().iterdir() if (p / CONFIG).is_file())


def shipped_policy(name: str) -> Path:
    path = _shipped_root() / name
    if not (path / CONFIG).is_file():
        raise CheckpointError(f"no shipped policy {name!r}; shipped: {', '.join(shipped_policies()) or 'none'}")
    return path


def is_shipped(path: Path) -> bool:
    return Path(path).resolve().parent == _shipped_root().resolve()


def resolve_run(name_or_run: str | os.PathLike) -> Path:
    """A run folder as given, or else the shipped policy of that name."""
    path = Path(name_or_run)
    if (path / CONFIG).is_file():
        return path
    if path.exists() or len(path.parts) > 1:
        raise CheckpointError(f"{name_or_run}: not a run folder (no {CONFIG})")
    try:
        return shipped_policy(str(name_or_run))
    except CheckpointError:
        raise CheckpointError(
            f"{name_or_run}: neither a run folder nor a shipped policy (shipped: {', '.join(shipped_policies())})"
        ) from None


def default_output(run: Path, given: Path | None, name: str) -> Path:
    """Where a command writes its output for `run`: as given, in the run folder, or for a
    shipped policy in the working folder (`<stem>-<policy><suffix>`), never into the package."""
    if given is not None:
        return given
    if is_shipped(run):
        return Path(f"{Path(name).stem}-{run.name}{Path(name).suffix}")
    return Path(run) / name


def run_and_output(name_or_run: str | os.PathLike, given: Path | None, name: str) -> tuple[Path, Path]:
    """The run a command reads (a folder or a shipped name) and where its output goes
    (`default_output`), checked writable before the work starts."""
    run = resolve_run(name_or_run)
    out = default_output(run, given, name)
    check_writable(out)
    return run, out


def _stages(run_dir: Path, upto: int | None = None, state: dict | None = None) -> list[tuple[Path | None, dict]]:
    """(folder, {run, steps}) of each run a policy was trained through, its first start first,
    following `init_from`: a start's steps are those it had when the fine-tune began (recorded in
    the fine-tune's checkpoints; its newest otherwise). A shipped start stands for its own
    exported lineage; a start this machine no longer holds has folder and steps None. A fine-tune
    counts its steps from 0, so a shipped policy's training is their sum. `upto`: the run's own
    steps, where not its newest; `state`: the run's checkpoint they come from, where already read."""
    config = json.loads((Path(run_dir) / CONFIG).read_text())
    state = load_checkpoint(run_dir) if state is None else state
    own = (Path(run_dir), {"run": Path(run_dir).name, "steps": state["global_step"] if upto is None else upto})
    start = config.get("init_from")
    if not start:
        return [own]
    fork = state.get("init_from_step")
    try:
        start_dir = resolve_run(start)
    except CheckpointError:
        return [(None, {"run": Path(start).name, "steps": fork}), own]
    info = start_dir / "policy.json"
    exported = json.loads(info.read_text()).get("lineage") if info.is_file() else None
    if exported:  # the shipped folder stands for its last stage (its metrics may hold them all)
        *before, last = exported
        return [*((None, dict(stage)) for stage in before), (start_dir, dict(last)), own]
    return [*_stages(start_dir, fork), own]


def joined_metrics(stages: list[tuple[Path | None, dict]]) -> str | None:
    """The metrics of `stages` in one file, each stage's steps (and iterations) after the ones
    before it and cut where the next began, so a fine-tune's learning curves show its whole
    training; in the last stage's columns (nan where an earlier stage had none). A shipped
    policy exported with every stage's metrics stands for the stages up to it. None where a
    stage's folder or metrics are not on this machine."""
    tables: list[tuple[list[str], list[dict], int] | None] = []
    before = 0  # the steps of the stages already passed
    for folder, stage in stages:
        if stage["steps"] is None:
            return None
        path = None if folder is None else metrics_path(folder)
        steps = stage["steps"]
        if folder is not None and _holds_every_stage(folder):
            tables, steps = [], before + steps  # its file already joins the stages up to it
        before += stage["steps"]
        if path is None or not path.is_file():
            tables.append(None)
            continue
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            rows = [r for r in reader if None not in r.values() and int(r["step"]) <= steps]
            tables.append((reader.fieldnames or [], rows, steps))
    if any(t is None for t in tables):
        return None
    header = tables[-1][0]
    if "step" not in header or "iteration" not in header:
        return None
    lines, steps, iterations = [",".join(header)], 0, 0
    for _, rows, stage_steps in tables:
        for r in rows:
            moved = r | {"step": str(int(r["step"]) + steps), "iteration": str(int(r["iteration"]) + iterations)}
            lines.append(",".join(moved.get(k, "nan") for k in header))
        steps += stage_steps
        iterations += int(rows[-1]["iteration"]) if rows else 0
    return "\n".join(lines) + "\n"


def _holds_every_stage(folder: Path) -> bool:
    info = Path(folder) / "policy.json"
    return info.is_file() and json.loads(info.read_text()).get("metrics") == "every stage"


def export_policy(run_dir: Path, out: Path, note: str = "", checkpoint: str = LATEST) -> Path:
    """Copy a run's config and a policy (actor, critic, normalizer; no optimizer; the latest or
    the `checkpoint` named) to `out`, with its `lineage` in policy.json."""
    state = load_checkpoint(run_dir, checkpoint)
    stages = _stages(run_dir, state["global_step"], state)  # read once: each stage's checkpoint and config
    trained_through = [stage for _, stage in stages]
    out.mkdir(parents=True, exist_ok=True)
    config = json.loads((Path(run_dir) / CONFIG).read_text())
    config["runs_dir"] = "runs"  # not the exporting machine's folder
    if len(Path(config.get("init_from", "")).parts) > 1:
        config["init_from"] = Path(config["init_from"]).name  # the run's name, not where it lay
    write_atomic(out / CONFIG, json.dumps(config, indent=2))
    policy = ("agent", "normalizer", "learning_rate")  # no optimizer moments
    kept = ("global_step", "iteration", "rng", "obs_dim", "act_dim", "obs_layout", "init_from_step")
    slim = {k: state[k] for k in kept if k in state}
    if "groups" in state:
        slim["groups"] = {
            agent: {**group, "ppo": {k: group["ppo"][k] for k in policy}} for agent, group in state["groups"].items()
        }
    else:  # a checkpoint from before policy groups
        slim["ppo"] = {k: state["ppo"][k] for k in policy}
    with atomic_open(out / "checkpoints" / LATEST, "wb") as f:
        torch.save(slim, f)
    info = {"exported_from": Path(run_dir).name, "global_step": state["global_step"], "note": note}
    if checkpoint != LATEST:
        info["checkpoint"] = checkpoint
    info["lineage"] = trained_through
    if all(r["steps"] is not None for r in trained_through):
        info["steps_with_starts"] = sum(r["steps"] for r in trained_through)
    metrics = joined_metrics(stages)
    info["metrics"] = "every stage" if metrics is not None and len(stages) > 1 else "this run's"
    if metrics is None:  # a start is not on this machine
        metrics = joined_metrics(stages[-1:])
    write_atomic(out / "policy.json", json.dumps(info, indent=2))
    if metrics is not None:
        write_atomic(out / METRICS, metrics)
    return out
