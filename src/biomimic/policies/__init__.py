"""Trained policies shipped with the package, each a minimal run folder (config.json and
checkpoints/latest.pt without optimizer state), so every run command works on them."""

from __future__ import annotations

import json
import shutil
from importlib.resources import files
from pathlib import Path

from biomimic.errors import CheckpointError
from biomimic.learn.checkpoint import LATEST, atomic_torch_save, load_checkpoint


def shipped_policies() -> list[str]:
    root = Path(str(files("biomimic.policies")))
    return sorted(p.name for p in root.iterdir() if (p / "config.json").is_file())


def shipped_policy(name: str) -> Path:
    path = Path(str(files("biomimic.policies") / name))
    if not (path / "config.json").is_file():
        raise CheckpointError(f"no shipped policy {name!r}; shipped: {', '.join(shipped_policies()) or 'none'}")
    return path


def resolve_policy(name_or_run: str) -> Path:
    """A run folder as given, or else the shipped policy of that name."""
    path = Path(name_or_run)
    if (path / "config.json").is_file():
        return path
    if path.exists() or len(path.parts) > 1:
        raise CheckpointError(f"{name_or_run}: not a run folder (no config.json)")
    return shipped_policy(name_or_run)


def export_policy(run_dir: Path, out: Path, note: str = "") -> Path:
    """Copy a run's config and latest policy (actor, critic, normalizer; no optimizer) to `out`."""
    state = load_checkpoint(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = json.loads((Path(run_dir) / "config.json").read_text())
    config["runs_dir"] = "runs"  # not the exporting machine's folder
    if len(Path(config.get("init_from", "")).parts) > 1:
        config["init_from"] = Path(config["init_from"]).name  # the run's name, not where it lay
    (out / "config.json").write_text(json.dumps(config, indent=2))
    slim = {
        "ppo": {k: state["ppo"][k] for k in ("agent", "normalizer", "learning_rate")},
        **{k: state[k] for k in ("global_step", "iteration", "obs_dim", "act_dim")},
        "rng": state["rng"],
    }
    atomic_torch_save(slim, out / "checkpoints" / LATEST)
    info = {"exported_from": Path(run_dir).name, "global_step": state["global_step"], "note": note}
    (out / "policy.json").write_text(json.dumps(info, indent=2))
    if (Path(run_dir) / "metrics.csv").is_file():
        shutil.copy(Path(run_dir) / "metrics.csv", out / "metrics.csv")
    return out


__all__ = ["export_policy", "resolve_policy", "shipped_policies", "shipped_policy"]
