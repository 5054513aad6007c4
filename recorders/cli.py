"""Recording subcommands of ``miccheck`` (devices, calibrate, record; rollout in ``recorders/rollout.py``,
listen in ``recorders/listen_cli.py``, synth in ``recorders/sim/cli.py``).

Loaded through the ``miccheck.commands`` entry point; handlers import the
heavy modules (OpenCV, PortAudio, h5py) only when they run.

    miccheck devices [--json] [--no-cameras]
    miccheck calibrate PORT --out FILE [--seconds S] [--sim]
    miccheck record OUT --episodes N --seconds S --task T --label key=value ... [--reset-seconds R]
                    [--leader-port P --follower-port P --camera DEV --mic NAME --calibration FILE | --config FILE.json]
    miccheck record OUT --sim [--fault-rate F]
    miccheck record OUT --sim TASK [--episodes N] [--seed S]   (TASK: sound-sorting, ...; recorders.sim.tasks)

``--label key=a,b,c`` gives episode 1 ``a``, episode 2 ``b``, ... (cycling), so one command can
record a labelled series. Exit status of ``record``: 0 all episodes saved, 1 an episode ended with
an error (its data is saved), 2 bad arguments or a device that cannot be opened, 130 interrupted
(the current episode is saved).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys

from .sim.tasks import task_names


def register(sub) -> None:
    """Add the recording subcommands to the ``miccheck`` parser."""
    from miccheck_data.cli_types import non_negative, positive

    p = sub.add_parser("devices", help="list audio inputs, cameras and serial ports for recording")
    p.add_argument("--json", action="store_true")
    p.add_argument("--no-cameras", action="store_true", help="do not probe /dev/video* (opening cameras can be slow)")
    p.set_defaults(func=cmd_devices)

    from .sim.cli import add_synth_commands

    add_synth_commands(sub)

    try:
        from .so101.cli import add_calibrate_command
    except ImportError as exc:  # scservo_sdk or pyserial missing: say so when the command is used
        from miccheck_data.cli_errors import missing_module

        reason = missing_module(exc)
        # prefix_chars that no argument starts with: every argument, options included, lands in `rest`,
        # so the command says why it is unavailable instead of rejecting its own options.
        p = sub.add_parser("calibrate", help="record an SO-101 arm's range of motion (unavailable)",
                           prefix_chars="\0", add_help=False)
        p.add_argument("rest", nargs=argparse.REMAINDER)
        p.set_defaults(func=lambda args: _unavailable("calibrate", reason))
    else:
        add_calibrate_command(sub)

    p = sub.add_parser(
        "record", help="record episodes (SO-101 joints, cameras, pin mic) into a dataset folder",
        description="Record episodes into the MicCheck dataset folder OUT (created if missing). With a terminal, "
                    "keys control the episode (s stop+save, r re-record, d discard, y/n success, q quit); without "
                    "one, the episodes are recorded back to back with the reset pause.")
    p.add_argument("out", metavar="OUT", help="dataset folder (created if missing)")
    g = p.add_argument_group("episodes")
    g.add_argument("--episodes", type=positive(int), default=None, help="number of episodes (default 1)")
    g.add_argument("--seconds", type=positive(float), default=None, help="length of each episode (default 10)")
    g.add_argument("--task", default=None, help="task name stored with each episode")
    g.add_argument("--label", action="append", default=[], metavar="KEY=VALUE",
                   help="episode label; repeat for more keys; VALUE a,b,c cycles over the episodes")
    g.add_argument("--reset-seconds", type=non_negative(float), default=None, help="pause between episodes (default 5; 1 with --sim)")
    g.add_argument("--rate", type=positive(float), default=None, help="control rate in Hz (default 50)")
    g.add_argument("--name", default=None, help="dataset name when OUT is created")
    g.add_argument("--quiet", action="store_true", help="no status line")
    h = p.add_argument_group("hardware")
    h.add_argument("--leader-port", help="serial port of the leader arm (e.g. /dev/ttyACM0)")
    h.add_argument("--follower-port", help="serial port of the follower arm")
    h.add_argument("--calibration", metavar="FILE", help="follower calibration JSON (from `miccheck calibrate`)")
    h.add_argument("--leader-calibration", metavar="FILE", help="leader calibration JSON (default: --calibration)")
    h.add_argument("--camera", action="append", default=[], metavar="[NAME=]DEVICE",
                   help="camera device or index; repeat for more cameras (first is 'front')")
    h.add_argument("--camera-size", default="640x480", metavar="WxH")
    h.add_argument("--fps", type=positive(float), default=30.0, help="camera frame rate (default 30)")
    h.add_argument("--mic", metavar="NAME|INDEX", help="audio input (name substring or index; see `miccheck devices`)")
    h.add_argument("--mic-latency", default="block", metavar="block|reported|SECONDS",
                   help="how much older than its callback a block's first sample is: block (default; the "
                        "block's duration, right with the clock's envelope fit), reported (PortAudio's "
                        "reported input latency, an upper bound), or seconds measured for your mic")
    h.add_argument("--keep-torque", action="store_true", help="leave the follower's torque on when done")
    h.add_argument("--config", metavar="FILE.json", help="hardware (and session) settings as JSON")
    s = p.add_argument_group("simulation")
    s.add_argument("--sim", nargs="?", const="standins", choices=("standins", *task_names()), default=None,
                   metavar="RIG", help="record from a simulated rig: plain --sim (or --sim standins) for the "
                   "stand-ins (servo simulators on ptys, a paced video file, PulseAudio null sink or generated audio); "
                   f"--sim TASK ({', '.join(task_names())}) for scripted expert demonstrations in that task's "
                   "simulator (episode i: condition i mod the task's conditions, scene (--seed, i); --seconds caps "
                   "an episode, default the task's)")
    s.add_argument("--fault-rate", type=float, default=0.0, help="per-reply servo fault probability (--sim)")
    s.add_argument("--sim-video", metavar="FILE", help="video file for the simulated camera")
    s.add_argument("--sim-audio", choices=("auto", "pulse", "generator", "none"), default="auto")
    s.add_argument("--sync-every", type=non_negative(float), default=0.0, metavar="S",
                   help="inject a flash frame + click every S seconds (--sim alignment checks)")
    s.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_record)

    from .rollout import register as register_rollout

    register_rollout(sub)

    from .listen_cli import register as register_listen

    register_listen(sub)


def _unavailable(name: str, reason: str) -> int:
    print(f"miccheck: error: {name}: unavailable: {reason}", file=sys.stderr)
    return 2


def cmd_devices(args) -> int:
    from .devices import describe_devices, format_devices

    info = describe_devices(cameras=not args.no_cameras)
    if args.json:
        print(json.dumps(info, indent=1, sort_keys=True, default=str))
    else:
        print(format_devices(info))
    return 0


# --------------------------------------------------------------------------- record


def parse_labels(items: list[str], episodes: int) -> list[dict]:
    """``["object=cup,plate", "condition=dry"]`` -> per-episode label dicts (values cycle)."""
    table: dict[str, list[str]] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--label {item!r}: expected KEY=VALUE")
        key, value = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ValueError(f"--label {item!r}: empty key")
        table[key] = [v.strip() for v in value.split(",")] if value else [""]
    return [{k: vs[i % len(vs)] for k, vs in table.items()} for i in range(episodes)]


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = text.lower().split("x")
        return int(w), int(h)
    except ValueError:
        raise ValueError(f"--camera-size {text!r}: expected WIDTHxHEIGHT, e.g. 640x480") from None


def _plans(args, config: dict):
    from .session import EpisodePlan

    seconds = args.seconds if args.seconds is not None else float(config.get("seconds", 10.0))
    if seconds <= 0:
        raise ValueError("--seconds must be > 0")
    cfg_eps = config.get("episodes")
    if args.episodes is not None:
        n = args.episodes
    elif isinstance(cfg_eps, list):
        n = len(cfg_eps)
    else:
        n = int(cfg_eps or 1)
    if n < 1:
        raise ValueError("--episodes must be >= 1")
    base = {str(k): str(v) for k, v in (config.get("labels") or {}).items()}
    cli = parse_labels(args.label, n)
    plans = []
    for i in range(n):
        labels = dict(base)
        extra = cfg_eps[i % len(cfg_eps)] if isinstance(cfg_eps, list) and cfg_eps else {}
        labels.update({str(k): str(v) for k, v in (extra.get("labels") or {}).items()})
        labels.update(cli[i])
        plans.append(EpisodePlan(float(extra.get("seconds", seconds)), labels, extra.get("task"), extra.get("notes", "")))
    return plans


def _hardware_config(args, config: dict):
    from .devices import CameraConfig, hardware_config_from

    cfg = hardware_config_from(config)
    for key in ("leader_port", "follower_port", "calibration", "leader_calibration", "mic"):
        if getattr(args, key) is not None:
            setattr(cfg, key, getattr(args, key))
    if args.mic_latency != "block" or "mic_compensation" not in config:
        cfg.mic_compensation = args.mic_latency
    if args.keep_torque:
        cfg.keep_torque = True
    if args.camera:
        w, h = _parse_size(args.camera_size)
        cfg.cameras = {}
        for i, item in enumerate(args.camera):
            name, dev = item.split("=", 1) if "=" in item else ("front" if i == 0 else f"cam{i}", item)
            cfg.cameras[name] = CameraConfig(device=dev, width=w, height=h, fps=args.fps)
    if not (cfg.follower_port or cfg.leader_port or cfg.cameras or cfg.mic is not None):
        raise ValueError("nothing to record: give --follower-port/--leader-port, --camera, --mic, "
                         "or --config FILE.json (or --sim for the simulated rig)")
    if cfg.leader_port and not cfg.follower_port:
        raise ValueError("--leader-port needs --follower-port (the leader only commands a follower)")
    return cfg


def _install_sigterm() -> None:
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        pass


def _record_sim_task(args, err) -> int:
    """``miccheck record OUT --sim TASK``: the task's expert demonstrations through the session."""
    from miccheck_data import Dataset

    from .sim.tasks import task

    rig = task(args.sim).rig()
    n = args.episodes if args.episodes is not None else 1
    seconds = args.seconds if args.seconds is not None else rig.DEMO_SECONDS
    ds = Dataset.create(args.out, name=args.name or args.sim, exist_ok=True)
    results = rig.record_demonstrations(ds, episodes=n, seed=args.seed, max_seconds=seconds,
                                        status=False if args.quiet else sys.stderr)
    saved = [r for r in results if r.saved]
    ok = sum(bool(r.success) for r in saved)
    print(f"recorded {len(saved)} {args.sim} demonstration(s) into {args.out} "
          f"({sum(r.duration_s for r in saved):.1f} s simulated; {ok} succeeded)", file=sys.stderr)
    return 1 if any(r.end_reason == "error" for r in results) else 0


def cmd_record(args) -> int:
    import threading

    from miccheck_data import Dataset

    from .session import BusDeadError, RecorderError

    def err(msg: str, code: int = 2) -> int:
        print(f"miccheck: error: record: {msg}", file=sys.stderr)
        return code

    if args.sim in task_names():
        if args.config:
            return err("--config and --sim cannot be combined")
        return _record_sim_task(args, err)
    try:
        config = {}
        if args.config:
            if args.sim:
                return err("--config and --sim cannot be combined")
            from .devices import load_config

            config = load_config(args.config)
        plans = _plans(args, config)
        rate = args.rate if args.rate is not None else float(config.get("rate_hz", 50.0))
        if rate <= 0:
            raise ValueError("--rate must be > 0")
        reset = args.reset_seconds if args.reset_seconds is not None else float(
            config.get("reset_seconds", 1.0 if args.sim else 5.0))
        task = args.task if args.task is not None else str(config.get("task", "sim" if args.sim else ""))
        if not 0 <= args.fault_rate <= 1:
            raise ValueError("--fault-rate must be between 0 and 1")
        hw = None if args.sim else _hardware_config(args, config)
    except ValueError as exc:
        return err(str(exc))

    ds = Dataset.create(args.out, name=args.name, exist_ok=True)
    _install_sigterm()
    rig = None
    try:
        if args.sim:
            from .standins import SimulatedRig

            rig = SimulatedRig(fault_rate=args.fault_rate, video=args.sim_video, audio=args.sim_audio,
                               seed=args.seed, fps=args.fps)
            rig.start()
            d = rig.describe()
            print(f"simulated rig: servo buses {d['servo_buses']['leader']} (leader), "
                  f"{d['servo_buses']['follower']} (follower), fault rate {args.fault_rate:g}; "
                  f"audio: {d['audio']}", file=sys.stderr)
            if d["audio_note"]:
                print(f"note: {d['audio_note']}", file=sys.stderr)
            robot_type = "so101_sim"
        else:
            from .devices import HardwareRig

            rig = HardwareRig(hw).start()
            robot_type = "so101" if rig.follower is not None else "none"
        session = rig.session(ds, rate_hz=rate, task=task, robot_type=robot_type, status=not args.quiet)
        stop_sync = threading.Event()
        if args.sim and args.sync_every > 0:
            def sync_loop():
                while not stop_sync.wait(args.sync_every):
                    try:
                        rig.inject_sync_event()
                    except Exception:
                        pass

            threading.Thread(target=sync_loop, name="sync-events", daemon=True).start()
        try:
            with session:
                results = session.record(plans, reset_seconds=reset)
        finally:
            stop_sync.set()
    except KeyboardInterrupt:
        print("miccheck record: interrupted; the current episode was saved", file=sys.stderr)
        return 130
    except BusDeadError as exc:
        return err(f"{exc}; the episode so far was saved in {args.out}", 1)
    except RecorderError as exc:
        return err(str(exc), 1)
    except Exception as exc:
        # Devices that cannot be opened: cameras, audio, serial ports, calibration files.
        from .audio import AudioDeviceError, AudioUnavailableError
        from .camera import CameraError

        known = (AudioDeviceError, AudioUnavailableError, CameraError, FileNotFoundError, ValueError)
        try:
            from .so101 import BusError, CalibrationError

            known = known + (BusError, CalibrationError)
        except ImportError:
            pass
        if isinstance(exc, known):
            return err(str(exc))
        raise
    finally:
        if rig is not None:
            rig.close()
    saved = [r for r in results if r.saved]
    errors = [r for r in results if r.end_reason == "error"]
    degraded = [r.episode_id for r in saved if r.summary.get("degraded")]
    print(f"recorded {len(saved)} episode(s) into {args.out} "
          f"({sum(r.duration_s for r in saved):.1f} s)"
          + (f"; degraded (streams below their nominal rate): {', '.join(degraded)}" if degraded else ""),
          file=sys.stderr)
    return 1 if errors else 0
