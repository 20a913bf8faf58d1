"""A simulated driver who drives when the experimenter says so, as a study subject does.

In a live study (`lbg-net study run`) the experimenter tells the subject "start" and
"stop"; the simulated person hears the same words: the phase of the study's trial
marker (:class:`~lbg_net.bus.messages.StudyTrial`), and nothing else of it — never the
condition, the guidance mode or the trial's place in the schedule (:func:`heard`).

* before the first "start" and after each "stop" it holds the wheel straight and keeps
  its foot off the pedal (a relaxed hand and foot: spring-dampers to zero);
* each "start" begins a new drive: a fresh :class:`DriverOperator` of the same person
  (same parameters and seed, so every trial draws the same plan and motor noise: the
  trials of one session differ by what the person feels, as the chapter 4 study's
  conditions do with ``paired_noise``), which plans its path from where it then sees the robot.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

from lbg_net.sim.operators.driver import DriverOperator, DriverParams

Heard = Literal["start", "stop"]


def heard(marker) -> Heard | None:
    """What a subject hears of a study trial marker: "start" or "stop" (an end or an abort).
    Reads the marker's ``phase`` only."""
    phase = getattr(marker, "phase", None)
    if phase == "start":
        return "start"
    if phase in ("end", "aborted"):
        return "stop"
    return None


class CuedDriver:
    """The :class:`DriverOperator` interface (observe, plan, limb_torques, ``p``), driving only
    between a "start" and the next "stop" (:meth:`hear`)."""

    def __init__(self, make: Callable[[], DriverOperator]):
        self._make = make
        self.driver: DriverOperator | None = None
        self.p: DriverParams = make().p
        self.starts = 0   # "start"s heard

    @property
    def driving(self) -> bool:
        return self.driver is not None

    def hear(self, word: Heard | None) -> None:
        if word == "start":
            self.driver = self._make()
            self.starts += 1
        elif word == "stop":
            self.driver = None

    def observe(self, t: float, x: float, y: float, heading: float) -> None:
        if self.driver is not None:
            self.driver.observe(t, x, y, heading)

    def plan(self, t: float) -> None:
        if self.driver is not None:
            self.driver.plan(t)

    def limb_torques(self, steer: float, steer_rate: float, pedal: float, pedal_rate: float) -> tuple[float, float]:
        """Hand torque (N·m) and foot force (N): the driver's while driving; otherwise a hand
        holding the wheel straight and a foot resting off the pedal (no tremor)."""
        if self.driver is not None:
            return self.driver.limb_torques(steer, steer_rate, pedal, pedal_rate)
        p = self.p
        return -p.hand_stiffness * steer - p.hand_damping * steer_rate, -p.foot_stiffness * pedal - p.foot_damping * \
            pedal_rate
