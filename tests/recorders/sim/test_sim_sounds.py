"""The sounds that make the simulated tasks hard: the shared mic high-pass, the room's random events, the
range of screws, and the servo and gripper sounds that follow the motion (recorders.sim.pin_mic,
recorders.sim.sound_sorting.room / acoustics)."""
from __future__ import annotations

import numpy as np

from recorders.sim.pin_mic import HighPass
from recorders.sim.sound_sorting.acoustics import GripperMic, Screw
from recorders.sim.sound_sorting.room import CHUNK_S, RoomSounds

SR = 48000


def _gain_db(f_hz: float) -> float:
    t = np.arange(2 * SR) / SR
    x = np.sin(2 * np.pi * f_hz * t)
    y = HighPass(SR).process(x)
    return 20 * np.log10(np.std(y[SR:]) / np.std(x[SR:]))


def test_high_pass_removes_sub_20_hz_and_keeps_the_audio_band():
    assert _gain_db(10.0) < -18 and _gain_db(30.0) < -5 and _gain_db(1000.0) > -0.1
    assert abs(HighPass(SR).process(np.ones(SR))[-100:]).max() < 1e-6  # DC gone


def test_high_pass_in_blocks_equals_the_whole_stream():
    x = np.random.default_rng(0).standard_normal(7000)
    h = HighPass(SR)
    pieces = np.concatenate([h.process(x[:960]), h.process(x[960:961]), h.process(x[961:5000]), h.process(x[5000:])])
    np.testing.assert_allclose(pieces, HighPass(SR).process(x), atol=1e-12)


def test_room_sounds_follow_the_sample_clock_not_the_questions():
    whole = RoomSounds(np.random.default_rng(3), SR).due(0, int(2.5 * CHUNK_S * SR))
    room = RoomSounds(np.random.default_rng(3), SR)
    step = 960
    pieces = [ev for s in range(0, int(2.5 * CHUNK_S * SR), step) for ev in room.due(s, s + step)]
    assert [t for t, _ in pieces] == [t for t, _ in whole] and len(whole) > 0
    for (_, a), (_, b) in zip(pieces, whole):
        np.testing.assert_array_equal(a, b)
    late = RoomSounds(np.random.default_rng(3), SR).due(int(CHUNK_S * SR), int(2 * CHUNK_S * SR))
    assert [t for t, _ in late] == [t for t, _ in whole if CHUNK_S * SR <= t < 2 * CHUNK_S * SR]


def test_room_event_rates_and_levels_vary_between_episodes():
    rates = [RoomSounds(np.random.default_rng(s), SR).rate_hz for s in range(40)]
    assert 0.1 <= min(rates) < 0.2 and 0.7 < max(rates) <= 1.0
    peaks = [np.abs(sig).max() for s in range(10) for _, sig in RoomSounds(np.random.default_rng(s), SR).due(0, 60 * SR)]
    assert 20 * np.log10(min(peaks)) < -50 and 20 * np.log10(max(peaks)) > -32


def test_screws_range_from_loud_to_near_the_noise_floor():
    screws = [Screw(np.random.default_rng(s)) for s in range(200)]
    loud = np.array([s.loudness for s in screws])
    assert 20 * np.log10(loud.max() / loud.min()) > 25  # more than 25 dB between the loudest and the quietest
    masses = np.array([s.mass_g for s in screws])
    rings = np.array([s.ring_hz for s in screws])
    assert np.corrcoef(np.log(masses), np.log(rings))[0, 1] < -0.9  # small screws ring higher


def test_servo_noise_follows_speed_and_torque_reversals():
    def level(velocities, holding=False, cap_acc=0.0, seed=1):
        mic = GripperMic(np.random.default_rng(seed), SR)
        out = [mic.block(960, np.asarray(v, float), holding, cap_acc) for v in velocities]
        return float(np.mean(np.concatenate(out[2:]) ** 2))

    still = level([np.zeros(6)] * 20)
    steady = level([np.full(6, 100.0)] * 20)
    shake = level([np.full(6, 100.0 * (-1) ** (k // 4)) for k in range(20)])  # reversals every 4 steps
    assert steady > 3 * still and shake > steady
    held = level([np.zeros(6)] * 40, holding=True, cap_acc=10.0)
    assert held > still  # the hold hum and creaks of the jaws under load


def test_servo_and_creak_levels_differ_between_episodes():
    mics = [GripperMic(np.random.default_rng(s), SR) for s in range(60)]
    for attr in ("servo_level", "backlash_level", "creak_level", "creak_rate"):
        v = np.array([getattr(m, attr) for m in mics])
        assert v.max() / v.min() > 3, attr
