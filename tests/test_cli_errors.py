"""Every ``miccheck`` subcommand against broken inputs: one ``miccheck: error:`` line, exit 2, no traceback.

The subcommands are enumerated from ``build_parser()`` (the ones ``recorders`` and ``miccheck_models``
register included), so a new subcommand is covered by the generic cases (a bad option, every path
argument missing) without touching this file. The cases run in-process through ``main(argv)``; the Hub
commands (a closed port and a server answering 500 as ``HF_ENDPOINT``) and a missing ``sounddevice`` run
as real processes. "unexpected" in a message means the last-resort handler caught something nobody
anticipated, so every case here also asserts its absence.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from miccheck_data import Dataset
from miccheck_data.cli import build_parser, main

from conftest import write_episode

TOKEN = "hf_CLI_ERRORS_SECRET_42"
REPO = Path(__file__).resolve().parents[1]


def leaves(parser: argparse.ArgumentParser, prefix: tuple = ()):
    """``(("train", "melcnn"), subparser)`` for every runnable subcommand."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix, parser
        return
    for name, sp in subs[0].choices.items():
        yield from leaves(sp, prefix + (name,))


LEAVES = {" ".join(path): p for path, p in leaves(build_parser())}


def assert_clean(rc, err: str, expected: int = 2, match: str | None = None, out: str = "") -> str:
    """The run failed with ``expected`` and a ``miccheck: error:`` last line, no traceback, nothing unexpected.

    ``expected`` 1 is ``validate``'s verdict: its problems are on stdout (``out``), not an error line."""
    text = err.replace("\r", "\n")
    lines = [line for line in text.splitlines() if line.strip()]
    assert rc == expected, f"exit {rc}, expected {expected}:\n{text[-3000:]}"
    assert "Traceback" not in text + out and "unexpected" not in text, text[-3000:]
    if expected == 1:
        assert out.strip() and not out.strip().endswith(": valid"), out
        return out.strip().splitlines()[-1]
    assert lines and lines[-1].startswith("miccheck: error: "), text[-3000:]
    if match is not None:
        assert match in lines[-1], lines[-1]
    return lines[-1]


def run_main(capsys, *argv) -> tuple[int, str, str]:
    """``main(argv)`` in this process: exit status, stdout, stderr."""
    capsys.readouterr()
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------------------------------ fixtures
@pytest.fixture(autouse=True)
def _no_real_hub(monkeypatch, tmp_path):
    """In-process Hub calls go to a closed port, never to huggingface.co, and no cache outside tmp."""
    import huggingface_hub.constants as constants

    from _hub_standin import isolate_hf

    isolate_hf(monkeypatch, tmp_path / "hf")
    closed = "http://127.0.0.1:9"
    monkeypatch.setattr(constants, "ENDPOINT", closed)
    monkeypatch.setattr(constants, "HUGGINGFACE_CO_URL_TEMPLATE", closed + "/{repo_id}/resolve/{revision}/{filename}")


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    """Broken inputs, made once: paths, files, datasets and run folders."""
    import torch

    from miccheck_models.act.config import ACTConfig
    from miccheck_models.act.policy import ACTPolicy
    from miccheck_models.melcnn.config import MelCNNConfig
    from miccheck_models.melcnn.model import MelCNN
    from miccheck_models.melcnn.train import default_features

    root = tmp_path_factory.mktemp("bad")
    b = {"root": root, "missing": root / "missing", "empty": root / "empty", "text": root / "text.h5"}
    b["empty"].mkdir()
    b["text"].write_text("this is not HDF5\n")
    ds = Dataset.create(root / "ds", name="ds")
    for i, obj in enumerate(["glass_cup", "plush_toy"]):
        write_episode(ds.new_episode, seed=i, seconds=0.3, labels={"object": obj, "interaction": "tap", "condition": ""})
    b["ds"] = ds.root
    b["nothing"] = Dataset.create(root / "nothing", name="nothing").root  # a dataset of zero episodes
    sf.write(str(root / "zero.wav"), np.zeros((0, 1), np.int16), 16_000, subtype="PCM_16")
    b["zero_wav"] = root / "zero.wav"

    torch.manual_seed(0)
    mel = MelCNN(MelCNNConfig(class_names=["glass_cup", "plush_toy", "blank"], features=default_features(16_000)))
    b["mel"] = mel.eval().save_pretrained(root / "mel")
    cfg = ACTConfig.small(camera_names=("front",), use_audio=False)
    stats = {"observation.state": {"mean": np.zeros(6), "std": np.ones(6)},
             "action": {"mean": np.zeros(6), "std": np.ones(6)}}
    policy = ACTPolicy.from_config(cfg, stats)
    b["act"] = policy.save(root / "act")

    def damaged(src: Path, name: str, how) -> Path:
        import shutil

        dst = root / name
        shutil.copytree(src, dst)
        how(dst)
        return dst

    b["damaged_mel"] = [
        damaged(b["mel"], "mel_no_model", lambda d: (d / "model.safetensors").unlink()),
        damaged(b["mel"], "mel_no_config", lambda d: (d / "config.json").unlink()),
        damaged(b["mel"], "mel_bad_json", lambda d: (d / "config.json").write_text("{not json")),
        damaged(b["mel"], "mel_list_json", lambda d: (d / "config.json").write_text("[]")),
        damaged(b["mel"], "mel_truncated", lambda d: _truncate(d / "model.safetensors")),
        damaged(b["mel"], "mel_random", lambda d: (d / "model.safetensors").write_bytes(os.urandom(4096))),
        damaged(b["mel"], "mel_wrong_config",
                lambda d: (d / "config.json").write_text(json.dumps({"model": "miccheck-melcnn", "nope": 1}))),
        damaged(b["mel"], "mel_bad_train_config", lambda d: (d / "train_config.json").write_bytes(b"\xff\xfe[")),
        b["act"],  # a run of the other model type
        b["empty"],
        b["text"],
    ]
    b["damaged_act"] = [
        damaged(b["act"], "act_no_stats", lambda d: (d / "stats.safetensors").unlink()),
        damaged(b["act"], "act_no_model", lambda d: (d / "model.safetensors").unlink()),
        damaged(b["act"], "act_truncated", lambda d: _truncate(d / "model.safetensors")),
        damaged(b["act"], "act_random", lambda d: (d / "model.safetensors").write_bytes(os.urandom(4096))),
        damaged(b["act"], "act_bad_json", lambda d: (d / "config.json").write_text("{not json")),
        damaged(b["act"], "act_list_json", lambda d: (d / "config.json").write_text("[]")),
        damaged(b["act"], "act_bad_stats", lambda d: (d / "stats.safetensors").write_bytes(b"\0" * 64)),
        b["mel"],
        b["empty"],
    ]
    return b


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])


OUTPUTS = ("out",)  # argument names of folders a command creates: a missing one is fine there


def _missing_args(name: str, parser: argparse.ArgumentParser, missing: Path) -> list[str] | None:
    """The command with every input path missing and every repo id malformed (None: it has no input)."""
    argv, inputs = name.split(), 0
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction) or (a.option_strings and not a.required):
            continue
        inputs += a.dest not in OUTPUTS
        value = "not a repo id" if "repo" in a.dest else str(missing / a.dest)
        argv += ([a.option_strings[0]] if a.option_strings else []) + [value]
    return argv if inputs else None


# ------------------------------------------------------------------------------------ generic cases
@pytest.mark.parametrize("name", sorted(LEAVES))
def test_bad_option_is_one_line(name, capsys):
    rc, _, err = run_main(capsys, *name.split(), "--no-such-option")
    assert_clean(rc, err, match=name)


@pytest.mark.parametrize("name", sorted(n for n, p in LEAVES.items() if _missing_args(n, p, Path("m"))))
def test_missing_paths(name, bad, capsys, monkeypatch):
    monkeypatch.setenv("HF_TOKEN", TOKEN)
    rc, out, err = run_main(capsys, *_missing_args(name, LEAVES[name], bad["missing"]))
    line = assert_clean(rc, err, out=out)
    assert TOKEN not in err, line
    assert not bad["missing"].exists(), f"{name} created {bad['missing']}"


# ----------------------------------------------------------------------------------- specific cases
def _specific(b) -> list[tuple[list, int]]:
    """``(argv, expected exit)`` for every broken input of every subcommand."""
    cases = []
    for cmd in ("info", "recover", "migrate"):
        cases += [([cmd, b["text"]], 2), ([cmd, b["empty"]], 2)]
    cases += [(["validate", b["text"]], 1), (["validate", b["empty"]], 1)]
    from recorders.sim.tasks import task_names

    for what in ("materials", *task_names()):
        cases += [(["synth", what, b["text"]], 2), (["synth", what, b["root"] / "s", "--seed", "x"], 2)]
    cases += [(["synth", "materials", b["root"] / "s2", "--seconds", "-1"], 2),
              (["synth", "materials", b["root"] / "s3", "--takes-per-class", "0"], 2),
              (["synth", "sound-sorting", b["root"] / "s4", "--episodes", "-3"], 2)]
    cases += [(["import-wav", b["empty"], b["root"] / "w1"], 2),
              (["import-wav", b["root"], b["root"] / "w2", "--label-regex", "("], 2),
              (["import-wav", b["root"], b["root"] / "w3", "--test-regex", "[a-"], 2)]
    for fmt in ("hf", "lerobot"):
        cases += [(["export", fmt, b["empty"], b["root"] / f"x_{fmt}"], 2),
                  (["export", fmt, b["text"], b["root"] / f"y_{fmt}"], 2),
                  (["export", fmt, b["ds"], b["text"]], 2)]
    cases += [(["import", "hf", b["empty"], b["root"] / "i1"], 2), (["import", "hf", b["text"], b["root"] / "i2"], 2),
              (["publish", b["empty"], "me/x"], 2), (["publish", b["text"], "me/x"], 2)]
    for model in ("melcnn", "act"):
        cases += [(["train", model, "--dataset", b["empty"], "--out", b["root"] / f"t_{model}"], 2),
                  (["train", model, "--dataset", b["nothing"], "--out", b["root"] / f"u_{model}"], 2),
                  (["train", model, "--dataset", b["text"], "--out", b["root"] / f"v_{model}"], 2)]
    cases += [(["train", "melcnn", "--dataset", b["ds"], "--out", b["root"] / "t2", "--channels", "a,b"], 2),
              (["train", "melcnn", "--dataset", b["ds"], "--out", b["root"] / "t3", "--label-key", "nope"], 2)]
    for run in b["damaged_mel"]:
        cases += [(["eval", "melcnn", run, "--dataset", b["ds"]], 2), (["classify", run, b["zero_wav"]], 2),
                  (["push-model", run, "me/m"], 2)]
    cases += [(["classify", b["mel"], b["zero_wav"]], 2), (["classify", b["mel"], b["text"]], 2),
              (["classify", b["mel"], b["empty"]], 2), (["classify", b["mel"], b["ds"] / "manifest.json"], 2),
              (["classify", b["mel"], b["zero_wav"], "--hop", "0"], 2),
              (["eval", "melcnn", b["mel"], "--dataset", b["empty"]], 2)]
    for run in b["damaged_act"]:
        cases += [(["eval", "act", run, "--episodes", "1", "--no-video"], 2),
                  (["rollout", run, b["root"] / "roll", "--sim"], 2)]
    cases += [(["push-model", run, "me/a"], 2) for run in b["damaged_act"][:2]]
    cases += [(["pull-model", "not a repo id"], 2), (["pull-model", "../../etc"], 2),
              (["demo", "--out", b["text"]], 2), (["demo", "--epochs", "many"], 2),
              (["devices", "--json", "--bogus"], 2),
              (["calibrate", b["missing"] / "tty", "--out", b["root"] / "c.json", "--seconds", "0.1"], 2),
              (["calibrate", "--sim", "--out", b["root"] / "c.json", "--seconds", "-1"], 2),
              (["record", b["root"] / "r", "--sim", "--seconds", "x"], 2),
              (["record", b["root"] / "r", "--sim", "--fps", "0"], 2),
              (["record", b["root"] / "r", "--sim", "--fault-rate", "2"], 2),
              (["record", b["root"] / "r", "--sim", "--label", "novalue"], 2),
              (["record", b["root"] / "r", "--config", b["missing"] / "rig.json"], 2),
              (["record", b["root"] / "r", "--config", b["text"]], 2),
              (["record", b["text"], "--sim", "--seconds", "0.2"], 2)]
    cases += [(["annotate", "contacts", b["text"]], 2), (["annotate", "contacts", b["empty"]], 2),
              (["view", b["text"]], 2), (["view", b["empty"]], 2),
              (["listen", b["text"]], 2), (["listen", b["damaged_mel"][0]], 2),
              (["listen", b["mel"], "--hop", "0"], 2)]
    return cases


def test_every_subcommand_has_a_specific_case(bad):
    covered = set()
    for argv, _ in _specific(bad):
        words = [str(a) for a in argv]
        covered.add(" ".join(words[:2]) if " ".join(words[:2]) in LEAVES else words[0])
    assert covered >= set(LEAVES), f"no broken-input case for {sorted(set(LEAVES) - covered)}"


def test_specific_broken_inputs(bad, capsys, monkeypatch):
    monkeypatch.setenv("HF_TOKEN", TOKEN)
    failures = []
    for argv, expected in _specific(bad):
        rc, out, err = run_main(capsys, *argv)
        try:
            line = assert_clean(rc, err, expected, out=out)
            assert TOKEN not in err
        except AssertionError as exc:
            failures.append(f"{' '.join(map(str, argv))}:\n{exc}")
        else:
            print(f"{' '.join(map(str, argv))} -> {line}", file=sys.__stdout__)
    assert not failures, "\n\n".join(failures)


def test_train_melcnn_refuses_one_class(bad, capsys, tmp_path):
    """One class is learnt by a constant: "accuracy 1.0" would mean nothing, so training refuses."""
    from miccheck_data.importers import import_audio_files

    (tmp_path / "wavs" / "cup").mkdir(parents=True)
    for i in range(4):
        sf.write(str(tmp_path / "wavs" / "cup" / f"{i}.wav"),
                 np.random.default_rng(i).integers(-3000, 3000, 16_000).astype(np.int16), 16_000)
    one = import_audio_files(tmp_path / "wavs", tmp_path / "one", progress=False).root
    rc, _, err = run_main(capsys, "train", "melcnn", "--dataset", one, "--out", tmp_path / "run", "--workers", "0")
    assert_clean(rc, err, match="only one class ('cup')")


def test_unanticipated_failure_says_unexpected(capsys, monkeypatch, tmp_path):
    """The last-resort handler: a bug is one line with its type, and MICCHECK_DEBUG=1 shows the traceback."""
    import miccheck_data.cli as cli

    def boom(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "cmd_info", boom)
    rc, _, err = run_main(capsys, "info", tmp_path)
    assert rc == 2 and "Traceback" not in err
    assert err.strip() == "miccheck: error: info: unexpected ZeroDivisionError: a bug (set MICCHECK_DEBUG=1 for the traceback)"
    monkeypatch.setenv("MICCHECK_DEBUG", "1")
    rc, _, err = run_main(capsys, "info", tmp_path)
    assert rc == 2 and "Traceback" in err and err.strip().endswith("(set MICCHECK_DEBUG=1 for the traceback)")
    monkeypatch.delenv("MICCHECK_DEBUG")

    def leaky(args):
        raise RuntimeError(f"server said: you sent Bearer {TOKEN}")

    monkeypatch.setattr(cli, "cmd_info", leaky)
    rc, _, err = run_main(capsys, "info", tmp_path)
    assert rc == 2 and "unexpected RuntimeError: server said: you sent Bearer ***" in err and TOKEN not in err


# ------------------------------------------------------------------------------- real processes
class _Answer500(BaseHTTPRequestHandler):
    """Answers every request with 500 and echoes the request's Authorization header back."""

    def _reply(self):
        body = f"bad request, you sent: {self.headers.get('Authorization')}".encode()
        self.send_response(500)
        self.send_header("Content-Type", "text/plain")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    do_GET = do_POST = do_PUT = do_HEAD = do_DELETE = _reply

    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def server500():
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Answer500)
    srv.daemon_threads = True
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()
    srv.server_close()


def cli(*argv, env_extra=None, tmp: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HF_")}
    env.update({"HF_TOKEN": TOKEN, "HF_HOME": str(tmp / "hfhome"), "TMPDIR": str(tmp), "HF_HUB_DISABLE_TELEMETRY": "1",
                "HF_HUB_ETAG_TIMEOUT": "5", "HF_HUB_DOWNLOAD_TIMEOUT": "5",
                "PYTHONPATH": os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])})
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-m", "miccheck_data.cli", *map(str, argv)], env=env,
                          capture_output=True, text=True, timeout=120, cwd=tmp)


@pytest.mark.parametrize("where", ["closed", "500"])
def test_hub_commands_unreachable_or_failing(where, bad, server500, tmp_path):
    endpoint = "http://127.0.0.1:9" if where == "closed" else server500  # port 9 (discard) is closed here
    (tmp_path / "tmp").mkdir()
    for argv in (["publish", bad["ds"], "me/rec"], ["import", "hf", "me/rec", tmp_path / "imp"],
                 ["push-model", bad["mel"], "me/mel"], ["pull-model", "me/mel", "--out", tmp_path / "pulled"]):
        r = cli(*argv, env_extra={"HF_ENDPOINT": endpoint}, tmp=tmp_path / "tmp")
        line = assert_clean(r.returncode, r.stderr, match=endpoint)
        assert ("cannot reach the Hub at" if where == "closed" else "answered 500") in line, line
        assert TOKEN not in r.stderr + r.stdout, line
        assert ("me/rec" if "rec" in str(argv) else "me/mel") in line
    assert not (tmp_path / "imp").exists() and not (tmp_path / "pulled").exists()
    assert not list((tmp_path / "tmp").glob("miccheck-*")), "a failed download left its temporary folder"


def test_record_without_sounddevice_names_the_extra(tmp_path):
    """``sounddevice`` absent (simulated: ``sys.modules['sounddevice'] = None`` in a sitecustomize)."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text("import sys\nsys.modules['sounddevice'] = None\n")
    extra = {"PYTHONPATH": os.pathsep.join([str(site), str(REPO), os.environ.get("PYTHONPATH", "")])}
    r = cli("record", tmp_path / "out", "--mic", "pulse", "--seconds", "0.5", env_extra=extra, tmp=tmp_path)
    assert_clean(r.returncode, r.stderr, match="pip install 'miccheck[record]'")
    assert "libportaudio2" in r.stderr
    r = cli("devices", "--no-cameras", env_extra=extra, tmp=tmp_path)
    assert r.returncode == 0 and "miccheck[record]" in r.stdout + r.stderr, r.stdout + r.stderr


def test_missing_servo_sdk_says_what_to_install(tmp_path):
    """``scservo_sdk`` (feetech-servo-sdk, a core dependency) absent: record and calibrate say what to install."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text("import sys\nsys.modules['scservo_sdk'] = None\n")
    extra = {"PYTHONPATH": os.pathsep.join([str(site), str(REPO), os.environ.get("PYTHONPATH", "")])}
    for argv in (["record", tmp_path / "out", "--sim", "--seconds", "0.3"],
                 ["calibrate", "--sim", "--out", tmp_path / "c.json"]):
        r = cli(*argv, env_extra=extra, tmp=tmp_path)
        assert_clean(r.returncode, r.stderr, match="scservo_sdk is not installed (pip install feetech-servo-sdk)")
