"""``UnpluggingSim``: the unplugging environment (reset, step, observation, outcome).

The arm and its clocks are the sound-sorting ones; the plug's mechanics are in ``connector``, its sounds
in ``sounds``, the picture in ``render``. Randomness: ``seed`` splits into five independent streams
(scene, pixel noise, microphone, connector, room). The condition only scales the scene's holding-force
draw (``world.hold_force``), so two sims of one seed render the same frames and hear the same servo,
room and grasp sounds while their arms move alike; the pull's scrape and the release come from the
connector stream and differ.
"""
from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np

from ..pin_mic import SAMPLE_RATE, sample_time_ns, to_int16
from ..sound_sorting.acoustics import GripperMic
from ..sound_sorting.env import seed_sequence
from ..sound_sorting.room import RoomSounds
from .connector import Connector
from .render import Camera, UnplugRenderer
from .sounds import ConnectorSounds
from .world import (
    CONDITIONS,
    HOME_POSE,
    JOINT_LIMITS,
    MAX_SPEED,
    SOCKET_X,
    SOCKET_Y,
    forward_kinematics,
    hold_force,
)


class UnpluggingSim:
    """Kinematic SO-101-like arm, a connector seated in a socket, a camera and a pin mic.

    Parameters are those of ``SoundSortingSim`` with ``condition`` ("tight" or "loose": the socket's
    holding force range, ``world.HOLD_N``) in place of ``has_screw``, and ``hold_u``: the holding-force draw
    in [0, 1) to use instead of the scene's own (spread scenes, ``world.spread_hold_u``). One ``step()`` is
    ``1 / control_rate_hz`` s; its audio is the samples ``[floor((k-1) sr / rate), floor(k sr / rate))``.

    Observation (``reset()`` / ``step()``), a dict: ``state`` float32 (6,) joints (deg, gripper %);
    ``image`` uint8 (H, W, 3) or None (``render=False``); ``audio`` int16 (n, 1) the step's samples;
    ``audio_time_ns``, ``audio_start_sample``, ``time_ns`` (int64), ``step`` (int).
    """

    def __init__(self, seed, condition: str, *, image_size: tuple[int, int] = (96, 128),
                 control_rate_hz: float = 50.0, audio_rate: int = SAMPLE_RATE, pixel_noise: float = 2.0,
                 start_time_ns: int = 1_000_000_000, hold_u: float | None = None):
        if condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {CONDITIONS}, not {condition!r}")
        self.condition = condition
        # The scene's holding-force draw in [0, 1) in place of its own (``world.spread_hold_u``); None: its own.
        self.hold_u_override = None if hold_u is None else float(hold_u)
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.control_rate_hz = float(control_rate_hz)
        self.audio_rate = int(audio_rate)
        self.pixel_noise = float(pixel_noise)
        self.dt = 1.0 / self.control_rate_hz
        self._step_ns = Fraction(10 ** 9) / Fraction(self.control_rate_hz)
        self._samples_per_step = Fraction(self.audio_rate) / Fraction(self.control_rate_hz)
        scene, pixels, mic, connector, room = seed_sequence(seed).spawn(5)
        self._scene_rng = np.random.default_rng(scene)
        self._pixel_rng = np.random.default_rng(pixels)
        self._mic_rng = np.random.default_rng(mic)
        self._connector_rng = np.random.default_rng(connector)
        self._room_rng = np.random.default_rng(room)
        self.camera = Camera(self.image_size)
        self._clock_ns = int(start_time_ns) - 10 ** 9
        self._episode_started = False
        self.k = 0

    # ------------------------------------------------------------- episodes
    def reset(self, *, condition: str | None = None) -> dict:
        """Start a new episode (next scene of the seed's stream); returns the first observation."""
        if condition is not None:
            if condition not in CONDITIONS:
                raise ValueError(f"condition must be one of {CONDITIONS}, not {condition!r}")
            self.condition = condition
        rng = self._scene_rng
        self.hold_u = float(rng.uniform())      # drawn first, the same under both conditions
        if self.hold_u_override is not None:    # drawn all the same: the rest of the scene stays as it was
            self.hold_u = self.hold_u_override
        self.socket_xy = np.array([rng.uniform(*SOCKET_X), rng.uniform(*SOCKET_Y)])
        self.q = np.clip(HOME_POSE + rng.uniform(-3, 3, 6) * np.array([1, 1, 1, 1, 2, 3]), *JOINT_LIMITS.T)
        self.renderer = UnplugRenderer(self.camera, rng, self._pixel_rng, self.pixel_noise, self.socket_xy)
        self.hold_n = hold_force(self.condition, self.hold_u)
        self.connector = Connector(self.hold_n, self.socket_xy)
        self.q_prev = self.q.copy()
        self.target = self.q.copy()
        tool = forward_kinematics(self.q)["tool"]
        self._tool_hist = [tool.copy(), tool.copy()]
        self.mic = GripperMic(self._mic_rng, self.audio_rate)
        self.sounds = ConnectorSounds(self._connector_rng, self.mic)
        self.room = RoomSounds(self._room_rng, self.audio_rate)
        self._force_prev = 0.0
        self._clock_ns = (self.time_at_step(self.k) if self._episode_started else self._clock_ns) + 10 ** 9
        self.t0_ns = self._clock_ns
        self._episode_started = True
        self.k = 0
        self._events: list[dict] = []
        return self._observation(render=True, audio=np.zeros((0, 1), np.int16), audio_start=0)

    def time_at_step(self, k: int) -> int:
        """Simulated time (ns) of control step ``k`` of this episode (exact integer arithmetic)."""
        return self.t0_ns + (k * self._step_ns.numerator) // self._step_ns.denominator

    def samples_before_step(self, k: int) -> int:
        return (k * self._samples_per_step.numerator) // self._samples_per_step.denominator

    def sample_time_ns(self, index: int) -> int:
        return sample_time_ns(self.t0_ns, index, self.audio_rate)

    # ----------------------------------------------------------------- step
    def step(self, action: np.ndarray, *, render: bool = True) -> dict:
        """Apply joint targets ``action`` (6,) deg/% for one control period; returns the observation.

        Servos move toward their clipped targets at most ``MAX_SPEED * dt`` per step; the jaws cannot
        close through a held plug."""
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
        self.q = self.q + np.clip(self.target - self.q, -MAX_SPEED * dt, MAX_SPEED * dt)
        tool_prev = forward_kinematics(self.q_prev)["tool"]
        tool = forward_kinematics(self.q)["tool"]
        c = self.connector
        events, self.q[5] = c.step(tool, tool_prev, float(self.q_prev[5]), float(self.q[5]), dt)
        for kind, data in events:
            self._emit(t_end, kind, **data)
        audio, start = self._listen(tool, events)
        return self._observation(render=render, audio=audio, audio_start=start)

    def _listen(self, tool: np.ndarray, events: list[tuple[str, dict]]) -> tuple[np.ndarray, int]:
        """The step's samples: the connector's scrape and transients, the grasp click, the room, the
        gripper mic's own sounds. Returns int16 (n, 1) and the index of its first sample."""
        mic, dt, c = self.mic, self.dt, self.connector
        start, stop = self.samples_before_step(self.k - 1), self.samples_before_step(self.k)
        n = stop - start
        at = max(n - 1, 0)   # the step's events happen at its end
        for kind, data in events:
            if kind == "grasp":
                for delay, signal in mic.contact_sound("grasp", 1.0):
                    mic.add(at + delay, signal)
            elif kind == "release":
                mic.add(at, self.sounds.click())
            else:
                for delay, signal in self.sounds.event_sound(kind, float(data.get("speed_m_s", 0.0))):
                    mic.add(at + delay, signal)
        ratio = c.force / c.hold_n if c.state == "seated" and c.held else 0.0
        hiss, bursts = self.sounds.scrape(n, ratio, c.force > self._force_prev)
        self._force_prev = c.force
        mic.add(0, hiss)
        for offset, signal in bursts:
            mic.add(offset, signal)
        for t, signal in self.room.due(start, stop):
            mic.add(t - start, signal)
        acc = (tool - 2 * self._tool_hist[1] + self._tool_hist[0]) / (dt * dt)
        self._tool_hist = [self._tool_hist[1], tool.copy()]
        velocity = (self.q - self.q_prev) / dt
        pcm = mic.block(n, velocity, c.held, float(np.linalg.norm(acc)) if c.held else 0.0)
        return to_int16(pcm)[:, None], start

    def _emit(self, time_ns: int, kind: str, **data: Any) -> None:
        self._events.append({"time_ns": int(time_ns), "kind": kind, "data": data})

    def pop_events(self) -> list[dict]:
        """Events since the last call: ``time_ns``, ``kind`` (jaws_closed: the jaws closed past the
        plug's width while not holding it, ``miss_mm`` from the grip point, ``radius_mm`` the most that
        grasps; grasp, release, gave_up, yank, jaws_open, dropped, plug_landed) and ``data``."""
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
    def outcome(self) -> str:
        """unplugged, held, seated, yanked or dropped (``Connector.outcome``)."""
        return self.connector.outcome()

    def failure(self) -> str | None:
        return self.connector.failure()

    def success(self) -> bool:
        """The plug came free without a yank and is held, lifted clear of the socket."""
        return self.connector.unplugged

    def done(self) -> bool:
        """Decided: unplugged, or the plug was yanked or dropped and lies still."""
        c = self.connector
        return c.unplugged or (c.state in ("yanked", "dropped") and not np.any(c.vel))

    @property
    def cap(self) -> np.ndarray:
        """The plug's grip point (3,) m, under the name the sound-sorting rig compares twins by."""
        return self.connector.grip

    @property
    def plug_position(self) -> np.ndarray:
        """Privileged: the plug's grip point (3,) m (for experts and tests, not for policies)."""
        return self.connector.grip.copy()

    @property
    def tool_position(self) -> np.ndarray:
        return forward_kinematics(self.q)["tool"]

    # -------------------------------------------------------------- drawing
    def render(self) -> np.ndarray:
        """RGB uint8 (H, W, 3) of the current state."""
        return self.renderer.draw(self.q, self.connector.grip, self.connector.held)

    def render_at(self, time_ns: int) -> np.ndarray:
        """RGB uint8 (H, W, 3) at ``time_ns`` within the last step (joints and plug interpolated)."""
        t1 = self.time_at_step(self.k)
        t0 = self.time_at_step(self.k - 1) if self.k > 0 else t1
        alpha = 1.0 if t1 == t0 else min(max((int(time_ns) - t0) / (t1 - t0), 0.0), 1.0)
        c = self.connector
        q = self.q_prev + alpha * (self.q - self.q_prev)
        grip = c.grip_prev + alpha * (c.grip - c.grip_prev)
        return self.renderer.draw(q, grip, c.held)
