"""Embodiments and the scenes they are simulated in."""

from biomimic.bodies.registry import BODIES, BodyInfo, body_info
from biomimic.bodies.scene import Body, Floor, RoughTerrain, build_spec, compile_spec, load_body, terrain_heights

__all__ = [
    "BODIES",
    "Body",
    "BodyInfo",
    "Floor",
    "RoughTerrain",
    "body_info",
    "build_spec",
    "compile_spec",
    "terrain_heights",
    "load_body",
]
