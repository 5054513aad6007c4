"""ACT presets: one resolution for every entry point, flags default to the preset, and a run folder that
carries its preset into evaluation."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from miccheck_data.cli import build_parser, main
from miccheck_models.act.presets import PRESETS, SOUND_SORTING, get_preset
from miccheck_models.act.train import ACTTrainConfig
from miccheck_models.cli import train_act_parser, train_config_from_args

REPO = Path(__file__).resolve().parents[2]
TRAIN = ["train", "act", "--dataset", "d", "--out", "o"]


def _benchmark():
    spec = importlib.util.spec_from_file_location("bench_act_ablation", REPO / "benchmarks" / "bench_act_ablation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _resolved(tc: ACTTrainConfig) -> dict:
    """Everything train_config.json holds that does not come from the dataset."""
    tc = tc.resolved()
    return {"train": tc.to_dict(), "preset": get_preset(tc.preset).to_dict(), "act": tc.declared_config().to_dict()}


def test_benchmark_defaults_and_cli_preset_resolve_to_the_same_recipe():
    bench = _benchmark()
    from_bench = _resolved(bench.train_config(bench.parse_args([]), use_audio=True))
    from_cli = _resolved(train_config_from_args(build_parser().parse_args(TRAIN + ["--preset", "sound-sorting"])))
    from_torchrun = _resolved(train_config_from_args(train_act_parser().parse_args(TRAIN[2:] + ["--preset", "sound-sorting"])))
    assert from_bench == from_cli == from_torchrun
    t, act = from_cli["train"], from_cli["act"]
    assert (t["steps"], t["audio_window_s"], t["audio_tokens"], t["oversample_motion"]) == (12000, 1.0, 5, 3.0)
    assert (act["chunk_size"], act["n_action_steps"], act["n_audio_tokens"], act["image_size"]) == (50, 40, 5, [96, 128])
    # the vision-only arm differs in exactly that
    vision = _resolved(bench.train_config(bench.parse_args([]), use_audio=False))
    assert {k for k in vision["train"] if vision["train"][k] != t[k]} == {"use_audio"}


def test_every_recipe_flag_defaults_to_the_preset():
    args = build_parser().parse_args(TRAIN)
    for flag in ("steps", "batch_size", "chunk_size", "audio_window", "audio_tokens", "oversample_motion",
                 "n_action_steps"):
        assert getattr(args, flag) is None, flag
    for name, preset in PRESETS.items():
        tc = train_config_from_args(build_parser().parse_args(TRAIN + ["--preset", name]))
        assert (tc.steps, tc.batch_size, tc.oversample_motion) == (preset.steps, preset.batch_size,
                                                                    preset.oversample_motion)
    tc = train_config_from_args(build_parser().parse_args(TRAIN + ["--preset", "sound-sorting", "--steps", "7"]))
    assert tc.steps == 7 and tc.audio_window_s == SOUND_SORTING.audio_window_s


def test_help_lists_the_recipe_not_the_experiments(capsys):
    with pytest.raises(SystemExit):
        main(["train", "act", "--help"])
    text = capsys.readouterr().out
    assert "--preset" in text and "sound-sorting" in text and "--n-action-steps" in text
    assert "--image-shift" in text  # a recipe field (ACTPreset.image_shift_px), so an override
    for experiment in ("--state-velocity", "decoder", "paired"):
        assert experiment not in text
    # ... which stay in the Python API
    tc = ACTTrainConfig.from_preset("small", state_velocity=True, image_shift_px=2,
                                    model_overrides={"decoder_input": "queries"})
    assert tc.declared_config().state_velocity and tc.declared_config().decoder_input == "queries"


def test_unknown_preset_and_setting_are_errors():
    with pytest.raises(ValueError, match="sound-sorting"):
        ACTTrainConfig.from_preset("no-such")
    with pytest.raises(TypeError, match="audio_window"):
        ACTTrainConfig.from_preset("small", audio_window=1.0)
    with pytest.raises(ValueError, match="dataset"):
        type(SOUND_SORTING)(name="x", summary="", model={"camera_names": ("a",)})


def test_the_run_folder_carries_the_preset_into_evaluation(tmp_path, sound_sorting_rig):
    from miccheck_models.act.evaluate import evaluate_act_sim
    from miccheck_models.act.policy import ACTPolicy
    from recorders.sim.sound_sorting import write_demonstrations

    demos, run = tmp_path / "demos", tmp_path / "run"
    write_demonstrations(demos, episodes=2, seed=0)
    assert main(["train", "act", "--dataset", str(demos), "--out", str(run), "--preset", "sound-sorting",
                 "--steps", "2", "--batch-size", "2", "--workers", "0"]) == 0
    saved = json.loads((run / "train_config.json").read_text())
    assert saved["train"]["preset"] == "sound-sorting" and saved["preset"] == SOUND_SORTING.to_dict()
    assert saved["train"]["steps"] == 2 and saved["train"]["audio_window_s"] == 1.0
    config = ACTPolicy.load(run).config
    assert (config.n_action_steps, config.audio_window_s, config.n_audio_tokens) == (40, 1.0, 5)
    assert config.control_rate_hz == 50.0 and config.camera_names == ("front",)
    s = evaluate_act_sim(run, episodes_per_condition=1, max_seconds=0.06, save_frames=False)  # `miccheck eval act`'s
    assert s["n_action_steps"] == 40 and s["control_rate_hz"] == config.control_rate_hz
    assert s["audio_rate"] == config.audio_sample_rate


def test_evaluation_runs_the_simulator_at_the_runs_rates_and_window(tmp_path, monkeypatch, sound_sorting_rig):
    import numpy as np

    import recorders.sim.sound_sorting.rig as rig_module
    from miccheck_data.features import LogMelConfig
    from miccheck_models.act.config import ACTConfig
    from miccheck_models.act.evaluate import evaluate_act_sim
    from miccheck_models.act.policy import ACTPolicy

    config = ACTConfig.small(camera_names=("front",), control_rate_hz=25.0, audio_window_s=1.0,
                             audio_features=LogMelConfig.policy(sample_rate=16_000))
    stats = {"observation.state": {"mean": np.zeros(6), "std": np.ones(6)},
             "action": {"mean": np.zeros(6), "std": np.ones(6)},
             "observation.audio": {"mean": np.zeros(32), "std": np.ones(32)}}
    run = ACTPolicy.from_config(config, stats).save(tmp_path / "run")
    seen = {}

    def spy(dataset, source, **kw):
        seen.update(kw, audio_s=source.audio_s)
        return sound_sorting_rig(dataset, source, **kw)

    monkeypatch.setattr(rig_module, "run_rollouts", spy)
    s = evaluate_act_sim(run, episodes_per_condition=1, max_seconds=0.12, save_frames=False)
    assert (seen["control_rate_hz"], seen["audio_rate"], seen["audio_s"]) == (25.0, 16_000, 1.0)
    assert seen["image_size"] == (96, 128) and s["audio_rate"] == 16_000 and seen["max_seconds"] == 0.12


def test_image_shift_is_a_preset_field_the_cli_overrides():
    from miccheck_data.cli import build_parser
    from miccheck_models.cli import train_config_from_args

    assert ACTTrainConfig.from_preset("small").image_shift_px == 0
    args = build_parser().parse_args(["train", "act", "--dataset", "d", "--out", "o", "--preset", "small",
                                      "--image-shift", "3"])
    assert train_config_from_args(args).image_shift_px == 3
    args = build_parser().parse_args(["train", "act", "--dataset", "d", "--out", "o", "--preset", "small"])
    assert train_config_from_args(args).image_shift_px == 0
