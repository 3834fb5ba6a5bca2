"""ASF/AMC (the CMU database's native format) on hand-written files with known answers."""

import numpy as np
import pytest

from biomimic.errors import MotionFormatError
from biomimic.motion.asf import load_asf_amc, parse_asf
from biomimic.motion.markers import up_rotation

UNIT = 0.0254 / 0.45  # one CMU length unit, m

ASF = """# a hand-written skeleton: a leg and a sideways bone with its own axes
:version 1.10
:name test
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name lfemur
     direction 0 -1 0
     length 10
     axis 0 0 0 XYZ
     dof rx ry rz
  end
  begin
     id 2
     name ltibia
     direction 0 -1 0
     length 10
     axis 0 0 0 XYZ
     dof rx
  end
  begin
     id 3
     name side
     direction 1 0 0
     length 5
     axis 0 0 90 XYZ
     dof rx
  end
:hierarchy
  begin
    root lfemur side
    lfemur ltibia
  end
"""


def _amc(frames: list[dict[str, str]]) -> str:
    lines = [":FULLY-SPECIFIED", ":DEGREES"]
    for k, frame in enumerate(frames, start=1):
        lines.append(str(k))
        lines += [f"{bone} {values}" for bone, values in frame.items()]
    return "\n".join(lines) + "\n"


REST = {"root": "0 0 0 0 0 0", "lfemur": "0 0 0", "ltibia": "0", "side": "0"}


def _write(tmp_path, frames, asf=ASF, name="a"):
    (tmp_path / f"{name}.asf").write_text(asf)
    (tmp_path / f"{name}.amc").write_text(_amc(frames))
    return tmp_path / f"{name}.asf", tmp_path / f"{name}.amc"


def _lab(markers, name):
    """A point back in the lab frame (y up) and CMU units."""
    return markers.positions[:, markers.names.index(name)] @ up_rotation("y") / UNIT


def test_rest_pose_and_one_joint_rotated_90_degrees(tmp_path):
    bent = dict(REST, lfemur="90 0 0", side="90")
    markers = load_asf_amc(*_write(tmp_path, [REST, bent]))
    assert markers.fps == 120.0 and sorted(markers.names) == ["lfemur", "ltibia", "root", "side"]
    np.testing.assert_allclose(_lab(markers, "lfemur")[0], [0, -10, 0], atol=1e-9)
    np.testing.assert_allclose(_lab(markers, "ltibia")[0], [0, -20, 0], atol=1e-9)
    np.testing.assert_allclose(_lab(markers, "side")[0], [5, 0, 0], atol=1e-9)
    # The thigh swung 90 deg about the lab x axis: from pointing down to pointing along -z, and
    # the shank, not rotated against it, with it.
    np.testing.assert_allclose(_lab(markers, "lfemur")[1], [0, 0, -10], atol=1e-9)
    np.testing.assert_allclose(_lab(markers, "ltibia")[1], [0, 0, -20], atol=1e-9)
    # The sideways bone's rx is about its own x axis, which its ASF axis (90 deg about z) turns
    # onto the lab y axis: (1, 0, 0) goes to (0, 0, -1).
    np.testing.assert_allclose(_lab(markers, "side")[1], [0, 0, -5], atol=1e-9)
    assert np.linalg.norm(markers.positions[0, 1] - markers.positions[0, 0]) == pytest.approx(10 * UNIT)  # metres
    assert markers.positions[0, 1, 2] < 0  # z up after conversion: the thigh hangs below the root


def test_root_translation_and_rotation(tmp_path):
    moved = dict(REST, root="1 2 3 0 90 0")
    markers = load_asf_amc(*_write(tmp_path, [REST, moved]))
    np.testing.assert_allclose(_lab(markers, "root")[1], [1, 2, 3], atol=1e-9)
    np.testing.assert_allclose(_lab(markers, "side")[1] - [1, 2, 3], [0, 0, -5], atol=1e-9)  # 90 deg about y


def test_two_subjects_in_one_lab_frame(tmp_path):
    """Two people captured together are two files on one clock in one lab frame: each keeps its
    place, so the pair's relative placement is the capture's."""
    a = load_asf_amc(*_write(tmp_path, [dict(REST, root="0 17 0 0 0 0")] * 3, name="22"))
    b = load_asf_amc(*_write(tmp_path, [dict(REST, root="15 10 5 0 180 0")] * 3, name="23"))
    gap = b.positions[:, 0] - a.positions[:, 0]
    np.testing.assert_allclose(np.linalg.norm(gap, axis=1), np.linalg.norm([15, -7, 5]) * UNIT)
    np.testing.assert_allclose(_lab(b, "side")[0] - [15, 10, 5], [-5, 0, 0], atol=1e-9)  # turned around


@pytest.mark.parametrize(
    "asf_edit, amc_frames, match",
    [
        (("direction 0 -1 0\n     length 10", "direction 0 -1\n     length 10"), None, "lfemur. direction needs 3"),
        (("length 0.45", "length -1"), None, "units length must be positive"),
        (("lfemur ltibia", "lfemur nosuch"), None, "unknown bone 'nosuch'"),
        (("dof rx\n", "dof rq\n"), None, "bone 'ltibia' dof"),
        (None, [REST, dict(REST, lfemur="0 0")], "frame 2: bone 'lfemur' needs 3"),
        (None, [REST, {"lfemur": "0 0 0"}], "frame 2 has no root"),
        (None, [REST, dict(REST, knee="0")], "frame 2: bone 'knee' is not in the skeleton"),
        (None, [REST, dict(REST, ltibia="nan")], "frame 2: bone 'ltibia' needs 1 finite"),
        (None, [REST], "needs at least 2 frames"),
    ],
)  # fmt: skip
def test_malformed_files_name_the_file_and_field(tmp_path, asf_edit, amc_frames, match):
    asf = ASF if asf_edit is None else ASF.replace(*asf_edit, 1)
    paths = _write(tmp_path, amc_frames or [REST, REST], asf=asf)
    with pytest.raises(MotionFormatError, match=match) as err:
        load_asf_amc(*paths)
    assert str(tmp_path) in str(err.value)


def test_garbage_is_a_format_error(tmp_path):
    (tmp_path / "x.asf").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(MotionFormatError, match="x.asf"):
        parse_asf(tmp_path / "x.asf")


def _cmu_asf() -> str:
    """A CMU-named skeleton (lab frame y up, facing +z, left +x): pelvis, legs, back and arms."""
    bones, hierarchy = [], {"root": ["lhipjoint", "rhipjoint", "lowerback"]}
    for side, x in (("l", 1.0), ("r", -1.0)):
        bones += [
            (f"{side}hipjoint", (x, -1, 0), 2.0, "rx ry rz"),
            (f"{side}femur", (0, -1, 0), 7.5, "rx ry rz"),
            (f"{side}tibia", (0, -1, 0), 7.5, "rx"),
            (f"{side}foot", (0, -0.3, 1), 2.5, "rx rz"),
        ]
        hierarchy.update({f"{side}hipjoint": [f"{side}femur"], f"{side}femur": [f"{side}tibia"]})
        hierarchy[f"{side}tibia"] = [f"{side}foot"]
        bones += [
            (f"{side}clavicle", (x, 0.2, 0), 3.0, "ry rz"),
            (f"{side}humerus", (x, 0, 0), 5.0, "rx ry rz"),
            (f"{side}radius", (x, 0, 0), 4.5, "rx"),
        ]
        hierarchy.update({f"{side}clavicle": [f"{side}humerus"], f"{side}humerus": [f"{side}radius"]})
    bones += [
        ("lowerback", (0, 1, 0), 2.5, "rx ry rz"),
        ("thorax", (0, 1, 0), 5.5, "rx"),
        ("upperneck", (0, 1, 0), 1.5, "rx"),
    ]
    hierarchy.update({"lowerback": ["thorax"], "thorax": ["upperneck", "lclavicle", "rclavicle"]})
    blocks = "".join(
        f"  begin\n    name {n}\n    direction {d[0]} {d[1]} {d[2]}\n    length {length}\n    axis 0 0 0 XYZ\n"
        f"    dof {dof}\n  end\n"
        for n, d, length, dof in bones
    )
    tree = "".join(f"    {p} {' '.join(c)}\n" for p, c in hierarchy.items())
    head = ":units\n  length 0.45\n  angle deg\n:root\n  order TX TY TZ RX RY RZ\n  axis XYZ\n"
    return f"{head}:bonedata\n{blocks}:hierarchy\n  begin\n{tree}  end\n"


def test_a_cmu_capture_retargets_through_the_dataset_job(tmp_path, monkeypatch):
    """`biomimic retarget` finds the subject's skeleton (22.asf for 22_01.amc), maps the CMU bone
    names onto the body's sites and converts the clip."""
    import csv

    from biomimic.cli import main

    src = tmp_path / "cmu" / "22"
    src.mkdir(parents=True)
    (src / "22.asf").write_text(_cmu_asf())
    frames = []
    for t in range(120):  # 1 s at 120 fps: walking forward with the thighs swinging
        swing = 20 * np.sin(2 * np.pi * t / 120)
        knee = 15 * (1 + np.sin(2 * np.pi * t / 120))
        frames.append({
            "root": f"0 17.6 {t * 0.15:.3f} 0 0 0",
            "lfemur": f"{-swing:.3f} 0 0", "rfemur": f"{swing:.3f} 0 0",
            "ltibia": f"{knee:.3f}", "rtibia": f"{30 - knee:.3f}",
        })  # fmt: skip
    (src / "22_01.amc").write_text(_amc(frames))
    out = tmp_path / "out"
    assert main(["retarget", str(src), "--body", "legs22", "--out", str(out), "--workers", "1"]) == 0
    with (out / "summary.csv").open() as f:
        (row,) = list(csv.DictReader(f))
    assert row["clip"] == "22_01" and row["status"] == "done" and int(row["frames"]) == 100  # 100 Hz control
    assert float(row["site_rmse_m"]) < 0.05


def test_a_two_person_capture_retargets_as_a_pair(tmp_path):
    """Two CMU-style subjects on one clock in one lab frame (the supporter 1.2 m in front,
    turned to face the other) through `biomimic retarget-pair`: a PairMotion whose two people keep
    their distance, and the pair's quality report beside it."""
    import json

    from biomimic.cli import main
    from biomimic.motion.pair import PairMotion

    for subject, root in (("23", "0 17.6 21.3 0 180 0"), ("22", "0 17.6 0 0 0 0")):
        (tmp_path / f"{subject}.asf").write_text(_cmu_asf())
        (tmp_path / f"{subject}_01.amc").write_text(_amc([dict(root=root)] * 60))
    out = tmp_path / "pair.npz"
    args = ["retarget-pair", str(tmp_path / "23_01.amc"), str(tmp_path / "22_01.amc"), "--out", str(out)]
    assert main([*args, "--recipient-body", "humanoid:height=1.6,mass=55,sex=female"]) == 0
    pair = PairMotion.load(out)
    assert pair.roles == ["supporter", "recipient"] and pair.fps == 30.0
    gap = np.linalg.norm(pair.motions["supporter"].qpos[:, :2] - pair.motions["recipient"].qpos[:, :2], axis=1)
    np.testing.assert_allclose(gap, 21.3 * UNIT, atol=0.05)  # 1.2 m apart, as captured
    report = json.loads(out.with_suffix(".quality.json").read_text())
    assert report["pair"]["max_root_distance_drift_m"] < 0.05 and report["pair"]["max_interpenetration_m"] == 0.0
