"""Policy surgery for fine-tuning on a task with more inputs than the policy was trained on."""

from __future__ import annotations

import torch

from biomimic.errors import CheckpointError


def widen_inputs(ppo_state: dict, obs_dim: int) -> dict:
    """A policy state that takes `obs_dim` observations, from one trained on the first of them.

    Used to fine-tune a policy on a task that appends inputs to the observation it was trained
    on (the gait task's phase after the imitation task's observation): the new input columns
    of the first actor and critic layers start at zero and their normaliser at mean 0, variance
    1, so the widened policy acts exactly as the old one until training gives the new inputs
    weight. The optimizer's moments, shaped for the old inputs, are dropped.
    """
    agent = dict(ppo_state["agent"])
    old = ppo_state["normalizer"]["mean"].shape[0]
    if obs_dim < old:
        raise CheckpointError(f"cannot narrow a policy from {old} to {obs_dim} observations")
    extra = obs_dim - old
    for key, w in agent.items():
        if key.endswith("inp.0.weight"):
            agent[key] = torch.cat([w, w.new_zeros(w.shape[0], extra)], dim=1)
    norm = dict(ppo_state["normalizer"])
    norm["mean"] = torch.cat([norm["mean"], norm["mean"].new_zeros(extra)])
    norm["var"] = torch.cat([norm["var"], norm["var"].new_ones(extra)])
    state = {k: v for k, v in ppo_state.items() if k != "optimizer"}
    return {**state, "agent": agent, "normalizer": norm}
