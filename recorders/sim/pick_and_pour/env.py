"""``PickAndPourSim``: pick a deformable cap holding a screw, lift it, tilt it to pour the screw into the
target container.

It is the sound-sorting simulator (``SoundSortingSim``: clocks, joint servos, the step, the
observation) with this task's cap, gripper contact (``grip``), screw and sounds (``pad_sounds``) in
place of the sound-sorting ones. The arm, camera, microphone, room and screw rattle are reused.

State, each step: the gripper servo's setpoint moves toward the commanded gripper target at the servo's
speed; the jaws follow it freely until they touch the cap, then stand where pad and cap balance the servo
(``grip.jaw_width``): the gripper joint reads the real jaw spacing. Phases of a held, lifted cap:
``lift`` (tilt under 10 deg, within 3 cm of the table), ``carry`` (higher), ``tilt`` (10 deg or more).
"""
from __future__ import annotations

import math

import numpy as np

from ..pin_mic import SAMPLE_RATE, to_int16
from ..sound_sorting.acoustics import GripperMic, Screw, coupling_to_mic
from ..sound_sorting.env import SoundSortingSim, seed_sequence
from ..sound_sorting.room import RoomSounds
from ..sound_sorting.world import (
    CAP_HEIGHT,
    GRASP_RADIUS,
    GRAVITY,
    HOME_POSE,
    JOINT_LIMITS,
    MAX_SPEED,
    bin_at,
    forward_kinematics,
    surface_z,
)
from .grip import SLIP_MARGIN, crushed, hold_need, jaw_width
from .pad_sounds import PadSounds
from .render import PourRenderer
from .world import CAP_START_X, CAP_START_Y, CONDITIONS, TARGET, draw_cap, pct_to_width, width_to_pct

PHASES = ("lift", "carry", "tilt")
#: Growth of the grip force per control step (N) at which the squeeze's press noise is at full level.
PRESS_FULL_N_PER_STEP = 0.03
UP = np.array([0.0, 0.0, 1.0])


def gripper_frame(q) -> np.ndarray:
    """(3, 3) columns: the jaw direction (spread), the gripper axis (palm -> tool), their cross product."""
    fk = forward_kinematics(q)
    s, d = fk["spread"], fk["tool_dir"]
    return np.stack([s, d, np.cross(s, d)], axis=1)


class PickAndPourSim(SoundSortingSim):
    """The simulator (module docstring). ``condition``: ``"soft"`` or ``"stiff"`` cap (``world.CONDITIONS``);
    ``audio=False`` skips the microphone (silent steps, no rattle: for controllers that do not listen);
    the other parameters and the observation are ``SoundSortingSim``'s.

    Streams: the five of ``SoundSortingSim`` (scene, pixels, mic, screw, room) plus a sixth for the cap's
    condition-dependent properties. The scene (look, cap position, cap size), the mic, the screw and the
    room draw the same under both conditions, so until the jaws touch the cap both conditions of a scene
    render the same images and record the same audio.
    """

    def __init__(self, seed, condition: str = "soft", *, image_size: tuple[int, int] = (96, 128),
                 control_rate_hz: float = 50.0, audio_rate: int = SAMPLE_RATE, pixel_noise: float = 2.0,
                 start_time_ns: int = 1_000_000_000, audio: bool = True):
        if condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {CONDITIONS}, not {condition!r}")
        super().__init__(seed, True, image_size=image_size, control_rate_hz=control_rate_hz,
                         audio_rate=audio_rate, pixel_noise=pixel_noise, start_time_ns=start_time_ns)
        self.condition = condition
        self.audio_on = bool(audio)
        self._cap_rng = np.random.default_rng(seed_sequence(seed).spawn(6)[5])

    # ------------------------------------------------------------- episodes
    def reset(self, *, condition: str | None = None) -> dict:
        """Start a new episode (next scene of the seed); returns the first observation."""
        if condition is not None:
            if condition not in CONDITIONS:
                raise ValueError(f"condition must be one of {CONDITIONS}, not {condition!r}")
            self.condition = condition
        rng = self._scene_rng
        self.cap_xy0 = np.array([rng.uniform(*CAP_START_X), rng.uniform(*CAP_START_Y)])
        self.q = np.clip(HOME_POSE + rng.uniform(-3, 3, 6) * np.array([1, 1, 1, 1, 2, 3]), *JOINT_LIMITS.T)
        self.renderer = PourRenderer(self.camera, rng, self._pixel_rng, self.pixel_noise)
        self.props = draw_cap(rng, self._cap_rng, self.condition)
        self.q_prev, self.target = self.q.copy(), self.q.copy()
        self.setpoint = float(self.q[5])         # the gripper servo's own setpoint (%)
        self.cap = np.array([self.cap_xy0[0], self.cap_xy0[1], CAP_HEIGHT / 2])  # the cap's centre, m
        self.cap_prev = self.cap.copy()
        self.axis = UP.copy()                    # the cap's mouth direction
        self.cap_state = "resting"               # "resting" | "held" | "falling"
        self.cap_vel = np.zeros(3)
        self._cap_hist = [self.cap.copy(), self.cap.copy()]
        self._local = (np.zeros(3), UP.copy())   # the cap's offset and axis in the gripper frame while held
        self.grasp_count = 0
        self.force, self._force_prev = 0.0, 0.0
        self.lifted = False
        self.grasp: dict | None = None           # the grasp at lift-off (closing, squeeze, force)
        self.slips = {p: 0 for p in PHASES}
        self._crept: set[str] = set()
        self.dropped_in: str | None = None       # phase of the slip that dropped the cap
        self.crush_mode: str | None = None
        self.max_closing = None                  # deepest setpoint past the cap's diameter while touching (mm)
        self.peak_tilt = 0.0
        self.screw_state = "in_cap"              # "in_cap" | "falling" | "landed"
        self.screw_pos, self.screw_vel = None, np.zeros(3)
        self.screw_in: str | None = None         # where the screw landed
        self.landed_in: str | None = None        # where the cap landed (dropped or crushed)
        self.mic = GripperMic(self._mic_rng, self.audio_rate)
        self.pad = PadSounds(self.mic)
        self.room = RoomSounds(self._room_rng, self.audio_rate)
        self.screw = Screw(self._screw_rng)
        self._clock_ns = (self.time_at_step(self.k) if self._episode_started else self._clock_ns) + 10 ** 9
        self.t0_ns = self._clock_ns
        self._episode_started = True
        self.k = 0
        self._events: list[dict] = []
        self.n_impacts = 0
        return self._observation(render=True, audio=np.zeros((0, 1), np.int16), audio_start=0)

    @property
    def has_screw(self) -> bool:  # the sound-sorting base reads it; here there is always a screw
        return True

    @has_screw.setter
    def has_screw(self, value) -> None:
        pass

    # ----------------------------------------------------------------- step
    def _grasp_or_release(self, tool, tool_prev, t_end, sounds) -> None:
        """The gripper servo, the jaws on the cap: touch, squeeze, crush, release."""
        dt, props = self.dt, self.props
        step = MAX_SPEED[5] * dt
        self.setpoint += float(np.clip(self.target[5] - self.setpoint, -step, step))
        w_set = pct_to_width(self.setpoint)
        w_prev = pct_to_width(self.q_prev[5])
        self._force_prev = self.force
        d = props.diameter_mm
        if self.cap_state == "resting" and w_set < d <= w_prev:
            centre = self.cap
            miss = float(np.linalg.norm(tool - centre))
            self._emit(t_end, "jaws_closed", miss_mm=round(1e3 * miss, 2), radius_mm=round(1e3 * GRASP_RADIUS, 2))
            if miss < GRASP_RADIUS and abs(self.axis[2]) > 0.99:
                self.cap_state = "held"
                self.grasp_count += 1
                frame = gripper_frame(self.q)
                self._local = (frame.T @ (self.cap - tool), frame.T @ self.axis)
                speed = (w_prev - w_set) / dt
                self._emit(t_end, "grasp", closing_speed_mm_s=round(speed, 2))
                sounds.append(("touch", speed))
        if self.cap_state == "held":
            if w_set >= d:  # opened past the cap: let go
                self.cap_state = "falling" if self.lifted else "resting"
                self.cap_vel = (tool - tool_prev) / dt
                self.force = 0.0
                self._emit(t_end, "release")
                self.q[5] = width_to_pct(w_set)
                return
            closing = d - w_set
            self.max_closing = closing if self.max_closing is None else max(self.max_closing, closing)
            w, f = jaw_width(props, w_set)
            mode = crushed(props, w, f)
            if mode is not None:
                self.crush_mode = mode
                self.cap_state = "falling"
                out = forward_kinematics(self.q)["tool_dir"]
                self.cap_vel = (tool - tool_prev) / dt + np.array([0.25 * math.copysign(1.0, out[0] or 1.0), 0.0, 0.35])
                self.force = 0.0
                self._emit(t_end, "crush", mode=mode, squeeze_mm=round(d - w, 3), force_n=round(f, 3),
                           setpoint_pct=round(self.setpoint, 3))
                sounds.append(("crush", 0.0))
                self.q[5] = width_to_pct(w_set)
                return
            self.force = f
            self.q[5] = width_to_pct(w)
        else:
            self.force = 0.0
            self.q[5] = width_to_pct(w_set)

    def tilt_deg(self) -> float:
        """The cap's tilt from upright (deg)."""
        return math.degrees(math.acos(float(np.clip(self.axis[2], -1.0, 1.0))))

    def phase(self) -> str:
        if self.tilt_deg() >= 10.0:
            return "tilt"
        return "lift" if self.cap[2] - CAP_HEIGHT / 2 < 0.03 else "carry"

    def _move_cap(self, tool, t_end, sounds) -> None:
        """The held cap moves with the jaws (and may slip); a released, dropped or crushed one falls."""
        dt = self.dt
        if self.cap_state == "held":
            frame = gripper_frame(self.q)
            self.cap = tool + frame @ self._local[0]
            self.axis = frame @ self._local[1]
            self.cap[2] = max(self.cap[2], CAP_HEIGHT / 2)  # the table stops a cap pushed into it
            self.peak_tilt = max(self.peak_tilt, self.tilt_deg())
            if not self.lifted and self.cap[2] > CAP_HEIGHT / 2 + 0.002:
                self.lifted = True
                w = pct_to_width(self.q[5])
                self.grasp = {"setpoint_pct": round(self.setpoint, 3), "jaw_mm": round(w, 3),
                              "closing_mm": round(self.props.diameter_mm - pct_to_width(self.setpoint), 3),
                              "squeeze_mm": round(self.props.diameter_mm - w, 3), "force_n": round(self.force, 3),
                              "need_n": round(self.props.hold_n, 3), "margin": round(self.force / self.props.hold_n, 3)}
                self._emit(t_end, "lift_off", **self.grasp)
            if self.lifted:
                self._check_slip(t_end, sounds)
        elif self.cap_state == "falling":
            self.cap_vel[2] -= GRAVITY * dt
            self.cap = self.cap + self.cap_vel * dt
            floor = surface_z(self.cap[0], self.cap[1]) + CAP_HEIGHT / 2
            if self.cap[2] <= floor:
                speed = float(-self.cap_vel[2])
                self.cap[2] = floor
                self.cap_vel[:] = 0.0
                self.cap_state = "resting"
                self.landed_in = bin_at(self.cap[0], self.cap[1]) or ("table" if floor > 0 else "floor")
                self._emit(t_end, "cap_landed", where=self.landed_in, speed_m_s=round(speed, 4))
                sounds.append(("land", speed))
                if self.screw_state == "in_cap":  # the screw comes out where the cap lands
                    self._screw_lands(t_end, self.cap.copy(), speed, sounds)
        self._move_screw(t_end, sounds)

    def _check_slip(self, t_end, sounds) -> None:
        dt = self.dt
        acc = (self.cap - 2 * self.cap_prev + self._cap_hist[1]) / (dt * dt)
        need = hold_need(self.props, float(np.linalg.norm(acc)), self.tilt_deg())
        margin = self.force / need
        phase = self.phase()
        if margin < 1.0:
            self.slips[phase] += 1
            self.dropped_in = phase
            self.cap_state = "falling"
            self.cap_vel = (self.cap - self.cap_prev) / dt
            self.force = 0.0
            self._emit(t_end, "slip", phase=phase, dropped=True, margin=round(margin, 3))
            sounds.append(("slip_drop", 0.0))
        elif margin < SLIP_MARGIN and phase not in self._crept:
            self._crept.add(phase)
            self.slips[phase] += 1
            self._emit(t_end, "slip", phase=phase, dropped=False, margin=round(margin, 3))
            sounds.append(("creep", 0.0))

    def _move_screw(self, t_end, sounds) -> None:
        dt = self.dt
        if self.screw_state == "in_cap" and self.cap_state == "held" and self.tilt_deg() > self.props.pour_tilt_deg:
            mouth = self.cap + self.axis * CAP_HEIGHT / 2
            self.screw_state = "falling"
            self.screw_pos = mouth
            self.screw_vel = (self.cap - self.cap_prev) / dt + 0.08 * self.axis
            self._emit(t_end, "pour", tilt_deg=round(self.tilt_deg(), 2))
            sounds.append(("slide_out", 0.0))
        elif self.screw_state == "falling":
            self.screw_vel[2] -= GRAVITY * dt
            self.screw_pos = self.screw_pos + self.screw_vel * dt
            floor = surface_z(self.screw_pos[0], self.screw_pos[1])
            if self.screw_pos[2] <= floor:
                self._screw_lands(t_end, self.screw_pos, float(-self.screw_vel[2]), sounds)

    def _screw_lands(self, t_end, pos, speed, sounds) -> None:
        floor = surface_z(pos[0], pos[1])
        self.screw_state = "landed"
        self.screw_pos = np.array([pos[0], pos[1], floor])
        self.screw_in = bin_at(pos[0], pos[1]) or ("table" if floor == 0.0 else "floor")
        self._emit(t_end, "screw_landed", where=self.screw_in, speed_m_s=round(speed, 4))
        sounds.append(("screw_land", speed))

    def _listen(self, tool, t_start, sounds) -> tuple[np.ndarray, int]:
        """The step's samples: screw rattle, the pad's contact sounds, room sounds, servo noise."""
        mic, dt = self.mic, self.dt
        start, stop = self.samples_before_step(self.k - 1), self.samples_before_step(self.k)
        self._cap_hist = [self._cap_hist[1], self.cap_prev.copy()]
        if not self.audio_on:
            return np.zeros((stop - start, 1), np.int16), start
        held = self.cap_state == "held"
        cap_acc = (self.cap - 2 * self._cap_hist[1] + self._cap_hist[0]) / (dt * dt)
        if self.screw_state == "in_cap":
            # The screw rattles in the cap's own frame: gravity and the cap's acceleration turned into it.
            frame = gripper_frame(self.q) if held else np.eye(3)
            z = self.axis
            x = np.cross(frame[:, 0], z) if held else np.array([1.0, 0.0, 0.0])
            x = x / (np.linalg.norm(x) + 1e-12)
            y = np.cross(z, x)
            g_eff = np.array([0.0, 0.0, -GRAVITY]) - cap_acc
            local = np.array([g_eff @ x, g_eff @ y, g_eff @ z])
            fake = np.array([-local[0], -local[1], -GRAVITY - local[2]])
            coupling = coupling_to_mic(held, float(np.linalg.norm(self.cap - tool)))
            for t_imp, v in self.screw.step(fake, dt, substeps=20):
                click, amp = self.screw.click(mic, v, coupling)
                mic.add(int(t_imp * self.audio_rate), click)
                self.n_impacts += 1
                self._emit(t_start + int(t_imp * 1e9), "rattle_impact", speed_m_s=round(v, 4), amplitude=round(amp, 4))
        pad, n = self.pad, stop - start
        rising = max(self.force - self._force_prev, 0.0) / PRESS_FULL_N_PER_STEP if held else 0.0
        for kind, strength in sounds:
            pairs = {"touch": lambda: pad.touch(strength, self.props.stiffness_n_mm), "crush": pad.crush,
                     "slip_drop": lambda: pad.slip(True), "creep": lambda: pad.slip(False),
                     "slide_out": lambda: pad.slide_out(self.screw.loudness),
                     "screw_land": lambda: pad.screw_lands(self.screw.loudness, self.screw.ring_hz, strength),
                     "land": lambda: mic.contact_sound("land", strength)}[kind]()
            for delay, signal in pairs:
                mic.add(delay, signal)
        if held and rising > 0.0:
            mic.add(0, pad.press(n, self.force, rising, self.props.stiffness_n_mm))
            for delay, signal in pad.creaks(n, self.force, rising):
                mic.add(delay, signal)
        for t, signal in self.room.due(start, stop):
            mic.add(t - start, signal)
        velocity = (self.q - self.q_prev) / dt
        pcm = mic.block(n, velocity, held, float(np.linalg.norm(cap_acc)) if held else 0.0)
        return to_int16(pcm)[:, None], start

    # -------------------------------------------------------------- results
    def outcome(self) -> str | None:
        """``crushed`` / ``slipped`` (the cap left the jaws), ``poured`` (the screw in the target, the cap
        held), ``spilled`` (the screw elsewhere, the cap held); None while undecided."""
        if self.crush_mode is not None:
            return "crushed"
        if self.dropped_in is not None:
            return "slipped"
        if self.screw_state == "landed":
            return "poured" if self.screw_in == TARGET and self.cap_state == "held" else "spilled"
        return None

    def failure(self) -> str | None:
        """Why an episode failed: ``grasp_missed`` (never held the cap), ``crushed``, ``slipped``,
        ``spilled``, ``released`` (let go without a slip), ``no_pour`` (held, never poured); None on success."""
        if self.success():
            return None
        out = self.outcome()
        if out in ("crushed", "slipped", "spilled"):
            return out
        if self.grasp_count == 0:
            return "grasp_missed"
        return "released" if self.cap_state != "held" else "no_pour"

    def success(self) -> bool:
        """The screw rests in the target container and the jaws still hold the cap."""
        return self.screw_state == "landed" and self.screw_in == TARGET and self.cap_state == "held"

    def done(self) -> bool:
        """Decided: the screw landed and the cap is not in the air."""
        return self.screw_state == "landed" and self.cap_state != "falling"

    @property
    def correct_bin(self) -> str:
        return TARGET

    def summary(self) -> dict:
        """JSON-able: outcome, failure, success, the grasp at lift-off, slips per phase, peak tilt, the cap."""
        return {"outcome": self.outcome() or "none", "failure": self.failure(), "success": self.success(),
                "grasped": self.grasp_count > 0, "grasp": self.grasp, "slips": dict(self.slips),
                "max_closing_mm": None if self.max_closing is None else round(self.max_closing, 3),
                "dropped_in": self.dropped_in, "crush": self.crush_mode, "peak_tilt_deg": round(self.peak_tilt, 2),
                "screw_in": self.screw_in, "cap_landed_in": self.landed_in, "steps": self.k,
                "impacts": int(self.n_impacts), "cap": self.props.to_dict()}

    # -------------------------------------------------------------- drawing
    def _render(self, q: np.ndarray, cap: np.ndarray) -> np.ndarray:
        axis = gripper_frame(q) @ self._local[1] if self.cap_state == "held" else self.axis
        return self.renderer.draw_pour(q, cap, axis)
