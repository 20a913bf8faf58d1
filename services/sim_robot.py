"""A service that runs the robot side of the DaNI UDP protocol, simulated, so a
setup file can start the simulated robot next to the proxy (``lbg-net launch``
starts only services). It is the same simulator as ``lbg-net sim-robot``; on the
bus it only has a liveliness token and a health message."""

from __future__ import annotations

from lbg_net.devices.robot.robot_sim import RobotSimParams, RobotSimulator

from lbg_net.bus.runtime import Service


class SimRobotService(Service):
    KIND = "sim_robot"
    Params = RobotSimParams
    #: a new episode puts the simulated robot back at the world's start (the study executor's reset)
    LIVE_PARAMS = ("episode",)

    def setup(self) -> None:
        sim = RobotSimulator(self.params)
        sim.open()
        self.sim = sim
        host, port = self.sim.address
        self.log.info("simulated DaNI listening on udp %s:%d", host, port)

    def apply_params(self, new: RobotSimParams, prepared=None) -> None:
        if new.episode != self.params.episode:
            self.sim.reset_world()
        self.params = new

    def step(self, now: float) -> None:
        self.sim.tick(now)

    def health_detail(self) -> str:
        if getattr(self, "sim", None) is None:
            return self.fault_detail
        peer = f"{self.sim.peer[0]}:{self.sim.peer[1]}" if self.sim.peer else "none"
        return f"controller {peer}; {'deadman (motors stopped)' if self.sim.deadman else 'driving'}"

    def health(self):
        import dataclasses

        h = super().health()
        if getattr(self, "sim", None) is None:
            return h
        return dataclasses.replace(h, rejected={**h.rejected, **{f"udp:{k}": v for k, v in self.sim.rejects.items()}})

    def safe_stop(self) -> None:
        if getattr(self, "sim", None) is not None:
            self.sim.close()
