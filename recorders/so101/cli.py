"""Command-line entry for SO-101 calibration.

``add_calibrate_command(subparsers)`` adds::

    calibrate PORT --out FILE [--seconds S] [--sim]

to an existing argparse parser; ``args.func(args)`` runs it and returns the
process exit code (0 ok, 2 a usage error or a bus or calibration failure, with one
``miccheck: error: calibrate: ...`` line on stderr).
"""

from __future__ import annotations

import argparse
import sys

from .bus import BusError, FeetechBus
from .calibration import CalibrationError, calibrate
from .sim_bus import ServoBusSimulator, sweep_trajectory


def add_calibrate_command(subparsers) -> argparse.ArgumentParser:
    """Register the ``calibrate`` sub-command on an ``add_subparsers()`` object."""
    p = subparsers.add_parser(
        "calibrate",
        help="record an SO-101 arm's range of motion into a calibration JSON",
        description="Switch torque off, record each joint's min/max while the arm is moved "
        "by hand, and write the calibration file. Prompts only when stdin is a terminal.",
    )
    p.add_argument("port", metavar="PORT", nargs="?", help="serial port, e.g. /dev/ttyACM0 (ignored with --sim)")
    p.add_argument("--out", metavar="FILE", required=True, help="calibration JSON to write")
    p.add_argument("--seconds", metavar="S", type=float, default=10.0, help="recording time in seconds (default 10)")
    p.add_argument("--sim", action="store_true", help="use a simulated arm moved by a scripted hand")
    p.set_defaults(func=run_calibrate)
    return p


def run_calibrate(args: argparse.Namespace) -> int:
    if args.seconds <= 0:
        print("miccheck: error: calibrate: --seconds must be > 0", file=sys.stderr)
        return 2
    if not args.sim and not args.port:
        print("miccheck: error: calibrate: PORT is required unless --sim is given", file=sys.stderr)
        return 2
    sim = None
    try:
        if args.sim:
            # Slightly more than one full sweep fits in the recording window.
            sim = ServoBusSimulator(trajectory=sweep_trajectory(period_s=args.seconds / 1.25)).start()
            port = sim.port_path
        else:
            port = args.port
        with FeetechBus(port) as bus:
            calibrate(bus, args.out, seconds=args.seconds, interactive=False if args.sim else None)
        return 0
    except (BusError, CalibrationError) as exc:
        print(f"miccheck: error: calibrate: {exc}", file=sys.stderr)
        return 2
    finally:
        if sim is not None:
            sim.stop()
