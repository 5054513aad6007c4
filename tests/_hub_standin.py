"""A small stand-in for the Hugging Face Hub's HTTP endpoints, on 127.0.0.1 only (the one mocked part).

It implements what ``huggingface_hub`` needs for ``create_repo``, ``create_branch``, ``upload_folder`` /
``create_commit`` (validate-yaml, preupload with blob ids for unchanged-file detection, the NDJSON commit
with regular files and deletions), ``delete_file``, ``create_tag`` / ``delete_tag`` / ``list_repo_refs``,
``repo_info``, ``list_repo_tree`` and ``hf_hub_download`` / ``snapshot_download`` (HEAD + GET resolve).
Files live in a temporary folder as git-style blobs; commits are applied atomically (all or nothing).

    with HubStandin(tmp_path / "hub") as hub:
        env = {"HF_ENDPOINT": hub.url, "HF_TOKEN": "test-token"}
        ...
        hub.files("me/data")                  # {path: bytes} at main
        hub.commits("me/data")                # oldest first: {"oid", "message", "added", "deleted"}

``hold_next_commit(after=n)`` lets ``n`` commits land, then makes the next commit request wait (``commit_arrived`` is set) until
``release_commit()``; the held commit is then dropped and the connection closed without a reply, as
when a client is killed mid-upload.
"""
from __future__ import annotations

import base64
import hashlib
import json
import re
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlparse

import yaml

GITATTRIBUTES = b"*.parquet filter=lfs diff=lfs merge=lfs -text\n*.safetensors filter=lfs diff=lfs merge=lfs -text\n"
_TYPES = {"models": "model", "datasets": "dataset", "spaces": "space"}


def git_blob_id(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


class _Error(Exception):
    def __init__(self, status: int, message: str, code: str | None = None):
        super().__init__(message)
        self.status, self.message, self.code = status, message, code


class HubStandin:
    def __init__(self, root: str | Path):
        self.root = Path(root)
        (self.root / "blobs").mkdir(parents=True, exist_ok=True)
        self.repos: dict[tuple[str, str], dict] = {}
        self.lock = threading.RLock()
        self.requests: list[tuple[str, str, bool]] = []  # (method, path, had an Authorization header)
        self._hold = False
        self._hold_after = 0
        self.commit_arrived = threading.Event()
        self._release = threading.Event()
        handler = type("Handler", (_Handler,), {"hub": self})
        self.server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self.server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self) -> "HubStandin":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._release.set()
        self.server.shutdown()
        self.server.server_close()

    # --------------------------------------------------------------- test controls
    def hold_next_commit(self, after: int = 0) -> None:
        """Hold the commit request that comes after ``after`` more commits have landed."""
        self._hold = True
        self._hold_after = int(after)
        self.commit_arrived.clear()
        self._release.clear()

    def release_commit(self) -> None:
        self._release.set()

    # ---------------------------------------------------------------- inspection
    def repo(self, repo_id: str, repo_type: str = "dataset") -> dict:
        return self.repos[(repo_type, repo_id)]

    def head(self, repo_id: str, repo_type: str = "dataset", revision: str = "main") -> str:
        return self._resolve(self.repo(repo_id, repo_type), revision)

    def files(self, repo_id: str, repo_type: str = "dataset", revision: str = "main") -> dict[str, bytes]:
        r = self.repo(repo_id, repo_type)
        tree = r["commits"][self._resolve(r, revision)]["files"]
        return {p: (self.root / "blobs" / b).read_bytes() for p, b in tree.items()}

    def commits(self, repo_id: str, repo_type: str = "dataset", revision: str = "main") -> list[dict]:
        r = self.repo(repo_id, repo_type)
        out, oid = [], self._resolve(r, revision)
        while oid is not None:
            c = r["commits"][oid]
            out.append({"oid": oid, "message": c["message"], "added": c["added"], "deleted": c["deleted"]})
            oid = c["parent"]
        return out[::-1]

    def tags(self, repo_id: str, repo_type: str = "dataset") -> dict[str, str]:
        return dict(self.repo(repo_id, repo_type)["tags"])

    # ------------------------------------------------------------------ internals
    def _put_blob(self, data: bytes) -> str:
        oid = git_blob_id(data)
        path = self.root / "blobs" / oid
        if not path.exists():
            path.write_bytes(data)
        return oid

    def _resolve(self, repo: dict, revision: str) -> str:
        revision = unquote(revision)
        if revision in repo["branches"]:
            return repo["branches"][revision]
        if revision in repo["tags"]:
            return repo["tags"][revision]
        if revision in repo["commits"]:
            return revision
        raise _Error(404, f"Invalid rev id: {revision}", "RevisionNotFound")

    def _get_repo(self, rtype: str, repo_id: str) -> dict:
        r = self.repos.get((rtype, repo_id))
        if r is None:
            raise _Error(404, "Repository not found", "RepoNotFound")
        return r

    def _commit(self, repo: dict, branch: str, message: str, added: dict[str, bytes], deleted: list[str],
                deleted_folders: list[str] = (), parent: str | None = None) -> str:
        head = repo["branches"].get(branch)
        if parent is not None and head is not None and not head.startswith(parent):
            raise _Error(412, "A commit has happened since the parent commit")
        files = dict(repo["commits"][head]["files"]) if head else {}
        really_deleted = []
        for p in deleted:
            if p not in files:
                raise _Error(404, f"A file with this name doesn't exist: {p}", "EntryNotFound")
            del files[p]
            really_deleted.append(p)
        for folder in deleted_folders:
            for p in [p for p in files if p.startswith(folder.rstrip("/") + "/")]:
                del files[p]
                really_deleted.append(p)
        for p, data in added.items():
            files[p] = self._put_blob(data)
        oid = hashlib.sha1(json.dumps([head, message, sorted(files.items()), len(repo["commits"])]).encode()).hexdigest()
        repo["commits"][oid] = {"parent": head, "message": message, "files": files,
                                "added": sorted(added), "deleted": sorted(really_deleted)}
        repo["branches"][branch] = oid
        return oid


class _Handler(BaseHTTPRequestHandler):
    hub: HubStandin
    protocol_version = "HTTP/1.0"

    def log_message(self, *args) -> None:  # quiet
        pass

    # ------------------------------------------------------------------ plumbing
    def _body(self) -> bytes:
        n = int(self.headers.get("Content-Length") or 0)
        return self.rfile.read(n) if n else b""

    def _send(self, status: int, payload=None, headers: dict | None = None, body: bytes | None = None) -> None:
        data = body if body is not None else (b"" if payload is None else json.dumps(payload).encode())
        self.send_response(status)
        self.send_header("Content-Type", "application/json" if body is None else "application/octet-stream")
        self.send_header("Content-Length", str(len(data)))
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)

    def _dispatch(self) -> None:
        url = urlparse(self.path)
        self.hub.requests.append((self.command, url.path, "Authorization" in self.headers))
        try:
            self._route(url.path, parse_qs(url.query))
        except _Error as e:
            headers = {"X-Error-Message": e.message}
            if e.code:
                headers["X-Error-Code"] = e.code
            self._send(e.status, {"error": e.message}, headers)

    do_GET = do_POST = do_HEAD = do_DELETE = do_PUT = _dispatch

    # -------------------------------------------------------------------- routes
    def _route(self, path: str, query: dict) -> None:
        if path == "/api/repos/create" and self.command == "POST":
            return self._create_repo(json.loads(self._body() or b"{}"))
        if path == "/api/validate-yaml" and self.command == "POST":
            return self._validate_yaml(json.loads(self._body() or b"{}"))
        m = re.match(r"^/api/(models|datasets|spaces)/([^/]+/[^/]+)(?:/(.*))?$", path)
        if m:
            rtype, repo_id, rest = _TYPES[m.group(1)], m.group(2), m.group(3) or ""
            return self._api(rtype, repo_id, rest, query)
        m = re.match(r"^/(?:(datasets|spaces)/)?([^/]+/[^/]+)/resolve/([^/]+)/(.+)$", path)
        if m and self.command in ("GET", "HEAD"):
            rtype = _TYPES[m.group(1)] if m.group(1) else "model"
            return self._resolve_file(rtype, m.group(2), unquote(m.group(3)), unquote(m.group(4)))
        raise _Error(404, f"no route for {self.command} {path}")

    def _create_repo(self, payload: dict) -> None:
        hub = self.hub
        rtype = payload.get("type") or "model"
        name, org = payload["name"], payload.get("organization")
        repo_id = f"{org}/{name}" if org else f"user/{name}"
        prefix = "" if rtype == "model" else f"{rtype}s/"
        with hub.lock:
            if (rtype, repo_id) in hub.repos:
                return self._send(409, {"error": "You already created this repo", "url": f"{hub.url}/{prefix}{repo_id}"})
            repo = {"private": payload.get("visibility") == "private" or bool(payload.get("private")),
                    "commits": {}, "branches": {}, "tags": {}}
            hub.repos[(rtype, repo_id)] = repo
            hub._commit(repo, "main", "initial commit", {".gitattributes": GITATTRIBUTES}, [])
        self._send(200, {"url": f"{hub.url}/{prefix}{repo_id}", "name": repo_id, "id": repo_id})

    def _validate_yaml(self, payload: dict) -> None:
        text = payload.get("content", "")
        m = re.match(r"^---\n(.*?)\n---", text, re.S)
        try:
            meta = yaml.safe_load(m.group(1)) if m else {}
        except yaml.YAMLError as exc:
            return self._send(400, {"errors": [{"message": f"invalid YAML: {exc}"}], "warnings": []})
        if meta is not None and not isinstance(meta, dict):
            return self._send(400, {"errors": [{"message": "metadata must be a mapping"}], "warnings": []})
        self._send(200, {"errors": [], "warnings": []})

    def _api(self, rtype: str, repo_id: str, rest: str, query: dict) -> None:
        hub = self.hub
        with hub.lock:
            repo = hub._get_repo(rtype, repo_id)
        parts = rest.split("/", 1) if rest else [""]
        op, arg = parts[0], unquote(parts[1]) if len(parts) > 1 else ""
        if op in ("", "revision") and self.command == "GET":
            with hub.lock:
                sha = hub._resolve(repo, arg or "main")
                files = repo["commits"][sha]["files"]
            info = {"id": repo_id, "sha": sha, "private": repo["private"], "disabled": False,
                    "siblings": [{"rfilename": p} for p in sorted(files)], "tags": [], "downloads": 0, "likes": 0}
            return self._send(200, info)
        if op == "tree" and self.command == "GET":
            rev, _, sub = arg.partition("/")
            with hub.lock:
                sha = hub._resolve(repo, rev)
                files = repo["commits"][sha]["files"]
            recursive = query.get("recursive", ["false"])[0].lower() in ("1", "true")
            out = []
            for p, b in sorted(files.items()):
                if sub and not p.startswith(sub.rstrip("/") + "/"):
                    continue
                rel = p[len(sub.rstrip("/")) + 1:] if sub else p
                if not recursive and "/" in rel:
                    continue
                out.append({"type": "file", "oid": b, "size": (hub.root / "blobs" / b).stat().st_size, "path": p})
            return self._send(200, out)
        if op == "preupload" and self.command == "POST":
            payload = json.loads(self._body() or b"{}")
            with hub.lock:
                head = repo["branches"].get(arg or "main")
                files = repo["commits"][head]["files"] if head else {}
            return self._send(200, {"files": [{"path": f["path"], "uploadMode": "regular", "shouldIgnore": False,
                                               "oid": files.get(f["path"])} for f in payload.get("files", [])],
                                    "commitOid": head})
        if op == "commit" and self.command == "POST":
            return self._commit(repo, arg or "main", query, rtype, repo_id)
        if op == "tag" and self.command == "POST":
            payload = json.loads(self._body() or b"{}")
            with hub.lock:
                if payload["tag"] in repo["tags"]:
                    raise _Error(409, f"Tag {payload['tag']} already exists")
                repo["tags"][payload["tag"]] = hub._resolve(repo, arg or "main")
            return self._send(200, {})
        if op == "tag" and self.command == "DELETE":
            with hub.lock:
                if repo["tags"].pop(arg, None) is None:
                    raise _Error(404, f"no tag {arg}", "RevisionNotFound")
            return self._send(200, {})
        if op == "branch" and self.command == "POST":
            payload = json.loads(self._body() or b"{}")
            with hub.lock:
                if arg in repo["branches"]:
                    raise _Error(409, f"Branch {arg} already exists")
                repo["branches"][arg] = hub._resolve(repo, payload.get("startingPoint") or "main")
            return self._send(200, {})
        if op == "refs" and self.command == "GET":
            with hub.lock:
                branches = [{"name": b, "ref": f"refs/heads/{b}", "targetCommit": c} for b, c in repo["branches"].items()]
                tags = [{"name": t, "ref": f"refs/tags/{t}", "targetCommit": c} for t, c in repo["tags"].items()]
            return self._send(200, {"branches": branches, "tags": tags, "converts": []})
        raise _Error(404, f"no route for {self.command} /api/{rtype}s/{repo_id}/{rest}")

    def _commit(self, repo: dict, branch: str, query: dict, rtype: str, repo_id: str) -> None:
        hub = self.hub
        body = self._body()
        if "create_pr" in query:
            raise _Error(400, "pull requests are not supported by the stand-in")
        header, added, deleted, deleted_folders = None, {}, [], []
        for line in body.splitlines():
            if not line.strip():
                continue
            item = json.loads(line)
            key, value = item["key"], item["value"]
            if key == "header":
                header = value
            elif key == "file":
                if value.get("encoding") != "base64":
                    raise _Error(400, "only base64 file content is supported")
                added[value["path"]] = base64.b64decode(value["content"])
            elif key == "deletedFile":
                deleted.append(value["path"])
            elif key == "deletedFolder":
                deleted_folders.append(value["path"])
            else:
                raise _Error(400, f"unsupported commit operation {key!r} (the stand-in stores regular files only)")
        if header is None:
            raise _Error(400, "commit without header")
        if hub._hold and hub._hold_after > 0:
            hub._hold_after -= 1
        elif hub._hold:
            hub._hold = False
            hub.commit_arrived.set()
            hub._release.wait(timeout=120)
            self.close_connection = True  # dropped: nothing applied, no reply
            return
        with hub.lock:
            if branch not in repo["branches"]:
                raise _Error(404, f"Invalid rev id: {branch}", "RevisionNotFound")
            oid = hub._commit(repo, branch, header.get("summary", ""), added, deleted, deleted_folders,
                              header.get("parentCommit"))
        prefix = "" if rtype == "model" else f"{rtype}s/"
        self._send(200, {"commitUrl": f"{hub.url}/{prefix}{repo_id}/commit/{oid}", "commitOid": oid, "success": True,
                         "pullRequestUrl": None})

    def _resolve_file(self, rtype: str, repo_id: str, revision: str, path: str) -> None:
        hub = self.hub
        with hub.lock:
            repo = hub._get_repo(rtype, repo_id)
            sha = hub._resolve(repo, revision)
            blob = repo["commits"][sha]["files"].get(path)
        if blob is None:
            raise _Error(404, "Entry not found", "EntryNotFound")
        data = (hub.root / "blobs" / blob).read_bytes()
        self._send(200, body=data, headers={"X-Repo-Commit": sha, "ETag": f'"{blob}"'})


def isolate_hf(monkeypatch, folder: str | Path) -> None:
    """Keep in-process ``huggingface_hub`` / ``datasets`` calls out of the user's caches: the hub cache
    and the datasets cache go to ``folder`` (both are read per call), and uploads take the plain
    ``create_commit`` path instead of starting an hf_xet session (which keeps logs in ``~/.cache``;
    the subprocess tests exercise the hf_xet upload pipeline with their own ``HF_HOME``)."""
    import datasets
    import huggingface_hub.constants as constants

    folder = Path(folder)
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(folder / "hub"))
    monkeypatch.setattr(constants, "HF_HUB_DISABLE_XET", True)
    monkeypatch.setattr(datasets.config, "HF_DATASETS_CACHE", str(folder / "datasets"))
