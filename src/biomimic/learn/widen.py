"""Policy surgery for fine-tuning on a task whose observation has terms the policy lacks."""

from __future__ import annotations

from biomimic.tasks.observations import ObsLayout, column_map


def widen_inputs(ppo_state: dict, old: ObsLayout, new: ObsLayout) -> dict:
    """A policy state that reads observations laid out as `new`, from one trained on `old`.

    Columns are matched by term name, wherever each term sits: a term inserted in the middle
    or moved keeps its weights. Terms the policy never saw (e.g. the gait phase, a partner's
    state) get zero weights in the first actor and critic layers and a normaliser at mean 0,
    variance 1, so the widened policy acts exactly as the old one until training gives the new
    inputs weight. The optimizer's moments, shaped for the old inputs, are dropped.
    """
    new_cols, old_cols = column_map(old, new)
    agent = dict(ppo_state["agent"])
    for key, w in agent.items():
        if key.endswith("inp.0.weight"):
            wide = w.new_zeros(w.shape[0], new.size)
            wide[:, new_cols] = w[:, old_cols]
            agent[key] = wide
    norm = dict(ppo_state["normalizer"])
    mean, var = norm["mean"].new_zeros(new.size), norm["var"].new_ones(new.size)
    mean[new_cols], var[new_cols] = norm["mean"][old_cols], norm["var"][old_cols]
    norm["mean"], norm["var"] = mean, var
    state = {k: v for k, v in ppo_state.items() if k != "optimizer"}
    return {**state, "agent": agent, "normalizer": norm}
