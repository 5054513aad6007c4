"""The sound-sorting microphone: a pin mic in the gripper, the screw that rattles in the cap, contact sounds.

Everything is synthesised in float full-scale units (1.0 = int16 full scale, see ``..pin_mic``) and
converted once per control step. Transients (clicks, thuds) are written into a "pending" buffer that
reaches into the future, so a click that starts near the end of a step rings on into the next blocks
without any seam. The mic's capsule/codec high-pass (``..pin_mic.HighPass``, 30 Hz) and its gain act
on the sum. There is no mains hum here: the pin mic is battery powered and wireless (the materials
chain does add one).

What the mic hears, and at what level (peaks in dBFS before the per-episode mic gain of +-1.6 dB;
"per episode" draws come from the mic stream, which the condition never touches):

==========================  ==================  =================================================
sound                       level (dBFS)        what and why
==========================  ==================  =================================================
noise floor                 -56 .. -52 RMS      capsule and preamp self noise, gently pink
servo tones + broadband     up to about -30     gear mesh tone following each joint's speed, motor
                                                noise rising with speed and torque (acceleration);
                                                a per-episode servo level of -6..+6 dB (servo units
                                                and gear wear differ)
gear backlash ticks         -50 .. -28          when a joint's torque reverses (its acceleration
                                                changes sign: mid-move, and twice per shake cycle)
                                                the gear teeth cross their play and knock: metal
                                                gears ring at 2-4.5 kHz, like a small screw
gripper creaks              -50 .. -28          plastic jaws and pads stick-slip: 1-4 creaks as they
                                                settle on a grasp, then at a rate that grows with the
                                                held cap's acceleration (0.3-8 /s at 10 m/s^2)
hold hum                    about -50           the gripper servo stalled on the cap (120 Hz)
jaws on the cap             -15 / -26           grasp click, release tick
cap leaving the table       -45 .. -32          the rim scrapes off the table as it is lifted
cap pushed onto the table   up to -20           a held cap pressed into the table (a bad grasp)
cap landing, bounce, wall   -45 .. -30          heard through the air after release; a second
                                                smaller bounce, and a knock on the bin wall when it
                                                lands near one
room sounds                 -62 .. -25          ``room.RoomSounds``: knocks, clanks, bursts
screw impacts               -41 .. -6           ``Screw``: the condition, loud to near the floor's
                                                peaks (per-episode median click, 30 scenes)
==========================  ==================  =================================================
"""
from __future__ import annotations

import math

import numpy as np

from ..pin_mic import HighPass
from .world import GRAVITY, MAX_SPEED

_PENDING = 1 << 15      # samples of future audio kept (0.68 s at 48 kHz)
_CLICK_LEN = 2048       # samples synthesised per transient (43 ms at 48 kHz)
AIR_COUPLING = 0.06     # a contact mic hears airborne sound weakly: the cap off the gripper is quiet
RATTLE_SPEED_MIN = 0.015  # m/s: slower wall contacts make no audible click (and stop bouncing)
BACKLASH_ACC_REF = 3000.0  # deg/s^2: torque reversal at which a backlash tick has its episode's level

# Servo-to-mic coupling per joint: the wrist and gripper servos sit next to the mic.
_MOTOR_COUPLING = np.array([0.15, 0.25, 0.45, 1.0, 0.9, 1.0])
_MOTOR_TONE_HZ_PER_DEG_S = np.array([1.1, 1.3, 1.6, 2.0, 2.3, 1.8])  # gear-mesh tone vs joint speed


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


class GripperMic:
    """The pin mic in the gripper: noise floor + servo noise + creaks + transients, one control step at a time.

    ``rng`` is the episode's microphone stream (the same in both conditions); ``block`` returns the
    next samples as floats (full scale 1.0), ``add`` schedules a transient into them.
    """

    def __init__(self, rng: np.random.Generator, sample_rate: int):
        self.rng = rng
        self.sr = int(sample_rate)
        self.pending = np.zeros(_PENDING)
        self.phase = np.zeros(6)                 # gear-tone phase per joint (continuous across blocks)
        self.hum_phase = 0.0
        self.prev_vel = np.zeros(6)              # signed joint speeds (deg/s) at the end of the last block
        self.prev_acc = np.zeros(6)              # and accelerations (deg/s^2)
        self.prev_hold = 0.0
        self._env: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.t_click = np.arange(_CLICK_LEN) / self.sr
        self.highpass = HighPass(self.sr)
        # Per-episode microphone and arm character, the same in both conditions.
        self.gain = rng.uniform(0.83, 1.2)
        self.floor = rng.uniform(0.0015, 0.0025)
        self.servo_level = _loguniform(rng, 0.5, 2.0)           # -6 .. +6 dB
        self.backlash_level = _loguniform(rng, 0.003, 0.04)     # -50 .. -28 dBFS peak at the reference torque
        self.backlash_hz = rng.uniform(2000.0, 4500.0)
        self.creak_level = _loguniform(rng, 0.003, 0.04)        # -50 .. -28 dBFS peak
        self.creak_rate = _loguniform(rng, 0.3, 8.0)            # creaks/s at 10 m/s^2 of the held cap
        self.creak_hz = rng.uniform(900.0, 2500.0)

    def _envelopes(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """rfft magnitude shapes for n samples: (noise floor: gently pink, motor: low-passed)."""
        if n not in self._env:
            f = np.fft.rfftfreq(n, 1.0 / self.sr)
            floor = 1.0 / np.sqrt(1.0 + f / 400.0)
            motor = 1.0 / (1.0 + (f / 2500.0) ** 2)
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

    def creak(self, amplitude: float) -> np.ndarray:
        """A stick-slip creak of the jaw pads: a few ms of noise through a resonance near ``creak_hz``."""
        rng = self.rng
        n = int(rng.uniform(0.003, 0.015) * self.sr)
        f0 = self.creak_hz * rng.uniform(0.85, 1.15)
        t = np.arange(_CLICK_LEN) / self.sr
        y = np.sin(2 * np.pi * f0 * t + rng.uniform(0, 2 * np.pi)) * np.exp(-t / 0.004)
        y = np.convolve(rng.standard_normal(n) * np.hanning(n), y)[:_CLICK_LEN]
        y[-64:] *= np.linspace(1.0, 0.0, 64)
        return y * amplitude / (np.max(np.abs(y)) + 1e-12)

    def block(self, n: int, velocity: np.ndarray, holding: bool, cap_acc: float = 0.0) -> np.ndarray:
        """Next ``n`` samples (float), given signed joint speeds ``velocity`` (6,) deg/s at the end of
        this step, whether the jaws hold the cap and its acceleration ``cap_acc`` (m/s^2)."""
        rng = self.rng
        dt = n / self.sr
        env_floor, env_motor = self._envelopes(n)
        # Pin-mic noise floor: white noise shaped to a gentle pink slope.
        out = np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * env_floor, n) * self.floor
        # Servo noise: per joint a gear-mesh tone whose pitch follows its speed, plus
        # low-passed broadband noise rising with speed and torque; levels ramp over the block.
        ramp = np.arange(1, n + 1) / n
        speed, prev_speed = np.abs(velocity), np.abs(self.prev_vel)
        acc = (velocity - self.prev_vel) / dt
        s0, s1 = prev_speed / MAX_SPEED, speed / MAX_SPEED
        torque = np.minimum(np.abs(acc) / BACKLASH_ACC_REF, 1.5)
        loud = (s0 + s1) > 1e-4
        if np.any(loud):
            broadband = np.zeros(n)
            for j in np.flatnonzero(loud):
                level = (s0[j] + (s1[j] - s0[j]) * ramp) * _MOTOR_COUPLING[j]
                f_hz = 60.0 + _MOTOR_TONE_HZ_PER_DEG_S[j] * (prev_speed[j] + (speed[j] - prev_speed[j]) * ramp)
                ph = self.phase[j] + 2 * np.pi * np.cumsum(f_hz) / self.sr
                self.phase[j] = ph[-1] % (2 * np.pi)
                out += 0.020 * self.servo_level * level * (np.sin(ph) + 0.4 * np.sin(2 * ph) + 0.2 * np.sin(3 * ph))
                broadband += level + 0.3 * torque[j] * _MOTOR_COUPLING[j]
            out += 0.010 * self.servo_level * broadband * np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * env_motor, n)
        # Gear backlash: a joint whose acceleration changes sign knocks its teeth across their play.
        flips = np.flatnonzero((np.sign(acc) * np.sign(self.prev_acc) < 0) & (np.abs(acc - self.prev_acc) > 50.0))
        for j in flips.tolist():
            amp = self.backlash_level * _MOTOR_COUPLING[j] * math.sqrt(min(abs(acc[j] - self.prev_acc[j]) / (2 * BACKLASH_ACC_REF), 1.5))
            f0 = self.backlash_hz * rng.uniform(0.95, 1.05)
            self.add(int(rng.integers(0, n)), self.modal(rng, [f0, 1.6 * f0, 2.7 * f0], [0.003, 0.002, 0.0015],
                                                          [1.0, 0.6, 0.4], amp * rng.uniform(0.6, 1.4)))
        # Creaks of the jaws under the held cap's inertial load.
        lam = self.creak_rate * min(cap_acc / 10.0, 3.0) * dt if holding else 0.0
        for _ in range(int(rng.poisson(lam))):
            self.add(int(rng.integers(0, n)), self.creak(self.creak_level * rng.uniform(0.3, 1.0)))
        # A gripper servo stalled on the cap hums a little (both conditions: it holds the same cap).
        hold = 1.0 if holding else 0.0
        if hold or self.prev_hold:
            level = self.prev_hold + (hold - self.prev_hold) * ramp
            ph = self.hum_phase + 2 * np.pi * 120.0 * np.arange(1, n + 1) / self.sr
            self.hum_phase = ph[-1] % (2 * np.pi)
            out += 0.003 * level * (np.sin(ph) + 0.5 * np.sin(3 * ph))
        self.prev_vel, self.prev_acc, self.prev_hold = velocity.copy(), acc, hold
        # Transients scheduled earlier (and those added for this step).
        out += self.pending[:n]
        self.pending[:-n] = self.pending[n:]
        self.pending[-n:] = 0.0
        return self.highpass.process(out) * self.gain

    def contact_sound(self, kind: str, strength: float) -> list[tuple[int, np.ndarray]]:
        """The transients of a gripper or cap event, drawn from the microphone's stream, as
        (delay in samples, signal) pairs. ``grasp`` (with the jaws' settling creaks), ``release``,
        ``lift`` (the cap leaving the table), ``press`` (a held cap pushed onto the table, ``strength``
        its speed in m/s), ``land`` / ``land_wall`` (the cap landing, ``strength`` its speed in m/s;
        ``land_wall`` also knocks on a bin wall), the last three heard through the air."""
        rng, sr = self.rng, self.sr
        if kind == "grasp":      # plastic jaws closing on a plastic cap, then the pads settle
            out = [(0, self.modal(rng, [900.0, 2100.0, 3900.0], [0.008, 0.005, 0.003], [1.0, 0.6, 0.3], 0.18))]
            for _ in range(int(rng.integers(1, 5))):
                out.append((int(rng.uniform(0.02, 0.4) * sr), self.creak(self.creak_level * rng.uniform(0.3, 1.0))))
            return out
        if kind == "release":    # jaws letting go: a faint tick
            return [(0, self.modal(rng, [1100.0, 2600.0], [0.004, 0.003], [1.0, 0.5], 0.05))]
        if kind == "lift":       # the rim leaving the table: a soft scrape, through the jaws
            return [(0, self.creak(_loguniform(rng, 0.0056, 0.025)))]
        if kind == "press":      # the held cap pushed onto the table: a thud through the jaws
            amp = min(0.1, 0.02 + 0.5 * strength)
            return [(0, self.modal(rng, [250.0, 700.0, 1600.0], [0.012, 0.006, 0.004], [1.0, 0.5, 0.3], amp))]
        # the cap landing (and bouncing once), heard through the air
        amp = min(1.0, 0.4 + strength) * AIR_COUPLING * 2.0 * rng.uniform(0.5, 1.2)
        land = [180.0, 420.0, 1100.0], [0.025, 0.015, 0.008], [1.0, 0.6, 0.3]
        out = [(0, self.modal(rng, *land, amp)),
               (int(rng.uniform(0.03, 0.08) * sr), self.modal(rng, *land, amp * rng.uniform(0.15, 0.4)))]
        if kind == "land_wall":  # the rim hit the bin wall on the way down
            out.append((int(rng.uniform(0.0, 0.01) * sr),
                        self.modal(rng, [320.0, 850.0, 2100.0], [0.015, 0.008, 0.004], [1.0, 0.6, 0.3], 0.6 * amp)))
        return out


class Screw:
    """A screw rattling inside the cap: a point mass in a closed cylinder moving with the cap.

    In the cap's (non-rotating) frame the screw feels gravity minus the cap's
    acceleration. When the cap's acceleration reverses (a shake) the screw flies
    across the free play and hits the wall: each wall or floor/lid contact faster
    than ``RATTLE_SPEED_MIN`` is an impact, returned with its speed. Slower
    contacts are inelastic, so a screw lying in a still cap stays silent.

    Screws differ (per episode, from the screw's own stream): mass 0.15-3 g (log-uniform: an M2x4 to
    an M4x16), and the cap's inside from bare hard plastic to a felt or foam liner (``damping``
    0.2-1, log-uniform). The click's amplitude goes with the impulse, ``m^0.7 v``, times the
    damping; its ring falls with size (``ring_hz`` about 3.3 kHz at 1 g, ``m^-1/3``); restitution
    0.2-0.6. Held, an episode's median click peaks between -41 dBFS (a light screw in a lined cap:
    at the noise floor's peaks, hidden by servo noise and creaks) and -6 dBFS (a heavy one in a bare
    cap); measured over scenes (500, 0..29), p10 / median / p90 -33 / -22 / -8 dBFS.
    """

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        # Per-episode screw and cap: mass, liner, free play, bounciness, friction, ring pitch.
        self.mass_g = _loguniform(rng, 0.15, 3.0)
        self.damping = _loguniform(rng, 0.2, 1.0)
        self.r_free = rng.uniform(0.006, 0.009)     # radial play of the screw's centre (m)
        self.h_free = rng.uniform(0.004, 0.007)     # vertical play (m)
        self.restitution = rng.uniform(0.20, 0.60)
        self.friction = rng.uniform(0.25, 0.40)
        self.ring_hz = min(3300.0 * self.mass_g ** (-1.0 / 3.0) * rng.uniform(0.9, 1.1), 9000.0)
        self.loudness = self.mass_g ** 0.7 * self.damping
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
        amp = min(0.7, 0.60 * coupling * self.loudness * min(speed / 0.5, 1.6) * rng.uniform(0.7, 1.3))
        f0 = self.ring_hz * rng.uniform(0.97, 1.03)
        click = mic.modal(rng, [f0, 1.73 * f0, 2.56 * f0, 3.41 * f0, 1250.0],
                          [0.012, 0.008, 0.005, 0.003, 0.004], [1.0, 0.7, 0.5, 0.3, 0.4], amp)
        return click, amp


def coupling_to_mic(grasped: bool, distance_m: float) -> float:
    """How well the mic hears the cap: fully through the jaws while held, else weakly through the air,
    falling off beyond 0.1 m (``distance_m``: cap to tool point)."""
    return 1.0 if grasped else AIR_COUPLING * min(1.0, 0.1 / max(distance_m, 0.1))
