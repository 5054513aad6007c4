"""Simulated sound-sorting task (the paper's task ii): sort a cap by whether it rattles.

A kinematic 6-joint arm shaped like the LeRobot SO-101 stands on a table with a
fixed camera behind, right of and above it. A cap lies on the table in front of the
robot; it hides a screw or it does not. The robot picks the cap, shakes it and
puts it in the LEFT bin if it rattled (screw inside) and in the RIGHT bin if it
did not. The screw is never visible and the shake looks the same either way:
**the rendering does not depend on the condition at all**, so only the pin
microphone clipped in the gripper tells the two conditions apart.

Contents, top to bottom:

* geometry and kinematics: ``forward_kinematics``, ``inverse_kinematics``
* the camera (pinhole projection + cv2 drawing)
* the audio model: pin-mic noise floor, servo noise, contact sounds and the
  screw, a point bouncing inside the cap whose wall impacts become metallic clicks
* ``SoundSortingSim``: reset / step / observation / outcome / success
* ``ScriptedExpert`` and ``scripted_demo``: the demonstrator
* ``write_demonstrations``: expert episodes into a MicCheck dataset
* ``evaluate_policy``, ``make_expert_policy``: closed-loop evaluation
* ``save_video``, ``frame_strip``: looking at rollouts

Frames and units
----------------
World frame: metres, origin at the robot base on the table top, +x forward
(away from the robot), +y to the robot's LEFT, +z up. The camera looks forward
over the robot's right shoulder, so the robot's left is also the image's left and
the "left" bin is on the left of the picture (the right bin is the nearer one).

Joints (degrees, gripper in percent), in ``JOINT_NAMES`` order:

* ``shoulder_pan``: azimuth of the arm plane, 0 = +x, positive turns left (+y).
* ``shoulder_lift``: upper-arm angle from vertical, positive leans forward.
* ``elbow_flex``: forearm angle relative to the upper arm, positive bends forward/down.
* ``wrist_flex``: gripper angle relative to the forearm, positive bends forward/down.
  The gripper points straight down when lift + elbow + wrist = 180.
* ``wrist_roll``: rotation of the gripper about its own axis (turns the jaws).
* ``gripper``: jaw opening, 0 = closed, 100 = fully open (70 mm between the jaws).

Randomness: ``SoundSortingSim(seed, ...)`` splits ``seed`` into independent
streams (scene, pixel noise, microphone noise, screw). Nothing the camera sees
draws from a stream the screw touches, so two sims with the same seed and the
same actions render identical images whatever ``has_screw`` is, and their audio
differs only by the rattle.

Only numpy and OpenCV are used here.
"""
from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import cv2
import numpy as np

__all__ = [
    "JOINT_NAMES", "JOINT_LIMITS", "HOME_POSE", "LABELS_BASE",
    "forward_kinematics", "inverse_kinematics",
    "SoundSortingSim", "ScriptedExpert", "scripted_demo",
    "write_demonstrations", "evaluate_policy", "make_expert_policy",
    "save_video", "frame_strip",
]

# =============================================================================
# Geometry (metres), close to the SO-101's proportions
# =============================================================================

JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")

#: (lower, upper) per joint, deg (gripper: %). Targets outside are clipped, like servo limits.
JOINT_LIMITS = np.array([[-110, 110], [-100, 100], [-10, 170], [-60, 160], [-160, 160], [0, 100]], dtype=np.float64)

#: Servo speed limits per joint (deg/s, gripper %/s): an STS3215 runs about 300 deg/s unloaded.
MAX_SPEED = np.array([240.0, 240.0, 300.0, 330.0, 330.0, 400.0])

#: Rest pose: upper arm nearly upright, forearm forward, gripper pointing down, jaws half open.
HOME_POSE = np.array([0.0, -10.0, 100.0, 90.0, 0.0, 40.0])

SHOULDER_HEIGHT = 0.11   # shoulder-lift axis above the table
BASE_RADIUS = 0.045
BASE_HEIGHT = 0.05
UPPER_ARM = 0.116        # shoulder-lift axis -> elbow axis
FOREARM = 0.135          # elbow axis -> wrist-flex axis
PALM = 0.055             # wrist-flex axis -> where the jaws start
TOOL = 0.100             # wrist-flex axis -> tool point (between the jaw tips)
JAW_MAX_SPACING = 0.070  # distance between the jaws at gripper = 100 %
LINK_WIDTH = 0.024       # drawn thickness of the links

CAP_RADIUS = 0.017
CAP_HEIGHT = 0.022
#: Gripper opening (%) at which the jaws touch the cap: they cannot close further while holding it.
CAP_GRIP_OPENING = 100.0 * 2 * CAP_RADIUS / JAW_MAX_SPACING
RELEASE_MARGIN = 3.0     # % beyond CAP_GRIP_OPENING at which the jaws let go
GRASP_RADIUS = 0.014     # the tool point must be this close to the cap's centre to grasp it

TABLE_X = (-0.10, 0.40)
TABLE_Y = (-0.32, 0.32)
FLOOR_Z = -0.75          # below the table top: where a cap pushed off the table ends
BIN_CENTRES = {"left": (0.12, 0.165), "right": (0.12, -0.165)}
BIN_SIZE = (0.095, 0.085)  # outer (x, y) extent
BIN_WALL = 0.035           # wall height
BIN_FLOOR = 0.004          # the bin floor's thickness: a cap in a bin rests this high

CAP_START_X = (0.165, 0.210)  # where reset() places the cap (its centre)
CAP_START_Y = (-0.030, 0.030)

GRAVITY = 9.81

# The expert's shake (wrist flex, with the elbow at 0.45 of the amplitude).
SHAKE_HZ = 3.0
SHAKE_CYCLES = 4
SHAKE_AMPLITUDE_DEG = 12.0
SHAKE_RISE_M_S = 0.02  # the cap rises at this rate while shaken

#: Labels every episode of this task carries (plus "condition").
LABELS_BASE = {"task": "sound_sorting", "object": "cap", "interaction": "shake"}


def forward_kinematics(q: Sequence[float]) -> dict[str, np.ndarray]:
    """Joint positions ``q`` (6,) in deg/% -> named world points (3,) in metres.

    Returns ``base_top``, ``shoulder``, ``elbow``, ``wrist``, ``palm``, ``tool``
    (the point between the jaw tips, where a grasped cap sits), ``jaw_base_a/b``,
    ``jaw_tip_a/b`` and the unit vectors ``tool_dir`` (palm -> tool) and ``spread``
    (jaw a -> jaw b direction, turned by wrist_roll).

    The pitch joints (lift, elbow, wrist) bend in the vertical plane at azimuth
    shoulder_pan; every angle is measured from vertical, so a link at absolute
    angle a points along (r, z) = (sin a, cos a).
    """
    pan, lift, elbow, wflex, roll = (math.radians(float(v)) for v in q[:5])
    grip = float(q[5])
    c, s = math.cos(pan), math.sin(pan)
    a1, a2 = lift, lift + elbow
    a3 = a2 + wflex
    er, ez = UPPER_ARM * math.sin(a1), SHOULDER_HEIGHT + UPPER_ARM * math.cos(a1)
    wr, wz = er + FOREARM * math.sin(a2), ez + FOREARM * math.cos(a2)
    tr, tz = math.sin(a3), math.cos(a3)

    def world(r: float, z: float) -> np.ndarray:
        return np.array([r * c, r * s, z])

    tool_dir = np.array([tr * c, tr * s, tz])
    lateral = np.array([-s, c, 0.0])                        # horizontal, normal to the arm plane
    in_plane = np.array([tz * c, tz * s, -tr])              # in the arm plane, normal to the tool
    spread = math.cos(roll) * lateral + math.sin(roll) * in_plane
    half = 0.5 * JAW_MAX_SPACING * min(max(grip, 0.0), 100.0) / 100.0
    palm = world(wr + PALM * tr, wz + PALM * tz)
    tool = world(wr + TOOL * tr, wz + TOOL * tz)
    return {
        "base_top": np.array([0.0, 0.0, BASE_HEIGHT]),
        "shoulder": np.array([0.0, 0.0, SHOULDER_HEIGHT]),
        "elbow": world(er, ez),
        "wrist": world(wr, wz),
        "palm": palm,
        "tool": tool,
        "jaw_base_a": palm - half * spread,
        "jaw_base_b": palm + half * spread,
        "jaw_tip_a": tool - half * spread,
        "jaw_tip_b": tool + half * spread,
        "tool_dir": tool_dir,
        "spread": spread,
    }


def inverse_kinematics(tool_xyz: Sequence[float], *, pitch_deg: float = 180.0, roll_deg: float = 0.0,
                       gripper: float = 50.0) -> np.ndarray:
    """Joint positions (6,) deg/% that put the tool point at ``tool_xyz`` (m).

    ``pitch_deg`` is the gripper's absolute angle from vertical (180 = pointing
    straight down). Elbow-up solution. Raises ``ValueError`` when out of reach.
    """
    x, y, z = (float(v) for v in tool_xyz)
    pan = math.atan2(y, x)
    r = math.hypot(x, y)
    p = math.radians(pitch_deg)
    # The wrist-flex axis lies TOOL behind the tool point along the gripper axis.
    wr, wz = r - TOOL * math.sin(p), z - TOOL * math.cos(p)
    dr, dz = wr, wz - SHOULDER_HEIGHT
    d2 = dr * dr + dz * dz
    cos_e = (d2 - UPPER_ARM ** 2 - FOREARM ** 2) / (2 * UPPER_ARM * FOREARM)
    if not -1.0 <= cos_e <= 1.0:
        raise ValueError(f"tool point {tool_xyz} is out of reach")
    elbow = math.acos(cos_e)  # > 0: bends forward, the elbow stays above the shoulder-wrist line
    beta = math.atan2(dr, dz)  # direction shoulder -> wrist, from vertical
    lift = beta - math.atan2(FOREARM * math.sin(elbow), UPPER_ARM + FOREARM * math.cos(elbow))
    wflex = p - lift - elbow
    q = np.degrees([pan, lift, elbow, wflex, 0.0, 0.0])
    q[4], q[5] = roll_deg, gripper
    return q


def _bin_at(x: float, y: float) -> str | None:
    """Which bin's footprint contains (x, y), if any. A cap over a wall falls in (kept simple)."""
    for name, (bx, by) in BIN_CENTRES.items():
        if abs(x - bx) <= BIN_SIZE[0] / 2 and abs(y - by) <= BIN_SIZE[1] / 2:
            return name
    return None


def _surface_z(x: float, y: float) -> float:
    """Height (m) of whatever a falling cap at (x, y) lands on: bin floor, table top or room floor."""
    if _bin_at(x, y) is not None:
        return BIN_FLOOR
    if TABLE_X[0] <= x <= TABLE_X[1] and TABLE_Y[0] <= y <= TABLE_Y[1]:
        return 0.0
    return FLOOR_Z


# =============================================================================
# Camera: pinhole projection and cv2 drawing
# =============================================================================

_SHIFT = 4            # cv2 sub-pixel bits: points are drawn at 1/16 px so slow motions still show
_ONE = 1 << _SHIFT


class _Camera:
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


def _ring_at(x: float, y: float, z: float, r: float) -> np.ndarray:
    """(14, 3) points of a horizontal circle of radius ``r`` centred at (x, y, z)."""
    out = np.empty((len(_UNIT_RING), 3))
    out[:, :2] = _UNIT_RING * r + (x, y)
    out[:, 2] = z
    return out


_BASE_RINGS = np.concatenate([_ring_at(0, 0, 0, BASE_RADIUS), _ring_at(0, 0, BASE_HEIGHT, BASE_RADIUS)])


def _box_pts(cx: float, cy: float, sx: float, sy: float, z: float) -> np.ndarray:
    hx, hy = sx / 2, sy / 2
    return np.array([[cx - hx, cy - hy, z], [cx + hx, cy - hy, z], [cx + hx, cy + hy, z], [cx - hx, cy + hy, z]])


# =============================================================================
# Audio: pin microphone in the gripper
# =============================================================================
#
# Everything is synthesised in float full-scale units (1.0 = int16 full scale)
# and converted once per control step. Transients (clicks, thuds) are written
# into a "pending" buffer that reaches into the future, so a click that starts
# near the end of a step rings on into the next blocks without any seam.

_PENDING = 1 << 14      # samples of future audio kept (0.34 s at 48 kHz)
_CLICK_LEN = 2048       # samples synthesised per transient (43 ms at 48 kHz)
_AIR_COUPLING = 0.06    # a contact mic hears airborne sound weakly: the cap off the gripper is quiet
_RATTLE_SPEED_MIN = 0.015  # m/s: slower wall contacts make no audible click (and stop bouncing)

# Servo-to-mic coupling per joint: the wrist and gripper servos sit next to the mic.
_MOTOR_COUPLING = np.array([0.15, 0.25, 0.45, 1.0, 0.9, 1.0])
_MOTOR_TONE_HZ_PER_DEG_S = np.array([1.1, 1.3, 1.6, 2.0, 2.3, 1.8])  # gear-mesh tone vs joint speed


class _PinMic:
    """Noise floor + servo noise + transients, one control step at a time."""

    def __init__(self, rng: np.random.Generator, sample_rate: int):
        self.rng = rng
        self.sr = int(sample_rate)
        self.pending = np.zeros(_PENDING)
        self.phase = np.zeros(6)                 # gear-tone phase per joint (continuous across blocks)
        self.hum_phase = 0.0
        self.prev_speed = np.zeros(6)            # joint speeds (deg/s) at the end of the last block
        self.prev_hold = 0.0
        self._env: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.t_click = np.arange(_CLICK_LEN) / self.sr
        # Per-episode microphone character (gain, noise level), the same in both conditions.
        self.gain = rng.uniform(0.8, 1.2)
        self.floor = rng.uniform(0.0015, 0.0025)

    def _envelopes(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """rfft magnitude shapes for n samples: (noise floor: gently pink, motor: low-passed)."""
        if n not in self._env:
            f = np.fft.rfftfreq(n, 1.0 / self.sr)
            floor = 1.0 / np.sqrt(1.0 + f / 400.0)
            motor = 1.0 / (1.0 + (f / 1800.0) ** 2)
            # Normalise to unit RMS for unit-variance white input.
            self._env[n] = (floor / np.sqrt(np.mean(floor ** 2)), motor / np.sqrt(np.mean(motor ** 2)))
        return self._env[n]

    def add(self, offset: int, signal: np.ndarray) -> None:
        """Add a transient starting ``offset`` samples after the start of the next block."""
        if offset >= _PENDING:
            return
        m = min(len(signal), _PENDING - offset)
        self.pending[offset:offset + m] += signal[:m]

    def modal(self, rng: np.random.Generator, freqs, decays_s, amps, amplitude: float,
              noise_s: float = 3e-4) -> np.ndarray:
        """A struck object: decaying sinusoids (modes) plus a short broadband tick, peak ~``amplitude``."""
        t = self.t_click
        f = np.asarray(freqs, dtype=np.float64)[:, None]
        d = np.asarray(decays_s, dtype=np.float64)[:, None]
        a = np.asarray(amps, dtype=np.float64)[:, None]
        ph = rng.uniform(0, 2 * np.pi, (len(f), 1))
        y = np.sum(a * np.exp(-t / d) * np.sin(2 * np.pi * f * t + ph), axis=0)
        y += 0.6 * rng.standard_normal(len(t)) * np.exp(-t / noise_s)
        y *= amplitude / (np.sum(a) + 0.6)
        y[-64:] *= np.linspace(1.0, 0.0, 64)  # no step at the end of the synthesised window
        return y

    def block(self, n: int, speed: np.ndarray, holding: bool) -> np.ndarray:
        """Next ``n`` samples (float), given joint speeds (6,) deg/s at the end of this step."""
        rng = self.rng
        env_floor, env_motor = self._envelopes(n)
        # Pin-mic noise floor: white noise shaped to a gentle pink slope.
        out = np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * env_floor, n) * self.floor
        # Servo noise: per joint a gear-mesh tone whose pitch follows its speed, plus
        # low-passed broadband noise; levels ramp linearly over the block (no zipper noise).
        ramp = np.arange(1, n + 1) / n
        s0, s1 = self.prev_speed / MAX_SPEED, speed / MAX_SPEED
        loud = (s0 + s1) > 1e-4
        if np.any(loud):
            broadband = np.zeros(n)
            for j in np.flatnonzero(loud):
                level = (s0[j] + (s1[j] - s0[j]) * ramp) * _MOTOR_COUPLING[j]
                f_hz = 60.0 + _MOTOR_TONE_HZ_PER_DEG_S[j] * (self.prev_speed[j] + (speed[j] - self.prev_speed[j]) * ramp)
                ph = self.phase[j] + 2 * np.pi * np.cumsum(f_hz) / self.sr
                self.phase[j] = ph[-1] % (2 * np.pi)
                out += 0.020 * level * (np.sin(ph) + 0.4 * np.sin(2 * ph) + 0.2 * np.sin(3 * ph))
                broadband += level
            out += 0.010 * broadband * np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * env_motor, n)
        # A gripper servo stalled on the cap hums a little (both conditions: it holds the same cap).
        hold = 1.0 if holding else 0.0
        if hold or self.prev_hold:
            level = self.prev_hold + (hold - self.prev_hold) * ramp
            ph = self.hum_phase + 2 * np.pi * 120.0 * np.arange(1, n + 1) / self.sr
            self.hum_phase = ph[-1] % (2 * np.pi)
            out += 0.003 * level * (np.sin(ph) + 0.5 * np.sin(3 * ph))
        self.prev_speed, self.prev_hold = speed.copy(), hold
        # Transients scheduled earlier (and those added for this step).
        out += self.pending[:n]
        self.pending[:-n] = self.pending[n:]
        self.pending[-n:] = 0.0
        return out * self.gain


class _Screw:
    """A screw rattling inside the cap: a point mass in a closed cylinder moving with the cap.

    In the cap's (non-rotating) frame the screw feels gravity minus the cap's
    acceleration. When the cap's acceleration reverses (a shake) the screw flies
    across the free play and hits the wall: each wall or floor/lid contact faster
    than ``_RATTLE_SPEED_MIN`` is an impact, returned with its speed. Slower
    contacts are inelastic, so a screw lying in a still cap stays silent.
    """

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        # Per-episode screw and cap: free play, bounciness, friction, ring pitch.
        self.r_free = rng.uniform(0.006, 0.009)     # radial play of the screw's centre (m)
        self.h_free = rng.uniform(0.004, 0.007)     # vertical play (m)
        self.restitution = rng.uniform(0.30, 0.50)
        self.friction = rng.uniform(0.25, 0.40)
        self.ring_hz = rng.uniform(3000.0, 3600.0)  # lowest metallic mode of the screw
        self.loudness = rng.uniform(0.8, 1.2)
        self.pos = [rng.uniform(-0.5, 0.5) * self.r_free, rng.uniform(-0.5, 0.5) * self.r_free, 0.0]
        self.vel = [0.0, 0.0, 0.0]

    def step(self, cap_acc: np.ndarray, dt: float, substeps: int) -> list[tuple[float, float]]:
        """Advance ``dt`` seconds with the cap accelerating at ``cap_acc`` (3,) m/s^2.

        Returns impacts as (time since the step start in s, normal speed in m/s).
        Plain floats: this runs ~20 substeps per control step and numpy scalars
        would cost ten times more.
        """
        ax, ay = -float(cap_acc[0]), -float(cap_acc[1])
        az = -GRAVITY - float(cap_acc[2])
        x, y, z = self.pos
        vx, vy, vz = self.vel
        if abs(ax) + abs(ay) < 1e-6 and abs(az + GRAVITY) < 1e-6 and z <= 0.0 and vx == vy == vz == 0.0:
            return []  # resting in a still cap: nothing to integrate
        h = dt / substeps
        e, R, H = self.restitution, self.r_free, self.h_free
        # A screw pressed against a wall by a steady acceleration gains |a| h per
        # substep and would "bounce" at that speed every substep: that is resting
        # contact, not an impact, so the audible threshold rises with |a| h.
        v_min = max(_RATTLE_SPEED_MIN, 2.0 * math.sqrt(ax * ax + ay * ay + az * az) * h)
        impacts: list[tuple[float, float]] = []
        for i in range(substeps):
            vx += ax * h
            vy += ay * h
            vz += az * h
            if z <= 0.0 and az < 0.0:
                # Lying on the floor and pressed onto it: Coulomb friction slows the sliding.
                sp = math.hypot(vx, vy)
                if sp > 0.0:
                    k = max(0.0, sp - self.friction * (-az) * h) / sp
                    vx, vy = vx * k, vy * k
            x += vx * h
            y += vy * h
            z += vz * h
            t = (i + 1) * h
            if z < 0.0 or z > H:                     # floor or lid
                vn = abs(vz)
                z = 0.0 if z < 0.0 else H
                vz = -e * vz if vn > v_min else 0.0
                if vn > v_min:
                    impacts.append((t, vn))
            rho = math.hypot(x, y)
            if rho > R:                              # side wall
                nx, ny = x / rho, y / rho
                vn = vx * nx + vy * ny
                x, y = nx * R, ny * R
                if vn > 0.0:
                    k = (1.0 + e) * vn if vn > v_min else vn
                    vx, vy = vx - k * nx, vy - k * ny
                    if vn > v_min:
                        impacts.append((t, vn))
        self.pos = [x, y, z]
        self.vel = [vx, vy, vz]
        return impacts


# =============================================================================
# The simulator
# =============================================================================

def _seed_sequence(seed) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, (tuple, list)):
        return np.random.SeedSequence([int(s) for s in seed])
    return np.random.SeedSequence(int(seed))


class SoundSortingSim:
    """Kinematic SO-101-like arm, a cap that may hold a screw, two bins, a camera and a pin mic.

    Parameters
    ----------
    seed : int or tuple of ints
        Seeds every random stream. Episodes drawn by successive ``reset()`` calls
        follow from it; the same seed gives the same scenes whatever ``has_screw`` is.
    has_screw : bool
        The condition: a screw in the cap (it rattles; goes LEFT) or not (RIGHT).
    image_size : (H, W)
        Rendered image size in pixels.
    control_rate_hz : float
        Control steps per second; one ``step()`` is ``1 / control_rate_hz`` s.
    audio_rate : int
        Microphone sample rate (Hz). Step k returns samples
        ``[floor((k-1) * audio_rate / control_rate), floor(k * audio_rate / control_rate))``,
        computed with exact rationals, so nothing drifts however long the episode.
    pixel_noise : float
        Std of the per-pixel camera noise (uint8 levels); 0 turns it off.
    start_time_ns : int
        Simulated monotonic clock at the first reset. The clock keeps running
        across resets (each reset jumps it 1 s ahead), like a host clock.

    Observation (``reset()`` / ``step()``), a dict:

    * ``state``: float32 (6,) joint positions, deg (gripper %), ``JOINT_NAMES`` order
    * ``image``: uint8 (H, W, 3) RGB at ``time_ns`` (None when ``step(render=False)``)
    * ``audio``: int16 (n, 1) the samples recorded during the step just taken
      (n = 0 after ``reset()``); ``audio_time_ns``: int64 time of its first sample;
      ``audio_start_sample``: its index in the episode's sample stream
    * ``time_ns``: int64 simulated monotonic time of the observation
    * ``step``: int control steps since reset
    """

    def __init__(self, seed, has_screw: bool, *, image_size: tuple[int, int] = (96, 128),
                 control_rate_hz: float = 50.0, audio_rate: int = 48000, pixel_noise: float = 2.0,
                 start_time_ns: int = 1_000_000_000):
        self.has_screw = bool(has_screw)
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.control_rate_hz = float(control_rate_hz)
        self.audio_rate = int(audio_rate)
        self.pixel_noise = float(pixel_noise)
        self.dt = 1.0 / self.control_rate_hz
        # Exact rationals for the clocks: Fraction(float) is the float's exact value.
        self._step_ns = Fraction(10 ** 9) / Fraction(self.control_rate_hz)
        self._samples_per_step = Fraction(self.audio_rate) / Fraction(self.control_rate_hz)
        scene, pixels, mic, screw = _seed_sequence(seed).spawn(4)
        self._scene_rng = np.random.default_rng(scene)
        self._pixel_rng = np.random.default_rng(pixels)
        self._mic_rng = np.random.default_rng(mic)
        self._screw_rng = np.random.default_rng(screw)
        self.camera = _Camera(self.image_size)
        self._clock_ns = int(start_time_ns) - 10 ** 9  # first reset moves it to start_time_ns
        self._episode_started = False

    # ------------------------------------------------------------- episodes
    def reset(self, *, has_screw: bool | None = None) -> dict:
        """Start a new episode (next scene from the seed's stream); returns the first observation."""
        if has_screw is not None:
            self.has_screw = bool(has_screw)
        rng = self._scene_rng
        # Scene draws, in a fixed order: they never depend on the condition.
        self.cap_xy0 = np.array([rng.uniform(*CAP_START_X), rng.uniform(*CAP_START_Y)])
        self.q = np.clip(HOME_POSE + rng.uniform(-3, 3, 6) * np.array([1, 1, 1, 1, 2, 3]), *JOINT_LIMITS.T)
        self._palette = self._draw_palette(rng)
        self._light = rng.uniform(-0.35, 0.35, 2)      # shadow offset per metre of height
        self._background = self._draw_background()
        self._noise_bank = self._draw_noise_bank() if self.pixel_noise > 0 else None
        self.q_prev = self.q.copy()
        self.target = self.q.copy()
        self.cap = np.array([self.cap_xy0[0], self.cap_xy0[1], 0.0])  # bottom centre, m
        self.cap_prev = self.cap.copy()
        self.cap_state = "resting"       # "resting" | "grasped" | "falling"
        self.grasp_count = 0             # successful grasps so far (evaluation tells misses from wrong bins)
        self.cap_vel = np.zeros(3)
        self._cap_hist = [self.cap.copy(), self.cap.copy()]  # for the cap's acceleration
        self._grip_offset = np.zeros(3)
        # Audio: the mic stream is the same in both conditions; the screw has its own stream.
        self.mic = _PinMic(self._mic_rng, self.audio_rate)
        self.screw = _Screw(self._screw_rng) if self.has_screw else None
        # The clock runs on across episodes: 1 s after the last step of the previous one.
        self._clock_ns = (self.time_at_step(self.k) if self._episode_started else self._clock_ns) + 10 ** 9
        self.t0_ns = self._clock_ns
        self._episode_started = True
        self.k = 0
        self._events: list[dict] = []
        self.n_impacts = 0
        self.landed_in: str | None = None
        return self._observation(render=True, audio=np.zeros((0, 1), np.int16), audio_start=0)

    def time_at_step(self, k: int) -> int:
        """Simulated time (ns) of control step ``k`` of this episode (exact integer arithmetic)."""
        return self.t0_ns + (k * self._step_ns.numerator) // self._step_ns.denominator

    def samples_before_step(self, k: int) -> int:
        """Audio samples recorded from the episode start up to control step ``k``."""
        return (k * self._samples_per_step.numerator) // self._samples_per_step.denominator

    def sample_time_ns(self, index: int) -> int:
        """Time (ns) of audio sample ``index`` of this episode (schema convention, integer)."""
        return self.t0_ns + (index * 10 ** 9) // self.audio_rate

    # ----------------------------------------------------------------- step
    def step(self, action: np.ndarray, *, render: bool = True) -> dict:
        """Apply joint targets ``action`` (6,) deg/% for one control period; returns the observation.

        Servos move toward their (clipped) targets at most ``MAX_SPEED * dt`` per
        step. The jaws cannot close through a held cap: while grasped the gripper
        stays at ``CAP_GRIP_OPENING`` or wider.
        """
        if not self._episode_started:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (6,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 6 finite joint targets, got {action!r}")
        self.target = np.clip(a, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
        dt = self.dt
        t_start = self.time_at_step(self.k)
        self.k += 1
        t_end = self.time_at_step(self.k)
        self.q_prev = self.q.copy()
        self.cap_prev = self.cap.copy()
        self.q = self.q + np.clip(self.target - self.q, -MAX_SPEED * dt, MAX_SPEED * dt)

        tool_prev = forward_kinematics(self.q_prev)["tool"]
        fk = forward_kinematics(self.q)
        tool = fk["tool"]
        sounds: list[tuple[str, float, float]] = []  # (kind, time in step (s), strength)

        # --- grasp / release ------------------------------------------------
        if self.cap_state == "grasped":
            if self.q[5] > CAP_GRIP_OPENING + RELEASE_MARGIN:
                self.cap_state = "falling"
                self.cap_vel = (tool - tool_prev) / dt  # the cap leaves with the gripper's velocity
                self._emit(t_end, "release")
                sounds.append(("release", dt, 1.0))
            else:
                self.q[5] = max(self.q[5], CAP_GRIP_OPENING)
        elif self.cap_state == "resting" and self.q_prev[5] >= CAP_GRIP_OPENING > self.q[5]:
            # The jaws just closed past the cap's width: if the cap is between them, they stop on it.
            centre = self.cap + np.array([0.0, 0.0, CAP_HEIGHT / 2])
            if np.linalg.norm(tool - centre) < GRASP_RADIUS:
                self.cap_state = "grasped"
                self.grasp_count += 1
                self.q[5] = CAP_GRIP_OPENING
                self._grip_offset = self.cap - tool
                self._emit(t_end, "grasp")
                sounds.append(("grasp", dt, 1.0))

        # --- cap motion (kinematic) -------------------------------------------
        if self.cap_state == "grasped":
            self.cap = tool + self._grip_offset
            self.cap[2] = max(self.cap[2], 0.0)  # the table stops a cap pushed into it
        elif self.cap_state == "falling":
            self.cap_vel[2] -= GRAVITY * dt
            self.cap = self.cap + self.cap_vel * dt
            floor = _surface_z(self.cap[0], self.cap[1])
            if self.cap[2] <= floor:
                speed = float(-self.cap_vel[2])
                self.cap[2] = floor
                self.cap_vel[:] = 0.0
                self.cap_state = "resting"
                self.landed_in = _bin_at(self.cap[0], self.cap[1]) or ("table" if floor == 0.0 else "floor")
                self._emit(t_end, "cap_landed", where=self.landed_in, speed_m_s=round(speed, 4))
                sounds.append(("land", dt, speed))

        # --- audio ------------------------------------------------------------
        mic = self.mic
        coupling = 1.0 if self.cap_state == "grasped" else _AIR_COUPLING * min(
            1.0, 0.1 / max(float(np.linalg.norm(self.cap - tool)), 0.1))
        self._cap_hist = [self._cap_hist[1], self.cap_prev.copy()]
        cap_acc = (self.cap - 2 * self._cap_hist[1] + self._cap_hist[0]) / (dt * dt)
        if self.screw is not None:
            for t_imp, v in self.screw.step(cap_acc, dt, substeps=20):
                amp = 0.30 * coupling * self.screw.loudness * min(v / 0.5, 1.6) * self._screw_rng.uniform(0.7, 1.3)
                f0 = self.screw.ring_hz * self._screw_rng.uniform(0.97, 1.03)
                click = mic.modal(self._screw_rng, [f0, 1.73 * f0, 2.56 * f0, 3.41 * f0, 1250.0],
                                  [0.012, 0.008, 0.005, 0.003, 0.004], [1.0, 0.7, 0.5, 0.3, 0.4], amp)
                mic.add(int(t_imp * self.audio_rate), click)
                self.n_impacts += 1
                self._emit(t_start + int(t_imp * 1e9), "rattle_impact", speed_m_s=round(v, 4),
                           amplitude=round(amp, 4), path="contact" if coupling == 1.0 else "air")
        for kind, t_s, strength in sounds:
            off = int(t_s * self.audio_rate) - 1
            if kind == "grasp":      # plastic jaws closing on a plastic cap
                snd = mic.modal(self._mic_rng, [900.0, 2100.0, 3900.0], [0.008, 0.005, 0.003], [1.0, 0.6, 0.3], 0.18)
            elif kind == "release":  # jaws letting go: a faint tick
                snd = mic.modal(self._mic_rng, [1100.0, 2600.0], [0.004, 0.003], [1.0, 0.5], 0.05)
            else:                    # the cap landing, heard through the air
                snd = mic.modal(self._mic_rng, [180.0, 420.0, 1100.0], [0.025, 0.015, 0.008], [1.0, 0.6, 0.3],
                                min(1.0, 0.4 + strength) * _AIR_COUPLING * 2.0)
            mic.add(max(off, 0), snd)
        speed = np.abs(self.q - self.q_prev) / dt
        start, stop = self.samples_before_step(self.k - 1), self.samples_before_step(self.k)
        pcm = mic.block(stop - start, speed, self.cap_state == "grasped")
        audio = np.clip(np.round(pcm * 32767.0), -32768, 32767).astype(np.int16)[:, None]
        return self._observation(render=render, audio=audio, audio_start=start)

    def _emit(self, time_ns: int, kind: str, **data: Any) -> None:
        self._events.append({"time_ns": int(time_ns), "kind": kind, "data": data})

    def pop_events(self) -> list[dict]:
        """Events since the last call: dicts with ``time_ns``, ``kind`` (grasp, release,
        cap_landed, rattle_impact) and ``data`` (JSON-able)."""
        out, self._events = sorted(self._events, key=lambda e: e["time_ns"]), []
        return out

    def _observation(self, *, render: bool, audio: np.ndarray, audio_start: int) -> dict:
        return {
            "state": self.q.astype(np.float32),
            "image": self.render() if render else None,
            "audio": audio,
            "audio_time_ns": np.int64(self.sample_time_ns(audio_start)),
            "audio_start_sample": int(audio_start),
            "time_ns": np.int64(self.time_at_step(self.k)),
            "step": self.k,
        }

    # -------------------------------------------------------------- results
    def outcome(self) -> str | None:
        """"left" / "right" when the cap rests in that bin, else None (held, falling, on the table...)."""
        if self.cap_state != "resting":
            return None
        return _bin_at(self.cap[0], self.cap[1])

    @property
    def correct_bin(self) -> str:
        return "left" if self.has_screw else "right"

    def success(self) -> bool:
        """The cap rests in the bin its condition asks for (screw -> left, none -> right)."""
        return self.outcome() == self.correct_bin

    def done(self) -> bool:
        """The episode is decided: the cap rests in a bin or fell off the table."""
        return self.cap_state == "resting" and (self.outcome() is not None or self.cap[2] < -0.1)

    @property
    def cap_position(self) -> np.ndarray:
        """Privileged: the cap's bottom centre (3,) m (for experts and tests, not for policies)."""
        return self.cap.copy()

    @property
    def tool_position(self) -> np.ndarray:
        return forward_kinematics(self.q)["tool"]

    # -------------------------------------------------------------- drawing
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

    def _draw_background(self) -> np.ndarray:
        """Table and bins: static for the episode, drawn once."""
        cam, pal, c = self.camera, self._palette, self._c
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
        for bx, by in BIN_CENTRES.values():
            floor = _box_pts(bx, by, BIN_SIZE[0], BIN_SIZE[1], 0.0)
            rim = _box_pts(bx, by, BIN_SIZE[0], BIN_SIZE[1], BIN_WALL)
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

    def render(self) -> np.ndarray:
        """RGB uint8 (H, W, 3) of the current state."""
        return self._render(self.q, self.cap)

    def render_at(self, time_ns: int) -> np.ndarray:
        """RGB uint8 (H, W, 3) at ``time_ns`` within the last step, interpolating joints and cap.

        Cameras run on their own clock: a frame taken between two control steps
        shows the arm between the two poses, not the nearest control step.
        """
        t1 = self.time_at_step(self.k)
        t0 = self.time_at_step(self.k - 1) if self.k > 0 else t1
        alpha = 1.0 if t1 == t0 else min(max((int(time_ns) - t0) / (t1 - t0), 0.0), 1.0)
        q = self.q_prev + alpha * (self.q - self.q_prev)
        cap = self.cap_prev + alpha * (self.cap - self.cap_prev)
        return self._render(q, cap)

    def _render(self, q: np.ndarray, cap: np.ndarray) -> np.ndarray:
        """Draw the arm at joints ``q`` and the cap at ``cap`` (bottom centre) over the background.

        All 3-D points go through one projection call (numpy call overhead, not
        pixels, is what costs at 96x128); items are then painted farthest first.
        """
        cam, pal, c = self.camera, self._palette, self._c
        img = self._background.copy()
        fk = forward_kinematics(q)
        tool = fk["tool"]
        lx, ly = self._light
        ring = _UNIT_RING
        nr = len(ring)

        # Shadows fall on whatever lies below the cap and the gripper (a height cue).
        shadows = []
        for x, y, z, r in ((cap[0], cap[1], cap[2], CAP_RADIUS), (tool[0], tool[1], tool[2], 0.012)):
            ground = _surface_z(x, y)
            if ground > -0.1:
                hgt = max(z - ground, 0.0)
                shadows.append(_ring_at(x + lx * hgt, y + ly * hgt, ground + 1e-4, r * (1 + 0.6 * hgt)))
        names = ("base_top", "shoulder", "elbow", "wrist", "palm", "jaw_base_a", "jaw_base_b", "jaw_tip_a", "jaw_tip_b")
        pts = np.concatenate([np.stack([fk[k] for k in names]), tool[None],
                              _BASE_RINGS,
                              _ring_at(cap[0], cap[1], cap[2], CAP_RADIUS),
                              _ring_at(cap[0], cap[1], cap[2] + CAP_HEIGHT, CAP_RADIUS), *shadows])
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

        for _, draw in sorted(items, key=lambda it: -it[0]):
            draw()
        if self._noise_bank is not None:
            # Sensor noise: a random frame of a pre-drawn bank, shifted by a random
            # offset; saturating cv2 add/subtract (cheap next to fresh gaussian draws).
            pos, neg = self._noise_bank
            i, dy, dx = (int(v) for v in self._pixel_rng.integers(0, [len(pos), cam.h, cam.w]))
            sl = np.s_[i, dy:dy + cam.h, dx:dx + cam.w]
            img = cv2.subtract(cv2.add(img, pos[sl]), neg[sl])
        return img


# =============================================================================
# The expert
# =============================================================================

def _min_jerk(q0: np.ndarray, q1: np.ndarray, n: int) -> np.ndarray:
    """(n, 6) poses from just after q0 to q1 along a minimum-jerk profile."""
    tau = np.arange(1, n + 1) / n
    s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
    return q0 + (q1 - q0) * s[:, None]


class ScriptedExpert:
    """The demonstrator: approach, grasp, lift, shake, listen, carry to a bin, release, retract.

    All of its random choices (timing, heights, drop point, final pose; the
    shake itself is fixed: ``SHAKE_HZ``, ``SHAKE_CYCLES``, ``SHAKE_AMPLITUDE_DEG``) are drawn in the constructor in a fixed order, so
    they do not depend on the condition; only the bin it heads for does.

    Parameters
    ----------
    sim : SoundSortingSim
        Right after ``reset()``; the expert reads the cap's position (privileged).
    rng : numpy Generator, int or None
        Variation of the demonstration.
    decision : None, "left", "right" or "audio"
        None: the expert knows the condition (screw -> left). "left"/"right":
        always that bin (a policy that ignores the sound). "audio": decide from
        what the microphone heard during the shake (high-band energy above
        ``audio_threshold``, calibrated at 48 kHz: with screw the score runs
        ~1.5e-5 to 1.2e-4, without ~2e-6 to 7e-6): an expert that listens
        instead of knowing.

    Call it with an observation dict, once per control step; it returns the
    joint targets (6,) float32. ``pop_events()`` gives the phase events
    (shake_start, shake_end, decision) issued at the last call; ``done`` is
    True once the retract is finished.
    """

    def __init__(self, sim: SoundSortingSim, rng=None, *, decision: str | None = None,
                 audio_threshold: float = 1e-5):
        if decision not in (None, "left", "right", "audio"):
            raise ValueError(f"decision must be None, 'left', 'right' or 'audio', got {decision!r}")
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.sim, self.decision_mode, self.audio_threshold = sim, decision, audio_threshold
        hz = sim.control_rate_hz
        n = lambda seconds: max(1, int(round(seconds * hz)))  # noqa: E731 - steps for a duration
        u = rng.uniform
        cap = sim.cap_position
        q0 = sim.q.copy()
        roll = u(-12, 12)
        grip_open, grip_close = u(75, 90), u(0, 8)
        pose = lambda xyz, grip: inverse_kinematics(xyz, roll_deg=roll, gripper=grip)  # noqa: E731
        grasp_xy = cap[:2] + rng.normal(0, 0.002, 2)
        grasp_z = CAP_HEIGHT / 2 + u(-0.002, 0.002)
        hover_z, lift_z = u(0.065, 0.08), u(0.095, 0.105)
        idle, t_approach, t_descend = u(0.15, 0.5), u(1.1, 1.5), u(0.6, 0.8)
        # The lift and the shake are one practised gesture: a policy sees one frame, and it cannot tell the
        # phase of an oscillation whose start, frequency or length vary between demonstrations; fitting all
        # of them at once averages the shake flat (too weak to rattle). Their ranges are narrow, the shake's
        # frequency, cycles and amplitude fixed; the variation is in the positions and the other timings.
        t_close, t_hold, t_lift = u(0.35, 0.5), u(0.15, 0.3), u(0.8, 0.9)
        shake_hz, shake_cycles = SHAKE_HZ, SHAKE_CYCLES
        shake_amp, elbow_share = SHAKE_AMPLITUDE_DEG, 0.45
        t_listen = u(0.25, 0.5)
        drop_jitter = u(-0.012, 0.012, 2)
        drop_hover_z, drop_z = u(0.095, 0.11), u(0.07, 0.085)
        t_carry, t_lower, t_open, t_wait, t_retract = u(1.1, 1.5), u(0.35, 0.5), u(0.3, 0.4), u(0.2, 0.3), u(1.0, 1.3)
        home = HOME_POSE + u(-4, 4, 6) * np.array([1, 1, 1, 1, 2, 0])
        # ------------------------------------------------ the common prefix
        above = pose([*grasp_xy, hover_z], grip_open)
        at_cap = pose([*grasp_xy, grasp_z], grip_open)
        closed = at_cap.copy()
        closed[5] = grip_close
        lifted = pose([*grasp_xy, lift_z], grip_close)
        parts = [np.repeat(q0[None], n(idle), axis=0),
                 _min_jerk(q0, above, n(t_approach)),
                 _min_jerk(above, at_cap, n(t_descend)),
                 _min_jerk(at_cap, closed, n(t_close)),
                 np.repeat(closed[None], n(t_hold), axis=0),
                 _min_jerk(closed, lifted, n(t_lift))]
        self.shake_start = sum(len(p) for p in parts)
        # Shake: wrist and elbow oscillate together; a half-cosine fade over the
        # first and last half cycle keeps velocity continuous at both ends.
        ns = n(shake_cycles / shake_hz)
        t = np.arange(1, ns + 1) / hz
        fade_n = max(1, int(round(hz / shake_hz / 2)))
        window = np.ones(ns)
        ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, fade_n + 1) / fade_n)
        window[:fade_n] = ramp
        window[-fade_n:] = np.minimum(window[-fade_n:], ramp[::-1])
        wave = np.sin(2 * np.pi * shake_hz * t) * window
        # The shake rises slowly: shaking in place returns to the same pose every cycle, and a policy that
        # sees one frame could not tell the first cycle from the last; the height says how far it is.
        rise = lambda k: pose([*grasp_xy, lift_z + SHAKE_RISE_M_S * k / hz], grip_close)  # noqa: E731
        shake = np.stack([rise(k) for k in range(1, ns + 1)])
        shake[:, 3] += shake_amp * wave
        shake[:, 2] += elbow_share * shake_amp * wave
        top = rise(ns)
        self.shake_end = self.shake_start + ns
        parts += [shake, np.repeat(top[None], n(t_listen), axis=0)]
        self._prefix = np.concatenate(parts)
        # ------------------------------------------- one suffix per bin
        self._suffix = {}
        for name, (bx, by) in BIN_CENTRES.items():
            xy = np.array([bx, by]) + drop_jitter
            over = pose([*xy, drop_hover_z], grip_close)
            low = pose([*xy, drop_z], grip_close)
            opened = low.copy()
            opened[5] = grip_open
            self._suffix[name] = np.concatenate([
                _min_jerk(top, over, n(t_carry)),
                _min_jerk(over, low, n(t_lower)),
                _min_jerk(low, opened, n(t_open)),
                np.repeat(opened[None], n(t_wait), axis=0),
                _min_jerk(opened, home, n(t_retract)),
                np.repeat(home[None], n(0.3), axis=0),
            ])
        self.k = 0
        self.chosen: str | None = None
        self.audio_score = 0.0
        self._score_sum, self._score_n = 0.0, 0
        self._events: list[tuple[str, dict]] = []

    @property
    def n_steps(self) -> int:
        """Planned length of the demonstration in control steps."""
        return len(self._prefix) + len(self._suffix["left"])

    @property
    def done(self) -> bool:
        return self.k >= self.n_steps

    def _decide(self) -> str:
        if self.decision_mode in ("left", "right"):
            return self.decision_mode
        if self.decision_mode == "audio":
            self.audio_score = self._score_sum / max(self._score_n, 1)
            return "left" if self.audio_score > self.audio_threshold else "right"
        return self.sim.correct_bin

    def __call__(self, obs: dict) -> np.ndarray:
        k = self.k
        if self.decision_mode == "audio" and self.shake_start < k <= len(self._prefix):
            # Listen during the shake (and the pause after it, for the ringing tail):
            # mean power of the first difference, a crude high-pass that favours
            # the metallic clicks over the lower-pitched servo noise.
            block = obs.get("audio_block", obs.get("audio"))
            if block is not None and len(block) > 1:
                x = np.asarray(block, dtype=np.float64).reshape(-1) / 32768.0
                self._score_sum += float(np.sum(np.diff(x) ** 2))
                self._score_n += len(x) - 1
        if k == self.shake_start:
            self._events.append(("shake_start", {}))
        if k == self.shake_end:
            self._events.append(("shake_end", {}))
        if k < len(self._prefix):
            a = self._prefix[k]
        else:
            if self.chosen is None:
                self.chosen = self._decide()
                self._events.append(("decision", {"bin": self.chosen}))
            suffix = self._suffix[self.chosen]
            a = suffix[min(k - len(self._prefix), len(suffix) - 1)]
        self.k += 1
        return a.astype(np.float32)

    def pop_events(self) -> list[tuple[str, dict]]:
        out, self._events = self._events, []
        return out


def scripted_demo(sim: SoundSortingSim, rng=None, *, decision: str | None = None,
                  render: bool = True) -> dict:
    """Reset ``sim`` (next scene of its seed) and run one expert episode; returns the rollout.

    Returns a dict: ``states`` float32 (T, 6) observed before each action,
    ``actions`` float32 (T, 6), ``images`` uint8 (T+1, H, W, 3) (or None),
    ``audio`` int16 (N, 1) the whole episode, ``times_ns`` int64 (T+1,),
    ``events`` list of dicts (sim and expert events, time-ordered),
    ``shake`` (first shake step, first step after it), ``outcome``, ``success``
    and ``expert`` (the ScriptedExpert, e.g. for its ``audio_score``).
    """
    obs = sim.reset()
    expert = ScriptedExpert(sim, rng, decision=decision)
    states, actions, images, audio, times, events = [], [], [obs["image"]], [], [obs["time_ns"]], []
    while not expert.done:
        a = expert(obs)
        for kind, data in expert.pop_events():
            events.append({"time_ns": int(obs["time_ns"]), "kind": kind, "data": data})
        states.append(obs["state"])
        actions.append(a)
        obs = sim.step(a, render=render)
        events.extend(sim.pop_events())
        images.append(obs["image"])
        audio.append(obs["audio"])
        times.append(obs["time_ns"])
    events.sort(key=lambda e: e["time_ns"])
    return {
        "states": np.asarray(states, np.float32), "actions": np.asarray(actions, np.float32),
        "images": np.asarray(images) if render else None, "audio": np.concatenate(audio),
        "times_ns": np.asarray(times, np.int64), "events": events,
        "shake": (expert.shake_start, expert.shake_end), "outcome": sim.outcome(), "success": sim.success(),
        "expert": expert,
    }


# =============================================================================
# Demonstrations -> MicCheck dataset
# =============================================================================

def write_demonstrations(dataset_root: str | Path, *, episodes: int = 20, seed: int = 0,
                         image_size: tuple[int, int] = (96, 128), camera_fps: float = 30.0,
                         control_rate_hz: float = 50.0, audio_rate: int = 48000, audio_block: int = 1024,
                         name: str = "sound-sorting", camera: str = "front", mic: str = "pin_mic",
                         log_impacts: bool = True, paired: bool = False) -> dict:
    """Record ``episodes`` expert demonstrations into a MicCheck dataset (created or appended to).

    Episode i has a screw when i is even (half each, as in the paper: 20 demos,
    10 per condition) and its own scene from seed ``(seed, i)``. With ``paired``
    episodes 2j and 2j+1 share scene ``(seed, j)`` and the expert's variation:
    each scene is demonstrated once with and once without the screw, so nothing
    but the sound (and what the expert does after listening) tells the two apart,
    and a policy cannot learn the bin from what a scene looks like. Streams, each at
    its own rate on the simulated monotonic clock:

    * ``audio/<mic>``: int16 mono at ``audio_rate`` Hz, in capture blocks of
      ``audio_block`` samples (host time of each block's first sample);
    * ``cameras/<camera>``: frames at ``camera_fps`` rendered at their own times
      (joints interpolated between control steps), JPEG;
    * ``robot``: state before and action of every control step (deg, gripper %);
    * events: grasp, release, shake_start, shake_end, decision, cap_landed and
      one ``rattle_impact`` per screw impact (``log_impacts``).

    Returns a summary: ``episodes`` (list of dicts: episode_id, condition,
    success, steps, duration_s, impacts), ``success_rate`` and ``root``.
    """
    from miccheck_data import AudioSpec, CameraSpec, Dataset, RobotSpec

    root = Path(dataset_root)
    ds = Dataset.open(root) if Dataset.is_dataset(root) else Dataset.create(root, name=name)
    h, w = int(image_size[0]), int(image_size[1])
    frame_ns = Fraction(10 ** 9) / Fraction(float(camera_fps))
    summary = []
    for i in range(int(episodes)):
        has_screw = i % 2 == 0
        condition = "has_screw" if has_screw else "no_screw"
        scene = i // 2 if paired else i
        sim = SoundSortingSim((seed, scene), has_screw, image_size=image_size,
                              control_rate_hz=control_rate_hz, audio_rate=audio_rate)
        obs = sim.reset()
        # The expert's own stream: the same variation whichever the condition.
        expert = ScriptedExpert(sim, np.random.default_rng([seed, scene, 1]))
        labels = {**LABELS_BASE, "condition": condition}
        with ds.new_episode(task="sound_sorting", labels=labels, control_rate_hz=control_rate_hz,
                            robot_type="so101_sim",
                            audio={mic: AudioSpec(sample_rate=audio_rate, channels=1)},
                            cameras={camera: CameraSpec(width=w, height=h, fps=float(camera_fps))},
                            robot=RobotSpec(joint_names=JOINT_NAMES, state_units="deg", action_units="deg"),
                            notes="simulated; gripper joint in percent (0 closed, 100 open)") as wr:
            cam_t0 = int(obs["time_ns"])

            def frame_time(j: int) -> int:  # the camera's own clock, exact
                return cam_t0 + (j * frame_ns.numerator) // frame_ns.denominator
            wr.append_frame(camera, obs["image"], frame_time(0))  # frame 0 at the episode start
            cam_j = 1
            pending, pending_n, first_sample = [], 0, 0
            n_impacts = 0
            while not expert.done:
                action = expert(obs)
                wr.append_robot(int(obs["time_ns"]), obs["state"], action)
                for kind, data in expert.pop_events():
                    wr.add_event(int(obs["time_ns"]), kind, **data)
                obs = sim.step(action, render=False)
                t_now = int(obs["time_ns"])
                for ev in sim.pop_events():
                    if ev["kind"] == "rattle_impact":
                        n_impacts += 1
                        if not log_impacts:
                            continue
                    wr.add_event(ev["time_ns"], ev["kind"], **ev["data"])
                # Camera frames whose exposure time fell within this control step.
                while frame_time(cam_j) <= t_now:
                    wr.append_frame(camera, sim.render_at(frame_time(cam_j)), frame_time(cam_j))
                    cam_j += 1
                # Audio arrives in the driver's fixed blocks, not in control steps.
                pending.append(obs["audio"])
                pending_n += len(obs["audio"])
                while pending_n >= audio_block:
                    buf = np.concatenate(pending)
                    wr.append_audio(mic, buf[:audio_block], sim.sample_time_ns(first_sample))
                    first_sample += audio_block
                    pending, pending_n = [buf[audio_block:]], pending_n - audio_block
            if pending_n:
                wr.append_audio(mic, np.concatenate(pending), sim.sample_time_ns(first_sample))
            wr.success = sim.success()
            episode_id = wr.episode_id
        summary.append({"episode_id": episode_id, "condition": condition, "success": sim.success(),
                        "outcome": sim.outcome(), "steps": sim.k, "duration_s": sim.k / control_rate_hz,
                        "impacts": n_impacts})
    return {"root": str(root), "episodes": summary,
            "success_rate": float(np.mean([e["success"] for e in summary])) if summary else float("nan")}


# =============================================================================
# Closed-loop evaluation
# =============================================================================

def evaluate_policy(policy_fn: Callable[[dict], np.ndarray], *, episodes_per_condition: int = 10,
                    seed: int = 1000, max_steps: int | None = None,
                    on_frame: Callable[[np.ndarray, dict], None] | None = None,
                    reset_fn: Callable[[dict], None] | None = None,
                    image_size: tuple[int, int] = (96, 128), control_rate_hz: float = 50.0,
                    audio_rate: int = 48000, history_s: float = 0.5, stop_on_outcome: bool = True,
                    record_frames: bool = False, conditions: Iterable[str] = ("has_screw", "no_screw")) -> dict:
    """Run ``policy_fn`` closed loop on both conditions; returns success rates and outcomes.

    Episode i of either condition uses the scene of seed ``(seed, i)``: the two
    conditions see the same scenes, so a policy that does not listen scores
    exactly the same on both scene sets and must guess the bin.

    Per step the policy gets a dict: ``state`` float32 (6,), ``image`` uint8
    (H, W, 3), ``audio_block`` int16 (n, 1) samples of the last step,
    ``audio_history`` int16 (history_s * audio_rate, 1) the latest samples,
    oldest first, zero before the episode start (take ``[-int(0.2 * sr):]`` for a
    0.2 s causal window), ``time_ns`` int64, ``step`` int. It returns joint
    targets (6,) deg/%.

    ``reset_fn(info)`` is called after each ``sim.reset()`` and before the first
    policy call, with info = {condition, episode, seed, sim}; ``sim`` is
    privileged (scripted baselines only). ``on_frame(image, info)`` is called
    after every step with info = {condition, episode, step, time_ns}.
    ``max_steps`` defaults to 15 s of control. With ``stop_on_outcome`` an
    episode ends as soon as the cap rests in a bin (or fell off the table).

    Returns {``success_rate``: {condition: rate}, ``overall_success_rate``,
    ``successes``: {condition: count}, ``episodes``: {condition: count},
    ``outcomes``: {condition: [outcome or None, ...]}, ``steps``: {condition:
    [steps, ...]}, ``details``: list of per-episode dicts (outcome, success, steps, grasped, impacts:
    screw impacts heard, cap_state, cap_xyz), ``frames``:
    {condition: [images of episode 0]} when ``record_frames``}.
    """
    max_steps = int(max_steps or round(15.0 * control_rate_hz))
    n_hist = int(round(history_s * audio_rate))
    result: dict[str, Any] = {"success_rate": {}, "successes": {}, "episodes": {}, "outcomes": {},
                              "steps": {}, "details": [], "frames": {}, "seed": seed}
    for cond in conditions:
        if cond not in ("has_screw", "no_screw"):
            raise ValueError(f"unknown condition {cond!r}")
        outcomes, steps, wins = [], [], 0
        for i in range(int(episodes_per_condition)):
            sim = SoundSortingSim((seed, i), cond == "has_screw", image_size=image_size,
                                  control_rate_hz=control_rate_hz, audio_rate=audio_rate)
            obs = sim.reset()
            if reset_fn is not None:
                reset_fn({"condition": cond, "episode": i, "seed": (seed, i), "sim": sim})
            history = np.zeros((n_hist, 1), np.int16)
            frames = [obs["image"]] if record_frames and i == 0 else None
            for _ in range(max_steps):
                action = policy_fn({"state": obs["state"], "image": obs["image"], "audio_block": obs["audio"],
                                    "audio_history": history.copy(), "time_ns": obs["time_ns"],
                                    "step": obs["step"]})
                obs = sim.step(np.asarray(action, dtype=np.float64))
                block = obs["audio"]
                m = min(len(block), n_hist)
                if m:
                    history[:-m] = history[m:]
                    history[-m:] = block[-m:]
                if frames is not None:
                    frames.append(obs["image"])
                if on_frame is not None:
                    on_frame(obs["image"], {"condition": cond, "episode": i, "step": obs["step"],
                                            "time_ns": int(obs["time_ns"])})
                if stop_on_outcome and sim.done():
                    break
            ok = sim.success()
            wins += ok
            outcomes.append(sim.outcome())
            steps.append(sim.k)
            result["details"].append({"condition": cond, "episode": i, "outcome": sim.outcome(),
                                      "success": ok, "steps": sim.k, "grasped": sim.grasp_count > 0,
                                      "impacts": int(sim.n_impacts),
                                      "cap_state": sim.cap_state,
                                      "cap_xyz": [round(float(v), 4) for v in sim.cap]})
            if frames is not None:
                result["frames"][cond] = frames
        n = int(episodes_per_condition)
        result["success_rate"][cond] = wins / n if n else float("nan")
        result["successes"][cond], result["episodes"][cond] = wins, n
        result["outcomes"][cond], result["steps"][cond] = outcomes, steps
    total = sum(result["episodes"].values())
    result["overall_success_rate"] = sum(result["successes"].values()) / total if total else float("nan")
    return result


def make_expert_policy(decision: str | None = None, seed: int = 0):
    """A (policy_fn, reset_fn) pair for ``evaluate_policy`` driven by ``ScriptedExpert``.

    Privileged (it reads the cap's position, and the condition when
    ``decision`` is None): an upper bound and a sanity check, not a baseline
    for learned policies. ``decision="right"`` ignores the sound (succeeds on
    no_screw only); ``decision="audio"`` listens to ``audio_block``.
    """
    state: dict[str, ScriptedExpert] = {}

    def reset_fn(info: dict) -> None:
        state["expert"] = ScriptedExpert(info["sim"], np.random.default_rng([seed, *info["seed"], 1]),
                                         decision=decision)

    def policy_fn(obs: dict) -> np.ndarray:
        return state["expert"](obs)

    return policy_fn, reset_fn


# =============================================================================
# Looking at rollouts
# =============================================================================

def save_video(frames: Sequence[np.ndarray], path: str | Path, *, fps: float = 50.0, scale: int = 4) -> Path:
    """Write RGB uint8 frames (H, W, 3) to an mp4 (cv2 'mp4v'), upscaled ``scale`` times."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    size = (w * scale, h * scale)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), size)
    if not vw.isOpened():
        raise OSError(f"cv2.VideoWriter cannot open {path}")
    try:
        for f in frames:
            big = cv2.resize(np.ascontiguousarray(f), size, interpolation=cv2.INTER_NEAREST)
            vw.write(cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
    finally:
        vw.release()
    return path


def frame_strip(frames: Sequence[np.ndarray], path: str | Path | None = None, *, n: int = 8,
                scale: int = 2) -> np.ndarray:
    """``n`` evenly spaced frames side by side (RGB uint8); saved as PNG when ``path`` is given."""
    idx = np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int)
    tiles = []
    for i in idx:
        f = cv2.resize(np.ascontiguousarray(frames[i]), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        tiles.append(np.pad(f, ((0, 0), (0, 2), (0, 0)), constant_values=255))
    strip = np.concatenate(tiles, axis=1)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
    return strip
