"""Batched simulators behind one interface."""

from biomimic.sim.base import SimState, Simulator
from biomimic.sim.mujoco_cpu import MujocoCPUSimulator

__all__ = ["MujocoCPUSimulator", "SimState", "Simulator"]
