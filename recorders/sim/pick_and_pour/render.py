"""The pick-and-pour camera: the sound-sorting scene (``SceneRenderer``: table, containers, arm, sensor
noise) with the cap drawn at any tilt.

Every cap is drawn at the nominal size (``CAP_RADIUS``, ``CAP_HEIGHT``): the real spread of diameters
is under a pixel here. The screw (a few mm) is never drawn: it is below a pixel, and inside the cap.
The drawing depends only on the scene stream, the joints and the cap's pose, never on the condition.
"""
from __future__ import annotations

import cv2
import numpy as np

from ..sound_sorting.render import _SHIFT, SceneRenderer
from ..sound_sorting.world import CAP_HEIGHT, CAP_RADIUS, surface_z

_ANGLES = np.linspace(0, 2 * np.pi, 14, endpoint=False)
#: A cap position the sound-sorting drawing leaves out (off the table, below it: no shadow, not drawn).
OFFSTAGE = np.array([5.0, 5.0, -1.0])


def _rim(centre: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(14, 3) points of a circle of radius ``CAP_RADIUS`` around ``centre``, normal to ``axis``."""
    ref = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, ref)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    return centre + CAP_RADIUS * (np.cos(_ANGLES)[:, None] * u + np.sin(_ANGLES)[:, None] * v)


class PourRenderer(SceneRenderer):
    """``draw_pour(q, centre, axis)``: the arm at joints ``q`` and the cap with its centre at ``centre`` (3,) m
    and its mouth along the unit vector ``axis`` (3,)."""

    def draw_pour(self, q: np.ndarray, centre: np.ndarray, axis: np.ndarray) -> np.ndarray:
        cam, pal, c = self.camera, self.palette, self._c
        img = self.background.copy()
        if centre[2] > -0.1:  # a cap that fell off the table is out of sight
            ground = surface_z(centre[0], centre[1])
            if ground > -0.1:  # its shadow, offset with height like the sound-sorting ones
                hgt = max(centre[2] - CAP_HEIGHT / 2 - ground, 0.0)
                spot = np.array([centre[0] + self.light[0] * hgt, centre[1] + self.light[1] * hgt, ground + 1e-4])
                uv, _ = cam.project(_rim(spot, np.array([0.0, 0.0, 1.0])))
                mask = np.zeros(img.shape[:2], np.uint8)
                cv2.fillConvexPoly(mask, cam.fixed(uv), 255, cv2.LINE_AA, _SHIFT)
                img[:] = (img * (1.0 - 0.45 / 255.0 * mask[..., None])).astype(np.uint8)
            bottom = _rim(centre - axis * CAP_HEIGHT / 2, axis)
            mouth = _rim(centre + axis * CAP_HEIGHT / 2, axis)
            uv, _ = cam.project(np.concatenate([bottom, mouth]))
            pts = cam.fixed(uv)
            cv2.fillConvexPoly(img, cv2.convexHull(pts), c(pal["cap"]), cv2.LINE_AA, _SHIFT)
            cv2.fillConvexPoly(img, pts[len(bottom):], c(pal["cap_top"]), cv2.LINE_AA, _SHIFT)
        # The arm (and the sensor noise) over it: the sound-sorting drawing with its own cap left out.
        saved = self.background
        self.background = img
        try:
            return self.draw(q, OFFSTAGE)
        finally:
            self.background = saved
