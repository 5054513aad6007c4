"""Share trained runs on the Hugging Face Hub: ``push_model(run, repo_id)`` and ``pull_model(repo_id)``.

A Mel-CNN run (``config.json`` with ``"model": "miccheck-melcnn"``) or an ACT run (``config.json`` with
``"format": "miccheck-act-policy/1"``) is uploaded as a model repo holding what reloads it (config,
``model.safetensors``, ``stats.safetensors`` for ACT), its metrics and settings (``*.json``, ``eval/``),
its pictures (confusion matrix, curves, rollout strips) and a generated ``README.md`` model card.
Training checkpoints (``checkpoint.pt``) and videos stay local. ``pull_model`` downloads a repo with
``snapshot_download`` into a folder that ``MelCNN.from_pretrained`` / ``ACTPolicy.load`` (or
``load_model``) read.

Token: ``token=``, else ``HF_TOKEN`` or the saved login; endpoint: ``endpoint=`` or ``HF_ENDPOINT``.
The CLI commands ``push-model`` and ``pull-model`` come from ``register(subparsers)``.
"""
from __future__ import annotations

import fnmatch
import json
import shutil
import tempfile
from pathlib import Path

from miccheck_data.errors import MicCheckError

__all__ = ["push_model", "pull_model", "load_model", "run_kind", "model_card", "register"]

MELCNN, ACT = "melcnn", "act"
INCLUDE = ("config.json", "model.safetensors", "stats.safetensors", "*.json", "*.png", "eval/*.json", "eval/*.png")
EXCLUDE = ("checkpoint.pt", "*.mp4", "README.md")


def run_kind(folder: str | Path) -> str:
    """``"melcnn"`` or ``"act"`` for a run (or pulled) folder; ``MicCheckError`` for anything else."""
    from .run_folder import kind_of, read_json

    folder = Path(folder)
    cfg = folder / "config.json"
    if not cfg.is_file():
        raise MicCheckError(folder, "config.json", "not a MicCheck model folder (no config.json)")
    kind = kind_of(read_json(cfg))
    if kind is None:
        raise MicCheckError(cfg, "model", "neither a Mel-CNN nor an ACT run")
    needed = ["model.safetensors"] + (["stats.safetensors"] if kind == ACT else [])
    for name in needed:
        if not (folder / name).is_file():
            raise MicCheckError(folder, name, f"missing: the {kind} run has no weights to share")
    return kind


def _files(run: Path) -> list[str]:
    out = []
    for p in sorted(run.rglob("*")):
        if not p.is_file():
            continue
        rel = p.relative_to(run).as_posix()
        if any(fnmatch.fnmatch(rel, pat) for pat in EXCLUDE):
            continue
        if any(fnmatch.fnmatch(rel, pat) for pat in INCLUDE) and rel.count("/") <= 1:
            out.append(rel)
    return out


def _load_json(path: Path) -> dict:
    """A run's optional JSON file for the card: {} when missing or unreadable (the card just says less)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    except (ValueError, RecursionError, OSError):  # not JSON, not UTF-8
        return {}
    return data if isinstance(data, dict) else {}


def model_card(run: str | Path, repo_id: str, *, license: str = "apache-2.0") -> str:
    """The README.md model card of a run: YAML header (library, tags, license, metrics) and a description."""
    from huggingface_hub import ModelCardData

    run = Path(run)
    kind = run_kind(run)
    cfg = _load_json(run / "config.json")
    metrics = _load_json(run / "metrics.json")
    train = _load_json(run / "train_config.json")
    if kind == MELCNN:
        card = ModelCardData(license=license, library_name="miccheck", pipeline_tag="audio-classification",
                             tags=["miccheck", "audio", "contact-sensing", "mel-cnn"])
        classes = cfg.get("class_names", [])
        feats = cfg.get("features", {})
        rate = feats.get("input_sample_rate") or feats.get("sample_rate")
        lines = [f"# {repo_id.split('/')[-1]}", "",
                 "A MicCheck Mel-CNN: it classifies what the gripper's pin microphone hears in "
                 f"{cfg.get('window_s', 1.0)} s windows ({rate} Hz, {feats.get('n_mels')} log-Mel bins; the "
                 "feature front end and its normalisation are part of the weights) into "
                 f"{len(classes)} classes: " + ", ".join(f"`{c}`" for c in classes) + ".", ""]
        if metrics:
            split = metrics.get("split", {}).get("description", "")
            lines += ["## Evaluation", "",
                      f"{'Test' if metrics.get('evaluated_on') == 'test' else 'Validation'} accuracy "
                      f"**{metrics.get('accuracy', float('nan')):.4f}**, macro-F1 "
                      f"**{metrics.get('macro_f1', float('nan')):.4f}** on {metrics.get('n', '?')} windows ({split}).", "",
                      "| class | recall | precision | support |", "|---|---|---|---|"]
            for c in classes:
                lines.append(f"| {c} | {metrics.get('per_class_recall', {}).get(c, 0):.3f} | "
                             f"{metrics.get('per_class_precision', {}).get(c, 0):.3f} | {metrics.get('support', {}).get(c, 0)} |")
            lines.append("")
        for pic, what in (("confusion.png", "Confusion matrix"), ("curves.png", "Training curves")):
            if (run / pic).is_file():
                lines += [f"![{what}]({pic})", ""]
        lines += ["## Use", "", "```python", "from miccheck_models.hub import pull_model",
                  "from miccheck_models.melcnn.model import MelCNN", "",
                  f"model = MelCNN.from_pretrained(pull_model({repo_id!r}))   # waveform (B, C, samples) -> logits",
                  "```", "", "or `miccheck classify RUN some_recording.wav` on the pulled folder."]
    else:
        act = cfg.get("act", {})
        fc = cfg.get("feature_config", {})  # format 1 kept the control rate there
        result = _load_json(run / "train_result.json")
        # `miccheck eval act` writes RUN/eval_seed<S>/ (older runs: RUN/): the newest evaluation
        evals = sorted([*run.glob("eval_sound_sorting.json"), *run.glob("*/eval_sound_sorting.json")],
                       key=lambda p: p.stat().st_mtime)
        ev = _load_json(evals[-1]) if evals else {}
        card = ModelCardData(license=license, library_name="miccheck", pipeline_tag="robotics",
                             tags=["miccheck", "robotics", "act", "imitation-learning", "audio"])
        lines = [f"# {repo_id.split('/')[-1]}", "",
                 "A MicCheck ACT policy (Action Chunking with Transformers) for an SO-101 arm, "
                 + ("fusing camera images, joint state and log-Mel tokens of the gripper's pin microphone."
                    if act.get("use_audio") else "from camera images and joint state (no audio)."), "",
                 f"- cameras: {', '.join(act.get('camera_names', []))}, image size {act.get('image_size')}",
                 f"- state / action dims: {act.get('state_dim')} / {act.get('action_dim')}, chunk {act.get('chunk_size')}",
                 f"- backbone {act.get('backbone')}, {act.get('dim_model')}-d transformer, "
                 f"control rate {act.get('control_rate_hz', fc.get('control_rate_hz'))} Hz", ""]
        if result:
            lines += [f"Trained {result.get('steps')} steps (final loss {result.get('final_loss')}).", ""]
        if ev:
            lines += ["## Closed-loop evaluation (simulated sound sorting)", "",
                      "| condition | success |", "|---|---|"]
            for c, r in ev.get("success_rate", {}).items():
                lines.append(f"| {c} | {r:.2f} ({ev.get('successes', {}).get(c)}/{ev.get('episodes_per_condition')}) |")
            lines += ["", f"Overall success {ev.get('overall_success_rate', float('nan')):.2f}.", ""]
        for pic in sorted(p.name for p in run.glob("*.png")):
            lines += [f"![{pic}]({pic})", ""]
        lines += ["## Use", "", "```python", "from miccheck_models.hub import pull_model",
                  "from miccheck_models.act.policy import ACTPolicy",
                  "from miccheck_models.act.runtime import ObservationEncoder", "",
                  f"policy = ACTPolicy.load(pull_model({repo_id!r}))",
                  "encoder = ObservationEncoder(policy)   # camera RGB, joints, recent pin-mic samples -> observation",
                  "```"]
    if train.get("dataset"):
        lines += ["", f"Training data: `{Path(str(train['dataset'])).name}`."]
    return f"---\n{card.to_yaml()}\n---\n\n" + "\n".join(lines) + "\n"


def push_model(run: str | Path, repo_id: str, *, private: bool = False, revision: str | None = None,
               token: str | None = None, endpoint: str | None = None, commit_message: str | None = None,
               license: str = "apache-2.0") -> dict:
    """Upload a Mel-CNN or ACT run folder with a model card; returns ``repo_id``, ``commit``, ``url``, ``files``.

    Re-running uploads only what changed (``upload_folder`` skips files the Hub already has)."""
    from huggingface_hub import HfApi

    from miccheck_data.hub.network import hub_error, is_network_error
    from miccheck_data.hub.publish import resolve_token

    from miccheck_data.hub._common import looks_like_repo_id

    if not looks_like_repo_id(repo_id):
        raise MicCheckError(repo_id, None, "not a Hub repo id of the form owner/name")
    run = Path(run)
    kind = run_kind(run)
    load_model(run)  # a damaged run is refused before anything is uploaded
    token = resolve_token(token)
    api = HfApi(token=token, endpoint=endpoint)
    files = _files(run)
    with tempfile.TemporaryDirectory(prefix="miccheck-push-") as tmp:
        stage = Path(tmp)
        for rel in files:
            (stage / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(run / rel, stage / rel)
        (stage / "README.md").write_text(model_card(run, repo_id, license=license))
        step = "create_repo"
        try:
            url = api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
            if revision and revision != "main":
                step = "create_branch"
                api.create_branch(repo_id, branch=revision, repo_type="model", exist_ok=True)
            step = "upload"
            info = api.upload_folder(folder_path=stage, repo_id=repo_id, repo_type="model", revision=revision,
                                     commit_message=commit_message or f"MicCheck {kind} run {run.name}")
        except Exception as exc:
            if not is_network_error(exc):
                raise
            raise hub_error(repo_id, step, exc, endpoint=endpoint, token=token) from None
    return {"repo_id": repo_id, "kind": kind, "commit": info.oid, "url": str(url), "files": files + ["README.md"]}


def pull_model(repo_id: str, *, revision: str | None = None, local_dir: str | Path | None = None,
               token: str | None = None, endpoint: str | None = None) -> Path:
    """Download a pushed run; returns the folder (``MelCNN.from_pretrained`` / ``ACTPolicy.load`` read it)."""
    from miccheck_data.hub._common import looks_like_repo_id
    from miccheck_data.hub.network import download_snapshot

    if not looks_like_repo_id(repo_id):
        raise MicCheckError(repo_id, None, "not a Hub repo id of the form owner/name")
    target = download_snapshot(repo_id, "model", revision=revision, token=token, endpoint=endpoint,
                               local_dir=local_dir)
    run_kind(target)  # a clear error when the repo is not a MicCheck model
    return target


def load_model(folder: str | Path, device: str = "cpu"):
    """``MelCNN`` or ``ACTPolicy`` from a run or pulled folder."""
    if run_kind(folder) == MELCNN:
        from .melcnn.model import MelCNN

        return MelCNN.from_pretrained(folder, map_location=device)
    from .act.policy import ACTPolicy

    return ACTPolicy.load(folder, device=device)


# ----------------------------------------------------------------------------------------------- CLI
def cmd_push_model(args) -> int:
    r = push_model(args.run, args.repo_id, private=args.private, revision=args.revision, commit_message=args.message,
                   license=args.license)
    print(f"pushed the {r['kind']} run {args.run} to {r['url']} ({len(r['files'])} files, commit {r['commit'][:12]})")
    return 0


def cmd_pull_model(args) -> int:
    folder = pull_model(args.repo_id, revision=args.revision, local_dir=args.out)
    print(f"pulled the {run_kind(folder)} model {args.repo_id} into {folder}")
    return 0


def register(sub) -> None:
    """Add ``push-model`` and ``pull-model`` to the ``miccheck`` command."""
    p = sub.add_parser("push-model", help="upload a Mel-CNN or ACT run to the Hugging Face Hub with a model card")
    p.add_argument("run", type=Path)
    p.add_argument("repo_id", help="owner/name of the model repo (created if needed)")
    p.add_argument("--private", action="store_true")
    p.add_argument("--revision", help="branch to upload to (created if needed; default main)")
    p.add_argument("--message", help="commit message")
    p.add_argument("--license", default="apache-2.0")
    p.set_defaults(func=cmd_push_model)
    p = sub.add_parser("pull-model", help="download a pushed Mel-CNN or ACT run")
    p.add_argument("repo_id")
    p.add_argument("--out", type=Path, help="folder to download into (default: a new temporary folder)")
    p.add_argument("--revision")
    p.set_defaults(func=cmd_pull_model)
