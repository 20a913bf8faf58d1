"""Lanes of the suite under pytest-xdist (``-n auto --dist loadgroup``, pyproject): which
test modules may share the machine, one xdist group per module, the readers-writer lock
that keeps at most two bus modules at a time, and the scheduler that hands each worker a
module the lock lets it start now, longest first. conftest.py wires these in."""

from __future__ import annotations

import fcntl
from contextlib import ExitStack, contextmanager
from pathlib import Path

# -- lanes (pytest-xdist, ``-n auto --dist loadgroup`` in pyproject) -----------------------
# A module here is in-process numerics with no bus, no processes, no threads and no
# wall-clock bound: it runs beside anything. Every other module (Zenoh sessions, launched
# services, servo loops, latency bounds) is in the bus lane: at most two bus modules at a
# time (BUS_SLOTS, each in its own worker), an EXCLUSIVE one alone (bus_lane); each asserts what holds on
# a busy host (docs/reliability.md), and CI runs the bus lane again beside a CPU hog.
BESIDE_OTHERS = {
    "control/test_control_filters.py", "control/test_control_laws.py",
    "control/test_control_limits.py", "control/test_control_modulation.py",
    "control/test_control_paths.py", "control/test_passivity.py", "control/test_render.py",
    "devices/test_evdev.py", "drilling/test_rendering.py", "drilling/test_rerun_view.py",
    "drilling/test_skill.py", "drilling/test_study.py", "drilling/test_thermal.py", "viz/test_catalog_view.py",
    "drilling/test_volume.py", "drilling/test_xray.py", "faults/test_rig_setup.py",
    "fuzz/test_codec_properties.py", "fuzz/test_config_properties.py",
    "models/test_bic.py", "models/test_classify.py", "models/test_cli.py", "models/test_data.py",
    "models/test_hcrf.py", "models/test_hmm.py", "models/test_hmm_gmr.py",
    "models/test_hmm_gmr_batch.py", "models/test_modelfile.py", "models/test_real_data.py",
    "models/test_seds.py", "models/test_single_stream_paths.py", "models/test_streaming.py",
    "phantom/test_sim_stylus.py", "phantom/test_stylus_operator.py",
    "phantom/test_stylus_render.py", "record/test_data.py", "record/test_files.py",
    "record/test_schema_fast.py", "record/test_catalog_export.py", "servo/test_servo_bad_input.py",
    "servo/test_servo_equivalence.py", "servo/test_servo_estop.py",
    "servo/test_servo_live_limits.py", "study/test_ch2_physics.py", "study/test_ch3_compare.py",
    "study/test_ch3_runtime_path.py", "study/test_ch4_driver.py",
    "study/test_ch4_study_parts.py", "study/test_ch4_tracks.py", "study/test_ch4_training.py",
    "study/test_committed_results.py", "study/test_posthoc_oracles.py",
    "study/test_protocol.py", "study/test_protocol_checks.py",
    "study/test_protocol_simulated.py", "study/test_report_tables.py", "study/test_pretest.py",
    "study/test_rm_anova_oracles.py", "study/test_stats_input.py",
    "study/test_study_run_identity.py", "study/test_study_setup.py", "stylus/test_ch2_study.py",
    "stylus/test_stylus_guidance.py", "stylus/test_stylus_sim.py",
    "stylus/test_stylus_training.py", "test_adding_a_device.py", "test_architecture.py",
    "test_ch4_study.py", "test_features.py", "test_guidance_commands.py", "test_messages.py",
    "test_metrics.py", "test_param_ranges.py", "test_seds_setpoints.py", "test_stats.py",
    # subprocesses without a wall-clock bound: a study killed and resumed, kernels compiled
    "study/test_protocol_resume.py", "models/test_kernels.py", "test_numba_cache.py",
    "study/test_study_workers.py", "test_smoke_lane.py", "test_simd.py", "test_cpu_hog.py",
    "test_lanes.py", "test_odometry.py", "models/test_fb_kernels.py", "study/test_preregistration.py",
}
# the small studies are run once per worker process (the small_study fixture): their
# readers share one lane so each study runs once
SMALL_STUDY_READERS = {"drilling/test_study.py", "stylus/test_ch2_study.py", "test_ch4_study.py",
                      "study/test_committed_results.py"}
TESTS = Path(__file__).resolve().parent


#: bus modules that must not share the machine with another bus module (a beside-others
#: numerics test may still run on the other core): bounds that need the other core free
EXCLUSIVE = {
    "test_guidance_loop.py",        # two setups at once, the outcome needs their loops on time
    "study/test_protocol_live.py",  # live sessions whose conditions' effect is measured
    "estop/test_estop_setup.py",    # e-stop latency bound over every output service
    "record/test_session.py",       # a whole setup with recorder and viewer processes
}

#: bus modules with no wall-clock bound (what a launched setup recorded must all come out;
#: a causal order of publish times): in the bus lane, so the run beside the CPU hog has
#: them, but they take no slot: they run beside the bus modules, never beside an
#: EXCLUSIVE one. Each held a slot for minutes that the bus modules waiting on it needed.
UNTIMED = {
    "record/test_setup_exports.py",
    "multihost/test_hlc_order.py",
}


def module_of(path) -> str:
    """A test module's path relative to tests/ (the names the tables above use)."""
    return Path(str(path)).resolve().relative_to(TESTS).as_posix()


def lane_of(module: str) -> str:
    """"beside" for in-process numerics (and the small-study readers), "bus" for the rest:
    Zenoh sessions, launched services, servo loops, latency bounds."""
    return "beside" if module in BESIDE_OTHERS or module in SMALL_STUDY_READERS else "bus"


def group_of(module: str) -> str:
    """The xdist group of a test module: its own (module fixtures are built once), or one
    group for the small-study readers (their study runs once)."""
    return "small_studies" if module in SMALL_STUDY_READERS else module


#: groups that take 30 s or more on the 2-core CI machine, longest first (measured with
#: ``--durations``): handed out before the rest so the run does not end waiting on one of
#: them. Only an order hint: a stale entry costs minutes, never a failure.
LONG_FIRST = (
    "small_studies", "study/test_protocol_live.py", "record/test_setup_exports.py",
    "study/test_protocol_live_shipped.py",
    "test_guidance_loop.py", "study/test_protocol_simulated.py", "study/test_protocol_resume.py",
    "drilling/test_skill.py", "test_e2e_drive.py", "faults/test_faults.py",
    "study/test_study_workers.py", "multihost/test_netns_teleop.py",
)


def kind_of(group: str) -> str:
    """"exclusive", "bus", "untimed" or "beside": what a group (a module, or small_studies) needs."""
    if group in EXCLUSIVE:
        return "exclusive"
    if group in UNTIMED:
        return "untimed"
    return "beside" if group == "small_studies" else lane_of(group)


#: how many bus modules may run at once (each in its own worker)
BUS_SLOTS = 2


@contextmanager
def bus_lane(root: Path, exclusive: bool, slot: bool = True):
    """Hold the run's bus lane (lock files in ``root``, shared by the workers): one of its
    :data:`BUS_SLOTS` slots for a bus module, all of them for an exclusive one; an
    :data:`UNTIMED` module (``slot=False``) takes none, only keeps an exclusive one out
    (a lock the untimed share and an exclusive module takes alone). A turnstile lets a
    waiting exclusive module in before the next shared one."""
    with ExitStack() as held:
        slots = [held.enter_context(open(root / f"bus-lane.slot{i}", "a")) for i in range(BUS_SLOTS)]
        apart = held.enter_context(open(root / "bus-lane.untimed", "a"))
        with open(root / "bus-lane.turnstile", "a") as turn:
            fcntl.flock(turn, fcntl.LOCK_EX)
            try:
                if exclusive:
                    mine = _take_all([*slots, apart])
                elif slot:
                    mine = [_take_one(slots)]
                else:
                    fcntl.flock(apart, fcntl.LOCK_SH)
                    mine = [apart]
            finally:
                fcntl.flock(turn, fcntl.LOCK_UN)
        try:
            yield
        finally:
            for slot in mine:
                fcntl.flock(slot, fcntl.LOCK_UN)


def _take_all(slots: list) -> list:
    for slot in slots:
        fcntl.flock(slot, fcntl.LOCK_EX)
    return slots


def _take_one(slots: list):
    """A slot nobody holds now, or (all taken) the first once it is released."""
    for slot in slots:
        try:
            fcntl.flock(slot, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return slot
        except BlockingIOError:
            continue
    fcntl.flock(slots[0], fcntl.LOCK_EX)
    return slots[0]


#: groups that keep a core busy for 30 s or more (simulated studies, compilers): one at a
#: time while other work can start, or two of them share a core and each runs past 60 s
CPU_HEAVY = {
    "small_studies", "study/test_protocol_simulated.py", "study/test_protocol_resume.py",
    "drilling/test_skill.py", "study/test_study_workers.py", "models/test_kernels.py",
}


def pick_group(queued: list[tuple[str, int]], others: list[str]) -> int:
    """Index into ``queued`` ((group, tests) in collection order) of the group a worker
    should start next, given the groups the other workers hold unfinished.

    A group the bus lane would make wait is passed over while another can start now:
    beside an exclusive group only beside groups; beside bus groups a bus group while a
    slot is free, never an exclusive one; an untimed group beside anything but an
    exclusive one; a CPU_HEAVY group not beside another. Among
    those that can start: beside a CPU_HEAVY group bus groups first; then LONG_FIRST
    first, then more tests first."""
    kinds = [kind_of(g) for g in others]
    heavy = any(g in CPU_HEAVY for g in others)

    def can_start(group: str) -> bool:
        if heavy and group in CPU_HEAVY:
            return False
        kind = kind_of(group)
        if kind == "beside":
            return True
        if "exclusive" in kinds:
            return False
        if kind == "untimed":
            return True
        buses = kinds.count("bus")
        return buses < BUS_SLOTS if kind == "bus" else buses == 0 and "untimed" not in kinds

    def rank(i: int):
        group, tests = queued[i]
        hint = LONG_FIRST.index(group) if group in LONG_FIRST else len(LONG_FIRST)
        # beside a CPU_HEAVY group the core it shares goes to a bus group (mostly waiting
        # on the wall clock) before a numerics one
        numerics_beside_heavy = heavy and kind_of(group) == "beside"
        return (not can_start(group), numerics_beside_heavy, hint, -tests, i)

    return min(range(len(queued)), key=rank)


def lane_scheduler(config, log):
    """xdist's loadgroup scheduling with :func:`pick_group` choosing each worker's next
    group instead of the queue's first (stock xdist: most tests first, lanes unseen)."""
    from xdist.scheduler import LoadGroupScheduling

    class LaneScheduling(LoadGroupScheduling):
        def _assign_work_unit(self, node) -> None:
            others = [group for other, work in self.assigned_work.items()
                      if other is not node
                      for group, tests in work.items() if not all(tests.values())]
            queued = [(group, len(tests)) for group, tests in self.workqueue.items()]
            chosen = queued[pick_group(queued, others)][0]
            self.workqueue.move_to_end(chosen, last=False)  # the base class takes the first
            super()._assign_work_unit(node)

    return LaneScheduling(config, log)
