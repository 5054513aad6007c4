"""``miccheck listen``'s logic on fake streams (sans-IO, milliseconds), and the session path on a generated
microphone with an injected classifier (real threads, a real HDF5 episode)."""
from __future__ import annotations

import numpy as np
import pytest

from miccheck_data import Dataset, EpisodeReader
from miccheck_data.validate import validate_episode
from recorders.audio import GeneratedAudioSource
from recorders.listen import ContactGate, ListeningHook, StreamListener, format_prediction
from recorders.listen_cli import listen, load_classifier

NS = 1_000_000_000
SR = 1000  # 1 sample = 1 ms: positions read as milliseconds


class Recorder:
    """A classifier that keeps every window it is given; 'loud' when the newest quarter has energy."""

    class_names = ("quiet", "loud")
    blank_label = "quiet"

    def __init__(self, window_s=0.1, sample_rate=SR):
        self.window_s, self.sample_rate = window_s, sample_rate
        self.windows = []

    def predict(self, window):
        self.windows.append(window.copy())
        tail = window[-len(window) // 4:, 0].astype(float)
        loud = float(np.mean(tail ** 2)) > 1e4
        return np.array([0.1, 0.9]) if loud else np.array([0.8, 0.2])


class StepClock:
    def __init__(self, t=10 * NS):
        self.t = t

    def __call__(self):
        self.t += 1_000_000  # every reading 1 ms later: a classifier call "takes" 1 ms
        return self.t


def ramp(n, start=0):
    return (np.arange(start, start + n) % 30000).astype(np.int16)[:, None]


def test_hops_follow_the_sample_count_and_windows_are_the_newest_samples():
    c = Recorder()
    lis = StreamListener(c, SR, hop_s=0.025, clock=StepClock())
    preds = []
    for k in range(0, 300, 10):  # 10-sample blocks
        preds += lis.push(ramp(10, k), position=k)
    assert [p.end_position for p in preds] == list(range(100, 301, 25))  # first a full window, then every hop
    for p, w in zip(preds, c.windows):
        assert np.array_equal(w[:, 0], np.arange(p.end_position - 100, p.end_position))
    assert lis.skipped == 0 and lis.gap_samples == 0


def test_a_burst_classifies_only_the_newest_boundary():
    c = Recorder()
    lis = StreamListener(c, SR, hop_s=0.025)
    assert lis.push(ramp(100), position=0)[0].end_position == 100
    preds = lis.push(ramp(120, 100), position=100)  # a stalled reader catches up: boundaries 125..200 inside
    assert [p.end_position for p in preds] == [200]
    assert lis.skipped == 3
    assert np.array_equal(c.windows[-1][:, 0], np.arange(100, 200))
    assert [p.end_position for p in lis.push(ramp(5, 220), position=220)] == [225]


def test_lost_samples_are_silence_in_the_window():
    c = Recorder()
    lis = StreamListener(c, SR, hop_s=0.05)
    lis.push(ramp(100), position=0)
    preds = lis.push(ramp(30, 130), position=130)  # positions 100..129 never arrived
    assert lis.gap_samples == 30
    assert [p.end_position for p in preds] == [150]
    w = c.windows[-1][:, 0]
    assert np.array_equal(w[:50], np.arange(50, 100)) and not w[50:80].any() and np.array_equal(w[80:], np.arange(130, 150))


def test_times_come_from_the_lower_envelope_of_arrivals_and_latency_is_counted():
    true_t0 = 50 * NS  # host time of position 0
    rng = np.random.default_rng(0)
    clock = StepClock(t=60 * NS)
    lis = StreamListener(Recorder(), SR, hop_s=0.05, clock=clock)
    preds = []
    for k in range(0, 400, 10):
        end_ns = true_t0 + (k + 10) * NS // SR
        delay = int(rng.uniform(0, 8e6)) if k % 50 else 0  # scheduling only ever delays a callback
        preds += lis.push(ramp(10, k), position=k, arrival_ns=end_ns + delay)
    assert lis.time_of(0) == true_t0
    p = preds[-1]
    assert p.end_ns == true_t0 + p.end_position * NS // SR
    assert p.decided_ns > p.end_ns and p.compute_ms == pytest.approx(1.0)
    assert p.latency_ms == pytest.approx((p.decided_ns - p.end_ns) / 1e6)


def test_onset_to_label_latency_on_a_fake_stream_is_within_a_hop():
    """A loud stretch from position 1234: the first 'loud' answer ends within one hop after it."""
    lis = StreamListener(Recorder(window_s=0.2), SR, hop_s=0.02)
    x = np.zeros(3000, dtype=np.int16)
    x[1234:1734] = 3000
    preds = []
    for k in range(0, 3000, 10):
        preds += lis.push(x[k:k + 10, None], position=k)
    first_loud = next(p for p in preds if p.label == "loud")
    assert 1234 < first_loud.end_position <= 1234 + 20 + 50  # a hop, plus the quarter window it needs
    assert [p.label for p in preds if 1800 <= p.end_position <= 1900] == ["quiet"] * 6  # the tail has left


def test_contact_gate_adapts_and_holds():
    g = ContactGate(on_db=12, off_db=6, hold_s=0.05, rise_db_per_s=3)
    states = [g.update(-60.0, 0.01) for _ in range(50)]
    assert not any(states) and g.floor_db == -60.0
    assert g.update(-30.0, 0.01)  # a tap
    assert g.update(-57.0, 0.01) and g.update(-57.0, 0.01)  # hysteresis: still within the hold
    assert not any([g.update(-58.0, 0.01) for _ in range(5)][-1:])
    # A slowly rising hum: the floor follows (3 dB/s at most), it never becomes a contact.
    assert not any(g.update(-60.0 + 2.0 * t / 100, 0.01) for t in range(300))
    assert not g.update(-100.0, 0.01)  # a much quieter input: the floor drops at once
    assert g.floor_db == -100.0
    floor = g.floor_db
    assert not g.update(-120.0, 0.01) and g.floor_db == floor  # digital zeros: no signal, the floor stays
    assert not g.update(-80.0, 0.01)  # 20 dB over the floor, but below min_dbfs (-70)
    assert g.update(-60.0, 0.01)
    assert not ContactGate(min_dbfs=-70).update(-80.0, 0.01) and not ContactGate().contact


def test_level_and_contact_reach_the_prediction_and_the_line():
    lis = StreamListener(Recorder(), SR, hop_s=0.05)
    x = np.full((100, 1), 100, np.int16)
    lis.push(x, position=0)
    x2 = np.full((100, 1), 10000, np.int16)  # the level is of the newest 0.1 s
    (p,) = lis.push(x2, position=100)
    assert p.contact and p.level_dbfs == pytest.approx(20 * np.log10(10000 / 32768), abs=0.01)
    line = format_prediction(p, lis.level_dbfs, lis.gate.contact, elapsed_s=1.5)
    assert "loud" in line and "p=0.90" in line and "-10.3 dBFS" in line and "contact" in line
    assert "no contact" in format_prediction(None, -80.0, False)
    assert p.event_data()["label"] == "loud" and p.event_data()["end_position"] == 200


class Level48k(Recorder):
    def __init__(self):
        super().__init__(window_s=0.2, sample_rate=48_000)


def test_listen_records_an_audio_episode_with_prediction_events(tmp_path):
    """The session path: a generated 48 kHz mic (real pacing thread), an injected classifier, real HDF5."""
    rate = 48_000

    def gen(start, n):  # silence, then a loud second from 0.6 s
        t = np.arange(start, start + n)
        return np.where((t >= int(0.6 * rate)) & (t < int(1.2 * rate)), 0.5 * np.sin(t * 0.3), 0.0)

    mic = GeneratedAudioSource(gen, sample_rate=rate, lookahead_s=0.05)
    ds = Dataset.create(tmp_path / "ds")
    hook, result = listen(mic, Level48k(), hop_s=0.1, seconds=1.6, dataset=ds, labels={"classifier": "fake"})
    assert result.saved and result.end_reason == "completed"
    errors = [p for p in validate_episode(result.path) if p.level == "error"]
    assert not errors, errors
    ep = EpisodeReader(result.path)
    try:
        events = ep.events("prediction")
        assert ep.labels["interaction"] == "listen" and ep.labels["classifier"] == "fake"
        assert abs(ep.audio("pin_mic").n_samples / rate - 1.6) < 0.1
    finally:
        ep.close()
    assert len(events) >= 10  # hops of 0.1 s over ~1.6 s, the first after a 0.2 s window
    times = [e.time_ns for e in events]
    assert times == sorted(times)
    labels = [e.data["label"] for e in events]
    assert "loud" in labels and labels[0] == "quiet" and labels[-1] == "quiet"
    assert all(set(e.data) >= {"label", "probability", "contact", "level_dbfs", "latency_ms"} for e in events)
    assert len(hook.history) == len(events)


def test_no_classifier_entry_point_for_a_folder_is_a_clear_error(tmp_path):
    from miccheck_data.errors import MicCheckError

    (tmp_path / "notarun").mkdir()
    with pytest.raises(MicCheckError, match="not a classifier run"):
        load_classifier(tmp_path / "notarun")
    with pytest.raises(MicCheckError, match="no miccheck.classifiers entry point 'nope'"):
        load_classifier(tmp_path / "notarun", name="nope")


def test_listen_cli_errors_exit_2(tmp_path):
    import subprocess
    import sys

    def run(*args):
        return subprocess.run([sys.executable, "-m", "miccheck_data.cli", "listen", *args], capture_output=True,
                              text=True, timeout=120)

    r = run(str(tmp_path / "missing"), "--seconds", "1")
    assert r.returncode == 2 and "miccheck: error:" in r.stderr and "missing" in r.stderr, r.stderr
    r = run(str(tmp_path), "--hop", "-1")
    assert r.returncode == 2 and "--hop" in r.stderr


def test_listen_cli_finds_the_classifier_entry_point_and_names_a_missing_mic(tmp_path):
    """Through the ``miccheck.classifiers`` entry point (registered for the subprocess when the installed
    metadata predates it): an untrained Mel-CNN run loads, and an input that does not exist is exit 2."""
    import subprocess
    import sys

    torch = pytest.importorskip("torch")
    pytest.importorskip("sounddevice")
    from listen_helpers import classifier_entry_point_env
    from miccheck_data.features import LogMelConfig
    from miccheck_models.melcnn.config import MelCNNConfig
    from miccheck_models.melcnn.model import MelCNN

    torch.manual_seed(0)
    run = MelCNN(MelCNNConfig(class_names=["a", "b"], features=LogMelConfig(n_fft=512, hop_length=256, n_mels=16)))
    run.save_pretrained(tmp_path / "run")
    r = subprocess.run([sys.executable, "-m", "miccheck_data.cli", "listen", str(tmp_path / "run"), "--mic",
                        "no-such-microphone-xyz", "--seconds", "1"], capture_output=True, text=True, timeout=120,
                       env=classifier_entry_point_env(tmp_path))
    assert r.returncode == 2, r.stderr
    assert "miccheck: error: listen:" in r.stderr and "no-such-microphone-xyz" in r.stderr, r.stderr
