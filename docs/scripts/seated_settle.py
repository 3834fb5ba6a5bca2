"""What a seated clip's first second does to the body with no policy at all (docs/assist.md, the
held-out get-up): the PD loops driven to the reference's joint angles (a 'reference'-mode action
of 0), from the clip's first frame placed exactly on its seat.

Twice: holding the first frame's targets for `--hold` control steps and then following the
clip, and following it from the start. Every `--every` control steps: the root's height and the
pelvis's forward pitch against the targets' pose (the reference's, or `--toward`'s), the left
ankle's height, and which bodies touch the seat and the floor. A body that drops onto its seat
and then lifts its feet while the reference keeps them planted shows where a tracking policy has
to work before the clip even rises.

    python docs/scripts/seated_settle.py RUN --motion CLIP.npz [--hold 15] [--steps 45]
    python docs/scripts/seated_settle.py RUN --motion CLIP.npz --toward OTHER.npz:FRAME

`--toward`: the PD loops driven to another pose's joint angles (a seated upright one) from the
clip's first frame: whether the body can sit up from there by its joints alone.
"""

import argparse
from pathlib import Path

import mujoco
import numpy as np
import torch
from rise_timing import pitch  # this folder's

from biomimic.analysis.policy import load_policy
from biomimic.motion.motion import Motion


def touching(model: mujoco.MjModel, data: mujoco.MjData, seat: set[int]) -> list[str]:
    """'seat:BODY' and 'floor:BODY' for each body in contact with the seat or the floor."""
    found = set()
    for c in data.contact[: data.ncon]:
        for world, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
            if model.geom_bodyid[world] == 0 and model.geom_bodyid[other] != 0:
                where = "seat" if world in seat else "floor"
                found.add(f"{where}:{model.body(model.geom_bodyid[other]).name}")
    return sorted(found)


def settle(task, hold: int, steps: int, every: int, toward: np.ndarray | None = None) -> list[dict]:
    """Rows every `every` control steps; `toward`, a pose (nq,): its joint angles as the targets
    throughout instead of the clip's (can the body get there from the clip's first frame?)."""
    model = task.sim.model
    data = mujoco.MjData(model)
    columns = task.actions.columns.numpy()
    clip = torch.zeros(1, dtype=torch.long)

    def reference(frame: int) -> np.ndarray:
        return task.ref.at(torch.tensor([frame]), clip).qpos[0].numpy()

    first = reference(0)
    data.qpos[: len(first)] = first
    mujoco.mj_forward(model, data)
    seat = {g for g in range(model.ngeom) if (model.geom(g).name or "").startswith("seat")}
    ankle = model.body("l_ankle").id
    substeps = task.sim.substeps  # physics steps per control step
    rows = []
    for step in range(steps + 1):
        target = reference(max(0, step - hold)) if toward is None else toward
        if step % every == 0:
            rows.append(
                {
                    "step": step,
                    "root_height_m": round(float(data.qpos[2]), 3),
                    "target_root_height_m": round(float(target[2]), 3),
                    "pelvis_pitch_deg": round(float(pitch(data.qpos[None, 3:7])[0])),
                    "target_pelvis_pitch_deg": round(float(pitch(target[None, 3:7])[0])),
                    "left_ankle_height_m": round(float(data.xpos[ankle, 2]), 3),
                    "touching": touching(model, data, seat),
                }
            )
        data.ctrl[:] = np.clip(target[columns], model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1])
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path, help="a humanoid run in 'reference' action mode (for its task settings)")
    parser.add_argument("--motion", required=True)
    parser.add_argument("--hold", type=int, default=15)
    parser.add_argument("--steps", type=int, default=45)
    parser.add_argument("--every", type=int, default=5)
    parser.add_argument(
        "--toward",
        default=None,
        help="MOTION.npz:FRAME: instead, drive the PD loops to that pose's joint angles from the clip's first frame",
    )
    args = parser.parse_args()
    _, task, _ = load_policy(args.run, 1, 300, 0, "latest.pt", start_noise=0.0, motion=args.motion, split="train")
    if task.actions.columns is None:
        raise SystemExit(f"{args.run}: not a 'reference' action-mode run")
    if args.toward:
        path, frame = args.toward.rsplit(":", 1)
        print(f"driven to the joint angles of {path} frame {frame} from the clip's first frame:")
        for row in settle(task, 0, args.steps, args.every, Motion.load(path).qpos[int(frame)]):
            print(" ", row)
        return
    for hold in (args.hold, 0):
        print(f"holding the first frame {hold} control steps, then following the clip:")
        for row in settle(task, hold, args.steps, args.every):
            print(" ", row)


if __name__ == "__main__":
    main()
