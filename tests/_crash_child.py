"""Child process for the SIGKILL tests: records a synthetic episode in real time until killed.

After each append it prints the recorded time span (ns) so the parent knows
exactly how much had been handed to the writer when it killed us.
"""
import sys
import time

import numpy as np

from miccheck_data import AudioSpec, CameraSpec, EpisodeWriter, RobotSpec

path, flush_interval = sys.argv[1], float(sys.argv[2])
rng = np.random.default_rng(0)
w = EpisodeWriter(path, audio={"mic": AudioSpec(48_000, 1)}, cameras={"cam": CameraSpec(64, 48, 30.0)},
                  robot=RobotSpec(joint_names=("a", "b", "c")), flush_interval_s=flush_interval)
print("ready", flush=True)
t0 = time.monotonic_ns()
block = 480  # 10 ms
i = 0
frame_img = rng.integers(0, 255, (48, 64, 3)).astype(np.uint8)
while True:
    t = t0 + i * 10_000_000
    w.append_audio("mic", np.full((block, 1), i % 30000, np.int16), t)
    if i % 2 == 0:
        w.append_robot(t, [i, i, i], [i, i, i])
    if i % 3 == 0:
        w.append_frame("cam", frame_img, t)
    if i % 50 == 0:
        w.add_event(t, "tick", i=i)
    i += 1
    print(i * 10_000_000, flush=True)
    sleep = t0 + i * 10_000_000 - time.monotonic_ns()
    if sleep > 0:
        time.sleep(sleep / 1e9)
