"""A small pygame canvas in world coordinates, shared by every system's drawer.

Drawers (one module per system in this package) receive a `Canvas` and draw with world
units (metres); the canvas maps them to pixels with y pointing up. pygame is imported
lazily so that envs without rendering never touch SDL. Headless use: SDL_VIDEODRIVER=dummy
(set automatically for rgb_array mode when no display is available).
"""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np

__all__ = ["Canvas", "Colors"]


class Colors:
    background = (250, 250, 248)
    grid = (228, 228, 224)
    axis = (190, 190, 185)
    body = (40, 90, 160)
    body_edge = (20, 40, 80)
    wheel = (30, 30, 30)
    goal = (60, 170, 90)
    trail = (230, 120, 40)
    text = (20, 20, 20)
    accent = (200, 40, 40)
    ghost = (150, 200, 160)


def _pygame():
    if "SDL_VIDEODRIVER" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["SDL_VIDEODRIVER"] = "dummy"
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    # Only the font module: a full pygame.init() would also open audio devices.
    if not pygame.font.get_init():
        pygame.font.init()
    return pygame


class Canvas:
    """A pygame Surface with a world-to-pixel transform.

    extent: (xmin, xmax, ymin, ymax) of the world shown; size: (width, height) in pixels.
    The scale is uniform (the smaller of the two axis scales) and the view is centred.
    """

    def __init__(self, size: tuple[int, int] = (512, 512), extent: Sequence[float] = (-4.0, 4.0, -4.0, 4.0)) -> None:
        self.pg = _pygame()
        self.size = (int(size[0]), int(size[1]))
        self.surface = self.pg.Surface(self.size)
        self.set_extent(extent)
        self._font = None

    def set_extent(self, extent: Sequence[float]) -> None:
        xmin, xmax, ymin, ymax = (float(v) for v in extent)
        self.extent = (xmin, xmax, ymin, ymax)
        w, h = self.size
        self.scale = min(w / (xmax - xmin), h / (ymax - ymin))
        self.cx, self.cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)

    # transforms --------------------------------------------------------------------
    def px(self, p: Sequence[float]) -> tuple[int, int]:
        w, h = self.size
        x = w / 2 + (float(p[0]) - self.cx) * self.scale
        y = h / 2 - (float(p[1]) - self.cy) * self.scale
        # clamp far-away points so pygame's int conversion never overflows
        return (int(np.clip(x, -1e5, 1e5)), int(np.clip(y, -1e5, 1e5)))

    def length(self, d: float) -> int:
        return max(1, int(round(d * self.scale)))

    # primitives -----------------------------------------------------------------------
    def clear(self) -> None:
        self.surface.fill(Colors.background)

    def grid(self, step: float = 1.0) -> None:
        xmin, xmax, ymin, ymax = self.extent
        for gx in np.arange(np.ceil(xmin / step) * step, xmax + 1e-9, step):
            color = Colors.axis if abs(gx) < 1e-9 else Colors.grid
            self.pg.draw.line(self.surface, color, self.px((gx, ymin)), self.px((gx, ymax)), 1)
        for gy in np.arange(np.ceil(ymin / step) * step, ymax + 1e-9, step):
            color = Colors.axis if abs(gy) < 1e-9 else Colors.grid
            self.pg.draw.line(self.surface, color, self.px((xmin, gy)), self.px((xmax, gy)), 1)

    def polygon(self, points: np.ndarray, color, width: int = 0) -> None:
        pts = [self.px(p) for p in np.asarray(points)]
        if len(pts) >= 3:
            self.pg.draw.polygon(self.surface, color, pts, width)

    def line(self, p0, p1, color, width: int = 2) -> None:
        self.pg.draw.line(self.surface, color, self.px(p0), self.px(p1), width)

    def polyline(self, points: np.ndarray, color, width: int = 2) -> None:
        pts = [self.px(p) for p in np.asarray(points)]
        if len(pts) >= 2:
            self.pg.draw.lines(self.surface, color, False, pts, width)

    def circle(self, center, radius: float, color, width: int = 0) -> None:
        self.pg.draw.circle(self.surface, color, self.px(center), self.length(radius), width)

    def dot(self, center, color, radius_px: int = 3) -> None:
        self.pg.draw.circle(self.surface, color, self.px(center), radius_px)

    def text(self, s: str, pos_px: tuple[int, int], color=Colors.text, size: int = 16) -> None:
        if self._font is None:
            self._font = self.pg.font.SysFont(None, size + 4)
        self.surface.blit(self._font.render(s, True, color), pos_px)

    def scale_bar(self, length: float = 1.0) -> None:
        """A bar of `length` metres in the lower-left corner, labelled."""
        w, h = self.size
        x0, y0 = 14, h - 18
        x1 = x0 + self.length(length)
        self.pg.draw.line(self.surface, Colors.text, (x0, y0), (x1, y0), 3)
        self.pg.draw.line(self.surface, Colors.text, (x0, y0 - 5), (x0, y0 + 5), 2)
        self.pg.draw.line(self.surface, Colors.text, (x1, y0 - 5), (x1, y0 + 5), 2)
        self.text(f"{length:g} m", (x0, y0 - 20))

    def inset(self) -> tuple[np.ndarray, float]:
        """(centre, radius) in world coordinates of a small round inset in the upper-right
        corner (the drawers' view of an angle the top view cannot show)."""
        xmin, xmax, ymin, ymax = self.extent
        r = 0.09 * (xmax - xmin)
        return np.array([xmax - 1.6 * r, ymax - 1.9 * r]), r

    def to_array(self) -> np.ndarray:
        """The canvas as an (H, W, 3) uint8 array."""
        return np.ascontiguousarray(np.transpose(self.pg.surfarray.pixels3d(self.surface), (1, 0, 2))).copy()


def rotation(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def rect_points(center, heading: float, length: float, width: float) -> np.ndarray:
    """Corners of a rectangle of given length (along heading) and width, world coordinates."""
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return np.asarray(center) + local @ rotation(heading).T
