"""The simulated wheel/pedal's compiled servo loop (500 Hz, its own thread, no GIL).

Per cycle (:func:`run_sim_wheel_pedal`): take new steer/pedal commands, read the
angles, render each axis (:func:`~lbg_net.control.servo.kernels.axis_torque`), add
the simulated operator's hand torque and foot force at that state, step the plant
once per elapsed period, publish the sample. On stop the loop publishes a last
sample with zero torque. An e-stop (:meth:`SimWheelPedalServo.set_estop`) zeroes
both torques inside the kernels while it is latched. A live torque ceiling
(:meth:`SimWheelPedalServo.set_force_limits`) reaches the loop through each axis's
live-limits seqlock (the kernels take it in ``poll_axis``; this file was touched so
numba's cache recompiles the loop with them).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lbg_net.control.passivity import WHEEL_TANK
from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.tank import initial_level
from lbg_net.control.servo.block import WriterLock, new_block, read_latest, seqlock_read, seqlock_write
from lbg_net.control.servo.config import ServoConfig
from lbg_net.control.servo.loop import ServoThread, begin_cycle, end_cycle, should_stop
from lbg_net.control.servo.renderers import AxisCommandSlot
from lbg_net.devices.wheel.base import WheelPedalSample
from lbg_net.sim.world.plant_kernels import limb_force, wheel_pedal_params, wheel_pedal_step
from lbg_net.sim.world.wheel_pedal import WheelPedalPlant

# the operator's limbs, written by Python: hand torque / foot force at (angle, rate) refs, K, B
LB_HAND, LB_STEER, LB_STEER_RATE, LB_HAND_K, LB_HAND_B = range(5)
LB_FOOT, LB_PEDAL, LB_PEDAL_RATE, LB_FOOT_K, LB_FOOT_B = range(5, 10)
LIMB_RECORD = 10
# the sample record
WS_STAMP, WS_STEER, WS_STEER_RATE, WS_PEDAL, WS_PEDAL_RATE, WS_T_STEER, WS_T_PEDAL, WS_FAULT = range(8)
WS_REASON_STEER, WS_REASON_PEDAL, WS_TANK_STEER, WS_TANK_PEDAL = 8, 9, 10, 11
WHEEL_SAMPLE = 12


@njit(nogil=True, cache=True)
def run_sim_wheel_pedal(timing, lateness_s, steer_block, pedal_block, scratch, steer_active, pedal_active,
                        steer_lim, pedal_lim, limb_block, state, prm, sample_block, dt):
    limb = np.zeros(LIMB_RECORD)
    limb_seq = 0.0
    sample = np.zeros(WHEEL_SAMPLE)
    t_s = t_p = 0.0
    while not should_stop(timing):
        now_ns, steps = begin_cycle(timing, lateness_s)
        now = now_ns * 1e-9
        k.poll_axis(steer_block, scratch, steer_lim, now, steer_active)
        k.poll_axis(pedal_block, scratch, pedal_lim, now, pedal_active)
        if limb_block[0] != limb_seq:
            got = seqlock_read(limb_block, limb, k.READ_TRIES)
            if got >= 0.0:
                limb_seq = got
        steer, steer_rate, pedal, pedal_rate = state[0], state[1], state[2], state[3]
        t_s = k.axis_torque(steer_active, steer_lim, steer, steer_rate, now)
        t_p = k.axis_torque(pedal_active, pedal_lim, pedal, pedal_rate, now)
        hand = limb_force(limb[LB_HAND], limb[LB_STEER], limb[LB_STEER_RATE], limb[LB_HAND_K], limb[LB_HAND_B],
                          steer, steer_rate)
        foot = limb_force(limb[LB_FOOT], limb[LB_PEDAL], limb[LB_PEDAL_RATE], limb[LB_FOOT_K], limb[LB_FOOT_B],
                          pedal, pedal_rate)
        for _ in range(steps):
            wheel_pedal_step(state, prm, t_s, t_p, hand, foot, dt)
        _fill(sample, now, steer, steer_rate, pedal, pedal_rate, t_s, t_p, steer_active, pedal_active)
        seqlock_write(sample_block, sample)
        end_cycle(timing)
    sample[WS_T_STEER] = sample[WS_T_PEDAL] = 0.0   # stopped: the last word is zero torque
    seqlock_write(sample_block, sample)


@njit(nogil=True, cache=True)
def _fill(sample, now, steer, steer_rate, pedal, pedal_rate, t_s, t_p, steer_active, pedal_active):
    sample[WS_STAMP] = now
    sample[WS_STEER], sample[WS_STEER_RATE], sample[WS_PEDAL], sample[WS_PEDAL_RATE] = steer, steer_rate, pedal, pedal_rate
    sample[WS_T_STEER], sample[WS_T_PEDAL] = t_s, t_p
    rs, rp = steer_active[k.A_REASON], pedal_active[k.A_REASON]
    sample[WS_FAULT] = k.FAULT_COMMAND if (rs != 0.0 or rp != 0.0) else 0
    sample[WS_REASON_STEER], sample[WS_REASON_PEDAL] = rs, rp
    sample[WS_TANK_STEER], sample[WS_TANK_PEDAL] = steer_active[k.A_TANK], pedal_active[k.A_TANK]


class SimWheelPedalServo:
    """The compiled loop of one simulated wheel/pedal over ``plant`` (whose state it
    takes at :meth:`start` and gives back at :meth:`stop`)."""

    def __init__(self, plant: WheelPedalPlant, config: ServoConfig):
        self.plant = plant
        self.config = config
        self.slots = {"steer": AxisCommandSlot(config.max_valid_s), "pedal": AxisCommandSlot(config.max_valid_s)}
        self.dt = 1.0 / config.rate_hz
        tank = config.tank_for(WHEEL_TANK)
        self.lims = {axis: k.axis_limits(lim.k_max, lim.b_max, lim.force_max, config.fade_s, config.max_valid_s,
                                         tank, self.dt)
                     for axis, lim in (("steer", plant.steer_limits), ("pedal", plant.pedal_limits))}
        self.live = {axis: k.LiveLimits(lim) for axis, lim in self.lims.items()}
        self.active = {"steer": k.new_axis_active(tank), "pedal": k.new_axis_active(tank)}
        self._scratch = np.zeros(k.AXIS_RECORD)
        #: tank levels (J, NaN: no tank) at the latest sample
        self.tank_j = (initial_level(tank), initial_level(tank))
        self.prm = wheel_pedal_params(plant)
        self.state = np.zeros(4)
        self.limb = WriterLock(new_block(LIMB_RECORD))
        self._limb = np.zeros(LIMB_RECORD)
        self.sample_block = new_block(WHEEL_SAMPLE)
        self._sample = np.zeros(WHEEL_SAMPLE)
        self.thread = ServoThread("sim-wheel", config)
        self.reason = ""

    def start(self) -> None:
        self.state[:] = self.plant.reading()
        self.thread.start(run_sim_wheel_pedal, self.slots["steer"].block, self.slots["pedal"].block, self._scratch,
                          self.active["steer"], self.active["pedal"], self.lims["steer"], self.lims["pedal"],
                          self.limb.block, self.state, self.prm, self.sample_block, self.dt)

    def stop(self) -> None:
        self.thread.stop()
        p = self.plant
        p.steer, p.steer_rate, p.pedal, p.pedal_rate = (float(x) for x in self.state)

    def read(self) -> tuple[WheelPedalSample, tuple[float, float]]:
        """The latest sample and the torques rendered at it (N·m)."""
        r = self._sample
        if read_latest(self.sample_block, r) <= 0.0:
            return WheelPedalSample(*self.plant.reading()), (0.0, 0.0)
        reasons = [f"{axis}: {k.REASON_NAMES.get(int(r[i]), '')}"
                   for axis, i in (("steer", WS_REASON_STEER), ("pedal", WS_REASON_PEDAL)) if r[i]]
        self.reason = "; ".join(reasons)
        self.tank_j = (float(r[WS_TANK_STEER]), float(r[WS_TANK_PEDAL]))
        s = WheelPedalSample(float(r[WS_STEER]), float(r[WS_STEER_RATE]), float(r[WS_PEDAL]),
                             float(r[WS_PEDAL_RATE]), int(r[WS_FAULT]))
        return s, (float(r[WS_T_STEER]), float(r[WS_T_PEDAL]))

    def set_estop(self, latched: bool) -> None:
        """Zero torque inside the loop from its next cycle while ``latched`` (the kernels'
        e-stop word), whatever the commands."""
        for lim in self.lims.values():
            k.set_estop_word(lim, latched)

    def set_force_limits(self, steer_nm: float, pedal_nm: float) -> None:
        """Render at most these torques (N·m, within the plant's limits; ValueError
        otherwise) from the loop's next cycle."""
        self.live["steer"].set_force_max(steer_nm)
        self.live["pedal"].set_force_max(pedal_nm)

    def set_limb(self, hand_nm: float, foot_n: float, at: WheelPedalSample, hand_gains: tuple[float, float],
                 foot_gains: tuple[float, float]) -> None:
        r = self._limb
        r[LB_HAND], r[LB_STEER], r[LB_STEER_RATE] = hand_nm, at.steer_rad, at.steer_rate_rad_s
        r[LB_HAND_K], r[LB_HAND_B] = hand_gains
        r[LB_FOOT], r[LB_PEDAL], r[LB_PEDAL_RATE] = foot_n, at.pedal_rad, at.pedal_rate_rad_s
        r[LB_FOOT_K], r[LB_FOOT_B] = foot_gains
        self.limb.write(r)
