"""Data-parallel training over two CPU processes (gloo), launched by the real `torchrun`: the
ranks step different environments but hold identical parameters after every update; rank 0
alone writes the run; a resumed two-process run goes on from its checkpoint."""

import hashlib
import json
import socket
import subprocess
import sys
import textwrap

from biomimic.runs import load_checkpoint, read_metrics

RANK_SCRIPT = textwrap.dedent(
    """
    import hashlib, json, sys
    from pathlib import Path
    import torch
    from biomimic.learn.ppo import PPOConfig
    from biomimic.learn.train import TrainConfig, Trainer
    from biomimic.tasks import ImitationConfig

    out = Path(sys.argv[1])
    cfg = TrainConfig(task=ImitationConfig(num_envs=4, nthread=1), ppo=PPOConfig(total_steps=3 * 2 * 4 * 8,
                      rollout_steps=8, width=16, blocks=1), runs_dir=str(out), run_name="dp", progress=False)
    trainer = Trainer(cfg, out / "dp")
    before = {k: v.clone() for k, v in trainer.groups["legs22"].ppo.agent.state_dict().items()}
    trainer.train()
    state = trainer.groups["legs22"].ppo.agent.state_dict()
    digest = hashlib.sha256(b"".join(v.numpy().tobytes() for v in state.values())).hexdigest()
    changed = any(not torch.equal(before[k], v) for k, v in state.items())
    qpos = float(trainer.task.sim.state().qpos.sum())
    norm = trainer.groups["legs22"].ppo.normalizer.mean.sum().item()
    record = {"digest": digest, "changed": changed, "qpos": qpos, "step": trainer.global_step, "normalizer": norm}
    (out / f"rank{trainer.world.rank}.json").write_text(json.dumps(record))
    """
)


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _torchrun(*args, timeout=300):
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-addr", "127.0.0.1",
           "--master-port", str(_port()), *args]  # fmt: skip
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, result.stderr[-3000:]
    return result


def test_two_ranks_hold_the_same_parameters_and_step_different_environments(tmp_path):
    script = tmp_path / "rank.py"
    script.write_text(RANK_SCRIPT)
    _torchrun(str(script), str(tmp_path))
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert ranks[0]["digest"] == ranks[1]["digest"] and ranks[0]["changed"]
    assert ranks[0]["normalizer"] == ranks[1]["normalizer"]  # one normalizer over both ranks' batches
    assert ranks[0]["qpos"] != ranks[1]["qpos"]  # each its own environments (seed + rank)
    assert ranks[0]["step"] == 3 * 2 * 4 * 8  # both ranks' steps counted
    rows = read_metrics(tmp_path / "dp")
    assert [int(r["step"]) for r in rows] == [64, 128, 192]  # rank 0 alone writes, once per iteration
    state = load_checkpoint(tmp_path / "dp")
    saved = state["groups"]["legs22"]["ppo"]["agent"]
    digest = hashlib.sha256(b"".join(v.numpy().tobytes() for v in saved.values())).hexdigest()
    assert digest == ranks[0]["digest"]


def test_a_two_process_run_from_the_command_line_resumes(tmp_path):
    common = ["--task.num-envs", "4", "--task.nthread", "1", "--ppo.rollout-steps", "8", "--ppo.width", "16",
              "--ppo.blocks", "1", "--checkpoint-every", "1", "--no-progress"]  # fmt: skip
    _torchrun("-m", "biomimic.cli", "train", "--runs-dir", str(tmp_path), "--run-name", "dp", "--total-steps", "128",
              *common)  # fmt: skip
    assert load_checkpoint(tmp_path / "dp")["global_step"] == 128
    _torchrun("-m", "biomimic.cli", "train", "--resume", str(tmp_path / "dp"), "--total-steps", "256")
    assert load_checkpoint(tmp_path / "dp")["global_step"] == 256
    assert [int(r["step"]) for r in read_metrics(tmp_path / "dp")] == [64, 128, 192, 256]


def test_each_rank_of_a_gpu_run_takes_its_own_card():
    """Under `torchrun --nproc-per-node 4 ... --task.device cuda`, local rank k works on cuda:k
    (its tensors and NCCL's collectives), not all four on cuda:0; CPU runs stay on the CPU."""
    from biomimic.learn.distributed import rank_device

    assert [rank_device("cuda", k) for k in range(4)] == ["cuda:0", "cuda:1", "cuda:2", "cuda:3"]
    assert rank_device("cuda:0", 2) == "cuda:2"
    assert rank_device("cpu", 3) == "cpu"
