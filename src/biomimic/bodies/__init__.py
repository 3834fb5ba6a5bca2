"""Embodiments and the scenes they are simulated in."""

from biomimic.bodies.registry import BODIES, BodyInfo, body_info
from biomimic.bodies.scene import Body, Floor, RoughTerrain, build_spec, compile_spec, ground_variant, load_body

__all__ = [
    "BODIES",
    "Body",
    "BodyInfo",
    "Floor",
    "RoughTerrain",
    "body_info",
    "build_spec",
    "compile_spec",
    "ground_variant",
    "load_body",
]
