"""Child process of the episode fuzz test: corrupts copies of episode files and judges each copy.

    python _fuzz_episodes_child.py OUT.jsonl SEED BASE.h5:N_XOR:N_META:N_BLOCK:N_ZERO:N_TRUNC ...

For every copy it runs ``validate_episode`` and two full reads through ``EpisodeReader`` (every
stream, every frame's bytes and decoded pixels, every event, every attribute), one with ``verify=False``
(what is there) and one with ``verify=True`` (what the reader lets through), each under a per-case
alarm. It appends one JSON line per copy to OUT.jsonl as soon as the copy is judged. It runs in its own process so that a hang inside HDF5 (which
no Python alarm can interrupt) or a crash ends this process, not the test run.
"""
from __future__ import annotations

import hashlib
import json
import random
import signal
import sys
import time
import traceback
from pathlib import Path

import h5py
import numpy as np

from miccheck_data.errors import MicCheckError
from miccheck_data.reader import EpisodeReader
from miccheck_data.validate import errors, validate_episode

CASE_LIMIT_S = 10.0  # per call; a healthy call takes milliseconds


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang()


def digest(path: Path, verify: bool) -> str:
    """SHA-256 over everything the reader returns for the file (and its ``summary``, which ``info`` prints)."""
    h = hashlib.sha256()

    def put(*items):
        for x in items:
            h.update(x.tobytes() if isinstance(x, np.ndarray) else repr(x).encode("utf-8", "surrogatepass"))

    with EpisodeReader(path, verify=verify) as ep:
        put(sorted(ep.attrs.items()), ep.labels, ep.episode_id, ep.task, ep.control_rate_hz, ep.version)
        put(ep.audio_names, ep.camera_names, ep.has_robot)
        for name in ep.audio_names:
            a = ep.audio(name)
            put(a.sample_rate, a.channels, a.device, a.n_samples, a.blocks, a.read())
        for name in ep.camera_names:
            c = ep.camera(name)
            put(c.encoding, c.width, c.height, c.fps, c.time_ns)
            for i in range(len(c)):
                if c.encoding == "jpeg":
                    put(c.frame_bytes(i))
                put(c.frame(i))
        if ep.has_robot:
            r = ep.robot
            put(r.joint_names, r.action_names, r.state_units, r.action_units, r.time_ns, r.state(), r.action())
        for e in ep.events():
            put(e.time_ns, e.kind, json.dumps(e.data, sort_keys=True))
        summary = ep.summary()  # what `miccheck info` prints
        summary.pop("path")
        put(json.dumps(summary, sort_keys=True, default=str))
    return h.hexdigest()


def chunk_mask(path: Path) -> np.ndarray:
    """True for every byte of the file that lies in a dataset chunk (the rest: metadata and heaps)."""
    mask = np.zeros(path.stat().st_size, dtype=bool)
    with h5py.File(path, "r", locking=False) as f:
        def visit(_, obj):
            if isinstance(obj, h5py.Dataset) and obj.chunks:
                for i in range(obj.id.get_num_chunks()):
                    info = obj.id.get_chunk_info(i)
                    mask[info.byte_offset: info.byte_offset + info.size] = True
        f.visititems(visit)
    return mask


def corruptions(data: bytes, mask: np.ndarray, rng: random.Random, counts: list[int]):
    """Yield (kind, description, corrupted bytes)."""
    n_xor, n_meta, n_block, n_zero, n_trunc = counts
    size = len(data)
    meta = np.flatnonzero(~mask)
    for _ in range(n_xor):
        off, x = rng.randrange(size), rng.randrange(1, 256)
        b = bytearray(data); b[off] ^= x
        yield "xor", f"byte {off} ^= {x:#04x}", bytes(b)
    for _ in range(n_meta):
        off, x = int(meta[rng.randrange(len(meta))]), rng.randrange(1, 256)
        b = bytearray(data); b[off] ^= x
        yield "xor-meta", f"byte {off} ^= {x:#04x} (outside chunks)", bytes(b)
    for kind, n in (("block", n_block), ("zeros", n_zero)):
        for _ in range(n):
            length = rng.randint(16, 4096)
            off = rng.randrange(size - length)
            fill = bytes(rng.randrange(256) for _ in range(length)) if kind == "block" else bytes(length)
            yield kind, f"{length} B at {off}", data[:off] + fill + data[off + length:]
    for _ in range(n_trunc):
        keep = rng.randrange(size)
        yield "truncate", f"kept {keep} of {size} B", data[:keep]


def judge(path: Path, original: str) -> dict:
    row = {"tracebacks": [], "hang": False}

    def timed(what, fn):
        signal.setitimer(signal.ITIMER_REAL, CASE_LIMIT_S)
        try:
            return fn()
        except Hang:
            row["hang"] = True
            row["tracebacks"].append(f"{what}: no result within {CASE_LIMIT_S} s")
        except MicCheckError as exc:
            return exc
        except Exception:
            row["tracebacks"].append(f"{what}: {traceback.format_exc()}")
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        return None

    problems = timed("validate", lambda: validate_episode(path))
    damage = errors(problems) if isinstance(problems, list) else []
    row["detected"] = bool(damage)
    row["problem"] = str(damage[0]) if damage else ""
    raw = timed("read(verify=False)", lambda: digest(path, verify=False))
    row["changed"] = raw != original  # an error (MicCheckError) counts as changed output
    checked = timed("read(verify=True)", lambda: digest(path, verify=True))
    row["verified_read"] = ("same" if checked == original else "error" if isinstance(checked, MicCheckError)
                            else "wrong")
    return row


def run_base(spec: str, rng: random.Random, log) -> None:
    """Corrupt copies of one base file (``BASE:N_XOR:N_META:N_BLOCK:N_ZERO:N_TRUNC``), one JSON line each."""
    base, *counts = spec.split(":")
    base = Path(base)
    data = base.read_bytes()
    original = digest(base, verify=True)
    assert digest(base, verify=False) == original and not errors(validate_episode(base))
    for n, (kind, what, blob) in enumerate(corruptions(data, chunk_mask(base), rng, [int(c) for c in counts])):
        # A new name for every copy: HDF5 hands a file still open in this process (a leaked handle)
        # to the next open of the same name, which would judge the previous copy again.
        case = base.with_name(f"case_{n:04d}.h5")
        case.write_bytes(blob)
        t = time.monotonic()
        row = judge(case, original)
        case.unlink()
        row.update(base=base.name, kind=kind, what=what, seconds=round(time.monotonic() - t, 3))
        log.write(json.dumps(row) + "\n")
        log.flush()  # a killed child still tells where it was


def main() -> None:
    out, seed, specs = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3:]
    signal.signal(signal.SIGALRM, _alarm)
    rng = random.Random(seed)
    with out.open("a") as log:
        for spec in specs:
            run_base(spec, rng, log)


if __name__ == "__main__":
    main()
