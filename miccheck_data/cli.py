"""The ``miccheck`` command. Data commands live here; other packages add theirs.

``recorders`` and ``miccheck_models`` register subcommands through the
``miccheck.commands`` entry-point group (a function ``register(subparsers)``),
so this package never imports them. Handlers import heavy modules lazily, so
``miccheck info`` does not pay for torch.
"""
from __future__ import annotations

import argparse
import json
import sys
from importlib.metadata import entry_points
from pathlib import Path

from .cli_errors import ArgumentParser, command_name, report_failure
from .errors import EpisodeFormatError, MicCheckError


def _print_json(obj) -> None:
    print(json.dumps(obj, indent=1, sort_keys=True, default=str))


def cmd_info(args) -> int:
    from .dataset import Dataset
    from .reader import EpisodeReader
    from .text import printable as p

    from .rates import degraded_streams

    path = Path(args.path)
    if path.is_dir():
        info = Dataset.open(path).summary()
    else:
        with EpisodeReader(path, allow_partial=path.name.endswith(".partial")) as ep:
            info = ep.summary()
            info["degraded"] = [d.to_json() for d in degraded_streams(ep)]
    if args.json:
        _print_json(info)  # JSON escapes control characters itself
        return 0
    # Labels, names and tasks are shown through `printable`: a newline or a terminal control sequence in a
    # label must not forge a line of output (such as "miccheck: valid").
    if "episodes" in info and isinstance(info["episodes"], int):
        print(f"dataset {p(info['name'])} (schema {p(info['schema_version'])}): {info['episodes']} episodes, "
              f"{info['duration_s']:.1f} s, {info['recovered']} recovered")
        for key, counts in sorted(info["labels"].items()):
            print(f"  label {p(key)}: " + ", ".join(f"{p(v) or '-'} x{n}" for v, n in sorted(counts.items())))
        for name, n in info["splits"].items():
            print(f"  split {p(name)}: {n} episodes")
        return 0
    print(f"episode {p(info['episode_id'])} (schema {p(info['schema_version'])}) {p(info['path'])}")
    print(f"  task {info['task']!r}, robot {p(info['robot_type'])}, {info['duration_s']:.3f} s, "
          f"control {info['control_rate_hz']} Hz, success {info['success']}, recovered {info['recovered']}")
    print("  labels " + ", ".join(f"{p(k)}={p(v)}" for k, v in sorted(info["labels"].items())))
    for name, a in info["audio"].items():
        print(f"  audio {p(name)}: {a['samples']} samples x{a['channels']} @ {a['sample_rate']} Hz "
              f"({a['duration_s']:.3f} s), {a['blocks']} blocks, {a['gaps']} gaps ({a['overflows']} overflows)")
    for name, c in info["cameras"].items():
        print(f"  camera {p(name)}: {c['frames']} frames {c['width']}x{c['height']} {p(c['encoding'])}, "
              f"nominal {c['nominal_fps']} fps, measured {c['measured_fps']} fps")
    if "robot" in info:
        r = info["robot"]
        print(f"  robot: {r['frames']} frames, {len(r['joints'])} joints ({p(r['state_units'])}), "
              f"measured {r['measured_rate_hz']} Hz")
    if info["events"]:
        print("  events " + ", ".join(f"{p(k)} x{n}" for k, n in sorted(info["events"].items())))
    if info["degraded"]:
        print("  DEGRADED: " + "; ".join(f"{p(d['stream'])} {d['count']} of ~{d['expected']:.0f} ({d['ratio']:.0%})"
                                        for d in info["degraded"]))
    return 0


def cmd_validate(args) -> int:
    from .validate import errors, validate_path

    if not Path(args.path).exists():  # nothing to give a verdict on: a failure (2), not "problems found" (1)
        raise MicCheckError(args.path, None, "no such file or folder")
    from .text import printable

    found = validate_path(args.path, decode_frames=not args.quick, degraded=True)
    valid = not errors(found)  # notes (e.g. "no checksums in this schema version") are not damage
    warnings = [p for p in found if p.level == "warning"]  # degraded streams: the exit status ignores them
    problems = [p for p in found if p.level != "warning"]
    if args.json:
        _print_json({"path": args.path, "valid": valid, "problems": [p.to_json() for p in problems],
                     "warnings": [w.to_json() for w in warnings]})
    else:
        for p in problems:
            print(printable(p))  # a file or label named "x\nmiccheck: valid" must not forge a line
        for w in warnings:
            print(printable(w))  # "warning: <file>: <stream>: degraded recording: ..."
        if valid:
            print(f"{args.path}: valid")
    return 0 if valid else 1


def cmd_recover(args) -> int:
    from .recover import recover_path

    path = Path(args.path)
    if not path.exists():
        raise MicCheckError(args.path, None, "no such file or folder")
    if path.is_dir() and not (path / "manifest.json").exists():
        raise MicCheckError(args.path, "manifest.json", "not a MicCheck dataset (no manifest.json)")
    reports = recover_path(args.path)
    if not reports:
        print(f"{args.path}: no .partial files to recover")
    for r in reports:
        print(r)
    return 0


def cmd_migrate(args) -> int:
    from .migrations import migrate_path

    for p in args.paths:
        if not Path(p).exists():
            raise MicCheckError(p, None, "no such file or folder")
        try:
            done = migrate_path(p)
        except (OSError, RuntimeError) as exc:  # h5py cannot open or read it
            raise EpisodeFormatError(p, None, f"not a readable HDF5 episode file ({str(exc).splitlines()[0][:200]})") from None
        for f, steps in done:
            print(f"{f}: " + (", ".join(steps) if steps else "already current"))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="miccheck", description="Acoustic contact sensing for robot learning.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("info", help="describe an episode file or dataset folder")
    p.add_argument("path")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("validate", help="check an episode or dataset; exit 1 when there are problems")
    p.add_argument("path")
    p.add_argument("--json", action="store_true")
    p.add_argument("--quick", action="store_true", help="do not decode every JPEG frame")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("recover", help="turn .partial files left by a killed recorder into episodes (skipping live "
                       "recordings) and register complete episodes the manifest does not list")
    p.add_argument("path", help="a .partial file or a dataset folder")
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser("migrate", help="upgrade episode files (or a dataset's episodes) to the current schema version")
    p.add_argument("paths", nargs="+")
    p.set_defaults(func=cmd_migrate)

    from .commands import register as register_data_commands

    register_data_commands(sub)
    for ep in sorted(entry_points(group="miccheck.commands"), key=lambda e: e.name):
        try:
            ep.load()(sub)
        except ImportError as exc:  # a package of the distribution is missing: say so, keep the rest
            print(f"miccheck: commands from {ep.value} unavailable ({exc})", file=sys.stderr)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand. Exit 0 done, 1 ``validate`` found problems (or ``record``: an episode ended with
    an error, its data saved), 2 any failure (one ``miccheck: error:`` line on stderr), 130 interrupted."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from .openmp import set_openmp_wait_policy

    # Before any handler imports torch: passive unless the subcommand owns the cores (train act sets None).
    set_openmp_wait_policy(getattr(args, "omp_wait_policy", "PASSIVE"))
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("miccheck: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # every failure, MicCheckError first, becomes one line and exit 2
        return report_failure(exc, command_name(args))


if __name__ == "__main__":
    sys.exit(main())
