"""Rerun logging of lbg telemetry, shared by the live viewer service and
``lbg-net view FILE.mcap``. Rerun is imported lazily (extra ``viz``).

Entities (timeline ``time``: when the message reached the viewer or recorder):

- ``/angles/{steer,pedal}`` and ``/angles/{steer,pedal}_setpoint`` (HMM-GMR
  set-points, eq. 21/22), ``/angles/{steer,pedal}_command`` (the commanded
  impedance set-point), rad;
- ``/gains/{steer,pedal,stylus,model}/{K,B}``: stiffness and damping of the
  impedance commands and of the similarity modulation;
- ``/similarity/<model>``: log-likelihood per skill model (-inf not drawn);
- ``/effort/torque/{steer,pedal}`` N·m, ``/effort/force/stylus/{x,y,z}`` N;
- ``/robot/{linear,angular,collisions}``, ``/drive/{linear,angular}``;
- ``/map/...``: obstacle world, robot pose, trail and ultrasonic beam in 2-D.
  Rerun's 2-D views draw y downwards, so map entities are logged with y
  negated (display coordinates): left of the robot is up on screen;
- ``/stylus/{tip,trail,reference,force}`` in 3-D (m; the force arrow is
  scaled by ``force_scale_m_per_n``);
- ``/health/<service>/{p99_late_ms,max_late_ms,late_pct,rejected}`` and
  ``/events`` (text log of health state changes and faults, e-stop engages,
  releases and latch changes, live parameter changes);
- ``/estop/<service>/latched``: 1 while the service's e-stop latch is set, else 0;
- ``/study/trial``: the study trial markers (text log);
- ``/other/<key>``: a message of a type with no view of its own (a type added
  after this module was written) as a text log of its fields, so nothing on the
  bus is dropped without a trace (:func:`has_view` says which types have one).

Every key is decimated to ``max_rate_hz`` (time series) or ``map_rate_hz``
(map and stylus scenes), so kHz streams never flood the viewer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from lbg_net.bus.config import build
from lbg_net.bus.wire import message_text
from lbg_net.sim.world.obstacles import World, WorldSpec
from lbg_net.errors import LbgError
from lbg_net.bus.messages import (
    DriveCommand,
    EstopEngage,
    EstopRelease,
    EstopState,
    Health,
    ImpedanceCommand,
    Message,
    ParamChange,
    RobotState,
    Setpoints,
    Similarity,
    StylusImpedanceCommand,
    StudyTrial,
    StylusState,
    UltrasonicReading,
    WheelPedalState,
)

APP_ID = "lbg_net"
#: keys drawn in the map/stylus scenes (decimated to ``map_rate_hz``)
_SCENE_KEYS = ("/robot/state", "/robot/truth", "/robot/ultrasonic", "/phantom/state", "/impedance/stylus")
TIMELINE = "time"


class RerunMissing(LbgError):
    """rerun-sdk is not installed."""


def require_rerun():
    try:
        import rerun as rr
    except ImportError:
        raise RerunMissing("the viewer needs rerun-sdk: pip install 'lbg-net[viz]'") from None
    return rr


@dataclass(frozen=True)
class DisplayParams:
    """How much to show: per-key display rates (Hz), trail lengths (points), the
    ultrasonic beam width (rad) and the stylus force arrow scale (m/N)."""

    max_rate_hz: float = 50.0
    map_rate_hz: float = 20.0
    trail_points: int = 2000
    beam_width_rad: float = 1.0
    force_scale_m_per_n: float = 0.01
    window_s: float = 30.0

    def __post_init__(self) -> None:
        for name in (
            "max_rate_hz",
            "map_rate_hz",
            "beam_width_rad",
            "force_scale_m_per_n",
            "window_s",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 (got {getattr(self, name)})")
        if self.trail_points < 2:
            raise ValueError(f"trail_points must be >= 2 (got {self.trail_points})")


def _flip(x: float, y: float) -> list[float]:
    return [x, -y]


def blueprint(window_s: float = 30.0):
    """The layout: time series left, robot map and stylus scene in the middle,
    loop statistics and health events right."""
    import rerun.blueprint as rrb

    recent = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-window_s),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )

    def series(origin: str, name: str):
        return rrb.TimeSeriesView(origin=origin, name=name, time_ranges=[recent])

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                series("/angles", "Steering & pedal vs HMM-GMR set-points (rad)"),
                series("/gains", "Gains K and B"),
                series("/similarity", "Similarity (log-likelihood)"),
                series("/effort", "Torques (N·m) and forces (N)"),
            ),
            rrb.Vertical(
                rrb.Spatial2DView(origin="/map", name="Robot in the obstacle world"),
                rrb.Spatial3DView(origin="/stylus", name="Stylus path and guidance force"),
                series("/robot", "Robot speed"),
            ),
            rrb.Vertical(
                series("/health", "Loop statistics"),
                rrb.TextLogView(origin="/events", name="Service health"),
            ),
            column_shares=[3, 3, 2],
        ),
        collapse_panels=True,
    )


def _circle(cx: float, cy: float, r: float, n: int = 32) -> list[list[float]]:
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    return [_flip(cx + r * math.cos(t), cy + r * math.sin(t)) for t in a]


class TelemetryLogger:
    """lbg messages -> Rerun entities on one recording stream.

    ``due(key, t_ns)`` says whether a sample on ``key`` at ``t_ns`` should be shown
    (decimation; call it before decoding); ``log(key, msg, t_ns)`` logs it."""

    def __init__(self, rec, params: DisplayParams = DisplayParams()):
        self.rr = require_rerun()
        self.rec = rec
        self.p = params
        self._next_ns: dict[str, int] = {}
        self._trail: list[list[float]] = []
        self._stylus_trail: list[list[float]] = []
        self._health_state: dict[str, str] = {}
        self._estop_latched: dict[str, bool] = {}
        self._robot: RobotState | None = None
        self.logged = 0
        self.skipped = 0

    # -- decimation ----------------------------------------------------------------
    def due(self, key: str, t_ns: int) -> bool:
        """True at most ``max_rate_hz`` times a second per key (health: always)."""
        if key.endswith("/health"):
            return True
        if t_ns < self._next_ns.get(key, 0):
            self.skipped += 1
            return False
        rate = self.p.map_rate_hz if key.endswith(_SCENE_KEYS) else self.p.max_rate_hz
        self._next_ns[key] = t_ns + int(1e9 / rate)
        return True

    # -- static content ------------------------------------------------------------
    def log_setup(self) -> None:
        rr = self.rr
        lines = rr.SeriesLines
        styles = {
            "/angles/steer": ("steer", [31, 119, 180]),
            "/angles/steer_setpoint": ("steer set-point", [255, 127, 14]),
            "/angles/steer_command": ("steer command", [255, 187, 120]),
            "/angles/pedal": ("pedal", [44, 160, 44]),
            "/angles/pedal_setpoint": ("pedal set-point", [214, 39, 40]),
            "/angles/pedal_command": ("pedal command", [255, 152, 150]),
        }
        for path, (name, color) in styles.items():
            self.rec.log(path, lines(names=name, colors=[color]), static=True)

    def log_world(self, world: World | dict[str, Any] | None) -> None:
        """Draw an obstacle world on the map: a :class:`World`, or the YAML mapping
        of a world file (as stored in a recording's manifest), validated as one."""
        if not world:
            return
        if not isinstance(world, World):
            world = World(build(WorldSpec, world, key="world"))
        rr = self.rr
        spec = world.spec
        if spec.circles:
            self.rec.log(
                "/map/world/obstacles",
                rr.LineStrips2D(
                    [_circle(*c) for c in spec.circles], colors=[[200, 80, 60]], radii=0.01
                ),
                static=True,
            )
        if spec.segments:
            self.rec.log(
                "/map/world/walls",
                rr.LineStrips2D(
                    [[_flip(a, b), _flip(c, d)] for a, b, c, d in spec.segments],
                    colors=[[90, 90, 90]],
                    radii=0.02,
                ),
                static=True,
            )
        if spec.route:
            self.rec.log(
                "/map/world/route",
                rr.LineStrips2D(
                    [[_flip(x, y) for x, y in spec.route]], colors=[[120, 170, 220]], radii=0.005
                ),
                static=True,
            )
        ys = [y for seg in spec.segments for y in (seg[1], seg[3])] or [-1.0, 1.0]
        gx = spec.goal_x_m
        self.rec.log(
            "/map/world/goal",
            rr.LineStrips2D(
                [[_flip(gx, min(ys)), _flip(gx, max(ys))]],
                colors=[[40, 180, 40]],
                radii=0.015,
                labels=["goal"],
            ),
            static=True,
        )
        sx, sy, _ = spec.start
        self.rec.log(
            "/map/world/start",
            rr.Points2D([_flip(sx, sy)], radii=0.05, colors=[[40, 180, 40]]),
            static=True,
        )

    # -- messages ------------------------------------------------------------------
    def _scalar(self, path: str, value: float) -> None:
        if math.isfinite(value):
            self.rec.log(path, self.rr.Scalars(value))

    def log(self, key: str, msg: Message, t_ns: int) -> None:
        self.rec.set_time(TIMELINE, timestamp=np.datetime64(t_ns, "ns"))
        _HANDLERS.get(type(msg), TelemetryLogger._other)(self, key, msg)
        self.logged += 1

    def _wheel(self, key: str, m: WheelPedalState) -> None:
        self._scalar("/angles/steer", m.steer_rad)
        self._scalar("/angles/pedal", m.pedal_rad)
        self._scalar("/effort/torque/steer", m.steer_torque_nm)
        self._scalar("/effort/torque/pedal", m.pedal_torque_nm)

    def _setpoints(self, key: str, m: Setpoints) -> None:
        self._scalar("/angles/steer_setpoint", m.steer_rad)
        self._scalar("/angles/pedal_setpoint", m.pedal_rad)

    def _impedance(self, key: str, m: ImpedanceCommand) -> None:
        axis = m.axis if m.axis in ("steer", "pedal") else "other"
        self._scalar(f"/gains/{axis}/K", m.stiffness)
        self._scalar(f"/gains/{axis}/B", m.damping)
        self._scalar(f"/angles/{axis}_command", m.setpoint_rad)

    def _similarity(self, key: str, m: Similarity) -> None:
        for name, score in zip(m.models, m.scores):
            self._scalar(f"/similarity/{name or 'model'}", score)
        self._scalar("/gains/model/K", m.stiffness)
        self._scalar("/gains/model/B", m.damping)

    def _drive(self, key: str, m: DriveCommand) -> None:
        self._scalar("/drive/linear", m.linear_m_s)
        self._scalar("/drive/angular", m.angular_rad_s)

    def _robot_state(self, key: str, m: RobotState) -> None:
        rr = self.rr
        if key.endswith("/robot/truth"):
            # a simulator's true body, beside what the robot reports (its odometry): drawn
            # apart, so the robot's pose, trail and rates stay the robot's own
            self.rec.log("/map/robot/truth", rr.Points2D([_flip(m.x_m, m.y_m)], radii=0.05,
                                                         colors=[[120, 120, 120]]))
            return
        self._robot = m
        pos = _flip(m.x_m, m.y_m)
        self._trail.append(pos)
        if len(self._trail) > self.p.trail_points:
            del self._trail[: len(self._trail) - self.p.trail_points]
        color = [220, 40, 40] if m.collision else [30, 30, 200]
        self.rec.log("/map/robot/pose", rr.Points2D([pos], radii=0.18, colors=[color]))
        self.rec.log(
            "/map/robot/heading",
            rr.Arrows2D(
                origins=[pos],
                vectors=[_flip(0.4 * math.cos(m.heading_rad), 0.4 * math.sin(m.heading_rad))],
                colors=[color],
            ),
        )
        self.rec.log(
            "/map/robot/trail", rr.LineStrips2D([self._trail], colors=[[30, 30, 200]], radii=0.01)
        )
        self._scalar("/robot/linear", m.linear_m_s)
        self._scalar("/robot/angular", m.angular_rad_s)
        self._scalar("/robot/collisions", float(m.collisions))

    def _ultrasonic(self, key: str, m: UltrasonicReading) -> None:
        r = self._robot
        if r is None:
            return
        rr = self.rr
        half = self.p.beam_width_rad / 2
        fan = [_flip(r.x_m, r.y_m)]
        for a in np.linspace(r.heading_rad - half, r.heading_rad + half, 9):
            fan.append(_flip(r.x_m + m.range_m * math.cos(a), r.y_m + m.range_m * math.sin(a)))
        fan.append(fan[0])
        self.rec.log("/map/robot/beam", rr.LineStrips2D([fan], colors=[[240, 180, 0]], radii=0.005))
        if m.valid:
            a = r.heading_rad + m.angle_rad
            hit = _flip(r.x_m + m.distance_m * math.cos(a), r.y_m + m.distance_m * math.sin(a))
            self.rec.log("/map/robot/echo", rr.Points2D([hit], radii=0.05, colors=[[255, 120, 0]]))
        else:
            self.rec.log("/map/robot/echo", rr.Clear(recursive=False))

    def _stylus(self, key: str, m: StylusState) -> None:
        for axis, f in zip("xyz", m.force_n):
            self._scalar(f"/effort/force/stylus/{axis}", f)
        if len(m.position_m) != 3 or len(m.force_n) != 3:
            return  # not a 3-D tool tip (the contract allows fewer axes): no scene
        rr = self.rr
        tip = list(m.position_m)
        self._stylus_trail.append(tip)
        if len(self._stylus_trail) > self.p.trail_points:
            del self._stylus_trail[: len(self._stylus_trail) - self.p.trail_points]
        self.rec.log("/stylus/tip", rr.Points3D([tip], radii=0.002, colors=[[30, 30, 200]]))
        self.rec.log(
            "/stylus/trail",
            rr.LineStrips3D([self._stylus_trail], radii=0.0005, colors=[[30, 30, 200]]),
        )
        scale = self.p.force_scale_m_per_n
        self.rec.log(
            "/stylus/force",
            rr.Arrows3D(
                origins=[tip], vectors=[[scale * f for f in m.force_n]], colors=[[220, 40, 40]]
            ),
        )

    def _stylus_command(self, key: str, m: StylusImpedanceCommand) -> None:
        pts = np.asarray(m.path_m, float).reshape(-1, 3)
        if len(pts) >= 2:
            self.rec.log(
                "/stylus/reference",
                self.rr.LineStrips3D([pts], radii=0.001, colors=[[40, 180, 40]]),
            )
        self._scalar("/gains/stylus/K", m.stiffness)
        self._scalar("/gains/stylus/B", m.damping)

    def _health(self, key: str, h: Health) -> None:
        base = f"/health/{h.service or 'unknown'}"
        self._scalar(f"{base}/p99_late_ms", h.p99_late_s * 1e3)
        self._scalar(f"{base}/max_late_ms", h.max_late_s * 1e3)
        self._scalar(f"{base}/late_pct", 100.0 * h.late_cycles / h.cycles if h.cycles else 0.0)
        self._scalar(f"{base}/rejected", float(sum(h.rejected.values())))
        before = self._health_state.get(h.service)
        if before != h.state:
            self._health_state[h.service] = h.state
            level = "ERROR" if h.state == "fault" else "INFO"
            text = f"{h.service}: {before or 'new'} -> {h.state}" + (
                f": {h.detail}" if h.detail else ""
            )
            self.rec.log("/events", self.rr.TextLog(text, level=level))

    def _estop_state(self, key: str, m: EstopState) -> None:
        service = m.service or "unknown"
        self._scalar(f"/estop/{service}/latched", 1.0 if m.latched else 0.0)
        before = self._estop_latched.get(service)
        if before != m.latched:
            self._estop_latched[service] = m.latched
            text = (f"{service}: e-stop latched by {m.engaged_by or '?'}" if m.latched
                    else f"{service}: e-stop {'released' if before else 'not latched'}")
            if m.last_refusal:
                text += f" ({m.releases_refused} releases refused, last: {m.last_refusal})"
            self.rec.log("/events", self.rr.TextLog(text, level="WARN" if m.latched else "INFO"))

    def _estop_engage(self, key: str, m: EstopEngage) -> None:
        self.rec.log("/events", self.rr.TextLog(f"e-stop engaged by {m.issuer or '?'}: {m.reason}", level="WARN"))

    def _estop_release(self, key: str, m: EstopRelease) -> None:
        self.rec.log("/events", self.rr.TextLog(f"e-stop release requested by {m.issuer or '?'}", level="INFO"))

    def _param_change(self, key: str, m: ParamChange) -> None:
        text = (f"{m.service}: {m.path or '(all params)'} = {m.value_json} (was {m.previous_json}) "
                f"set by {m.source or '?'}")
        self.rec.log("/events", self.rr.TextLog(text, level="INFO"))

    def _other(self, key: str, m: Message) -> None:
        """A type with no view of its own: its fields as text on ``/other/<key>``."""
        self.rec.log(f"/other/{key}", self.rr.TextLog(f"{m.SCHEMA} {message_text(m)}", level="DEBUG"))

    def _study_trial(self, key: str, m: StudyTrial) -> None:
        """The current study trial (lbg-net study run): what the experimenter sees beside the drive."""
        end = f" ({m.end_reason})" if m.end_reason else ""
        text = (f"{m.study} {m.subject} trial {m.index + 1} ({m.study_phase}): {m.condition} [{m.guidance}] "
                f"{m.phase}{end}")
        self.rec.log("/study/trial", self.rr.TextLog(text, level="WARN" if m.phase == "aborted" else "INFO"))


_HANDLERS = {
    WheelPedalState: TelemetryLogger._wheel,
    Setpoints: TelemetryLogger._setpoints,
    ImpedanceCommand: TelemetryLogger._impedance,
    Similarity: TelemetryLogger._similarity,
    DriveCommand: TelemetryLogger._drive,
    RobotState: TelemetryLogger._robot_state,
    UltrasonicReading: TelemetryLogger._ultrasonic,
    StylusState: TelemetryLogger._stylus,
    StylusImpedanceCommand: TelemetryLogger._stylus_command,
    Health: TelemetryLogger._health,
    StudyTrial: TelemetryLogger._study_trial,
    EstopState: TelemetryLogger._estop_state,
    EstopEngage: TelemetryLogger._estop_engage,
    EstopRelease: TelemetryLogger._estop_release,
    ParamChange: TelemetryLogger._param_change,
}


def has_view(cls: type[Message]) -> bool:
    """True if messages of ``cls`` have entities of their own (else they go to ``/other/<key>``)."""
    return cls in _HANDLERS


# --------------------------------------------------------------------------- sinks


@dataclass(frozen=True)
class Sink:
    """Where the telemetry shows: ``spawn`` a local viewer, ``connect`` to one at
    ``url`` (``rerun+http://host:9876/proxy``), or ``save`` an .rrd at ``path``."""

    kind: str = "spawn"
    url: str = ""
    path: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("spawn", "connect", "save"):
            raise ValueError(f"sink must be spawn, connect or save (got {self.kind!r})")
        if self.kind == "connect" and not self.url:
            raise ValueError("a connect sink needs a url")
        if self.kind == "save" and not self.path:
            raise ValueError("a save sink needs a path")


def open_stream(sink: Sink, *, window_s: float = 30.0, recording_id: str | None = None):
    """A Rerun recording stream sending to ``sink``, with the blueprint."""
    rr = require_rerun()
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    # only our own "time" timeline: the SDK's log_time would be the replay's wall clock for a recording
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    bp = blueprint(window_s)
    if sink.kind == "save":
        rec.save(sink.path, default_blueprint=bp)
    elif sink.kind == "connect":
        rec.connect_grpc(sink.url, default_blueprint=bp)
    else:
        rec.spawn(default_blueprint=bp)
    return rec


def close_stream(rec) -> None:
    rec.flush(timeout_sec=10.0)
    rec.disconnect()
