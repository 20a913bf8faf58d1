"""A live trial's metrics from the session's MCAP: the recording cut at the trial's
:class:`~lbg_net.bus.messages.StudyTrial` start and end markers, the chapter 4 metrics
computed with the functions the simulated studies use (lbg_net.study.metrics,
lbg_net.trials.drive.obstacles_hit).

The file may still be open (the recorder writes the whole session): the reader stops at
the last complete record, so a trial is read once its end marker has been flushed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lbg_net.bus.config import build
from lbg_net.bus.messages import ROBOT_STATE, ROBOT_TRUTH, STUDY_TRIAL, ULTRASONIC, WHEEL_STATE, decode
from lbg_net.record.reader import RecordingReader
from lbg_net.sim.world.obstacles import World, WorldSpec
from lbg_net.study.metrics import average_closeness, count_collisions
from lbg_net.trials.drive import obstacles_hit

#: a robot moving faster than this (m/s) has started the trial (as lbg_net.trials.drive)
STARTED_M_S = 0.02


def _name(topic) -> str:
    return f"{topic.service}/{topic.name}"


@dataclass
class TrialCut:
    """The messages of one trial (between its markers), decoded, per ``<segment>/<topic>``."""

    start_ns: int
    end_ns: int
    end_reason: str
    messages: dict[str, list]
    world: dict | None = None     # the recording's obstacle world (manifest), if it names one


def cut_trial(path: str | Path, rig: str, subject: str, index: int, end_seq: int | None = None) -> TrialCut | None:
    """The last start..end/aborted window of (subject, index) in the recording (the one whose
    end marker has sequence number ``end_seq``, if given), or None if that end marker is not
    in the file (yet)."""
    marker = STUDY_TRIAL.key(rig)
    wanted = {t.key(rig): _name(t) for t in (ROBOT_STATE, ROBOT_TRUTH, ULTRASONIC, WHEEL_STATE)}
    reader = RecordingReader(path)
    start = None
    held: dict[str, list] = {name: [] for name in wanted.values()}
    found = None
    for m in reader.messages():
        topic = m.channel.topic
        if topic == marker:
            t = decode(m.data)
            if t.subject != subject or t.index != index:
                continue
            if t.phase == "start":
                start, held = m.log_time_ns, {name: [] for name in wanted.values()}
            elif start is not None and (end_seq is None or t.seq == end_seq):
                found = TrialCut(start, m.log_time_ns, t.end_reason, held)
                start = None
        elif start is not None and topic in wanted:
            held[wanted[topic]].append(decode(m.data))
    if found is not None:
        found.world = reader.world_spec()
    return found


def drive_metrics(cut: TrialCut) -> dict:
    """The chapter 4 columns of one recorded drive: collisions (rising edges of the robot's
    contact flag), completion time from the first motion to the goal line, mean sensed
    obstacle distance while driving, the RMS wheel guidance torque, cones hit (when the
    recording names its world). The robot is measured where it really is: on the simulator's
    ``robot/truth`` when the recording has it, else on what the robot reported (a real robot:
    its odometry, as an experimenter without a tracker would have it)."""
    reported, truth, echo, wheel = (cut.messages.get(_name(t), []) for t in (ROBOT_STATE, ROBOT_TRUTH, ULTRASONIC,
                                                                                WHEEL_STATE))
    robot = truth or reported
    t = np.array([r.stamp_s for r in robot])
    moving = [r.stamp_s for r in robot if abs(r.linear_m_s) > STARTED_M_S]
    started = moving[0] if moving else None
    was_finished = bool(robot) and robot[0].finished
    finished_at = next((r.stamp_s for r in robot if r.finished), None) if not was_finished else None
    done = started is not None and finished_at is not None
    collisions = count_collisions(np.array([r.collision for r in robot], dtype=float))
    lo = started if started is not None else np.inf
    hi = finished_at if finished_at is not None else np.inf
    window = [e for e in echo if lo <= e.stamp_s <= hi]
    torque = np.array([w.steer_torque_nm for w in wheel])
    hit = cones = 0
    if cut.world:
        w = World(build(WorldSpec, cut.world, key="world"))
        hit = obstacles_hit(w, np.array([r.x_m for r in robot]), np.array([r.y_m for r in robot]))
        cones = len(w.radii)
    return {
        "obstacles_hit_pct": 100.0 * hit / cones if cones else float("nan"),
        "collisions": collisions, "collided_pct": 100.0 * (collisions > 0),
        "time_s": (finished_at - started) if done else float("nan"),
        "closeness_m": average_closeness(np.array([e.distance_m for e in window]),
                                         np.array([e.valid for e in window], dtype=bool)),
        "guidance_torque_rms_nm": float(np.sqrt(np.mean(torque ** 2))) if torque.size else float("nan"),
        "finished": done, "samples": int(t.size),
    }
