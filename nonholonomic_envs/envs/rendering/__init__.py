"""pygame rendering: a world-coordinate `Canvas` and one drawer module per system."""

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors

__all__ = ["Canvas", "Colors"]
