"""``MaterialSortingSim``: the material-sorting environment, sound sorting's with a pad for the cap.

It is a :class:`~recorders.sim.sound_sorting.env.SoundSortingSim` without a screw (the arm, clocks,
grasp, carry, release and landing physics, the gripper mic's servo and gear noise, creaks and contact
sounds, the room sounds are all its own), with three changes:

* the object is a sticky-note pad (``world``): ``sim.cap`` is its bottom centre, ``pad_position`` says so;
* the camera draws the pad (``render.PadRenderer`` wraps the episode's scene renderer at its first frame);
* while the jaws hold the pad pressed on the table and it slides, ``drag_sound.DragSound`` adds the face's
  sound to the microphone: the film's squeak or the paper's texture (the condition).

Randomness: sound sorting's five streams (scene, pixels, mic, "screw", room); the fourth, which sound
sorting draws only for a screw, is here the pad face's and the only one the condition touches, so two
sims of one seed driven alike render identical frames, move identically and differ in sound only while
the pad slides.
"""
from __future__ import annotations

import numpy as np

from ..sound_sorting.env import SoundSortingSim
from .drag_sound import V_MIN, DragSound
from .render import PadRenderer
from .world import CORRECT_BIN, PAD_START_X, PAD_START_Y, press_force


class MaterialSortingSim(SoundSortingSim):
    """Kinematic SO-101-like arm, a sticky-note pad bare or wrapped in film, two bins, a camera, a pin mic.

    ``seed`` and the keywords are ``SoundSortingSim``'s; ``film`` is the condition (film: the LEFT bin,
    the paper's "plastic end"; bare paper: the RIGHT bin, its "normal end"). Observations are
    ``SoundSortingSim``'s. After each step ``slide_speed`` (m/s) and ``slide_force`` (N, 0 when the held
    pad does not touch the table) describe the contact; ``slid_m`` sums the distance slid pressed.
    """

    CAP_START_X, CAP_START_Y = PAD_START_X, PAD_START_Y  # the pad's marked spot (world.py)

    def __init__(self, seed, film: bool, **kwargs):
        super().__init__(seed, False, **kwargs)
        self.film = bool(film)

    @property
    def condition(self) -> str:
        return "film" if self.film else "paper"

    def reset(self, *, film: bool | None = None) -> dict:
        """Start a new episode (the next scene of the seed); returns the first observation."""
        if film is not None:
            self.film = bool(film)
        self.slide_speed = self.slide_force = 0.0
        self.slid_m = 0.0
        self.drag = DragSound(self._screw_rng, self.audio_rate, self.film)
        return super().reset(has_screw=False)

    # ----------------------------------------------------------------- sound
    def _contact(self, tool: np.ndarray) -> tuple[float, float]:
        """(sliding speed m/s, normal force N) of the held pad on the table this step (0, 0: no contact)."""
        if self.cap_state != "grasped":
            return 0.0, 0.0
        free_z = float((tool + self._grip_offset)[2])  # where the jaws would put the pad's bottom
        if free_z > 0.0 or self.cap[2] > 0.0:
            return 0.0, 0.0
        speed = float(np.linalg.norm(self.cap[:2] - self.cap_prev[:2])) / self.dt if self.cap_prev[2] <= 0.0 else 0.0
        return speed, press_force(-free_z)

    def _listen(self, tool: np.ndarray, t_start: int, sounds: list) -> tuple[np.ndarray, int]:
        """The pad face's sliding sound (``DragSound``) into the mic, then sound sorting's microphone."""
        speed, force = self._contact(tool)
        n = self.samples_before_step(self.k) - self.samples_before_step(self.k - 1)
        sound, transients = self.drag.block(n, (self.slide_speed, speed), (self.slide_force, force))
        if force > 0.0 and speed > V_MIN:
            self.slid_m += speed * self.dt
        self.slide_speed, self.slide_force = speed, force
        self.mic.add(0, sound)
        for offset, signal in transients:
            self.mic.add(offset, signal)
        return super()._listen(tool, t_start, sounds)

    # --------------------------------------------------------------- results
    @property
    def correct_bin(self) -> str:
        return CORRECT_BIN[self.condition]

    @property
    def pad_position(self) -> np.ndarray:
        """Privileged: the pad's bottom centre (3,) m (for experts and tests, not for policies)."""
        return self.cap.copy()

    def _render(self, q: np.ndarray, cap: np.ndarray) -> np.ndarray:
        if not isinstance(self.renderer, PadRenderer):  # the episode's first frame: the pad's colour
            self.renderer = PadRenderer(self.renderer, self._scene_rng)
        return self.renderer.draw(q, cap)
