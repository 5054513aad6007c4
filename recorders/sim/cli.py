"""``miccheck synth``: simulated datasets (the embedded defaults), registered by ``recorders.cli``.

    miccheck synth materials OUT [--seed S] [--takes-per-class N] [--seconds S]
    miccheck synth TASK OUT [--episodes N] [--seed S] [--height H] [--width W] [--paired-scenes] [--successes-only]
                            [--spread-scenes]   (unplugging: the holding force)
                                                                    (TASK: recorders.sim.tasks)

Handlers import the simulators only when they run.
"""
from __future__ import annotations

from pathlib import Path


def cmd_synth_materials(args) -> int:
    from .materials import write_materials_dataset

    ds = write_materials_dataset(args.out, seed=args.seed, takes_per_class=args.takes_per_class,
                                 duration_s=args.seconds)
    print(f"wrote {len(ds)} episodes to {ds.root} ({sum(e['duration_s'] for e in ds.entries):.0f} s of audio)")
    return 0


def cmd_synth_task(args) -> int:
    from .tasks import task

    rig = task(args.what).rig()
    write = rig.write_demonstrations
    spread = getattr(args, "spread_scenes", False)  # only tasks with a spread quantity have the flag
    paired = {"paired": True} if args.paired_scenes else {}
    if spread:
        paired["spread_scenes"] = True
    if args.successes_only:
        from .successful_demos import write_successful_demonstrations

        strata = {"stratify": rig.SPREAD_LABEL} if spread and args.paired_scenes else {}
        summary = write_successful_demonstrations(write, args.out, episodes=args.episodes, seed=args.seed,
                                                  image_size=(args.height, args.width),
                                                  conditions=len(rig.CONDITIONS), **paired, **strata)
        kept = f" (successful ones: kept {args.episodes} of {summary['recorded']} recorded)"
    else:
        summary = write(args.out, episodes=args.episodes, seed=args.seed, image_size=(args.height, args.width), **paired)
        kept = ""
    pairs = (" (each scene once per condition)" if args.paired_scenes else "") + \
        (f" ({task(args.what).spread} spread over its range)" if spread else "")
    print(f"wrote {args.episodes} {args.what} demonstrations{pairs}{kept} to {args.out}: {summary}")
    return 0


def add_synth_commands(sub) -> None:
    """Add ``synth materials`` and ``synth TASK`` (each simulated task) to the ``miccheck`` parser."""
    from miccheck_data.cli_types import positive

    from .tasks import TASKS

    p = sub.add_parser("synth", help="generate simulated datasets (the embedded defaults)")
    ss = p.add_subparsers(dest="what", metavar="WHAT")
    ss.required = True
    m = ss.add_parser("materials", help="the simulated material benchmark (9 objects + blank, 4 interactions)")
    m.add_argument("out", type=Path)
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--takes-per-class", type=positive(int), default=40, help="takes per class, spread over the 4 interactions")
    m.add_argument("--seconds", type=positive(float), default=4.0, help="length of each take")
    m.set_defaults(func=cmd_synth_materials)
    for t in TASKS.values():
        s = ss.add_parser(t.name, help=f"scripted demonstrations of {t.help}")
        s.add_argument("out", type=Path)
        s.add_argument("--episodes", type=positive(int), default=20)
        s.add_argument("--seed", type=int, default=0)
        s.add_argument("--height", type=positive(int), default=96)
        s.add_argument("--width", type=positive(int), default=128)
        s.add_argument("--paired-scenes", action="store_true",
                       help="demonstrate each scene once under every condition (episodes 2j, 2j+1 share scene j), so "
                            "the look of a scene cannot tell a policy the condition; default: a new scene per episode")
        s.add_argument("--successes-only", action="store_true",
                       help="keep only demonstrations that succeeded (the paper's protocol): records up to 3x as "
                            "many scenes and keeps the first that succeed, half per condition (whole pairs with "
                            "--paired-scenes); OUT must not hold a dataset yet")
        if t.spread:
            s.add_argument("--spread-scenes", action="store_true",
                           help=f"spread {t.spread} over its range scene by scene (a golden-ratio sequence), so that "
                                "any ten demonstrations cover it; with --paired-scenes --successes-only, the first "
                                "successful scene in each tenth of the range is kept; default: an independent draw "
                                "per scene")
        s.set_defaults(func=cmd_synth_task)
