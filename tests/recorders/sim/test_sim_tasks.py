"""Every simulated task in the registry provides what ``record``, ``rollout``, ``synth`` and ``eval act`` call."""
import inspect

import pytest

from recorders.sim.tasks import TASKS, task, task_names

CONTRACT = ("CONDITIONS", "BINS", "DEMO_SECONDS", "ROLLOUT_SECONDS", "record_demonstrations", "run_rollouts",
            "write_demonstrations")


@pytest.mark.parametrize("name", list(TASKS))
def test_each_task_rig_module_has_the_contract(name):
    rig = task(name).rig()
    missing = [k for k in CONTRACT if not hasattr(rig, k)]
    assert not missing, f"{name}: recorders.sim.{TASKS[name].package}.rig lacks {missing}"
    assert len(rig.CONDITIONS) >= 2 and rig.ROLLOUT_SECONDS > 0 and rig.DEMO_SECONDS > 0
    params = inspect.signature(rig.run_rollouts).parameters
    for kw in ("episodes_per_condition", "seed", "max_seconds", "status", "task", "swap_audio", "image_size"):
        assert kw in params, f"{name}: run_rollouts has no {kw}="


def test_unknown_task_is_one_clear_error():
    with pytest.raises(ValueError, match="unknown simulated task 'pouring'.*sound-sorting"):
        task("pouring")
    assert "sound-sorting" in task_names()
