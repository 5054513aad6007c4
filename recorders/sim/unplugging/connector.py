"""The connector's mechanics: a plug held in its socket by friction, the jaws on it, the pull, the release.

A kinematic model, one control step at a time (``Connector.step``):

* **grasp**: jaws closing past the plug's width (``PLUG_GRIP_OPENING``) with the tool point within
  ``GRASP_RADIUS`` of the grip point stop on the plug; it is held.
* **seated and held**: the plug does not move; the tool's displacement since the grasp stretches the
  foam pads, and its component along ``PULL_AXIS`` is the pull, force ``F = PAD_STIFFNESS * pull`` (N).
  When ``F`` reaches the holding force the plug comes free (``release``). A pull above ``GRIP_LIMIT_N``,
  or the tool moved more than ``SLIP_OFFSET`` across the axis (e.g. lifted), slides the jaws off the
  seated plug; opening them lets go of it: either way the plug stays in, ``gave_up``.
* **free and held**: the pads relax, the plug moves with the tool. A plug pulled on more than
  ``YANK_TRAVEL`` along the axis past where it came free is ``yank``-ed: torn from the jaws, it falls.
  Opening the jaws drops it.

A pull at speed ``v`` (m/s) releases after ``hold / (PAD_STIFFNESS v)`` seconds, and a puller has
``YANK_TRAVEL / v`` seconds after that to stop: at the expert's 3 mm/s, 0.25-1.25 s (loose) or
1.5-4.2 s (tight) to the release and 0.83 s to stop. A pull of one fixed duration is too short for some
sockets (gave up) and too long for others (yank), and no fixed duration succeeds under both conditions of
one scene (tight(u) > loose(u) + 0.83 s for every scene draw u).

``Connector.step`` returns the step's mechanical events as (kind, data) pairs; ``state`` is "seated",
"free", "yanked" or "dropped"; ``held`` whether the jaws hold the plug.
"""
from __future__ import annotations

import numpy as np

from .world import (
    GRASP_RADIUS,
    GRAVITY,
    GRIP_LIMIT_N,
    LIFT_CLEAR,
    PAD_STIFFNESS,
    PLUG_GRIP_OPENING,
    PLUG_SIZE,
    PULL_AXIS,
    RELEASE_MARGIN,
    SLIP_OFFSET,
    YANK_TRAVEL,
    seated_grip_point,
)


class Connector:
    """One episode's plug and socket. ``hold_n``: the holding force (N); ``socket_xy``: the socket's centre.

    ``grip`` (3,) m is the plug's grip point (where the tool point holds it); ``force`` the pull (N) on a
    seated plug; ``pull`` the tool's displacement along ``PULL_AXIS`` since the grasp (m).
    """

    def __init__(self, hold_n: float, socket_xy):
        self.hold_n = float(hold_n)
        self.seat = seated_grip_point(socket_xy)
        self.grip = self.seat.copy()
        self.grip_prev = self.grip.copy()
        self.state = "seated"
        self.held = False
        self.grasps = 0
        self.force = 0.0
        self.peak_force = 0.0
        self.pull = 0.0
        self.pulled = False          # a pull force was ever applied to the seated plug
        self.release_pull: float | None = None   # pull coordinate at the release
        self.lost: str | None = None   # why the jaws lost a seated plug (slipped, opened, too_hard)
        self._reopen = False           # the jaws slid off the plug: they grasp again only after opening
        self._tool_at_grasp = np.zeros(3)
        self._offset = np.zeros(3)
        self.vel = np.zeros(3)

    @property
    def lifted(self) -> float:
        """Height (m) of the plug above its seated height."""
        return float(self.grip[2] - self.seat[2])

    @property
    def unplugged(self) -> bool:
        """Free, held and lifted clear: the task done (no yank: a yanked plug is not held)."""
        return self.state == "free" and self.held and self.lifted >= LIFT_CLEAR

    def step(self, tool: np.ndarray, tool_prev: np.ndarray, grip_prev: float, grip: float,
             dt: float) -> tuple[list[tuple[str, dict]], float]:
        """Advance one step: tool point ``tool`` (3,) (was ``tool_prev``), jaw opening ``grip`` % (was
        ``grip_prev``). Returns (events, the jaw opening the plug allows: ``grip`` or wider)."""
        events: list[tuple[str, dict]] = []
        self.grip_prev = self.grip.copy()
        if self.held and grip > PLUG_GRIP_OPENING + RELEASE_MARGIN:   # the jaws opened
            self.held = False
            events.append(("jaws_open", {}))
            if self.state == "seated":
                self.lost = "opened"
                if self.pulled:
                    events.append(("gave_up", {"reason": "opened", "force_n": round(self.force, 2)}))
            elif self.state == "free":
                self.state = "dropped"
                self.vel = (tool - tool_prev) / dt
                events.append(("dropped", {}))
            self.force = 0.0
        elif self._reopen:
            self._reopen = grip <= PLUG_GRIP_OPENING + RELEASE_MARGIN
        elif not self.held and self.state in ("seated", "free") and grip_prev >= PLUG_GRIP_OPENING > grip:
            miss = float(np.linalg.norm(tool - self.grip))
            events.append(("jaws_closed", {"miss_mm": round(1e3 * miss, 2), "radius_mm": round(1e3 * GRASP_RADIUS, 2)}))
            if miss < GRASP_RADIUS:                                    # closed around the plug
                self.held = True
                self.grasps += 1
                self.lost = None
                self._tool_at_grasp = tool.copy()
                self._offset = self.grip - tool
                events.append(("grasp", {"seated": self.state == "seated"}))
        if self.held:
            grip = max(grip, PLUG_GRIP_OPENING)
            if self.state == "seated":
                self._seated_pull(tool, events)
            if self.state == "free":
                self.grip = tool + self._offset
                self.pull = float((tool - self._tool_at_grasp) @ PULL_AXIS)
                if self.pull - self.release_pull > YANK_TRAVEL:
                    self.state, self.held = "yanked", False
                    self.vel = (tool - tool_prev) / dt + 0.4 * PULL_AXIS   # it flies off the jaws
                    events.append(("yank", {"travel_m": round(self.pull - self.release_pull, 4)}))
        if self.state in ("yanked", "dropped"):
            self._fall(dt, events)
        return events, grip

    def _seated_pull(self, tool: np.ndarray, events: list[tuple[str, dict]]) -> None:
        d = tool - self._tool_at_grasp
        self.pull = float(d @ PULL_AXIS)
        across = float(np.linalg.norm(d - (d @ PULL_AXIS) * PULL_AXIS))
        self.force = PAD_STIFFNESS * max(self.pull, 0.0)
        self.peak_force = max(self.peak_force, self.force)
        if self.force > 0.0 and not self.pulled:
            self.pulled = True
        if self.force >= self.hold_n:
            self.state = "free"
            self.release_pull = self.pull
            self._offset = np.zeros(3)   # the pads relax: the plug sits at the tool point again
            events.append(("release", {"force_n": round(self.force, 2), "hold_n": round(self.hold_n, 2)}))
            self.force = 0.0
        elif self.force > GRIP_LIMIT_N or across > SLIP_OFFSET:
            self.held, self._reopen = False, True
            self.lost = "too_hard" if self.force > GRIP_LIMIT_N else "slipped"
            events.append(("gave_up", {"reason": self.lost, "force_n": round(self.force, 2)}))
            self.force = 0.0

    def _fall(self, dt: float, events: list[tuple[str, dict]]) -> None:
        floor = PLUG_SIZE[2] / 2
        if self.grip[2] <= floor and not np.any(self.vel):
            return
        self.vel[2] -= GRAVITY * dt
        self.grip = self.grip + self.vel * dt
        if self.grip[2] <= floor:
            events.append(("plug_landed", {"speed_m_s": round(float(-self.vel[2]), 3)}))
            self.grip[2] = floor
            self.vel[:] = 0.0

    def outcome(self) -> str:
        """Where the episode stands: unplugged, held (free in the jaws, not lifted clear), seated, yanked,
        dropped."""
        if self.unplugged:
            return "unplugged"
        if self.state == "free":
            return "held"
        return self.state

    def failure(self) -> str | None:
        """None when unplugged, else why not: grasp_missed (never held it), gave_up (still seated),
        yanked, dropped, not_lifted (free in the jaws, not lifted clear)."""
        o = self.outcome()
        if o == "unplugged":
            return None
        if self.grasps == 0:
            return "grasp_missed"
        return {"seated": "gave_up", "yanked": "yanked", "dropped": "dropped", "held": "not_lifted"}[o]

