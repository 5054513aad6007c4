"""Calibration file format, unit conversion, the calibration run and the CLI."""

import argparse
import json
import time

import numpy as np
import pytest

from recorders.so101.bus import FeetechBus
from recorders.so101.calibration import (
    JOINT_NAMES,
    Calibration,
    CalibrationError,
    JointCalibration,
    calibrate,
)
from recorders.so101.cli import add_calibrate_command
from recorders.so101.sim_bus import ServoBusSimulator, sweep_trajectory


def make_calibration(**overrides) -> Calibration:
    joints = {
        n: JointCalibration(id=i + 1, drive_mode=0, homing_offset=0, range_min=1024, range_max=3072)
        for i, n in enumerate(JOINT_NAMES)
    }
    joints.update(overrides)
    return Calibration(joints)


def calibration_dict() -> dict:
    return make_calibration().to_dict()


# ---------------------------------------------------------------- file format


def test_json_round_trip(tmp_path):
    calib = make_calibration(wrist_roll=JointCalibration(5, 1, -120, 100, 4000))
    path = calib.save(tmp_path / "sub" / "arm.json")
    assert Calibration.load(path) == calib
    data = json.loads(path.read_text())
    assert list(data) == list(JOINT_NAMES)
    assert data["wrist_roll"] == {"id": 5, "drive_mode": 1, "homing_offset": -120, "range_min": 100, "range_max": 4000}
    assert not list(tmp_path.glob("**/*.partial"))


@pytest.mark.parametrize(
    "mutate, field, problem",
    [
        (lambda d: d["elbow_flex"].update(range_min="1024"), "elbow_flex.range_min", "expected an integer"),
        (lambda d: d["gripper"].update(range_max=5000), "gripper.range_max", "outside 0..4095"),
        (lambda d: d["gripper"].update(drive_mode=True), "gripper.drive_mode", "expected an integer"),
        (lambda d: d["wrist_flex"].update(range_min=3072), "wrist_flex.range_max", "must be below"),
        (lambda d: d["wrist_roll"].update(id=1), "wrist_roll.id", "also used by shoulder_pan"),
        (lambda d: d["shoulder_lift"].pop("homing_offset"), "shoulder_lift.homing_offset", "missing"),
        (lambda d: d["shoulder_lift"].update(extra=1), "shoulder_lift", "unknown key"),
        (lambda d: d.update(shoulder_pan=[1, 2]), "shoulder_pan", "expected an object"),
    ],
)
def test_bad_field_errors_name_file_and_field(tmp_path, mutate, field, problem):
    data = calibration_dict()
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=problem) as ei:
        Calibration.load(path)
    assert ei.value.path == str(path) and ei.value.field == field
    assert str(path) in str(ei.value) and field in str(ei.value)


def test_bad_file_errors(tmp_path):
    with pytest.raises(CalibrationError, match="not found"):
        Calibration.load(tmp_path / "missing.json")
    (tmp_path / "broken.json").write_text('{"shoulder_pan": {"id": 1,}')
    with pytest.raises(CalibrationError, match=r"broken.json: not valid JSON.*line 1"):
        Calibration.load(tmp_path / "broken.json")
    (tmp_path / "list.json").write_text("[]")
    with pytest.raises(CalibrationError, match="expected a JSON object"):
        Calibration.load(tmp_path / "list.json")
    data = calibration_dict()
    del data["gripper"]
    data["elbow"] = data.pop("elbow_flex")
    (tmp_path / "joints.json").write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match="missing joint.*elbow_flex, gripper"):
        Calibration.load(tmp_path / "joints.json")


# ---------------------------------------------------------------- units


def test_steps_to_joints():
    calib = make_calibration(
        wrist_roll=JointCalibration(5, 1, 0, 1024, 3072),
        gripper=JointCalibration(6, 0, 0, 2000, 3000),
    )
    out = calib.steps_to_joints({1: 2048, 2: 3072, 3: 1024, 4: 2048 + 512, 5: 3072, 6: 2500})
    assert out.dtype == np.float32 and out.shape == (6,)
    np.testing.assert_allclose(out, [0, 90, -90, 45, -90, 50], atol=1e-4)
    lo, hi = calib.joint_limits()
    np.testing.assert_allclose(lo, [-90, -90, -90, -90, -90, 0])
    np.testing.assert_allclose(hi, [90, 90, 90, 90, 90, 100])


def test_joints_to_steps_round_trip_and_clipping():
    calib = make_calibration(gripper=JointCalibration(6, 1, 0, 2000, 3000))
    goal = np.array([10.0, -20.0, 30.0, 0.0, 45.5, 25.0])
    steps = calib.joints_to_steps(goal)
    assert steps[6] == 2750  # drive_mode 1: 25 % counts from the max end
    np.testing.assert_allclose(calib.steps_to_joints(steps), goal, atol=360 / 4096)
    clipped = calib.joints_to_steps([500, -500, 0, 0, 0, 150])
    assert (clipped[1], clipped[2], clipped[6]) == (3072, 1024, 2000)
    with pytest.raises(ValueError, match="finite"):
        calib.joints_to_steps([0, 0, float("nan"), 0, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        calib.joints_to_steps([0, 0, 0])


# ---------------------------------------------------------------- arms


@pytest.fixture
def sim():
    with ServoBusSimulator(positions={i: 1500 + 100 * i for i in range(1, 7)}) as s:
        yield s


@pytest.fixture
def bus(sim):
    with FeetechBus(sim.port_path, timeout_s=0.03) as b:
        yield b


def test_leader_reads_joints_with_torque_off(sim, bus):
    from recorders.so101.arm import SO101Leader

    sim.set_register(2, "Torque_Enable", 1)
    calib = make_calibration()
    leader = SO101Leader(bus, calib)
    leader.connect()
    assert all(sim.get_register(i, "Torque_Enable") == 0 for i in range(1, 7))
    joints = leader.read_joints()
    assert joints.dtype == np.float32 and joints.shape == (6,)
    np.testing.assert_allclose(joints, calib.steps_to_joints([1600, 1700, 1800, 1900, 2000, 2100]))


def test_follower_moves_toward_goal_and_clips(sim, bus):
    from recorders.so101.arm import SO101Follower

    calib = make_calibration()
    follower = SO101Follower(bus, calib)
    follower.connect()
    follower.enable_torque()
    # Enabling torque must not make the arm jump.
    assert [sim.get_register(i, "Goal_Position") for i in range(1, 7)] == [1600, 1700, 1800, 1900, 2000, 2100]
    goal = np.array([20.0, -30.0, 10.0, 0.0, 5.0, 40.0], dtype=np.float32)
    sent = follower.write_joints(goal)
    np.testing.assert_allclose(sent, goal, atol=0.1)
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and not np.allclose(follower.read_joints(), goal, atol=0.1):
        time.sleep(0.02)
    np.testing.assert_allclose(follower.read_joints(), goal, atol=0.1)

    sent = follower.write_joints([400.0, -400.0, 0, 0, 0, 120.0])
    np.testing.assert_allclose(sent[[0, 1, 5]], [90, -90, 100])
    # Read back over the bus: the broadcast itself is never acknowledged.
    assert bus.sync_read("Goal_Position", [1, 2, 6]) == {1: 3072, 2: 1024, 6: 3072}
    with pytest.raises(ValueError):
        follower.write_joints([0, 0, 0, 0, 0, float("inf")])
    follower.disable_torque()
    assert all(sim.get_register(i, "Torque_Enable") == 0 for i in range(1, 7))


def test_connect_refuses_mismatched_homing_offset(sim, bus):
    from recorders.so101.arm import SO101Follower

    sim.set_register(3, "Homing_Offset", 55)
    with pytest.raises(CalibrationError, match=r"servo id 3.*Homing_Offset 55.*says 0"):
        SO101Follower(bus, make_calibration()).connect()


# ---------------------------------------------------------------- calibration run


def test_calibrate_records_range_non_interactive(tmp_path):
    out = tmp_path / "leader.json"
    with ServoBusSimulator(trajectory=sweep_trajectory(period_s=0.5)) as sim, FeetechBus(sim.port_path) as bus:
        prompts = []
        calib = calibrate(bus, out, seconds=0.6, sample_hz=100, interactive=False,
                          input_fn=prompts.append, print_fn=None)
    assert prompts == []
    assert Calibration.load(out) == calib
    spans = {1: 1000, 2: 900, 3: 900, 4: 900, 5: 1500, 6: 500}
    for n, i in zip(JOINT_NAMES, range(1, 7)):
        c = calib.joints[n]
        centre = 2500 if i == 6 else 2048
        # Sampling at 100 Hz can miss a peak by a few steps (more on a busy machine).
        assert abs(c.range_min - (centre - spans[i])) < 60, (n, c)
        assert abs(c.range_max - (centre + spans[i])) < 60, (n, c)
        assert c.homing_offset == 0


def test_calibrate_interactive_sets_homing(tmp_path):
    with ServoBusSimulator(positions={i: 1000 + 200 * i for i in range(1, 7)}) as sim, FeetechBus(sim.port_path) as bus:
        moved = []

        def hand(prompt):
            if "MIDDLE" not in prompt:
                sim.trajectory = lambda t: {i: 1000 + 200 * i + 300 * np.sin(20 * t) for i in range(1, 7)}
            moved.append(prompt)
            return ""

        calib = calibrate(bus, tmp_path / "c.json", seconds=0.5, sample_hz=100, interactive=True,
                          input_fn=hand, print_fn=None)
    assert len(moved) == 2
    for n, i in zip(JOINT_NAMES, range(1, 7)):
        c = calib.joints[n]
        assert c.homing_offset == 1000 + 200 * i - 2047
        assert abs(c.range_min - (2047 - 300)) < 30 and abs(c.range_max - (2047 + 300)) < 30


def test_calibrate_rejects_unmoved_joint_and_wrap(tmp_path):
    still = sweep_trajectory(period_s=0.3, spans={i: (2048, 800) for i in (1, 2, 4, 5, 6)})
    with ServoBusSimulator(trajectory=still) as sim, FeetechBus(sim.port_path) as bus:
        with pytest.raises(CalibrationError, match=r"not moved.*elbow_flex \(moved 0 steps\)"):
            calibrate(bus, tmp_path / "x.json", seconds=0.35, sample_hz=100, interactive=False, print_fn=None)
    wraps = sweep_trajectory(period_s=0.3, spans={i: (4000, 300) for i in range(1, 7)})
    with ServoBusSimulator(trajectory=wraps) as sim, FeetechBus(sim.port_path) as bus:
        with pytest.raises(CalibrationError, match="encoder wrap"):
            calibrate(bus, tmp_path / "x.json", seconds=0.35, sample_hz=100, interactive=False, print_fn=None)
    assert not (tmp_path / "x.json").exists()


# ---------------------------------------------------------------- CLI


def _parser():
    parser = argparse.ArgumentParser(prog="miccheck")
    add_calibrate_command(parser.add_subparsers(dest="command", required=True))
    return parser


def test_cli_calibrate_sim(tmp_path, capsys):
    out = tmp_path / "arm.json"
    args = _parser().parse_args(["calibrate", "sim", "--out", str(out), "--seconds", "0.5", "--sim"])
    assert args.func(args) == 0
    calib = Calibration.load(out)
    assert calib.ids == (1, 2, 3, 4, 5, 6)
    assert "calibration written to" in capsys.readouterr().out


def test_cli_errors(tmp_path, capsys):
    parser = _parser()
    args = parser.parse_args(["calibrate", "--out", str(tmp_path / "a.json")])
    assert args.func(args) == 2
    assert "PORT is required" in capsys.readouterr().err
    args = parser.parse_args(["calibrate", "/dev/no-such-tty", "--out", str(tmp_path / "a.json"), "--seconds", "0.1"])
    assert args.func(args) == 2
    assert "/dev/no-such-tty" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["calibrate", "x"])  # --out is required
