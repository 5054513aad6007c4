"""Data subcommands beyond the schema tools: imports, the HTML viewer, Hub export and publishing.

(``synth``, the simulated datasets, comes from ``recorders``: ``recorders/sim/cli.py``.)
"""
from __future__ import annotations

import sys
from pathlib import Path

from .cli_types import positive


def cmd_import_wav(args) -> int:
    from .importers import import_audio_files

    def warn(message: str) -> None:
        print(f"miccheck: warning: {message}", file=sys.stderr)

    ds = import_audio_files(args.folder, args.out, label_regex=args.label_regex, label_key=args.label_key,
                            test_regex=args.test_regex, warn=warn)
    splits = ", ".join(f"{k} {len(v)}" for k, v in ds.manifest["splits"].items())
    print(f"imported {len(ds)} files into {ds.root}" + (f" (splits: {splits})" if splits else ""))
    return 0


def cmd_view(args) -> int:
    from .viewer import write_view

    pages = write_view(args.path, args.out)
    total = sum(p.stat().st_size for p in pages)
    n = len(pages) - 1
    more = f" and {n} episode page{'s' * (n != 1)} beside it" if n else ""
    print(f"wrote {pages[0]}{more} ({total / 1e6:.1f} MB); open it in a browser")
    return 0


def register(sub) -> None:
    p = sub.add_parser("import-wav", help="import a folder of audio files as episodes")
    p.add_argument("folder", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--label-regex", help="regex on file names; named groups become labels "
                                         "(default: the parent folder's name is the label)")
    p.add_argument("--label-key", default="object", help="label key for an unnamed group or folder names")
    p.add_argument("--test-regex", help="files whose name matches form the 'test' split, the rest 'train'")
    p.set_defaults(func=cmd_import_wav)

    p = sub.add_parser("view", help="write a self-contained HTML page of an episode, or of a dataset and each "
                                    "of its episodes (frames, waveform, spectrogram, joints, events, audio)")
    p.add_argument("path", type=Path, help="an episode file or a dataset folder")
    p.add_argument("--out", type=Path, help="the page to write (default: <file stem>.html, or "
                                            "<folder>-view/index.html with the episode pages beside it)")
    p.set_defaults(func=cmd_view)

    _register_hub(sub)
    _register_annotate(sub)


# ---------------------------------------------------------------- automatic annotation (miccheck_data.annotate)
def cmd_annotate_contacts(args) -> int:
    from .annotate import annotate_contacts

    if not Path(args.path).exists():
        from .errors import MicCheckError

        raise MicCheckError(args.path, None, "no such file or folder")
    def say(r: dict) -> None:
        print(f"{r['path']}: {r['contacts']} contacts (replaced {r['removed'] // 2} automatic ones)", flush=True)

    annotate_contacts(args.path, mic=args.mic, on_episode=say)
    return 0


def _register_annotate(sub) -> None:
    p = sub.add_parser("annotate", help="add automatic annotations (events) to episodes, never touching samples")
    asub = p.add_subparsers(dest="what", metavar="WHAT")
    asub.required = True
    c = asub.add_parser("contacts", help="detect contacts in the audio; write them as automatic "
                                         "contact_on/contact_off events (replacing earlier automatic ones)")
    c.add_argument("path", help="an episode file or a dataset folder")
    c.add_argument("--mic", help="audio stream to listen to (default: the episode's only / first)")
    c.set_defaults(func=cmd_annotate_contacts)


# ---------------------------------------------------------------- Hugging Face Hub and LeRobot (miccheck_data.hub)
def cmd_export_hf(args) -> int:
    from .hub.export import export_hf

    meta = export_hf(args.dataset, args.out, license=args.license, shard_mb=args.shard_mb,
                     frame_images=not args.no_frame_images)
    configs = ", ".join(f"{k} ({v['rows']} rows)" for k, v in meta["configs"].items())
    print(f"wrote a Hub dataset folder of {meta['episodes']} episodes to {args.out}: {configs}")
    print(f"load a config with datasets.load_dataset({str(args.out)!r}, {next(iter(meta['configs']))!r})")
    return 0


def cmd_export_lerobot(args) -> int:
    from .hub.lerobot import export_lerobot

    r = export_lerobot(args.dataset, args.out)
    info = r["info"]
    print(f"wrote a LeRobotDataset {info['codebase_version']} to {args.out}: {info['total_episodes']} episodes, "
          f"{info['total_frames']} frames at {info['fps']} fps"
          + (f"; skipped {len(r['skipped'])} episodes without a robot stream" if r["skipped"] else ""))
    return 0


def cmd_import_hf(args) -> int:
    from .hub.importer import import_hf

    ds = import_hf(args.source, args.out, revision=args.revision)
    print(f"imported {len(ds)} episodes into {ds.root}")
    return 0


def cmd_publish(args) -> int:
    from .hub.publish import publish_dataset

    r = publish_dataset(args.dataset, args.repo_id, private=args.private, revision=args.revision,
                        license=args.license, shard_mb=args.shard_mb)
    print(f"published {r['episodes']} episodes to {r['url']} ({r['revision']} at {r['commit'][:12]}, tag {r['tag']})")
    return 0


def _register_hub(sub) -> None:
    p = sub.add_parser("export", help="export a dataset for the Hugging Face Hub or LeRobot")
    es = p.add_subparsers(dest="what", metavar="FORMAT")
    es.required = True
    h = es.add_parser("hf", help="a Hub dataset folder: Parquet configs episodes, frames, <camera>_frames + card")
    h.add_argument("dataset", type=Path)
    h.add_argument("out", type=Path)
    h.add_argument("--license", default="cc-by-4.0")
    h.add_argument("--shard-mb", type=positive(float), default=256.0, help="size of each Parquet shard")
    h.add_argument("--no-frame-images", action="store_true",
                   help="leave the frames config's images out (the <camera>_frames configs hold every frame)")
    h.set_defaults(func=cmd_export_hf)
    lr = es.add_parser("lerobot", help="the LeRobotDataset v3.0 layout (videos at the control rate, audio side folder)")
    lr.add_argument("dataset", type=Path)
    lr.add_argument("out", type=Path)
    lr.set_defaults(func=cmd_export_lerobot)

    p = sub.add_parser("import", help="rebuild episode files from a shared copy")
    isub = p.add_subparsers(dest="what", metavar="FORMAT")
    isub.required = True
    h = isub.add_parser("hf", help="from a `miccheck export hf` folder or a Hub dataset repo id")
    h.add_argument("source", help="a folder or a Hub repo id (owner/name)")
    h.add_argument("out", type=Path)
    h.add_argument("--revision", help="branch, tag or commit of a Hub repo")
    h.set_defaults(func=cmd_import_hf)

    p = sub.add_parser("publish", help="upload a dataset to the Hugging Face Hub (token: HF_TOKEN or `hf auth login`)")
    p.add_argument("dataset", type=Path)
    p.add_argument("repo_id", help="owner/name of the dataset repo (created if needed)")
    p.add_argument("--private", action="store_true")
    p.add_argument("--revision", help="branch to upload to (created if needed; default main)")
    p.add_argument("--license", default="cc-by-4.0")
    p.add_argument("--shard-mb", type=positive(float), default=256.0)
    p.set_defaults(func=cmd_publish)
