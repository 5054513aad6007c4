"""The sound-sorting camera: a fixed pinhole camera and the cv2 drawing of the scene.

``SceneRenderer`` holds one episode's look (palette, light direction, the static table and bins,
a bank of sensor noise) and draws a frame for joints ``q`` and a cap position. The look is drawn
from the scene's random stream only, never from one the screw touches, so both conditions of a
scene render pixel-identical frames.
"""
from __future__ import annotations

import math
from typing import Callable

import cv2
import numpy as np

from .world import (
    BASE_HEIGHT,
    BASE_RADIUS,
    BIN_CENTRES,
    BIN_SIZE,
    BIN_WALL,
    CAP_HEIGHT,
    CAP_RADIUS,
    TABLE_X,
    TABLE_Y,
    forward_kinematics,
    surface_z,
)

LINK_WIDTH = 0.024    # drawn thickness of the links (m)
_SHIFT = 4            # cv2 sub-pixel bits: points are drawn at 1/16 px so slow motions still show
_ONE = 1 << _SHIFT


class Camera:
    """A fixed pinhole camera behind, right of and above the robot, looking at the workspace.

    From there the robot's left is the image's left and the arm is seen from the
    side, so its reach and height show (a camera straight behind it would see
    every link foreshortened on one line).
    """

    def __init__(self, image_size: tuple[int, int], eye=(-0.22, -0.22, 0.42), target=(0.14, 0.0, 0.0),
                 hfov_deg: float = 66.0):
        self.h, self.w = int(image_size[0]), int(image_size[1])
        self.eye = np.asarray(eye, dtype=np.float64)
        f = np.asarray(target, dtype=np.float64) - self.eye
        f /= np.linalg.norm(f)
        right = np.cross(f, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(f, right)
        self.rot = np.stack([right, down, f])          # world -> camera (x right, y down, z forward)
        self.fx = 0.5 * self.w / math.tan(math.radians(hfov_deg) / 2)
        self.cx, self.cy = 0.5 * self.w, 0.5 * self.h

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) -> (pixel coordinates (N, 2) float, depth (N,) m)."""
        c = (np.asarray(pts, dtype=np.float64) - self.eye) @ self.rot.T
        z = np.maximum(c[:, 2], 1e-3)
        uv = np.empty((len(c), 2))
        uv[:, 0] = self.cx + self.fx * c[:, 0] / z
        uv[:, 1] = self.cy + self.fx * c[:, 1] / z
        return uv, z

    @staticmethod
    def fixed(uv: np.ndarray) -> np.ndarray:
        """Float pixels -> int32 fixed-point points for cv2 drawing with ``shift=_SHIFT``."""
        return np.round(uv * _ONE).astype(np.int32)

    def px(self, metres: float, depth: float) -> int:
        """Thickness in pixels of something ``metres`` wide at ``depth``."""
        return max(1, int(round(self.fx * metres / depth)))


_UNIT_RING = np.stack([np.cos(np.linspace(0, 2 * np.pi, 14, endpoint=False)),
                       np.sin(np.linspace(0, 2 * np.pi, 14, endpoint=False))], axis=1)


def ring_at(x: float, y: float, z: float, r: float) -> np.ndarray:
    """(14, 3) points of a horizontal circle of radius ``r`` centred at (x, y, z)."""
    out = np.empty((len(_UNIT_RING), 3))
    out[:, :2] = _UNIT_RING * r + (x, y)
    out[:, 2] = z
    return out


_BASE_RINGS = np.concatenate([ring_at(0, 0, 0, BASE_RADIUS), ring_at(0, 0, BASE_HEIGHT, BASE_RADIUS)])


def box_pts(cx: float, cy: float, sx: float, sy: float, z: float) -> np.ndarray:
    hx, hy = sx / 2, sy / 2
    return np.array([[cx - hx, cy - hy, z], [cx + hx, cy - hy, z], [cx + hx, cy + hy, z], [cx - hx, cy + hy, z]])


class SceneRenderer:
    """One episode's look and the drawing of its frames.

    Built at ``reset()``: draws the palette and the light direction from ``scene_rng`` (in that order),
    paints the static background and, when ``pixel_noise`` > 0, a bank of sensor noise from
    ``pixel_rng``, which ``draw`` also uses to place the noise on every frame.
    """

    def __init__(self, camera: "Camera", scene_rng: np.random.Generator, pixel_rng: np.random.Generator,
                 pixel_noise: float):
        self.camera = camera
        self.pixel_noise = float(pixel_noise)
        self._pixel_rng = pixel_rng
        self.palette = self._draw_palette(scene_rng)
        self.light = scene_rng.uniform(-0.35, 0.35, 2)      # shadow offset per metre of height
        self.background = self._draw_background()
        self.noise_bank = self._draw_noise_bank() if self.pixel_noise > 0 else None

    def _draw_palette(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Episode colours (RGB floats) with lighting gain and tint jitter baked in."""
        gain = rng.uniform(0.85, 1.15)
        tint = rng.uniform(-8, 8, 3)
        base = {
            "room": (60, 62, 70), "table": (196, 176, 146), "table_edge": (150, 130, 104),
            "bin_floor": (70, 95, 140), "bin_wall": (95, 125, 175), "bin_rim": (130, 160, 205),
            "robot": (235, 235, 230), "robot_dark": (130, 130, 128), "servo": (40, 40, 44),
            "cap": (205, 55, 45), "cap_top": (235, 95, 80), "shadow": (0, 0, 0),
        }
        pal = {}
        for k, v in base.items():
            own = rng.uniform(-6, 6, 3) if k in ("table", "cap", "bin_wall") else 0.0
            pal[k] = np.clip((np.asarray(v, dtype=np.float64) + own) * gain + tint, 0, 255)
        return pal

    @staticmethod
    def _c(col: np.ndarray) -> tuple[int, int, int]:
        return (int(col[0]), int(col[1]), int(col[2]))

    def _draw_table(self) -> np.ndarray:
        """The room and the table (its front edge and top): a new uint8 (H, W, 3) image."""
        cam, pal, c = self.camera, self.palette, self._c
        img = np.empty((cam.h, cam.w, 3), np.uint8)
        img[:] = c(pal["room"])
        fx = cam.fixed
        table = np.array([[TABLE_X[0], TABLE_Y[0], 0], [TABLE_X[1], TABLE_Y[0], 0],
                          [TABLE_X[1], TABLE_Y[1], 0], [TABLE_X[0], TABLE_Y[1], 0]], dtype=np.float64)
        edge = table.copy()
        edge[:, 2] = -0.03
        uv_t, _ = cam.project(table)
        uv_e, _ = cam.project(edge)
        # Front edge of the table (its thickness) then the top.
        cv2.fillPoly(img, [fx(np.concatenate([uv_t[[1, 2]], uv_e[[2, 1]]]))], c(pal["table_edge"]), cv2.LINE_AA, _SHIFT)
        cv2.fillPoly(img, [fx(uv_t)], c(pal["table"]), cv2.LINE_AA, _SHIFT)
        return img

    def _draw_background(self) -> np.ndarray:
        """Table and bins: static for the episode, drawn once."""
        cam, pal, c = self.camera, self.palette, self._c
        img = self._draw_table()
        fx = cam.fixed
        for bx, by in BIN_CENTRES.values():
            floor = box_pts(bx, by, BIN_SIZE[0], BIN_SIZE[1], 0.0)
            rim = box_pts(bx, by, BIN_SIZE[0], BIN_SIZE[1], BIN_WALL)
            uv_f, _ = cam.project(floor)
            uv_r, _ = cam.project(rim)
            cv2.fillPoly(img, [fx(uv_f)], c(pal["bin_floor"]), cv2.LINE_AA, _SHIFT)
            # Walls, farthest first (painter's order): each a quad floor edge -> rim edge.
            walls = [(i, (i + 1) % 4) for i in range(4)]
            _, depth = cam.project(0.5 * (floor + np.roll(floor, -1, axis=0)))
            for w in np.argsort(-depth):
                i, j = walls[w]
                quad = np.stack([uv_f[i], uv_f[j], uv_r[j], uv_r[i]])
                cv2.fillPoly(img, [fx(quad)], c(pal["bin_wall"]), cv2.LINE_AA, _SHIFT)
            cv2.polylines(img, [fx(uv_r)], True, c(pal["bin_rim"]), 1, cv2.LINE_AA, _SHIFT)
        return img

    def _draw_noise_bank(self, frames: int = 4) -> tuple[np.ndarray, np.ndarray]:
        """Gaussian pixel noise, split into saturating positive/negative uint8 parts,
        twice the image size in each direction so random crops stay fresh."""
        h, w = self.camera.h, self.camera.w
        n = np.round(self._pixel_rng.standard_normal((frames, 2 * h, 2 * w, 3), dtype=np.float32) * self.pixel_noise)
        n = np.clip(n, -255, 255)
        return np.maximum(n, 0).astype(np.uint8), np.maximum(-n, 0).astype(np.uint8)

    def draw(self, q: np.ndarray, cap: np.ndarray, extra: Callable | None = None) -> np.ndarray:
        """Draw the arm at joints ``q`` and the cap at ``cap`` (bottom centre) over the background.

        ``extra``: another task's objects, ``extra(img, fk)`` -> list of (depth in m, draw function),
        painted in depth order with the arm (``fk``: ``forward_kinematics(q)``). A cap below the table
        (z < -0.1) is not drawn.

        All 3-D points go through one projection call (numpy call overhead, not
        pixels, is what costs at 96x128); items are then painted farthest first.
        """
        cam, pal, c = self.camera, self.palette, self._c
        img = self.background.copy()
        fk = forward_kinematics(q)
        tool = fk["tool"]
        lx, ly = self.light
        ring = _UNIT_RING
        nr = len(ring)

        # Shadows fall on whatever lies below the cap and the gripper (a height cue).
        shadows = []
        for x, y, z, r in ((cap[0], cap[1], cap[2], CAP_RADIUS), (tool[0], tool[1], tool[2], 0.012)):
            ground = surface_z(x, y)
            if ground > -0.1:
                hgt = max(z - ground, 0.0)
                shadows.append(ring_at(x + lx * hgt, y + ly * hgt, ground + 1e-4, r * (1 + 0.6 * hgt)))
        names = ("base_top", "shoulder", "elbow", "wrist", "palm", "jaw_base_a", "jaw_base_b", "jaw_tip_a", "jaw_tip_b")
        pts = np.concatenate([np.stack([fk[k] for k in names]), tool[None],
                              _BASE_RINGS,
                              ring_at(cap[0], cap[1], cap[2], CAP_RADIUS),
                              ring_at(cap[0], cap[1], cap[2] + CAP_HEIGHT, CAP_RADIUS), *shadows])
        uv, depth = cam.project(pts)
        P = cam.fixed(uv)
        idx = {k: i for i, k in enumerate(names)}
        idx["tool"] = len(names)
        o_base = len(names) + 1
        o_cap = o_base + 2 * nr
        o_sh = o_cap + 2 * nr

        for s_i in range(len(shadows)):
            sp = P[o_sh + s_i * nr: o_sh + (s_i + 1) * nr]
            u = uv[o_sh + s_i * nr: o_sh + (s_i + 1) * nr]
            x0, y0 = np.maximum(u.min(axis=0).astype(int) - 1, 0)
            x1, y1 = np.minimum(u.max(axis=0).astype(int) + 2, [cam.w, cam.h])
            if x1 <= x0 or y1 <= y0:
                continue
            # Darken under the polygon: draw it on a small mask, scale those pixels.
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.fillConvexPoly(mask, sp - np.array([x0, y0], np.int32) * _ONE, 255, cv2.LINE_AA, _SHIFT)
            sub = img[y0:y1, x0:x1]
            img[y0:y1, x0:x1] = (sub * (1.0 - 0.45 / 255.0 * mask[..., None])).astype(np.uint8)

        items: list[tuple[float, Callable[[], None]]] = []

        def seg(a: str, b: str, width: float, col) -> None:
            i, j = idx[a], idx[b]
            d = 0.5 * float(depth[i] + depth[j])
            t = cam.px(width, d)
            p0, p1 = (int(P[i, 0]), int(P[i, 1])), (int(P[j, 0]), int(P[j, 1]))
            items.append((d, lambda: cv2.line(img, p0, p1, col, t, cv2.LINE_AA, _SHIFT)))

        base_hull = cv2.convexHull(P[o_base:o_cap])
        items.append((float(depth[o_base:o_cap].mean()) + 0.05,   # the base stands on the floor: behind all
                      lambda: cv2.fillConvexPoly(img, base_hull, c(pal["robot_dark"]), cv2.LINE_AA, _SHIFT)))
        seg("base_top", "shoulder", 0.03, c(pal["robot_dark"]))
        seg("shoulder", "elbow", LINK_WIDTH, c(pal["robot"]))
        seg("elbow", "wrist", LINK_WIDTH * 0.9, c(pal["robot"]))
        seg("wrist", "palm", LINK_WIDTH * 0.8, c(pal["servo"]))
        seg("jaw_base_a", "jaw_base_b", 0.010, c(pal["robot_dark"]))
        seg("jaw_base_a", "jaw_tip_a", 0.007, c(pal["robot"]))
        seg("jaw_base_b", "jaw_tip_b", 0.007, c(pal["robot"]))
        for joint in ("shoulder", "elbow", "wrist"):   # servo bodies at the joints
            i = idx[joint]
            r = cam.px(0.013, float(depth[i])) * _ONE
            p = (int(P[i, 0]), int(P[i, 1]))
            items.append((float(depth[i]) - 1e-3,
                          lambda p=p, r=r: cv2.circle(img, p, r, c(pal["servo"]), -1, cv2.LINE_AA, _SHIFT)))

        # The cap: a cylinder (hull of both rims) with a lighter top face.
        body, face = cv2.convexHull(P[o_cap:o_sh]), P[o_cap + nr:o_sh]

        def draw_cap() -> None:
            cv2.fillConvexPoly(img, body, c(pal["cap"]), cv2.LINE_AA, _SHIFT)
            cv2.fillConvexPoly(img, face, c(pal["cap_top"]), cv2.LINE_AA, _SHIFT)
        # A held cap sits between the jaws: paint it just before them so they wrap it.
        held = np.linalg.norm(cap + np.array([0.0, 0.0, CAP_HEIGHT / 2]) - tool) < 0.02
        cap_depth = float(depth[idx["tool"]]) + 5e-3 if held else float(depth[o_cap:o_sh].mean())
        if cap[2] > -0.1:  # a cap that fell off the table is out of sight below its edge
            items.append((cap_depth, draw_cap))

        if extra is not None:
            items += extra(img, fk)
        for _, draw in sorted(items, key=lambda it: -it[0]):
            draw()
        if self.noise_bank is not None:
            # Sensor noise: a random frame of a pre-drawn bank, shifted by a random
            # offset; saturating cv2 add/subtract (cheap next to fresh gaussian draws).
            pos, neg = self.noise_bank
            i, dy, dx = (int(v) for v in self._pixel_rng.integers(0, [len(pos), cam.h, cam.w]))
            sl = np.s_[i, dy:dy + cam.h, dx:dx + cam.w]
            img = cv2.subtract(cv2.add(img, pos[sl]), neg[sl])
        return img
