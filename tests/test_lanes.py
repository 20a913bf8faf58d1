"""The suite's lanes (tests/lanes.py): the scheduler's choice of a worker's next module and
the bus-lane lock, held by real processes, that the choice relies on."""

import contextlib
import multiprocessing
import time

import pytest

from tests.lanes import BUS_SLOTS, CPU_HEAVY, EXCLUSIVE, LONG_FIRST, UNTIMED, bus_lane, kind_of, pick_group

EXCL = sorted(EXCLUSIVE)[0]
BUS = "test_service_bus.py"
QUEUE = [("models/test_hmm.py", 26), ("test_service_bus.py", 9), (EXCL, 2), ("small_studies", 5)]


def test_an_idle_machine_takes_the_long_groups_first():
    assert QUEUE[pick_group(QUEUE, [])][0] == "small_studies"   # LONG_FIRST
    rest = [q for q in QUEUE if q[0] not in LONG_FIRST]
    assert rest[pick_group(rest, [])][0] == "models/test_hmm.py"  # then most tests


def test_beside_an_exclusive_group_only_beside_groups_start():
    queue = [("test_service_bus.py", 9), (EXCL, 2), ("models/test_hmm.py", 3)]
    assert queue[pick_group(queue, [EXCL])][0] == "models/test_hmm.py"


def test_an_exclusive_group_waits_for_the_bus_groups_and_full_slots_take_beside_work():
    queue = [(EXCL, 9), ("test_service_bus.py", 4), ("models/test_hmm.py", 3)]
    assert kind_of(EXCL) == "exclusive" and kind_of("test_service_bus.py") == "bus"
    assert queue[pick_group(queue, [])][0] == EXCL
    assert queue[pick_group(queue, [BUS])][0] == "test_service_bus.py"
    assert queue[pick_group(queue, ["test_launch.py", "record/test_replay.py"][:BUS_SLOTS])][0] == "models/test_hmm.py"


def test_cpu_heavy_groups_take_turns():
    heavy = sorted(CPU_HEAVY - {"small_studies"})
    queue = [("small_studies", 5), (heavy[0], 2), ("models/test_hmm.py", 26)]
    assert queue[pick_group(queue, [heavy[1]])][0] == "models/test_hmm.py"
    # and the core beside a heavy group goes to bus work before numerics
    assert (queue + [(BUS, 1)])[pick_group(queue + [(BUS, 1)], [heavy[1]])][0] == BUS
    assert queue[pick_group(queue, [BUS])][0] == "small_studies"


def test_with_nothing_that_can_start_the_queue_is_still_served():
    queue = [(EXCL, 2), ("test_service_bus.py", 9)]
    assert queue[pick_group(queue, [EXCL])][0] in {EXCL, "test_service_bus.py"}


def test_an_untimed_group_starts_beside_full_bus_slots_but_never_beside_an_exclusive_one():
    untimed = sorted(UNTIMED)[0]
    assert kind_of(untimed) == "untimed"
    queue = [(untimed, 3), (EXCL, 9), ("test_service_bus.py", 4)]
    full = ["test_launch.py", "record/test_replay.py"][:BUS_SLOTS]
    assert queue[pick_group(queue, full)][0] == untimed
    assert queue[pick_group(queue, [EXCL])][0] != untimed
    # an exclusive group waits for a running untimed one, bus groups do not
    rest = queue[1:]
    assert rest[pick_group(rest, [untimed])][0] == "test_service_bus.py"


def _hold(root, exclusive, log, hold_s, slot=True):
    with bus_lane(root, exclusive, slot=slot):
        log.put(("in", exclusive, time.monotonic()))
        time.sleep(hold_s)
        log.put(("out", exclusive, time.monotonic()))



@pytest.mark.timeout(120)
def test_the_bus_lane_lets_two_bus_modules_in_and_an_exclusive_one_alone(tmp_path):
    """Three shared holders and one exclusive in four processes: never more than
    BUS_SLOTS inside at once, and nobody inside while the exclusive one is."""
    ctx = multiprocessing.get_context("spawn")
    log = ctx.Queue()
    procs = [ctx.Process(target=_hold, args=(tmp_path, ex, log, 0.5)) for ex in (False, False, False, True)]
    for p in procs:
        p.start()
    events = sorted((log.get(timeout=60) for _ in range(2 * len(procs))), key=lambda e: e[2])
    for p in procs:
        p.join(timeout=30)
        assert p.exitcode == 0
    inside = []
    for what, exclusive, _t in events:
        if what == "in":
            assert "exclusive" not in inside, events
            assert not (exclusive and inside), events
            inside.append("exclusive" if exclusive else "bus")
            assert inside.count("bus") <= BUS_SLOTS, events
        else:
            inside.remove("exclusive" if exclusive else "bus")
    assert inside == []


@pytest.mark.timeout(120)
def test_an_untimed_module_takes_no_slot_and_keeps_an_exclusive_one_out(tmp_path):
    """Causality, not timing: an untimed holder gets in while this process holds every
    bus slot; an exclusive one is not in while this process holds the untimed lock, and
    gets in once it lets go."""
    ctx = multiprocessing.get_context("spawn")
    log = ctx.Queue()
    with contextlib.ExitStack() as held:
        for _ in range(BUS_SLOTS):
            held.enter_context(bus_lane(tmp_path, exclusive=False))
        untimed = ctx.Process(target=_hold, args=(tmp_path, False, log, 0.0, False))
        untimed.start()
        assert log.get(timeout=60)[0] == "in"   # while both slots are still held here
        assert log.get(timeout=60)[0] == "out"
        untimed.join(timeout=30)
    with bus_lane(tmp_path, exclusive=False, slot=False):
        excl = ctx.Process(target=_hold, args=(tmp_path, True, log, 0.0))
        excl.start()
        time.sleep(1.0)
        assert log.empty(), "an exclusive module got in beside an untimed one"
    assert log.get(timeout=60)[0] == "in"
    excl.join(timeout=30)
    assert excl.exitcode == 0


def test_every_module_the_lanes_name_exists():
    """A renamed or split module must not fall out of its lane silently."""
    from tests.lanes import BESIDE_OTHERS, SMALL_STUDY_READERS, TESTS

    named = BESIDE_OTHERS | SMALL_STUDY_READERS | EXCLUSIVE | UNTIMED | CPU_HEAVY | set(LONG_FIRST)
    missing = sorted(m for m in named - {"small_studies"} if not (TESTS / m).is_file())
    assert missing == []
