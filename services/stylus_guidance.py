"""Stylus path guidance service (chapter 2): inference output + tool position -> stylus
impedance commands, through :class:`lbg_net.guidance.stylus.StylusGuidance` (modes
none, constant, hmm, hcrf). Timer/trigger and staleness:
:mod:`lbg_net.services.guidance_base`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from lbg_net.bus.params import live_fields
from lbg_net.bus.messages import IMPEDANCE_STYLUS, SIMILARITY, STYLUS_STATE
from lbg_net.guidance.stylus import Mode, StylusGuidance, StylusGuidanceConfig
from lbg_net.services.guidance_base import GuidanceService, GuidanceTiming, output_of


@dataclass(frozen=True)
class StylusGuidanceParams(GuidanceTiming):
    """``mode`` overrides ``stylus.mode``; ``stylus`` holds the path, gains and limits."""

    mode: Mode = "none"
    stylus: StylusGuidanceConfig = StylusGuidanceConfig()


class StylusGuidanceService(GuidanceService):
    KIND = "stylus_guidance"
    Params = StylusGuidanceParams
    # the mode, gains, force limit, reference path and piece; not stylus.mode (``mode`` overrides it)
    LIVE_PARAMS = ("mode", "stale_s", *live_fields("stylus", StylusGuidanceConfig, exclude=("mode",)))

    def make_law(self, params: StylusGuidanceParams) -> StylusGuidance:
        return StylusGuidance(dataclasses.replace(params.stylus, mode=params.mode))

    def setup(self) -> None:
        self.law = self.make_law(self.params)
        self.sim_sub = self.bus.subscriber(SIMILARITY)
        self.stylus_sub = self.bus.subscriber(STYLUS_STATE, self.state_callback())
        self.stylus_pub = self.bus.publisher(IMPEDANCE_STYLUS)

    def guide(self, now: float) -> None:
        stale = self.params.stale_s
        cmd = self.law.command(now, self.next_seq(), output_of(self.sim_sub.latest_if_fresh(stale, now), None),
                               self.stylus_sub.latest_if_fresh(stale, now))
        if cmd is not None:
            self.stylus_pub.put(cmd)
