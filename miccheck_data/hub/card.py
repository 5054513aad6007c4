"""The dataset card of a Hub export: ``README.md``'s YAML header (configs, features, license, tags, the
``datasets`` infos) and its description (episodes, streams, labels, splits, configs, clocks, the way back).

``dataset_card(ds, meta, feats, rows, license, pretty_name, preview)`` returns the text; every value that
comes from the dataset (names, labels, splits) goes through ``markdown_text`` so it cannot inject markup.
"""
from __future__ import annotations

from ..dataset import Dataset
from ..text import markdown_text as md
from ._common import DATA_DIR, EPISODES_CONFIG, EXPORT_FORMAT, EXPORT_FORMAT_VERSION, FRAMES_CONFIG, SPLIT, schema_tag

__all__ = ["dataset_card"]


def dataset_card(ds: Dataset, meta: dict, feats: dict, rows: dict, license: str, pretty_name: str | None,
          preview: str | None = None) -> str:
    from datasets.info import DatasetInfo, DatasetInfosDict
    from datasets.splits import SplitDict, SplitInfo
    from huggingface_hub import DatasetCardData

    configs = [{"config_name": name, "data_files": [{"split": SPLIT, "path": f"{DATA_DIR}/{name}/*.parquet"}]}
               for name in feats]
    card_data = DatasetCardData(
        license=license, pretty_name=pretty_name or ds.name, task_categories=["robotics", "audio-classification"],
        tags=["miccheck", "audio", "robotics", "contact-sensing", schema_tag(meta["schema_version"])],
        configs=configs, miccheck={"format": EXPORT_FORMAT, "format_version": EXPORT_FORMAT_VERSION,
                                   "schema_version": meta["schema_version"]},
    )
    infos = {}
    for name, f in feats.items():
        splits = SplitDict()
        splits.add(SplitInfo(name=SPLIT, num_examples=rows[name]))
        infos[name] = DatasetInfo(features=f, splits=splits, config_name=name)
    DatasetInfosDict(infos).to_dataset_card_data(card_data)
    entries = ds.entries
    duration = sum(e["duration_s"] for e in entries)
    label_lines = []
    for key in ("object", "interaction", "condition"):
        counts: dict[str, int] = {}
        for e in entries:
            v = e["labels"].get(key, "")
            if v:
                counts[v] = counts.get(v, 0) + 1
        if counts:
            label_lines.append(f"- `{key}`: " + ", ".join(f"{md(v)} x{n}" for v, n in sorted(counts.items())))
    cams = sorted({c for e in entries for c in e.get("cameras", {})})
    mics = sorted({m for e in entries for m in e.get("audio", {})})
    n_robot = sum(1 for e in entries if e.get("robot_frames"))
    config_rows = "\n".join(f"| `{name}` | {rows[name]} | {_CONFIG_TEXT.get(name, _CONFIG_TEXT['camera']).format(name=name)} |"
                            for name in feats)
    body = _CARD_BODY.format(
        name=md(pretty_name or ds.name), n=len(entries), duration=duration, n_robot=n_robot,
        cams=", ".join(md(c) for c in cams) or "none", mics=", ".join(md(m) for m in mics) or "none",
        labels="\n".join(label_lines) or "- (no object/interaction/condition labels)",
        splits=", ".join(f"{md(k)} ({len(v)} episodes)" for k, v in ds.manifest["splits"].items()) or "none",
        schema=meta["schema_version"], config_rows=config_rows, tag=schema_tag(meta["schema_version"]),
        first_config=next(iter(feats)), license=md(license),
        preview=f"\n![Log-Mel spectrograms of a few episodes (time across, Mel bin up)]({preview})\n" if preview else "",
    )
    return f"---\n{card_data.to_yaml()}\n---\n{body}"


_CONFIG_TEXT = {
    EPISODES_CONFIG: "one row per episode: labels, task, success, root attributes, the first microphone as FLAC "
                     "(`audio`, playable on the Hub), every microphone's capture-block table, camera and robot "
                     "stream descriptions, events",
    FRAMES_CONFIG: "one row per control frame: `time_ns`, `timestamp`, `observation.state`, `action`, each camera's "
                   "latest JPEG at or before the frame time, the frame interval's audio samples (int16)",
    "camera": "every frame camera `{name}` captured, JPEG bytes unchanged, with its host time",
}

_CARD_BODY = """
# {name}

A MicCheck dataset: acoustic contact sensing for robot learning. A pin
microphone clipped into the gripper of an SO-101 arm records contact sounds alongside RGB cameras and
the arm's joints; every stream keeps its own rate and host timestamps.

- **{n} episodes**, {duration:.1f} s in total; {n_robot} with a robot stream.
- Microphones: {mics}. Cameras: {cams}.
- Labels:
{labels}
- MicCheck manifest splits: {splits} (the `splits` column; every config has the single split `train`).
- Episode schema **{schema}** (git tag `{tag}`). License: {license}.
{preview}
## Configs

| config | rows | what a row is |
|---|---|---|
{config_rows}

```python
from datasets import load_dataset
episodes = load_dataset("<this repo or folder>", "{first_config}", split="train")
```

## Clocks and samples

All times are int64 nanoseconds on the recording host's monotonic clock (`time_ns`); `timestamp` is
seconds since the episode's `start_time_ns` (its earliest sample of any stream). Audio keeps integer
sample indices; the time of sample `i` comes from its capture block
(`host_time_ns + (i - first_sample) * 1e9 // sample_rate`), stored per microphone in `audio_streams`.
Blocks flagged `1` (overflow) or `2` (gap) mark samples the driver lost; none are invented. In the
`frames` config, row `f` holds the samples `[index_at(t_f), index_at(t_f+1))` of the first microphone;
the first row also holds those before the first control frame and the last row those after the last,
so the rows together are the whole recording. Camera frames are the JPEG bytes as recorded (raw
cameras: lossless PNG).

## Back to MicCheck episode files

```bash
miccheck import hf <this repo or folder> data/copy    # rebuilds every episode file, streams bit-exact
```

`miccheck_data.views.AudioWindows(load_dataset(..., "episodes", split="train"))` and
`PolicyFrames(load_dataset(..., "frames", split="train"))` read this copy directly.
"""
