"""PHC / AssistMimic motion files (joblib pickles): refused without the opt-in, read with it
(joint positions through the user's SMPL model file), malformed sequences named."""

import joblib
import numpy as np
import pytest

from biomimic.errors import MotionFormatError
from biomimic.motion.dataset import SourceOptions, read_markers
from biomimic.motion.phc import load_phc
from biomimic.motion.synthetic import write_smpl_like_model


@pytest.fixture
def model(tmp_path):
    return write_smpl_like_model(tmp_path / "SMPL_NEUTRAL.npz", "SMPL")


def _seq(T=30):
    pose = np.zeros((T, 24, 3))
    pose[:, 0, 0] = np.pi / 2  # SMPL's y-up body stood up in the z-up world
    pose[:, 1, 0] = np.linspace(0, 0.5, T)  # the left hip swings forward
    return {"pose_aa": pose, "root_trans_offset": np.tile([0.0, 0.0, 0.9], (T, 1)), "beta": np.zeros(10),
            "gender": "neutral", "fps": 30}  # fmt: skip


def test_a_pickle_is_read_only_with_the_opt_in(tmp_path, model):
    path = tmp_path / "motions.pkl"
    joblib.dump({"walk": _seq(), "reach": _seq(20)}, path)
    with pytest.raises(MotionFormatError, match="trust-pickle"):
        load_phc(path, str(model))
    with pytest.warns(UserWarning, match="unpickling"):
        seqs = load_phc(path, str(model), trust_pickle=True)
    assert [n for n, _ in seqs] == ["walk", "reach"]
    walk = seqs[0][1]
    assert walk.fps == 30 and walk.positions.shape == (30, 24, 3)
    pelvis, knee = walk.names.index("pelvis"), walk.names.index("left_knee")
    np.testing.assert_allclose(walk.positions[:, pelvis, 2], 0.9, atol=1e-6)  # z up, where the file puts it
    assert walk.positions[-1, knee, 2] > walk.positions[0, knee, 2]  # the hip swing lifts the knee
    with pytest.warns(UserWarning):
        found, fmt = read_markers(path, SourceOptions(smpl_model=str(model), trust_pickle=True))
    assert [suffix for suffix, _ in found] == ["_walk", "_reach"] and fmt == "smpl"


@pytest.mark.parametrize(
    "seq, message",
    [
        ({"root_trans_offset": np.zeros((3, 3)), "fps": 30}, "needs pose_aa, root_trans_offset"),
        ({**_seq(), "pose_aa": np.zeros((30, 23, 3))}, "must be \\(frames, 24, 3\\)"),
        ({**_seq(), "root_trans_offset": np.zeros((29, 3))}, "30 frames but 'root_trans_offset' 29"),
        ({k: v for k, v in _seq().items() if k != "fps"}, "no frame rate"),
        ({**_seq(), "pose_aa": np.full((30, 72), np.nan)}, "NaN"),
    ],
)
def test_malformed_sequences_name_the_file_sequence_and_field(tmp_path, model, seq, message):
    path = tmp_path / "bad.pkl"
    joblib.dump({"clip7": seq}, path)
    with pytest.warns(UserWarning), pytest.raises(MotionFormatError, match=message) as err:
        load_phc(path, str(model), trust_pickle=True)
    assert "bad.pkl[clip7]" in str(err.value)


def test_garbage_is_a_format_error(tmp_path, model):
    path = tmp_path / "junk.pkl"
    path.write_bytes(b"not a pickle at all")
    with pytest.warns(UserWarning), pytest.raises(MotionFormatError, match="not a readable joblib pickle"):
        load_phc(path, str(model), trust_pickle=True)
