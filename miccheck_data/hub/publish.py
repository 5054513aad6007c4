"""Publish a MicCheck dataset to the Hugging Face Hub (``miccheck publish DATASET REPO_ID``).

The export folder (``export.py``) is built in a temporary folder and uploaded with ``huggingface_hub``:

1. ``create_repo(exist_ok=True)`` (and ``create_branch`` for ``--revision``).
2. If the repo holds the marker ``miccheck_export.json`` of a *different* export, it is deleted first:
   from then on until step 4 the repo does not claim to be a complete export.
3. ``upload_folder`` of the data files, deleting stale ``data/**`` shards of an earlier export.
4. ``upload_folder`` of ``README.md`` and the marker: the repo is complete again.
5. The git tag ``schema-v<MAJOR.MINOR>`` is (re)pointed at the head commit.

Retry-safe: the export is deterministic (same dataset -> same bytes) and ``upload_folder`` skips files
whose content the Hub already has (the preupload endpoint returns their blob ids), so running the same
command again after an interrupted upload sends only what did not land and duplicates nothing; an
interrupted run never leaves a marker that does not match the data. ``import_hf`` refuses a repo
without the marker ("interrupted export or upload").

The token comes from ``token=``, else ``HF_TOKEN`` or the login saved by ``hf auth login``
(``huggingface_hub.get_token``); the Hub endpoint from ``endpoint=`` or ``HF_ENDPOINT``.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from ..errors import MicCheckError
from ._common import CARD_NAME, DATA_DIR, MARKER_NAME, schema_tag
from .export import DEFAULT_SHARD_MB, export_hf
from .network import hub_error, is_network_error

__all__ = ["publish_dataset", "resolve_token", "hub_error"]


def resolve_token(token: str | None = None) -> str:
    """An explicit token, else ``HF_TOKEN`` / the saved login; a clear error when there is none."""
    if token:
        return token
    from huggingface_hub import get_token

    found = get_token()
    if not found:
        raise MicCheckError(None, "token", "no Hugging Face token: set HF_TOKEN or run `hf auth login`")
    return found




def _remote_text(api, repo_id: str, path: str, revision: str | None, repo_type: str) -> str | None:
    from huggingface_hub import hf_hub_download
    from huggingface_hub.errors import EntryNotFoundError, RevisionNotFoundError

    with tempfile.TemporaryDirectory(prefix="miccheck-marker-") as tmp:
        try:
            p = hf_hub_download(repo_id, path, repo_type=repo_type, revision=revision, token=api.token,
                                endpoint=api.endpoint, local_dir=tmp)
        except (EntryNotFoundError, RevisionNotFoundError):
            return None
        return Path(p).read_text()


def publish_dataset(dataset, repo_id: str, *, private: bool = False, revision: str | None = None,
                    token: str | None = None, endpoint: str | None = None, license: str = "cc-by-4.0",
                    shard_mb: float = DEFAULT_SHARD_MB, progress: bool = True) -> dict:
    """Export ``dataset`` and upload it to the Hub dataset repo ``repo_id``; returns what was published:
    ``repo_id``, ``revision``, ``commit`` (the head after the upload), ``tag``, ``files``, ``url``."""
    from huggingface_hub import HfApi

    from ._common import looks_like_repo_id

    if not looks_like_repo_id(repo_id):
        raise MicCheckError(repo_id, None, "not a Hub repo id of the form owner/name")
    token = resolve_token(token)
    api = HfApi(token=token, endpoint=endpoint)
    rtype = "dataset"
    with tempfile.TemporaryDirectory(prefix="miccheck-publish-") as tmp:
        folder = Path(tmp) / "export"
        meta = export_hf(dataset, folder, license=license, shard_mb=shard_mb, progress=progress)
        marker = (folder / MARKER_NAME).read_text()
        step = "create_repo"
        try:
            url = api.create_repo(repo_id, repo_type=rtype, private=private, exist_ok=True)
            if revision and revision != "main":
                step = "create_branch"
                api.create_branch(repo_id, branch=revision, repo_type=rtype, exist_ok=True)
            step = "marker"
            remote = _remote_text(api, repo_id, MARKER_NAME, revision, rtype)
            if remote is not None and remote != marker:
                api.delete_file(MARKER_NAME, repo_id, repo_type=rtype, revision=revision,
                                commit_message="MicCheck: updating the export (marker removed until it completes)")
            step = "upload data"
            api.upload_folder(folder_path=folder, repo_id=repo_id, repo_type=rtype, revision=revision,
                              ignore_patterns=[CARD_NAME, MARKER_NAME], delete_patterns=[f"{DATA_DIR}/**"],
                              commit_message=f"MicCheck export of {meta['dataset']['name']}: data files")
            step = "upload card"
            api.upload_folder(folder_path=folder, repo_id=repo_id, repo_type=rtype, revision=revision,
                              allow_patterns=[CARD_NAME, MARKER_NAME],
                              commit_message=f"MicCheck export of {meta['dataset']['name']}: card and completion "
                                             f"marker (schema {meta['schema_version']})")
            step = "tag"
            head = api.repo_info(repo_id, repo_type=rtype, revision=revision or "main").sha
            tag = schema_tag(meta["schema_version"])
            tags = {t.name: t.target_commit for t in api.list_repo_refs(repo_id, repo_type=rtype).tags}
            if tags.get(tag) != head:
                if tag in tags:
                    api.delete_tag(repo_id, tag=tag, repo_type=rtype)
                api.create_tag(repo_id, tag=tag, revision=head, repo_type=rtype,
                               tag_message=f"MicCheck episode schema {meta['schema_version']}")
        except Exception as exc:
            if not is_network_error(exc):
                raise
            raise hub_error(repo_id, step, exc, endpoint=endpoint, token=token) from None
        files = sorted(f["path"] for c in meta["configs"].values() for f in c["files"]) + [CARD_NAME, MARKER_NAME]
    return {"repo_id": repo_id, "revision": revision or "main", "commit": head, "tag": tag, "files": files,
            "url": str(url), "episodes": meta["episodes"]}
