"""Two people moving together (a supporter helping a recipient up): two Motions on one clock, in
one world frame, each under its role's name, with optional contact annotations.

Saved as one .npz: each role's Motion arrays under `<role>/`, the roles, and the contacts
(`contacts` (T, C) bool, one column per named pair of body parts, e.g.
'supporter/hand_l-recipient/hand_r'), checked on save and on load like a Motion.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from biomimic.errors import MotionFormatError
from biomimic.motion.guard import guarded_loader
from biomimic.motion.motion import Motion, read_npz, write_npz

SCHEMA_VERSION = 1
ROLES = ("supporter", "recipient")


@dataclass
class PairMotion:
    motions: dict[str, Motion]  # role -> that person's Motion, in the shared world frame
    contact_names: list[str] = field(default_factory=list)
    contacts: np.ndarray | None = None  # (T, C) bool: where the source has contact
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.check()

    @property
    def roles(self) -> list[str]:
        return list(self.motions)

    @property
    def fps(self) -> float:
        return next(iter(self.motions.values())).fps

    @property
    def num_frames(self) -> int:
        return next(iter(self.motions.values())).num_frames

    def check(self) -> None:
        if len(self.motions) != 2:
            raise MotionFormatError(f"a pair has two people, got roles {list(self.motions)}")
        for role, motion in self.motions.items():
            if not role or "/" in role or not isinstance(motion, Motion):
                raise MotionFormatError(f"role {role!r}: a plain name with a Motion")
            motion.check()
        clocks = {(m.fps, m.num_frames) for m in self.motions.values()}
        if len(clocks) != 1:
            raise MotionFormatError(f"the two motions must share one clock (fps, frames), got {sorted(clocks)}")
        if self.contacts is None:
            if self.contact_names:
                raise MotionFormatError("contact names without contact annotations")
            return
        contacts = np.asarray(self.contacts)
        if contacts.dtype != bool or contacts.shape != (self.num_frames, len(self.contact_names)):
            raise MotionFormatError(
                f"contacts must be bool of shape ({self.num_frames}, {len(self.contact_names)}), "
                f"got {contacts.dtype} {contacts.shape}"
            )
        for name in self.contact_names:
            parts = name.split("-")
            if len(parts) != 2 or any(p.split("/")[0] not in self.motions for p in parts):
                raise MotionFormatError(f"contact {name!r} must be 'role/part-role/part' of this pair's roles")

    def save(self, path: str | os.PathLike) -> Path:
        self.check()
        arrays = {"pair_schema_version": np.int64(SCHEMA_VERSION), "roles": np.array(self.roles, dtype=str)}
        for role, motion in self.motions.items():
            arrays.update({f"{role}/{k}": v for k, v in motion.to_arrays().items()})
        arrays["contact_names"] = np.array(self.contact_names, dtype=str)
        if self.contacts is not None:
            arrays["contacts"] = np.asarray(self.contacts, dtype=bool)
        arrays["pair_metadata"] = np.array(json.dumps(self.metadata))
        return write_npz(path, arrays, crash_label="pair_motion")

    @classmethod
    @guarded_loader
    def load(cls, path: str | os.PathLike) -> PairMotion:
        path = Path(path)
        data = read_npz(path, "pair motion")
        version = data.get("pair_schema_version")
        if version is None or version.shape != () or int(version) != SCHEMA_VERSION:
            raise MotionFormatError(f"{path}: not a pair motion of schema {SCHEMA_VERSION} (pair_schema_version)")
        roles = data.get("roles")
        if roles is None or roles.ndim != 1 or roles.dtype.kind != "U":
            raise MotionFormatError(f"{path}: 'roles' must be a list of names")
        motions = {}
        for role in map(str, roles):
            own = {k.removeprefix(f"{role}/"): v for k, v in data.items() if k.startswith(f"{role}/")}
            motions[role] = Motion.from_arrays(own, Path(f"{path}[{role}]"))
        try:
            metadata = json.loads(str(data.get("pair_metadata", "{}")))
        except json.JSONDecodeError as exc:
            raise MotionFormatError(f"{path}: pair_metadata is not valid JSON ({exc})") from exc
        names = data.get("contact_names", np.array([], dtype=str))
        try:
            return cls(motions, [str(n) for n in names], data.get("contacts"), metadata)
        except MotionFormatError as exc:
            raise MotionFormatError(f"{path}: {exc}") from exc
