"""What the wheel and stylus guidance services share: the 50 Hz timer or per-sample
trigger, staleness of the inference output, and its conversion for the engines.

``trigger: state`` computes and sends the commands from each device state sample as it
arrives instead of on the timer (the device's own rate, lowest latency); when the device
stops publishing no commands are sent, so they expire on the device. Similarity and
set-points older than ``stale_s`` count as absent: the learned modes then send zero
gains. Commands expire on the device, so a dead guidance service means no force.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal

from lbg_net.bus.config import check_range
from lbg_net.bus.messages import Setpoints, Similarity
from lbg_net.bus.runtime import Service
from lbg_net.guidance.inference import InferenceOutput

Trigger = Literal["timer", "state"]


@dataclass(frozen=True)
class GuidanceTiming:
    """When a guidance service sends: ``rate_hz`` on the timer, or on each device state
    (``trigger: state``); inference output older than ``stale_s`` counts as absent."""

    rate_hz: float = 50.0
    stale_s: float = 0.1
    trigger: Trigger = "timer"

    def __post_init__(self) -> None:
        check_range(self, 0.0, 1e4, "rate_hz", above=True)
        check_range(self, 0.0, 60.0, "stale_s", above=True)


def output_of(sim: Similarity | None, sp: Setpoints | None) -> InferenceOutput | None:
    """The engines' view of the latest (fresh) similarity and set-point messages."""
    if sim is None:
        return None
    setpoints = {}
    if sp is not None:
        setpoints = {"steer": (sp.steer_rad, sp.steer_rate_rad_s), "pedal": (sp.pedal_rad, sp.pedal_rate_rad_s)}
    return InferenceOutput(sim.models, sim.scores, sim.stiffness, sim.damping, setpoints)


class GuidanceService(Service):
    """Base of the guidance services: subclasses implement :meth:`make_law` and
    :meth:`guide`; their params extend :class:`GuidanceTiming`.

    A live change of the mode, gains or limits builds a new law off the loop (a path file
    is read there) and swaps it in on the loop thread: a guide call running on the state
    trigger's thread meanwhile finishes with the old law, the next uses the new one."""

    def make_law(self, params: Any) -> Any:
        raise NotImplementedError

    def prepare_params(self, new: Any) -> Any:
        return self.make_law(new)

    def apply_params(self, new: Any, prepared: Any = None) -> None:
        self.law = prepared if prepared is not None else self.make_law(new)
        self.params = new

    def state_callback(self):
        """The subscriber callback for the device state topic (None on the timer trigger)."""
        return self._on_state if self.params.trigger == "state" else None

    def step(self, now: float) -> None:
        if self.params.trigger == "timer":
            self.guide(now)

    def _on_state(self, _msg) -> None:
        # runs on the subscriber's callback thread, after the sample became its latest
        self.guide(time.monotonic())

    def guide(self, now: float) -> None:
        raise NotImplementedError
