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

from .errors import MicCheckError


def _print_json(obj) -> None:
    print(json.dumps(obj, indent=1, sort_keys=True, default=str))


def cmd_info(args) -> int:
    from .dataset import Dataset
    from .reader import EpisodeReader

    path = Path(args.path)
    if path.is_dir():
        info = Dataset.open(path).summary()
    else:
        info = EpisodeReader(path, allow_partial=path.name.endswith(".partial")).summary()
    if args.json:
        _print_json(info)
        return 0
    if "episodes" in info and isinstance(info["episodes"], int):
        print(f"dataset {info['name']} (schema {info['schema_version']}): {info['episodes']} episodes, "
              f"{info['duration_s']:.1f} s, {info['recovered']} recovered")
        for key, counts in sorted(info["labels"].items()):
            print(f"  label {key}: " + ", ".join(f"{v or '-'} x{n}" for v, n in sorted(counts.items())))
        for name, n in info["splits"].items():
            print(f"  split {name}: {n} episodes")
        return 0
    print(f"episode {info['episode_id']} (schema {info['schema_version']}) {info['path']}")
    print(f"  task {info['task']!r}, robot {info['robot_type']}, {info['duration_s']:.3f} s, "
          f"control {info['control_rate_hz']} Hz, success {info['success']}, recovered {info['recovered']}")
    print("  labels " + ", ".join(f"{k}={v}" for k, v in sorted(info["labels"].items())))
    for name, a in info["audio"].items():
        print(f"  audio {name}: {a['samples']} samples x{a['channels']} @ {a['sample_rate']} Hz "
              f"({a['duration_s']:.3f} s), {a['blocks']} blocks, {a['gaps']} gaps ({a['overflows']} overflows)")
    for name, c in info["cameras"].items():
        print(f"  camera {name}: {c['frames']} frames {c['width']}x{c['height']} {c['encoding']}, "
              f"nominal {c['nominal_fps']} fps, measured {c['measured_fps']} fps")
    if "robot" in info:
        r = info["robot"]
        print(f"  robot: {r['frames']} frames, {len(r['joints'])} joints ({r['state_units']}), "
              f"measured {r['measured_rate_hz']} Hz")
    if info["events"]:
        print("  events " + ", ".join(f"{k} x{n}" for k, n in sorted(info["events"].items())))
    return 0


def cmd_validate(args) -> int:
    from .validate import errors, validate_path

    problems = validate_path(args.path, decode_frames=not args.quick)
    valid = not errors(problems)  # notes (e.g. "no checksums in this schema version") are not damage
    if args.json:
        _print_json({"path": args.path, "valid": valid, "problems": [p.to_json() for p in problems]})
    else:
        for p in problems:
            print(p)
        if valid:
            print(f"{args.path}: valid")
    return 0 if valid else 1


def cmd_recover(args) -> int:
    from .recover import recover_path

    reports = recover_path(args.path)
    if not reports:
        print(f"{args.path}: no .partial files to recover")
    for r in reports:
        print(r)
    return 0


def cmd_migrate(args) -> int:
    from .migrations import migrate_file

    for p in args.paths:
        steps = migrate_file(p)
        print(f"{p}: " + (", ".join(steps) if steps else "already current"))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="miccheck", description="Acoustic contact sensing for robot learning.")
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

    p = sub.add_parser("recover", help="turn .partial files left by a killed recorder into episodes")
    p.add_argument("path", help="a .partial file or a dataset folder")
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser("migrate", help="upgrade episode files to the current schema version")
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
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MicCheckError as exc:
        print(f"miccheck: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("miccheck: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
