"""``miccheck listen``: what the pin mic hears, labelled live by a trained classifier.

    miccheck listen RUN [--mic NAME] [--hop 0.25] [--seconds S] [--record OUT]

The microphone is read through PortAudio (:class:`~recorders.audio.MicrophoneStream`); every ``--hop`` seconds
of samples the newest window goes to the classifier, and one live line shows the label, its probability,
the input level in dBFS, the contact state and the latency (a plain line a second when not a terminal).
``--record OUT`` keeps the stream as an audio-only episode of the dataset OUT (through the recording
session), with a ``prediction`` event (label, probability, contact, level_dbfs, latency_ms, end_position)
at each window's end time.

The classifier comes from the entry-point group ``miccheck.classifiers`` (Mel-CNN:
``miccheck_models.melcnn.live:load_classifier``), so ``recorders`` never imports a model package. A loader
is called as ``load(run, sample_rate=, threads=)`` and returns a classifier (see :mod:`recorders.listen`)
or None when ``run`` is not its kind of run.
"""
from __future__ import annotations

import sys
import time
from importlib.metadata import entry_points

CLASSIFIER_GROUP = "miccheck.classifiers"
NS = 1_000_000_000


def register(sub) -> None:
    """Add ``listen`` to the ``miccheck`` parser."""
    from miccheck_data.cli_types import positive

    p = sub.add_parser("listen", help="label what the microphone hears, live, with a trained Mel-CNN",
                       description="Stream the microphone through the classifier in RUN and show the label, its "
                                   "probability, the input level and the contact state; with --record, keep the "
                                   "stream as an episode with the predictions as events. Ctrl-C (or q) stops.")
    p.add_argument("run", help="classifier run folder (e.g. from `miccheck train melcnn`)")
    p.add_argument("--mic", metavar="NAME|INDEX", default=None,
                   help="audio input (name substring or index, `pulse` for PulseAudio; default: the default input)")
    p.add_argument("--hop", type=positive(float), default=0.25, help="seconds between predictions (default 0.25)")
    p.add_argument("--seconds", type=positive(float), default=None, help="stop after this long (default: Ctrl-C)")
    p.add_argument("--record", metavar="OUT", default=None,
                   help="keep the stream as an episode (audio + prediction events) in the dataset folder OUT")
    p.add_argument("--rate", type=positive(int), default=48_000, help="microphone sample rate (default 48000)")
    p.add_argument("--classifier", default=None, help=f"the {CLASSIFIER_GROUP} entry point to load RUN with "
                   "(default: the first that recognises it)")
    p.add_argument("--threads", type=positive(int), default=1, help="torch threads for inference (default 1)")
    p.add_argument("--quiet", action="store_true", help="no live line")
    p.set_defaults(func=cmd_listen)


def load_classifier(run, *, name: str | None = None, **options):
    """The classifier for ``run`` from the first ``miccheck.classifiers`` entry point that recognises it
    (or the one called ``name``); ``MicCheckError`` when none does."""
    from miccheck_data.errors import MicCheckError

    eps = sorted(entry_points(group=CLASSIFIER_GROUP), key=lambda e: e.name)
    names = ", ".join(dict.fromkeys(e.name for e in eps)) or "none installed"
    if name is not None:
        eps = [e for e in eps if e.name == name]
        if not eps:
            raise MicCheckError(None, "--classifier", f"no {CLASSIFIER_GROUP} entry point {name!r} (installed: {names})")
    for ep in eps:
        classifier = ep.load()(run, **options)
        if classifier is not None:
            return classifier
    raise MicCheckError(run, None, f"not a classifier run that an installed classifier loads ({CLASSIFIER_GROUP}: {names})")


def listen(mic, classifier, *, hop_s: float = 0.25, seconds: float | None = None, dataset=None, status=None,
           labels: dict | None = None, started=None, poll_s: float = 0.01):
    """Listen to ``mic`` (an :class:`~recorders.audio.AudioSourceBase`) with ``classifier`` until ``seconds``
    (None: until Ctrl-C, or ``q`` with a terminal; with ``dataset`` the session's keys: s or q stop and save).

    With ``dataset`` the stream is recorded as one episode through a
    :class:`~recorders.session.RecordingSession` (audio only; ``prediction`` events). ``status``: a
    :class:`~recorders.terminal.StatusLine` or None. ``started()`` is called once the microphone runs.
    Returns ``(hook, result)``: the :class:`~recorders.listen.ListeningHook` (its ``history`` holds the
    predictions) and the session's :class:`~recorders.episode.EpisodeResult` (None without ``dataset``).
    """
    from .listen import ListeningHook, StreamListener

    # Host times of positions: the listener's own envelope fit of the arrival times (the estimate the
    # microphone's clock makes, without its look-ahead; read on this thread, not the pump's).
    listener = StreamListener(classifier, mic.sample_rate, channels=mic.channels, hop_s=hop_s)
    hook = ListeningHook(listener, status=status)
    mic.taps.append(hook.feed)
    if dataset is None:
        from .terminal import KeyReader

        mic.start()
        try:
            if started is not None:
                started()
            end = None if seconds is None else time.monotonic_ns() + int(seconds * NS)
            with KeyReader() as keys:  # q / Esc stop when stdin is a terminal
                while end is None or time.monotonic_ns() < end:
                    mic.read_blocks()  # the tap feeds the hook; the timed blocks are not kept
                    hook.step()
                    if any(k in ("q", "esc") for k in keys.poll()):
                        break
                    time.sleep(poll_s)
        except KeyboardInterrupt:
            pass
        finally:
            mic.stop()
        return hook, None

    from .episode import EpisodePlan
    from .session import RecordingSession

    # 100 Hz ticks: the hook runs each tick, so a finished window waits at most 10 ms for its prediction.
    session = RecordingSession(dataset, audio={mic.name: mic}, rate_hz=100.0, task="listen", robot_type="none",
                               status=False, hooks=[hook])
    plan = EpisodePlan(seconds=seconds if seconds is not None else 7 * 24 * 3600.0,
                       labels={"interaction": "listen", **(labels or {})})
    result = None
    with session:
        if started is not None:
            started()
        try:
            result = session.record([plan], reset_seconds=0.0)[0]
        except KeyboardInterrupt:
            result = session.results[-1] if session.results else None
    return hook, result


def cmd_listen(args) -> int:
    """Exit 0 after listening (and saving the episode), 2 on bad arguments or a microphone that cannot be opened."""
    import statistics

    from miccheck_data import Dataset

    from .audio import AudioDeviceError, AudioUnavailableError, MicrophoneStream
    from .terminal import StatusLine

    classifier = load_classifier(args.run, name=args.classifier, sample_rate=args.rate, threads=args.threads)
    mic = MicrophoneStream(args.mic, sample_rate=args.rate)
    ds = Dataset.create(args.record, exist_ok=True) if args.record else None
    status = StatusLine(enabled=not args.quiet)
    names = ", ".join(classifier.class_names)

    def started():
        print(f"listening: {args.run} ({names}; window {classifier.window_s:g} s, hop {args.hop:g} s) "
              f"on {mic.device_info().get('name', args.mic)} at {mic.sample_rate} Hz"
              + (f"; recording into {args.record}" if ds is not None else ""), file=sys.stderr, flush=True)

    labels = {"classifier": str(args.run)}
    try:
        hook, result = listen(mic, classifier, hop_s=args.hop, seconds=args.seconds, dataset=ds, status=status,
                              labels=labels, started=started)
    except (AudioDeviceError, AudioUnavailableError) as exc:
        print(f"miccheck: error: listen: {exc}", file=sys.stderr)
        return 2
    status.message("")
    preds = list(hook.history)
    lat = [p.latency_ms for p in preds]
    text = f"{len(preds)} predictions"
    if lat:
        text += f", latency after the window's end: median {statistics.median(lat):.0f} ms, max {max(lat):.0f} ms"
    if hook.listener.skipped:
        text += f", {hook.listener.skipped} hops skipped (behind)"
    if result is not None:
        text += f"; episode {result.episode_id}: {'saved' if result.saved else 'not saved'} ({result.end_reason})"
    print(text, file=sys.stderr)
    return 0 if result is None or result.saved else 1
