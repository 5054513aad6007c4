"""The sound-sorting microphone: a pin mic in the gripper, the screw that rattles in the cap, contact sounds.

Everything is synthesised in float full-scale units (1.0 = int16 full scale, see ``..pin_mic``) and
converted once per control step. Transients (clicks, thuds) are written into a "pending" buffer that
reaches into the future, so a click that starts near the end of a step rings on into the next blocks
without any seam.
"""
from __future__ import annotations

import math

import numpy as np

from .world import GRAVITY, MAX_SPEED

_PENDING = 1 << 14      # samples of future audio kept (0.34 s at 48 kHz)
_CLICK_LEN = 2048       # samples synthesised per transient (43 ms at 48 kHz)
AIR_COUPLING = 0.06     # a contact mic hears airborne sound weakly: the cap off the gripper is quiet
RATTLE_SPEED_MIN = 0.015  # m/s: slower wall contacts make no audible click (and stop bouncing)

# Servo-to-mic coupling per joint: the wrist and gripper servos sit next to the mic.
_MOTOR_COUPLING = np.array([0.15, 0.25, 0.45, 1.0, 0.9, 1.0])
_MOTOR_TONE_HZ_PER_DEG_S = np.array([1.1, 1.3, 1.6, 2.0, 2.3, 1.8])  # gear-mesh tone vs joint speed


class GripperMic:
    """The pin mic in the gripper: noise floor + servo noise + transients, one control step at a time.

    ``rng`` is the episode's microphone stream (the same in both conditions); ``block`` returns the
    next samples as floats (full scale 1.0), ``add`` schedules a transient into them.
    """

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

    def contact_sound(self, kind: str, strength: float) -> np.ndarray:
        """The transient of a gripper event (``grasp``, ``release``) or the cap landing (``land``, ``strength``
        its speed in m/s), drawn from the microphone's stream."""
        if kind == "grasp":      # plastic jaws closing on a plastic cap
            return self.modal(self.rng, [900.0, 2100.0, 3900.0], [0.008, 0.005, 0.003], [1.0, 0.6, 0.3], 0.18)
        if kind == "release":    # jaws letting go: a faint tick
            return self.modal(self.rng, [1100.0, 2600.0], [0.004, 0.003], [1.0, 0.5], 0.05)
        # the cap landing, heard through the air
        return self.modal(self.rng, [180.0, 420.0, 1100.0], [0.025, 0.015, 0.008], [1.0, 0.6, 0.3],
                          min(1.0, 0.4 + strength) * AIR_COUPLING * 2.0)


class Screw:
    """A screw rattling inside the cap: a point mass in a closed cylinder moving with the cap.

    In the cap's (non-rotating) frame the screw feels gravity minus the cap's
    acceleration. When the cap's acceleration reverses (a shake) the screw flies
    across the free play and hits the wall: each wall or floor/lid contact faster
    than ``RATTLE_SPEED_MIN`` is an impact, returned with its speed. Slower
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
        v_min = max(RATTLE_SPEED_MIN, 2.0 * math.sqrt(ax * ax + ay * ay + az * az) * h)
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

    def click(self, mic: GripperMic, speed: float, coupling: float) -> tuple[np.ndarray, float]:
        """The metallic click of one impact at ``speed`` m/s, heard with ``coupling``: (samples, amplitude)."""
        rng = self.rng
        amp = 0.30 * coupling * self.loudness * min(speed / 0.5, 1.6) * rng.uniform(0.7, 1.3)
        f0 = self.ring_hz * rng.uniform(0.97, 1.03)
        click = mic.modal(rng, [f0, 1.73 * f0, 2.56 * f0, 3.41 * f0, 1250.0],
                          [0.012, 0.008, 0.005, 0.003, 0.004], [1.0, 0.7, 0.5, 0.3, 0.4], amp)
        return click, amp


def coupling_to_mic(grasped: bool, distance_m: float) -> float:
    """How well the mic hears the cap: fully through the jaws while held, else weakly through the air,
    falling off beyond 0.1 m (``distance_m``: cap to tool point)."""
    return 1.0 if grasped else AIR_COUPLING * min(1.0, 0.1 / max(distance_m, 0.1))
