"""Data subcommands beyond the schema tools: simulated datasets and imports."""
from __future__ import annotations

from pathlib import Path


def cmd_synth_materials(args) -> int:
    from .sim.materials_dataset import write_materials_dataset

    ds = write_materials_dataset(args.out, seed=args.seed, takes_per_class=args.takes_per_class,
                                 duration_s=args.seconds)
    print(f"wrote {len(ds)} episodes to {ds.root} ({sum(e['duration_s'] for e in ds.entries):.0f} s of audio)")
    return 0


def cmd_synth_sound_sorting(args) -> int:
    from .sim.sound_sorting import write_demonstrations

    summary = write_demonstrations(args.out, episodes=args.episodes, seed=args.seed,
                                   image_size=(args.height, args.width))
    print(f"wrote {args.episodes} demonstrations to {args.out}: {summary}")
    return 0


def cmd_import_wav(args) -> int:
    from .importers import import_audio_files

    ds = import_audio_files(args.folder, args.out, label_regex=args.label_regex, label_key=args.label_key,
                            test_regex=args.test_regex)
    splits = ", ".join(f"{k} {len(v)}" for k, v in ds.manifest["splits"].items())
    print(f"imported {len(ds)} files into {ds.root}" + (f" (splits: {splits})" if splits else ""))
    return 0


def register(sub) -> None:
    p = sub.add_parser("synth", help="generate simulated datasets (the embedded defaults)")
    ss = p.add_subparsers(dest="what", metavar="WHAT")
    ss.required = True
    m = ss.add_parser("materials", help="the simulated material benchmark (9 objects + blank, 4 interactions)")
    m.add_argument("out", type=Path)
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--takes-per-class", type=int, default=40, help="takes per class, spread over the 4 interactions")
    m.add_argument("--seconds", type=float, default=4.0, help="length of each take")
    m.set_defaults(func=cmd_synth_materials)
    s = ss.add_parser("sound-sorting", help="scripted demonstrations of the sound-sorting task")
    s.add_argument("out", type=Path)
    s.add_argument("--episodes", type=int, default=20)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--height", type=int, default=96)
    s.add_argument("--width", type=int, default=128)
    s.set_defaults(func=cmd_synth_sound_sorting)

    p = sub.add_parser("import-wav", help="import a folder of audio files as episodes")
    p.add_argument("folder", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--label-regex", help="regex on file names; named groups become labels "
                                         "(default: the parent folder's name is the label)")
    p.add_argument("--label-key", default="object", help="label key for an unnamed group or folder names")
    p.add_argument("--test-regex", help="files whose name matches form the 'test' split, the rest 'train'")
    p.set_defaults(func=cmd_import_wav)
