"""Inference service: skill models -> similarity, gains and set-points, for one or
several rigs, every 20 ms from past data only.

It subscribes, per rig, to the topics its models' features need, keeps the latest
message of each, and once per period runs :class:`lbg_net.guidance.inference.InferenceEngine`.
A rig whose inputs are stale (``stale_s``) publishes nothing — guidance then decays
to none — and its window restarts when the inputs return.

The model set (``spec``) can be changed live (:mod:`lbg_net.bus.params`): the new models
load off the loop while the old ones keep serving, and are swapped in between two steps
(every rig's window then restarts); a spec that does not load is refused and the old
models stay. The new models must read the same sources (the subscriptions stay).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

from lbg_net.bus.config import check_range, existing_file
from lbg_net.errors import ConfigError
from lbg_net.guidance.features import SOURCE_TOPICS
from lbg_net.guidance.inference import InferenceEngine, InferenceOutput
from lbg_net.bus.messages import SETPOINTS, SIMILARITY, Setpoints, Similarity
from lbg_net.bus.runtime import Service


@dataclass(frozen=True)
class InferenceParams:
    spec: Path                      # inference YAML (see lbg_net.training.drive)
    rigs: tuple[str, ...] = ()      # default: the setup's rig
    rate_hz: float = 50.0
    stale_s: float = 0.1
    # "timer": one window step per period (the thesis' 20 ms); "<source>" (e.g. wheel):
    # one step per message of that source, run in its callback — for replays and for
    # checking the service against the offline scorer sample by sample
    trigger: str = "timer"

    def __post_init__(self) -> None:
        existing_file("inference spec", self.spec)
        check_range(self, 0.0, 1e4, "rate_hz", above=True)
        check_range(self, 0.0, 60.0, "stale_s", above=True)


class InferenceService(Service):
    KIND = "inference"
    Params = InferenceParams
    LIVE_PARAMS = ("spec", "stale_s")

    @staticmethod
    def load_engine(spec: Path) -> InferenceEngine:
        from lbg_net.training.drive import load_inference_spec

        return InferenceEngine(load_inference_spec(spec))

    def prepare_params(self, new: InferenceParams) -> InferenceEngine | None:
        """Load the new model set (here, off the loop: the old one keeps serving meanwhile)."""
        if new.spec == self.params.spec:
            return None
        engine = self.load_engine(new.spec)
        if set(engine.sources) != set(self.engine.sources):
            raise ConfigError(f"the new models read {sorted(engine.sources)}, the running service subscribes to "
                              f"{sorted(self.engine.sources)}: restart it to change the sources",
                              key=f"services.{self.name}.params.spec")
        return engine

    def apply_params(self, new: InferenceParams, prepared: InferenceEngine | None = None) -> None:
        with self._lock:  # not while a trigger callback steps the old engine
            if prepared is not None:
                self.engine = prepared
                self.live = {rig: False for rig in self.rigs}  # every window restarts on the new models
            self.params = new

    def setup(self) -> None:
        self.engine = self.load_engine(self.params.spec)
        self.rigs = self.params.rigs or (self.rig,)
        self.sim_pub = {rig: self.bus.publisher(SIMILARITY, rig=rig) for rig in self.rigs}
        self.sp_pub = {rig: self.bus.publisher(SETPOINTS, rig=rig) for rig in self.rigs}
        self.live = {rig: False for rig in self.rigs}
        self.step_time_s = 0.0
        self._lock = threading.Lock()
        trigger = self.params.trigger
        if trigger != "timer" and trigger not in self.engine.sources:
            raise ConfigError(f"trigger {trigger!r} is not a source of the models ({self.engine.sources})",
                              key="params.trigger")
        # the trigger's handler runs after that subscriber stored the message as its latest
        self.subs = {rig: {src: self.bus.subscriber(
            SOURCE_TOPICS[src],
            (lambda _m, rig=rig: self._step_rig(rig, time.monotonic())) if src == trigger else None,
            rig=rig) for src in self.engine.sources} for rig in self.rigs}

    def step(self, now: float) -> None:
        if self.params.trigger != "timer":
            return
        t0 = time.perf_counter()
        with self._lock:
            latest = {rig: msgs for rig in self.rigs if (msgs := self._fresh_inputs(rig, now)) is not None}
            # all live rigs in one vectorised engine step (one similarity product per model)
            for rig, out in self.engine.step_many(latest).items():
                self._publish(rig, now, out)
        self.step_time_s = time.perf_counter() - t0

    def _step_rig(self, rig: str, now: float) -> None:
        with self._lock:
            latest = self._fresh_inputs(rig, now)
            if latest is not None:
                self._publish(rig, now, self.engine.step(rig, latest))

    def _fresh_inputs(self, rig: str, now: float) -> dict[str, object] | None:
        """The rig's latest message per source, or None if one is stale (the rig's window
        then restarts when its inputs return)."""
        latest = {src: sub.latest_if_fresh(self.params.stale_s, now) for src, sub in self.subs[rig].items()}
        if any(m is None for m in latest.values()):
            if self.live[rig]:
                self.engine.reset(rig)
                self.live[rig] = False
            return None
        self.live[rig] = True
        return latest

    def _publish(self, rig: str, now: float, out: InferenceOutput | None) -> None:
        if out is None:
            return
        seq = self.next_seq()
        self.sim_pub[rig].put(Similarity(seq=seq, stamp_s=now, models=out.model_names, scores=out.scores,
                                         stiffness=out.stiffness, damping=out.damping))
        if {"steer", "pedal"} <= out.setpoints.keys():
            (s, sd), (p, pd) = out.setpoints["steer"], out.setpoints["pedal"]
            self.sp_pub[rig].put(Setpoints(seq=seq, stamp_s=now, steer_rad=s, steer_rate_rad_s=sd,
                                           pedal_rad=p, pedal_rate_rad_s=pd))

    def health_detail(self) -> str:
        live = sum(self.live.values())
        return self.fault_detail or f"{live}/{len(self.rigs)} rigs live, last step {self.step_time_s * 1e3:.2f} ms"
