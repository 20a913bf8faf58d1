"""The simulated stylus's compiled servo loop: render the latest command and step
the plant at 1 kHz on a thread of its own, without the GIL.

Per cycle (:func:`run_sim_stylus`): take a new command if one was published, read
the tool state, render the force (:func:`~lbg_net.control.servo.kernels.stylus_force`),
add the simulated operator's limb force at that state, step the plant once per
elapsed period, publish the sample. Python reaches it only through seqlock blocks:
commands and the operator's limb (written by the service at its own pace) in, the
sample out. On stop the loop publishes a last sample with zero force. An e-stop
(:meth:`SimStylusServo.set_estop`) zeroes the force inside the kernel while latched. A
live force ceiling (:meth:`SimStylusServo.set_force_limit`) reaches the loop through the
limits record's live-limits seqlock (taken in ``poll_stylus``; this file was touched so
numba's cache recompiles the loop with it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lbg_net.control.passivity import STYLUS_TANK
from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.tank import initial_level
from lbg_net.control.servo.block import WriterLock, new_block, seqlock_read, seqlock_write
from lbg_net.control.servo.config import ServoConfig
from lbg_net.control.servo.loop import ServoThread, begin_cycle, end_cycle, should_stop
from lbg_net.control.servo.renderers import StylusCommandSlot
from lbg_net.devices.phantom.base import StylusSample
from lbg_net.devices.phantom.servo_sample import read_stylus_sample
from lbg_net.sim.world.plant_kernels import limb_force, stylus_params, stylus_step
from lbg_net.sim.world.stylus import StylusPlant

# the operator's limb, written by Python: force f0 at (x_ref, v_ref), arm K and B, buttons
LB_F0, LB_X, LB_V, LB_K, LB_B, LB_BUTTONS = 0, 3, 6, 9, 10, 11
LIMB_RECORD = 12


@njit(nogil=True, cache=True)
def run_sim_stylus(timing, lateness_s, cmd_block, cmd_scratch, active, lim, limb_block, state, prm,
                   sample_block, dt):
    limb = np.zeros(LIMB_RECORD)
    limb_seq = 0.0
    sample = np.zeros(k.STYLUS_SAMPLE)
    x, v = np.zeros(3), np.zeros(3)
    force, human = np.zeros(3), np.zeros(3)
    while not should_stop(timing):
        now_ns, steps = begin_cycle(timing, lateness_s)
        now = now_ns * 1e-9
        k.poll_stylus(cmd_block, cmd_scratch, lim, now, active)
        if limb_block[0] != limb_seq:
            got = seqlock_read(limb_block, limb, k.READ_TRIES)
            if got >= 0.0:
                limb_seq = got
        for d in range(3):
            x[d], v[d] = state[d], state[3 + d]
        k.stylus_force(active, lim, x, v, now, force)
        for d in range(3):
            human[d] = limb_force(limb[LB_F0 + d], limb[LB_X + d], limb[LB_V + d], limb[LB_K], limb[LB_B],
                                  x[d], v[d])
        for _ in range(steps):
            stylus_step(state, prm, human, force, dt)
        k.fill_stylus_sample(sample, now, x, v, force, int(limb[LB_BUTTONS]), 0, active)
        seqlock_write(sample_block, sample)
        end_cycle(timing)
    # stopped: the last word is zero force
    force[:] = 0.0
    k.fill_stylus_sample(sample, sample[k.SS_STAMP], x, v, force, int(limb[LB_BUTTONS]), 0, active)
    seqlock_write(sample_block, sample)


class SimStylusServo:
    """The compiled loop of one simulated stylus, over ``plant`` (whose state it takes
    at :meth:`start` and gives back at :meth:`stop`)."""

    def __init__(self, plant: StylusPlant, config: ServoConfig):
        lim = plant.limits
        self.plant = plant
        self.config = config
        self.slot = StylusCommandSlot(config.max_valid_s)
        self.dt = 1.0 / config.rate_hz
        tank = config.tank_for(STYLUS_TANK)
        self.lim = k.stylus_limits(lim.k_max, lim.b_max, lim.force_peak, config.fade_s, config.max_valid_s,
                                   tank, self.dt)
        self.live = k.LiveLimits(self.lim)
        self.active = k.new_stylus_active(tank)
        self._scratch = np.zeros(k.STYLUS_RECORD)
        #: tank level (J, NaN: no tank) at the latest sample
        self.tank_j = initial_level(tank)
        self.prm = stylus_params(plant, self.dt)
        self.state = np.zeros(6)
        self.limb = WriterLock(new_block(LIMB_RECORD))
        self._limb = np.zeros(LIMB_RECORD)
        self.sample_block = k.new_stylus_sample_block()
        self._sample = np.zeros(k.STYLUS_SAMPLE)
        self.thread = ServoThread("sim-stylus", config)
        self.reason = ""

    def start(self) -> None:
        self.state[:3], self.state[3:] = self.plant.x, self.plant.v
        self._limb[LB_BUTTONS] = self.plant.buttons
        self.limb.write(self._limb)
        self.thread.start(run_sim_stylus, self.slot.block, self._scratch, self.active, self.lim,
                          self.limb.block, self.state, self.prm, self.sample_block, self.dt)

    def stop(self) -> None:
        self.thread.stop()
        self.plant.x, self.plant.v = self.state[:3].copy(), self.state[3:].copy()

    def read(self) -> tuple[StylusSample, np.ndarray]:
        s, force, self.reason = read_stylus_sample(self.sample_block, self._sample)
        if s is not None:
            self.tank_j = float(self._sample[k.SS_TANK])
        if s is None:   # before the first cycle
            s = StylusSample(self.plant.x.copy(), self.plant.v.copy(), self.plant.buttons, 0)
        return s, force

    def set_estop(self, latched: bool) -> None:
        """Zero force inside the loop from its next cycle while ``latched`` (the kernels'
        e-stop word), whatever the command."""
        k.set_estop_word(self.lim, latched)

    def set_force_limit(self, force_n: float) -> None:
        """Render at most ``force_n`` (N, within the plant's peak; ValueError otherwise)
        from the loop's next cycle."""
        self.live.set_force_max(force_n)

    def set_limb(self, force_n: np.ndarray, x_ref: np.ndarray, v_ref: np.ndarray, stiffness: float,
                 damping: float, buttons: int) -> None:
        r = self._limb
        r[LB_F0:LB_F0 + 3], r[LB_X:LB_X + 3], r[LB_V:LB_V + 3] = force_n, x_ref, v_ref
        r[LB_K], r[LB_B], r[LB_BUTTONS] = stiffness, damping, buttons
        self.limb.write(r)
