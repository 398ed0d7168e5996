"""A tiny NumPy rasteriser for ``render_mode="rgb_array"``: fast, and needs no display."""

from __future__ import annotations

import numpy as np


class Canvas:
    """An RGB image with a world-to-pixel map for the box ``[x0, x1] x [y0, y1]``."""

    def __init__(self, xlim, ylim, width: int = 400, height: int = 400, background=(255, 255, 255)):
        self.xlim, self.ylim = (float(xlim[0]), float(xlim[1])), (float(ylim[0]), float(ylim[1]))
        self.w, self.h = int(width), int(height)
        self.img = np.empty((self.h, self.w, 3), dtype=np.uint8)
        self.img[:] = np.asarray(background, dtype=np.uint8)

    def to_px(self, xy) -> np.ndarray:
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        (x0, x1), (y0, y1) = self.xlim, self.ylim
        col = (xy[:, 0] - x0) / (x1 - x0) * (self.w - 1)
        row = (y1 - xy[:, 1]) / (y1 - y0) * (self.h - 1)
        return np.stack([row, col], axis=1)

    def disc(self, center, radius_px: float, color) -> None:
        r, c = self.to_px(center)[0]
        rr, cc = np.ogrid[: self.h, : self.w]
        self.img[(rr - r) ** 2 + (cc - c) ** 2 <= radius_px**2] = color

    def polyline(self, points, color, thickness_px: float = 1.5) -> None:
        pts = np.asarray(points, dtype=np.float64)
        for a, b in zip(pts[:-1], pts[1:]):
            n = int(np.ceil(np.max(np.abs(self.to_px(b) - self.to_px(a))))) + 2
            seg = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
            px = np.rint(self.to_px(seg)).astype(int)
            t = int(np.ceil(thickness_px / 2))
            for dr in range(-t, t + 1):
                for dc in range(-t, t + 1):
                    r = np.clip(px[:, 0] + dr, 0, self.h - 1)
                    c = np.clip(px[:, 1] + dc, 0, self.w - 1)
                    self.img[r, c] = color
