"""Hub network failures as one-line MicCheck errors that name the endpoint and repo, never the token.

``huggingface_hub`` raises its own ``HfHubHTTPError`` family for HTTP answers, ``LocalEntryNotFoundError``
when a download cannot reach the server, and lets the HTTP client's own errors (``ConnectError``,
timeouts) through from other calls. ``is_network_error`` tells all of those apart from MicCheck's own
failures; ``hub_error`` turns one into ``MicCheckError(repo_id, step, "...")``:

    me/rec: create_repo: cannot reach the Hub at http://127.0.0.1:9 (ConnectError: [Errno 111] Connection refused)
    me/rec: download: the Hub at https://hf.example answered 500 Internal Server Error

The server's reply body is left out (a server may echo the request, ``Authorization`` header included),
and anything that looks like a token is masked in what is kept.
"""
from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

from ..errors import MicCheckError

__all__ = ["is_network_error", "hub_error", "hub_endpoint", "scrub", "download_snapshot"]

# Modules whose exceptions are network or Hub failures (``httpx2`` is the HTTP client huggingface_hub uses).
_NETWORK_MODULES = ("huggingface_hub", "httpx", "httpx2", "httpcore", "requests", "urllib3", "hf_xet")
_TOKENISH = re.compile(r"\bhf_[A-Za-z0-9_-]{4,}|(?<=Bearer )\S+", re.IGNORECASE)
_HINTS = {401: " (is the token valid?)", 403: " (does the token have access to this repo?)",
          404: " (no such repo, revision or file, or no access to it)"}


def is_network_error(exc: BaseException) -> bool:
    """True for HTTP-client, connection and ``huggingface_hub`` errors (not for MicCheck's own)."""
    if isinstance(exc, MicCheckError):
        return False
    if isinstance(exc, (ConnectionError, TimeoutError)):
        return True
    return any(type(exc).__module__ == m or type(exc).__module__.startswith(m + ".") for m in _NETWORK_MODULES)


def hub_endpoint(endpoint: str | None = None) -> str:
    """The endpoint a call goes to: ``endpoint``, else ``HF_ENDPOINT`` / the library default."""
    if endpoint:
        return endpoint.rstrip("/")
    try:
        from huggingface_hub import constants

        return str(constants.ENDPOINT).rstrip("/")
    except Exception:  # pragma: no cover - huggingface_hub is a core dependency
        return os.environ.get("HF_ENDPOINT", "https://huggingface.co")


def scrub(text: str, *tokens: str | None, shapes: bool = True) -> str:
    """``text`` with the given tokens and ``HF_TOKEN`` replaced by ``***``; with ``shapes`` also anything
    shaped like a token (``hf_...``, what follows ``Bearer``)."""
    for t in (*tokens, os.environ.get("HF_TOKEN"), os.environ.get("HUGGING_FACE_HUB_TOKEN")):
        if t and len(t) >= 4:
            text = text.replace(t, "***")
    return _TOKENISH.sub("***", text) if shapes else text


def _chain(exc: BaseException) -> list[BaseException]:
    """``exc`` and the exceptions it was raised from, outermost first."""
    out = [exc]
    while (out[-1].__cause__ or out[-1].__context__) is not None and len(out) < 20:
        out.append(out[-1].__cause__ or out[-1].__context__)
    return out


def _status(exc: BaseException):
    """The HTTP response of the first exception in the chain that carries one, else None."""
    for e in _chain(exc):
        response = getattr(e, "response", None)
        if isinstance(getattr(response, "status_code", None), int):
            return response
    return None


def hub_error(repo_id: str | None, step: str, exc: BaseException, *, endpoint: str | None = None,
              token: str | None = None) -> MicCheckError:
    """One line for a failed Hub call: what was asked (``step``), where, and the HTTP status or the
    connection problem; never the server's body or the token."""
    where = hub_endpoint(endpoint)
    response = _status(exc)
    if response is not None:
        status = response.status_code
        reason = getattr(response, "reason_phrase", None) or getattr(response, "reason", None) or ""
        problem = f"the Hub at {where} answered {status} {reason}".rstrip() + _HINTS.get(status, "")
    else:
        cause = _chain(exc)[-1]
        first = (str(cause).strip().splitlines() or [""])[0]
        if first.startswith("Got: "):  # LocalEntryNotFoundError wraps the client's error as text
            first = first[5:]
        elif not first.startswith(type(cause).__name__):
            first = f"{type(cause).__name__}: {first}" if first else type(cause).__name__
        problem = f"cannot reach the Hub at {where} ({first[:300]})"
    return MicCheckError(repo_id, step, scrub(problem, token))


def download_snapshot(repo_id: str, repo_type: str, *, revision: str | None = None, token: str | None = None,
                      endpoint: str | None = None, local_dir: str | Path | None = None) -> Path:
    """``huggingface_hub.snapshot_download`` of a ``repo_type`` ("dataset" or "model") repo into
    ``local_dir`` (a new temporary folder by default), with its failures as one-line MicCheck errors:
    no such repo, no such revision, or the network. A failed download leaves no folder it created."""
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import RepositoryNotFoundError, RevisionNotFoundError

    made = local_dir is None or not Path(local_dir).exists()
    target = Path(local_dir) if local_dir else Path(tempfile.mkdtemp(prefix=f"miccheck-{repo_type}-"))
    try:
        snapshot_download(repo_id=repo_id, repo_type=repo_type, revision=revision, token=token,
                          local_dir=target, endpoint=endpoint)
    except Exception as exc:
        if made:
            shutil.rmtree(target, ignore_errors=True)
        if isinstance(exc, RevisionNotFoundError):
            raise MicCheckError(repo_id, "revision", f"the Hub {repo_type} repo has no revision {revision!r}") from None
        if isinstance(exc, RepositoryNotFoundError):
            raise MicCheckError(repo_id, None, f"no such {repo_type} repo on the Hub (or no access to it)") from None
        if is_network_error(exc):
            raise hub_error(repo_id, "download", exc, endpoint=endpoint, token=token) from None
        raise
    return target
