"""Under CI, a test that skips because a real-path stand-in is missing fails instead.

The stand-ins (the PulseAudio null sink behind tests marked ``pulseaudio``, the pseudo-terminal servo
bus behind tests marked ``standin``, headless Chromium behind tests marked ``browser``) replace real devices so that the real code paths run in the suite.
On a developer's machine such a test skips with its reason; when ``CI`` is set (``CI=true``, as CI
services and ``.ci/run`` set it) the skip becomes a failure, so a missing system package cannot turn
the real-device tests into silent skips. ``tests/conftest.py`` imports the hook.
"""
from __future__ import annotations

import os

import pytest

STANDIN_MARKERS = ("pulseaudio", "standin", "browser")


def under_ci() -> bool:
    """True when the ``CI`` environment variable is set to anything but empty, 0, false or no."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not (report.skipped and under_ci() and not hasattr(report, "wasxfail")):
        return
    marker = next((m for m in STANDIN_MARKERS if item.get_closest_marker(m)), None)
    if marker is None:
        return
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    reason = reason.removeprefix("Skipped: ")
    report.outcome = "failed"
    report.longrepr = (f"CI is set, but this '{marker}' test skipped: {reason}\n"
                       "A real-path stand-in did not start; .ci/run installs and starts them "
                       "(libportaudio2 pulseaudio pulseaudio-utils libasound2-plugins chromium, .ci/start-pulseaudio).")
