"""Seeded mutants of valid files in every format BioMimic reads (byte flips, truncations, deleted
or repeated lines, NaN/inf/huge numbers, BOMs, non-UTF-8 bytes, garbage; for .npz also arrays
swapped for wrong types, shapes and values): each one loads as a valid result or raises
`MotionFormatError`. No other exception, no hang, no crash of the caller, no garbage loaded."""

import io
import zipfile

import numpy as np
import pytest

from biomimic.errors import MotionFormatError
from biomimic.motion import Motion
from biomimic.motion.bvh import load_bvh
from biomimic.motion.c3d import load_c3d
from biomimic.motion.joint_angles import load_angle_csv, load_opensim
from biomimic.motion.library import load_motion
from biomimic.motion.markers import MarkerSet
from biomimic.motion.smpl import load_amass
from biomimic.motion.synthetic import write_c3d, write_smpl_like_model

MUTANTS = 350  # per format: 2,100 in all
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # columns a mutant renamed are dropped, with a warning
SPECIALS = [b"nan", b"inf", b"-inf", b"1e308", b"-1e308", b"1e999", b"99999999999999999999", b"-0", b"0x1F", b""]

BVH = b"""HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Thigh
  {
    OFFSET 0 -40 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.02
0 90 0 0 0 0 0 0 0
10 90 0 90 0 0 30 0 0
20 90 0 45 0 0 15 0 0
"""

MOT = b"""Coordinates
version=1
nRows=3
nColumns=5
inDegrees=yes
endheader
time\tpelvis_tx\tpelvis_ty\thip_flexion_r\tknee_angle_r
0.00\t0.0\t0.95\t10\t5
0.01\t0.01\t0.95\t12\t6
0.02\t0.02\t0.95\t14\t7
"""

CSV = b"time,hip_flexion_r,knee_angle_r,ankle_angle_r\n0.0,10,5,1\n0.01,12,6,2\n0.02,14,7,3\n0.03,16,8,4\n"


def _line_mutant(data: bytes, rng) -> bytes:
    lines = data.split(b"\n")
    k = int(rng.integers(len(lines)))
    op = int(rng.integers(4))
    if op == 0:
        del lines[k]
    elif op == 1:
        lines.insert(k, lines[k])
    elif op == 2:  # a number token becomes something else
        tokens = lines[k].replace(b"\t", b" ").split(b" ")
        if tokens:
            tokens[int(rng.integers(len(tokens)))] = SPECIALS[int(rng.integers(len(SPECIALS)))]
        lines[k] = b" ".join(tokens) if b"\t" not in lines[k] else b"\t".join(tokens)
    else:
        j = int(rng.integers(len(lines)))
        lines[k], lines[j] = lines[j], lines[k]
    return b"\n".join(lines)


def _byte_mutant(data: bytes, rng) -> bytes:
    op = int(rng.integers(8))
    b = bytearray(data)
    if op == 0:
        return bytes(b[: int(rng.integers(len(b)))])  # truncated
    if op == 1:
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(len(b)))
            b[i] ^= 1 << int(rng.integers(8))
        return bytes(b)
    if op == 2:
        b[int(rng.integers(len(b)))] = 0xFF
        return bytes(b)
    if op == 3:
        return b"\xef\xbb\xbf" + data  # UTF-8 byte-order mark
    if op == 4:
        i = int(rng.integers(len(b)))
        return bytes(b[:i]) + bytes(rng.integers(128, 256, size=4, dtype=np.uint8)) + bytes(b[i:])  # not UTF-8
    if op == 5:
        return b""
    if op == 6:
        return bytes(rng.integers(0, 256, size=int(rng.integers(1, 400)), dtype=np.uint8))
    return _line_mutant(data, rng)


def _array_mutant(arrays: dict, rng) -> bytes:
    arrays = dict(arrays)
    key = list(arrays)[int(rng.integers(len(arrays)))]
    arr = np.asarray(arrays[key])
    op = int(rng.integers(8))
    if op == 0:
        del arrays[key]
    elif op == 1 and arr.dtype.kind == "f" and arr.size:
        flat = arr.astype(np.float64).ravel().copy()
        flat[int(rng.integers(flat.size))] = [np.nan, np.inf, -np.inf, 1e308, -1e308][int(rng.integers(5))]
        arrays[key] = flat.reshape(arr.shape)
    elif op == 2:
        arrays[key] = np.array(["x", "y"])
    elif op == 3:
        arrays[key] = np.float64(rng.normal())
    elif op == 4:
        arrays[key] = np.zeros((0,) + arr.shape[1:])
    elif op == 5:
        arrays[key] = np.zeros(arr.shape[::-1] + (2,))
    elif op == 6:
        arrays[key] = np.full(arr.shape, np.nan)
    else:
        arrays[key] = arr.astype(np.int64) if arr.dtype.kind == "f" else arr.astype(str)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _plausible(result) -> bool:
    """What a loader may hand on: finite (markers: NaN is a lost marker) and in range."""
    if isinstance(result, MarkerSet):
        pos = result.positions
        rot_ok = result.rotations is None or bool(np.isfinite(result.rotations).all())
        return bool(not np.isinf(pos).any() and np.nanmax(np.abs(pos), initial=0) <= 1e4 and 0 < result.fps) and rot_ok
    arrays = [result.qpos, result.qvel] + ([result.site_pos] if result.site_pos is not None else [])
    arrays += [result.loop_offset] if result.loop_offset is not None else []
    values_ok = all(np.isfinite(a).all() and np.abs(a).max() <= 1e4 for a in arrays)
    return values_ok and 1 <= result.fps <= 10_000 and isinstance(result.metadata, dict)


def _fuzz(tmp_path, name, valid: bytes, load, arrays: dict | None = None, seed=0):
    rng = np.random.default_rng(seed)
    path = tmp_path / name
    outcomes = {"loaded": 0, "refused": 0}
    for k in range(MUTANTS):
        mutant = _array_mutant(arrays, rng) if arrays is not None and k % 2 else _byte_mutant(valid, rng)
        path.write_bytes(mutant)
        try:
            result = load(path)
        except MotionFormatError:
            outcomes["refused"] += 1
            continue
        except Exception as exc:  # noqa: BLE001 - the point of the test
            pytest.fail(f"mutant {k} of {name} raised {type(exc).__name__}: {exc}")
        assert _plausible(result), f"mutant {k} of {name} loaded as garbage"
        outcomes["loaded"] += 1
    assert outcomes["refused"] > MUTANTS // 10 and outcomes["loaded"] > 0, outcomes  # both paths exercised
    return outcomes


def test_bvh_mutants(tmp_path):
    _fuzz(tmp_path, "m.bvh", BVH, load_bvh)


def test_c3d_mutants(tmp_path):
    markers = MarkerSet(100.0, ["A", "B", "C"], np.random.default_rng(0).uniform(-1, 1, (8, 3, 3)))
    valid = write_c3d(markers, tmp_path / "valid.c3d").read_bytes()
    _fuzz(tmp_path, "m.c3d", valid, lambda p: load_c3d(p, timeout=2.0))


def test_opensim_and_csv_mutants(tmp_path, legs22):
    _fuzz(tmp_path, "m.mot", MOT, lambda p: load_opensim(p, legs22))
    _fuzz(tmp_path, "m.csv", CSV, lambda p: load_angle_csv(p, legs22), seed=1)


def test_motion_npz_mutants(tmp_path):
    walk = load_motion("walk", "legs22")
    short = Motion(walk.fps, walk.qpos[:6], walk.qvel[:6], walk.joint_names, walk.body, walk.site_names,
                   walk.site_pos[:6], walk.loop_offset, {"name": "short"})  # fmt: skip
    path = short.save(tmp_path / "valid.npz")
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    _fuzz(tmp_path, "m.npz", path.read_bytes(), Motion.load, arrays)


def test_smpl_npz_mutants(tmp_path):
    model = write_smpl_like_model(tmp_path / "smplh" / "male" / "model.npz", "SMPLH")
    arrays = {
        "poses": np.random.default_rng(0).normal(0, 0.2, (4, 156)),
        "trans": np.tile([0.1, 0.2, 0.9], (4, 1)),
        "betas": np.zeros(16),
        "gender": np.array("male"),
        "mocap_framerate": np.array(120.0),
    }
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _fuzz(tmp_path, "m.npz", buf.getvalue(), lambda p: load_amass(p, model_path=str(model)), arrays)


def test_a_zip_member_cut_short_is_a_format_error(tmp_path):
    path = load_motion("walk", "legs22").save(tmp_path / "w.npz")
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(MotionFormatError, match=str(path.name)):
        Motion.load(path)
    assert names
