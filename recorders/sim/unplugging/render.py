"""The unplugging camera picture: the sound-sorting camera and arm, the socket block and the plug.

``UnplugRenderer`` is the sound-sorting ``SceneRenderer`` (the same camera, palette, light, table,
arm drawing and sensor noise) with the bins replaced by the socket block, and the plug and its cable
drawn among the arm's parts in depth order. The look is drawn from the scene stream only; nothing in the
picture depends on the holding force, so both conditions of a scene render identical frames as long as
the arm and the plug are where they are.
"""
from __future__ import annotations

import cv2
import numpy as np

from ..sound_sorting.render import _SHIFT, Camera, SceneRenderer, box_pts
from .world import PLUG_SIZE, PLUG_Z, SOCKET_SIZE, plug_corners

__all__ = ["Camera", "UnplugRenderer", "HIDDEN_CAP"]

#: Where the sound-sorting renderer is told its cap is: below the table, so it draws none.
HIDDEN_CAP = np.array([10.0, 0.0, -1.0])


class UnplugRenderer(SceneRenderer):
    """One episode's look: ``SceneRenderer`` plus the socket at ``socket_xy`` (its centre, m).

    ``draw(q, grip, held)``: the arm at joints ``q`` (6,), the plug with its grip point at ``grip`` (3,),
    painted just behind the jaws while ``held``.
    """

    def __init__(self, camera: Camera, scene_rng: np.random.Generator, pixel_rng: np.random.Generator,
                 pixel_noise: float, socket_xy):
        self.socket_xy = (float(socket_xy[0]), float(socket_xy[1]))
        super().__init__(camera, scene_rng, pixel_rng, pixel_noise)

    def _draw_palette(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        pal = super()._draw_palette(rng)
        gain = rng.uniform(0.9, 1.1)
        for name, rgb in (("socket", (62, 64, 72)), ("socket_top", (92, 94, 104)), ("socket_face", (48, 50, 56)),
                          ("hole", (18, 18, 20)), ("plug", (225, 225, 215)), ("plug_top", (245, 245, 238)),
                          ("cable", (30, 30, 32))):
            pal[name] = np.clip(np.asarray(rgb, np.float64) * gain + rng.uniform(-6, 6, 3), 0, 255)
        return pal

    def _draw_background(self) -> np.ndarray:
        """Table and the socket block (a box, its socket in the front face): static, drawn once."""
        cam, pal, c, fx = self.camera, self.palette, self._c, self.camera.fixed
        img = self._draw_table()
        sx, sy = self.socket_xy
        dx, dy, dz = SOCKET_SIZE
        bottom = box_pts(sx + dx / 2, sy, dx, dy, 0.0)
        top = box_pts(sx + dx / 2, sy, dx, dy, dz)
        uv, _ = cam.project(np.concatenate([bottom, top]))
        P = fx(uv)
        cv2.fillConvexPoly(img, cv2.convexHull(P), c(pal["socket"]), cv2.LINE_AA, _SHIFT)
        cv2.fillConvexPoly(img, P[4:], c(pal["socket_top"]), cv2.LINE_AA, _SHIFT)
        # the front face (x = sx, facing the robot and the camera) and the socket's opening in it
        cv2.fillConvexPoly(img, P[[0, 3, 7, 4]], c(pal["socket_face"]), cv2.LINE_AA, _SHIFT)
        hw, hh = PLUG_SIZE[1] / 2 + 0.002, PLUG_SIZE[2] / 2 + 0.002
        hole = np.array([[sx, sy - hw, PLUG_Z - hh], [sx, sy + hw, PLUG_Z - hh],
                         [sx, sy + hw, PLUG_Z + hh], [sx, sy - hw, PLUG_Z + hh]])
        cv2.fillConvexPoly(img, fx(cam.project(hole)[0]), c(pal["hole"]), cv2.LINE_AA, _SHIFT)
        return img

    def draw(self, q: np.ndarray, grip: np.ndarray, held: bool = False) -> np.ndarray:  # type: ignore[override]
        cam, pal, c = self.camera, self.palette, self._c
        grip = np.asarray(grip, np.float64)
        corners = plug_corners(grip)
        front = corners[[0, 3, 4, 7]].mean(axis=0)          # the cable leaves the plug's front end
        cable_end = np.array([front[0] - 0.03, front[1], 0.0])
        uv, depth = cam.project(np.concatenate([corners, front[None], cable_end[None]]))
        P = cam.fixed(uv)
        body, face = cv2.convexHull(P[:8]), P[4:8]
        p0, p1 = (int(P[8, 0]), int(P[8, 1])), (int(P[9, 0]), int(P[9, 1]))
        width = cam.px(0.003, float(depth[8]))

        def extra(img: np.ndarray, fk: dict) -> list:
            def plug() -> None:
                cv2.line(img, p0, p1, c(pal["cable"]), width, cv2.LINE_AA, _SHIFT)
                cv2.fillConvexPoly(img, body, c(pal["plug"]), cv2.LINE_AA, _SHIFT)
                cv2.fillConvexPoly(img, face, c(pal["plug_top"]), cv2.LINE_AA, _SHIFT)
            tool_depth = float(cam.project(fk["tool"][None])[1][0])
            d = tool_depth + 5e-3 if held else float(depth[:8].mean())
            return [(d, plug)]

        return super().draw(q, HIDDEN_CAP, extra)
