"""``SoundSortingSim``: the sound-sorting environment (reset, step, observation, outcome).

It owns the episode's state and its clocks; the arm's geometry is in ``world``, the camera in
``render`` and the microphone in ``acoustics``.
"""
from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np

from ..pin_mic import SAMPLE_RATE, sample_time_ns, to_int16
from .acoustics import GripperMic, Screw, coupling_to_mic
from .render import Camera, SceneRenderer
from .room import RoomSounds
from .world import (
    BIN_CENTRES,
    BIN_SIZE,
    CAP_GRIP_OPENING,
    CAP_HEIGHT,
    CAP_RADIUS,
    CAP_START_X,
    CAP_START_Y,
    GRASP_RADIUS,
    GRAVITY,
    HOME_POSE,
    JOINT_LIMITS,
    MAX_SPEED,
    RELEASE_MARGIN,
    bin_at,
    forward_kinematics,
    surface_z,
)


def seed_sequence(seed) -> np.random.SeedSequence:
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

    #: Where reset() places the cap's centre (m, world x and y ranges); a task built on this world sets its own.
    CAP_START_X = CAP_START_X
    CAP_START_Y = CAP_START_Y

    def __init__(self, seed, has_screw: bool, *, image_size: tuple[int, int] = (96, 128),
                 control_rate_hz: float = 50.0, audio_rate: int = SAMPLE_RATE, pixel_noise: float = 2.0,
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
        # Five independent streams; only the screw's depends on the condition (it is drawn only with a
        # screw), so the camera, the mic's own sounds and the room are the same in both conditions.
        scene, pixels, mic, screw, room = seed_sequence(seed).spawn(5)
        self._scene_rng = np.random.default_rng(scene)
        self._pixel_rng = np.random.default_rng(pixels)
        self._mic_rng = np.random.default_rng(mic)
        self._screw_rng = np.random.default_rng(screw)
        self._room_rng = np.random.default_rng(room)
        self.camera = Camera(self.image_size)
        self._clock_ns = int(start_time_ns) - 10 ** 9  # first reset moves it to start_time_ns
        self._episode_started = False

    # ------------------------------------------------------------- episodes
    def reset(self, *, has_screw: bool | None = None) -> dict:
        """Start a new episode (next scene from the seed's stream); returns the first observation."""
        if has_screw is not None:
            self.has_screw = bool(has_screw)
        rng = self._scene_rng
        # Scene draws, in a fixed order: they never depend on the condition.
        self.cap_xy0 = np.array([rng.uniform(*self.CAP_START_X), rng.uniform(*self.CAP_START_Y)])
        self.q = np.clip(HOME_POSE + rng.uniform(-3, 3, 6) * np.array([1, 1, 1, 1, 2, 3]), *JOINT_LIMITS.T)
        self.renderer = SceneRenderer(self.camera, rng, self._pixel_rng, self.pixel_noise)  # the episode's look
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
        self.mic = GripperMic(self._mic_rng, self.audio_rate)
        self.room = RoomSounds(self._room_rng, self.audio_rate)
        self.screw = Screw(self._screw_rng) if self.has_screw else None
        self._pressed = False  # a held cap pushed onto the table (its thud sounds once per contact)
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
        return sample_time_ns(self.t0_ns, index, self.audio_rate)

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
        tool = forward_kinematics(self.q)["tool"]
        sounds: list[tuple[str, float, float]] = []  # (kind, time in step (s), strength)
        self._grasp_or_release(tool, tool_prev, t_end, sounds)
        self._move_cap(tool, t_end, sounds)
        audio, start = self._listen(tool, t_start, sounds)
        return self._observation(render=render, audio=audio, audio_start=start)

    def _grasp_or_release(self, tool: np.ndarray, tool_prev: np.ndarray, t_end: int,
                          sounds: list[tuple[str, float, float]]) -> None:
        """The jaws let go of a held cap opened past it, or stop on a resting cap they closed around."""
        dt = self.dt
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
            miss = float(np.linalg.norm(tool - centre))
            self._emit(t_end, "jaws_closed", miss_mm=round(1e3 * miss, 2), radius_mm=round(1e3 * GRASP_RADIUS, 2))
            if miss < GRASP_RADIUS:
                self.cap_state = "grasped"
                self.grasp_count += 1
                self.q[5] = CAP_GRIP_OPENING
                self._grip_offset = self.cap - tool
                self._emit(t_end, "grasp")
                sounds.append(("grasp", dt, 1.0))

    def _move_cap(self, tool: np.ndarray, t_end: int, sounds: list[tuple[str, float, float]]) -> None:
        """Kinematic cap: carried with the tool point while held, in free fall after a release."""
        dt = self.dt
        if self.cap_state == "grasped":
            self.cap = tool + self._grip_offset
            pressed = self.cap[2] < -0.001
            if pressed and not self._pressed:
                sounds.append(("press", dt, float(max(self.cap_prev[2] - self.cap[2], 0.0) / dt)))
            self._pressed = pressed
            self.cap[2] = max(self.cap[2], 0.0)  # the table stops a cap pushed into it
            if self.cap_prev[2] <= 0.0 < self.cap[2]:
                sounds.append(("lift", dt, 1.0))  # the rim leaves the table
        elif self.cap_state == "falling":
            self.cap_vel[2] -= GRAVITY * dt
            self.cap = self.cap + self.cap_vel * dt
            floor = surface_z(self.cap[0], self.cap[1])
            if self.cap[2] <= floor:
                speed = float(-self.cap_vel[2])
                self.cap[2] = floor
                self.cap_vel[:] = 0.0
                self.cap_state = "resting"
                self.landed_in = bin_at(self.cap[0], self.cap[1]) or ("table" if floor == 0.0 else "floor")
                self._emit(t_end, "cap_landed", where=self.landed_in, speed_m_s=round(speed, 4))
                sounds.append(("land_wall" if self._near_bin_wall() else "land", dt, speed))

    def _near_bin_wall(self) -> bool:
        """The landed cap's rim reaches a wall of the bin it is in."""
        name = bin_at(self.cap[0], self.cap[1])
        if name is None:
            return False
        bx, by = BIN_CENTRES[name]
        gap = min(BIN_SIZE[0] / 2 - abs(self.cap[0] - bx), BIN_SIZE[1] / 2 - abs(self.cap[1] - by))
        return gap < CAP_RADIUS

    def _listen(self, tool: np.ndarray, t_start: int,
                sounds: list[tuple[str, float, float]]) -> tuple[np.ndarray, int]:
        """The step's microphone samples: the screw's clicks, the step's contact sounds, room sounds,
        servo noise (``acoustics`` and ``room`` docstrings).

        Returns int16 (n, 1) and the index of its first sample in the episode's stream.
        """
        mic, dt = self.mic, self.dt
        coupling = coupling_to_mic(self.cap_state == "grasped", float(np.linalg.norm(self.cap - tool)))
        self._cap_hist = [self._cap_hist[1], self.cap_prev.copy()]
        cap_acc = (self.cap - 2 * self._cap_hist[1] + self._cap_hist[0]) / (dt * dt)
        if self.screw is not None:
            for t_imp, v in self.screw.step(cap_acc, dt, substeps=20):
                click, amp = self.screw.click(mic, v, coupling)
                mic.add(int(t_imp * self.audio_rate), click)
                self.n_impacts += 1
                self._emit(t_start + int(t_imp * 1e9), "rattle_impact", speed_m_s=round(v, 4),
                           amplitude=round(amp, 4), path="contact" if coupling == 1.0 else "air")
        for kind, t_s, strength in sounds:
            for delay, signal in mic.contact_sound(kind, strength):
                mic.add(max(int(t_s * self.audio_rate) - 1, 0) + delay, signal)
        start, stop = self.samples_before_step(self.k - 1), self.samples_before_step(self.k)
        for t, signal in self.room.due(start, stop):
            mic.add(t - start, signal)
        velocity = (self.q - self.q_prev) / dt
        grasped = self.cap_state == "grasped"
        pcm = mic.block(stop - start, velocity, grasped, float(np.linalg.norm(cap_acc)) if grasped else 0.0)
        return to_int16(pcm)[:, None], start

    def _emit(self, time_ns: int, kind: str, **data: Any) -> None:
        self._events.append({"time_ns": int(time_ns), "kind": kind, "data": data})

    def pop_events(self) -> list[dict]:
        """Events since the last call: dicts with ``time_ns``, ``kind`` (jaws_closed: the jaws closed past
        a resting cap, ``miss_mm`` from its centre, ``radius_mm`` the most that grasps; grasp, release,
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
        return bin_at(self.cap[0], self.cap[1])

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
        """Draw the arm at joints ``q`` and the cap at ``cap`` (bottom centre) in this episode's scene."""
        return self.renderer.draw(q, cap)
