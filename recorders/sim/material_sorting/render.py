"""The material-sorting camera: sound sorting's scene (``..sound_sorting.render.SceneRenderer``: camera,
palette, light, table, bins, arm, sensor noise) with a sticky-note pad where the cap was.

``PadRenderer`` takes over an episode's ``SceneRenderer`` (its palette, light, background and noise bank:
nothing is drawn twice) and draws the pad, a box in one of the usual sticky-note colours, under the arm:
the pad is painted onto the table layer first, then the arm, its shadow and the sensor noise as sound
sorting draws them (the cap is sent out of sight). From the camera, behind and above the arm, the links
and the jaws lie in front of the pad, so painting it first is the painter's order.

The film is a clear wrap a fraction of a millimetre thick: at 96x128 it shows no sheen or edge, and
nothing here depends on the condition (the pad's colour comes from the scene stream), so both conditions
of a scene render pixel-identical frames.
"""
from __future__ import annotations

import cv2
import numpy as np

from ..sound_sorting.render import _SHIFT, SceneRenderer, box_pts
from ..sound_sorting.world import surface_z
from .world import PAD_HEIGHT, PAD_SIDE

#: Where the wrapped renderer is told the cap is: off the table and below it, so it draws no cap and no
#: cap shadow.
_NOWHERE = np.array([10.0, 10.0, -1.0])

#: Sticky-note colours (RGB): canary yellow, pink, green, blue, orange.
PAD_COLOURS = ((246, 226, 92), (244, 150, 180), (170, 220, 120), (130, 190, 235), (247, 176, 90))


class PadRenderer:
    """One episode's look with a pad: ``draw(q, pad)`` -> RGB uint8 (H, W, 3) for joints ``q`` (6,)
    and the pad's bottom centre ``pad`` (3,) m.

    ``scene_rng`` (the scene stream, after the wrapped renderer drew from it) picks the pad's colour
    and shade.
    """

    def __init__(self, base: SceneRenderer, scene_rng: np.random.Generator):
        self.base = base
        self.camera = base.camera
        self.table_background = base.background
        colour = np.asarray(PAD_COLOURS[int(scene_rng.integers(len(PAD_COLOURS)))], np.float64)
        colour = np.clip(colour * scene_rng.uniform(0.9, 1.05) + scene_rng.uniform(-6, 6, 3), 0, 255)
        self.top = tuple(int(v) for v in colour)
        self.side = tuple(int(v) for v in 0.78 * colour)           # the stacked sheets' edges, shaded
        self.edge = tuple(int(v) for v in 0.6 * colour)
        self._key: tuple | None = None

    def _with_pad(self, pad: np.ndarray) -> np.ndarray:
        """The table layer with the pad (and its shadow when lifted) painted on."""
        cam, img = self.camera, self.table_background.copy()
        x, y, z = (float(v) for v in pad)
        if z < -0.1:  # fell off the table: out of sight below its edge
            return img
        fx = cam.fixed
        ground = surface_z(x, y)
        if ground > -0.1 and z - ground > 1e-4:  # a lifted pad's shadow, offset by the light
            lx, ly = self.base.light
            h = z - ground
            uv, _ = cam.project(box_pts(x + lx * h, y + ly * h, PAD_SIDE * (1 + 0.6 * h), PAD_SIDE * (1 + 0.6 * h),
                                        ground + 1e-4))
            mask = np.zeros(img.shape[:2], np.uint8)
            cv2.fillConvexPoly(mask, fx(uv), 255, cv2.LINE_AA, _SHIFT)
            img = (img * (1.0 - 0.45 / 255.0 * mask[..., None])).astype(np.uint8)
        bottom = box_pts(x, y, PAD_SIDE, PAD_SIDE, z)
        top = box_pts(x, y, PAD_SIDE, PAD_SIDE, z + PAD_HEIGHT)
        uv_b, _ = cam.project(bottom)
        uv_t, _ = cam.project(top)
        cv2.fillConvexPoly(img, cv2.convexHull(fx(np.concatenate([uv_b, uv_t]))), self.side, cv2.LINE_AA, _SHIFT)
        cv2.fillConvexPoly(img, fx(uv_t), self.top, cv2.LINE_AA, _SHIFT)
        cv2.polylines(img, [fx(uv_t)], True, self.edge, 1, cv2.LINE_AA, _SHIFT)
        return img

    def draw(self, q: np.ndarray, pad: np.ndarray) -> np.ndarray:
        key = tuple(np.round(np.asarray(pad, np.float64), 7).tolist())
        if key != self._key:  # the table layer changes only when the pad moves
            self.base.background = self._with_pad(np.asarray(pad, np.float64))
            self._key = key
        return self.base.draw(q, _NOWHERE)
