"""The live study executor (`lbg-net study run PROTOCOL --subject ID`): the protocol's setup
launched once, the guidance mode switched by live parameters between trials, trial markers
on ``lbg/<rig>/study/trial``, one MCAP per session, each trial's metrics from the recording.

* ``prepare`` writes the session's copy of ``live.setup`` (:mod:`lbg_net.ops.study_setup`:
  paths made absolute, the study's trained models with ``live.models: study``, the viewer's
  .rrd in ``sessions/``), launches it (its hub and services) and a recorder of its own
  (a one-service setup written to the store's ``sessions/``, joined to that hub) that
  records ``lbg/**`` into ``sessions/<subject>-<UTC time>.mcap``, with the subject, the
  protocol and the world in its manifest; then waits until the guidance service answers.
* ``switch`` sets ``<guidance_service>.<mode_param>`` (and the condition's ``params`` under
  ``params_path``) through :class:`~lbg_net.bus.params.ParamClient`; a refusal aborts the
  trial (nothing runs in a condition that was not applied).
* ``run`` puts the robot back at the start (a simulated one through the live ``episode``
  of the ``live.reset`` services, then waits for its state from there; a real one by the
  experimenter, whom the prompter asks), publishes the start marker (which a simulated
  operator with ``cue: study`` hears as "start"), waits for the goal line (the robot's ``finished``
  turning true), the time limit or the experimenter's key (Enter: end, ``a`` Enter: abort),
  publishes the end (or aborted) marker, then cuts the recording at the markers and computes
  the chapter's metrics from it (:mod:`lbg_net.study.protocol.recorded`).

Only the drive task (chapter 4) is measured from recordings so far.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from pathlib import Path

import yaml

from lbg_net.bus.config import SessionConfig
from lbg_net.bus.messages import ROBOT_STATE, STUDY_TRIAL, StudyTrial
from lbg_net.bus.params import ParamClient, ParamRefused, ParamTimeout
from lbg_net.bus.transport import HUB_ENV, Bus
from lbg_net.errors import ConfigError
from lbg_net.ops.launch import Launcher
from lbg_net.ops.study_halt import HaltWatch
from lbg_net.ops.study_setup import session_setup
from lbg_net.study.protocol.recorded import cut_trial, drive_metrics
from lbg_net.study.protocol.schedule import TrialPlan
from lbg_net.study.protocol.schema import Protocol
from lbg_net.study.protocol.session import LinePrompter, TrialAborted
from lbg_net.study.protocol.simulated import TrialOutcome
from lbg_net.study.protocol.tasks import COLUMNS

READY_TIMEOUT_S = 180.0      # services start (models load, servo loops compile) before the first trial
RESET_TIMEOUT_S = 5.0        # a reset robot publishes its state from the start
CUT_TIMEOUT_S = 10.0         # the recorder flushes the end marker (flush period 0.5 s)
RELEASE_WAIT_S = 2.0         # a latch seen before a trial: how long a release is awaited (after the prompt)
POLL_S = 0.02


class KeyQueue:
    """Lines typed on stdin, read by a daemon thread: the experimenter's keys during a trial."""

    def __init__(self, stream=None):
        self.lines: queue.Queue[str] = queue.Queue()
        stream = stream or sys.stdin
        if stream is not None and stream.isatty():
            threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.put(line.strip().lower())

    def poll(self) -> str | None:
        try:
            return self.lines.get_nowait()
        except queue.Empty:
            return None

    def wait(self) -> str:
        return self.lines.get()


class TerminalPrompter(LinePrompter):
    """The experimenter's terminal: what comes next, the rests; waits for Enter before each
    trial when stdin is a terminal (in a script it does not wait)."""

    def __init__(self, keys: KeyQueue | None = None, out=print):
        super().__init__(lambda msg: out(msg, flush=True))
        self.keys = keys or KeyQueue()
        self.interactive = sys.stdin is not None and sys.stdin.isatty()

    def next(self, plan: TrialPlan) -> None:
        super().next(plan)
        if self.interactive:
            self.out("  press Enter to start (during the trial: Enter ends it, 'a' Enter aborts it)")
            self.keys.wait()

    def rest(self, plan: TrialPlan) -> None:
        super().rest(plan)
        if self.interactive:
            self.out("  press Enter when the subject is ready")
            self.keys.wait()

    def reposition(self, plan: TrialPlan) -> None:
        super().reposition(plan)
        if self.interactive:
            self.out("  press Enter once it stands there")
            self.keys.wait()

    def latched(self, plan: TrialPlan, reason: str) -> None:
        super().latched(plan, reason)
        if self.interactive:
            self.out("  press Enter once it is released")
            self.keys.wait()

    def aborted(self, plan: TrialPlan, reason: str) -> bool:
        if not self.interactive:
            return super().aborted(plan, reason)
        self.out(f"  aborted ({reason}): Enter runs it again, 'q' Enter stops the session")
        return self.keys.wait() != "q"


def recorder_setup(folder: Path, rig: str, subject: str, protocol: Protocol, stamp: str,
                   setup_file: Path, spec: Path | None = None) -> tuple[Path, Path]:
    """(setup file, MCAP path) of the session's recorder: one service, client of the hub;
    ``setup_file`` (the session's setup, as launched) goes into the manifest, and with the
    study's models (``spec``) that inference file and its model files, hashed."""
    live = protocol.live
    mcap = folder / "sessions" / f"{subject}-{stamp}.mcap"
    params = {"path": str(mcap), "subject": subject, "label": f"{protocol.name} {subject}",
              "setup_file": str(Path(setup_file).resolve()), "notes": f"study {protocol.name}"}
    if spec is not None:
        spec = Path(spec).resolve()
        params["models"] = [str(spec)] + [str(m) for m in sorted(spec.parent.glob("*.npz"))]
    if live.world is not None:
        params["world"] = str(Path(live.world).resolve())
    setup = {"rig": rig, "hub": False, "session": {"mode": "client", "listen": [], "multicast": False},
             "services": {live.recorder: {"kind": "recorder", "params": params}}}
    path = folder / "sessions" / f"{subject}-{stamp}-recorder.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(setup, sort_keys=False))
    return path, mcap


class LiveExecutor:
    name = "live"

    def __init__(self, protocol: Protocol, file: str, folder: Path, subject: str, *, keys: KeyQueue | None = None,
                 prompter: LinePrompter | None = None, log=print, security=None):
        """``security(endpoints) -> (TlsConfig | None, AuthConfig | None)``: who the executor is
        on a secured hub (``lbg-net study run --pki/--identity/--user``; the ACL lets the
        experimenter set parameters and put markers); None: an open hub."""
        if protocol.live is None:
            raise ConfigError("the live executor needs a 'live' section (setup, guidance_service)", file=file,
                              key="live")
        if protocol.task != "drive":
            raise ConfigError(f"the live executor measures drive trials only so far (task {protocol.task})",
                              file=file, key="task")
        self.protocol, self.file, self.folder, self.subject = protocol, file, Path(folder), subject
        self.keys = keys or KeyQueue()
        self.prompter = prompter or TerminalPrompter(self.keys)
        self.log = log
        self.setup = self.recorder = self.bus = None
        self.mcap: Path | None = None
        self.rig = ""
        self.security = security
        self._seq = 0
        self._service_log = None

    # ----------------------------------------------------------------- session

    def prepare(self) -> None:
        if self.bus is not None:
            return
        live = self.protocol.live
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
        (self.folder / "sessions").mkdir(parents=True, exist_ok=True)
        self._service_log = (self.folder / "sessions" / f"{self.subject}-{stamp}.log").open("a")
        self.setup_file, spec = self._session_setup(stamp)
        self.setup = Launcher(self.setup_file, on_line=self._line)
        self.rig = self.setup.setup.rig
        if not self.setup.setup.hub:
            raise ConfigError("the live executor joins the setup's hub: the setup needs hub: true",
                              file=str(live.setup), key="hub")
        self.setup.start()
        rec_file, self.mcap = recorder_setup(self.folder, self.rig, self.subject, self.protocol, stamp,
                                             self.setup_file, spec)
        self.recorder = Launcher(rec_file, on_line=self._line, extra_env={HUB_ENV: self.setup.hub_endpoint})
        self.recorder.start()
        self.bus = Bus.open(self.session_config(self.setup.hub_endpoint), self.rig)
        self.marker = self.bus.publisher(STUDY_TRIAL)
        self.robot = self.bus.subscriber(ROBOT_STATE)
        self.cycles: dict[str, int] = {}   # loop cycles per service, from its health
        kinds = {name: entry.kind for name, entry in self.setup.setup.services.items()}
        self.halt = HaltWatch(self.bus, kinds, on_health=lambda h: self.cycles.__setitem__(h.service, h.cycles))
        self.params = ParamClient(self.bus, self.rig, timeout_s=5.0, source=f"lbg-net study run {self.subject}")
        self._wait_ready()
        self.setup_values = self._setup_values()
        self.episodes = {name: self._episode(name) for name in live.reset}
        self.log(f"setup {live.setup} running (session copy {self.setup_file}); recording the session to {self.mcap}")

    def _session_setup(self, stamp: str) -> tuple[Path, Path | None]:
        """(the session's copy of ``live.setup`` (lbg_net.ops.study_setup), the study's
        inference spec or None); with ``live.models: study`` the models are trained first
        (once per store, the simulated executor's training)."""
        live = self.protocol.live
        spec = None
        if live.models == "study":
            from lbg_net.study.protocol.simulated import SimulatedDrive

            spec = SimulatedDrive(self.protocol, self.file, self.folder, self.log).trained_models()
        sessions = self.folder / "sessions"
        path = session_setup(live.setup, sessions / f"{self.subject}-{stamp}-setup.yaml",
                             rrd=sessions / f"{self.subject}-{stamp}.rrd", spec=spec,
                             inference_service=live.inference_service, protocol_file=self.file)
        return path, spec

    def session_config(self, endpoint: str) -> SessionConfig:
        """The executor's session: a client of the setup's hub, with the experimenter's TLS
        leaf or user/password when ``security`` gives them."""
        tls, auth = self.security((endpoint,)) if self.security is not None else (None, None)
        return SessionConfig(mode="client", listen=(), connect=(endpoint,), multicast=False, tls=tls, auth=auth)

    def _line(self, name: str, line: str) -> None:
        if self._service_log is not None:
            self._service_log.write(f"[{name}] {line}\n")
            self._service_log.flush()

    def _not_looping(self) -> list[str]:
        """The setup's services that report no loop cycles run yet (a compiled servo loop
        reports none while it is still being compiled, and its device does not move)."""
        return [name for name in self.setup.setup.services if self.cycles.get(name, 0) == 0]

    def _wait_ready(self) -> None:
        """Every service runs its loop, the guidance service answers its params, the robot
        publishes, the recorder writes."""
        live = self.protocol.live
        deadline = time.monotonic() + READY_TIMEOUT_S
        while True:
            self._check_services()
            try:
                self.params.get(live.guidance_service, live.mode_param)
                if self.robot.latest() is not None and self.mcap.is_file() and not self._not_looping():
                    return
            except (ParamTimeout, ParamRefused):
                pass
            if time.monotonic() > deadline:
                waiting = self._not_looping()
                raise ConfigError(f"the setup did not come up in {READY_TIMEOUT_S:g} s (guidance service "
                                  f"{live.guidance_service!r}, robot state, recorder; services without loop "
                                  f"cycles: {', '.join(waiting) or 'none'})", file=str(live.setup))
            time.sleep(0.2)

    def _episode(self, service: str) -> int:
        try:
            return int(self.params.get(service, "episode"))
        except (ParamTimeout, ParamRefused) as exc:
            raise ConfigError(f"service {service!r} cannot put the robot back at the start (live param "
                              f"'episode'): {exc}", file=self.file, key="live.reset") from None

    def _check_services(self) -> None:
        for launcher in (self.setup, self.recorder):
            launcher.poll()
            if launcher.failed:
                raise TrialAborted(f"service {launcher.failed[0]} failed")

    def close(self) -> None:
        if self.bus is not None:
            self.bus.close()
            self.bus = None
        for launcher in (self.recorder, self.setup):  # the recorder first: it finalises the MCAP
            if launcher is not None:
                launcher.stop()
        self.recorder = self.setup = None
        if self._service_log is not None:
            self._service_log.close()
            self._service_log = None

    # ----------------------------------------------------------------- trials

    def _param_path(self, key: str) -> str:
        prefix = self.protocol.live.params_path
        return f"{prefix}.{key}" if prefix else key

    def _setup_values(self) -> dict[str, object]:
        """The setup's own value of every parameter some condition overrides: a condition
        that does not name it runs with that value, not the previous condition's."""
        keys = dict.fromkeys(k for c in self.protocol.conditions for k in c.params)
        return {k: self.params.get(self.protocol.live.guidance_service, self._param_path(k)) for k in keys}

    def switch(self, plan: TrialPlan) -> None:
        live = self.protocol.live
        condition = self.protocol.condition(plan.condition)
        try:
            for key, value in self.setup_values.items():
                self.params.set(live.guidance_service, self._param_path(key), condition.params.get(key, value))
            self.params.set(live.guidance_service, live.mode_param, plan.guidance)
        except (ParamRefused, ParamTimeout) as exc:
            raise TrialAborted(f"condition {plan.condition} not applied: {exc}") from None

    def _publish(self, plan: TrialPlan, phase: str, end_reason: str = "") -> None:
        self._seq += 1
        self.marker.put(StudyTrial(seq=self._seq, stamp_s=time.monotonic(), study=self.protocol.name,
                                   subject=plan.subject, condition=plan.condition, guidance=plan.guidance,
                                   task=plan.task, study_phase=plan.phase, index=plan.index,
                                   repetition=plan.repetition, phase=phase, end_reason=end_reason))

    def _wait_end(self, started: float) -> str:
        end = self.protocol.end
        latest = self.robot.latest()
        already = latest is not None and latest.msg.finished
        deadline = started + end.time_limit_s
        while True:
            self._check_services()
            halted = self.halt.since(started)
            if halted is not None:
                raise TrialAborted(halted)
            key = self.keys.poll()
            if key == "a":
                raise TrialAborted("abort key")
            if key is not None and end.key_press:
                return "key_press"
            latest = self.robot.latest()
            if end.goal_line and not already and latest is not None and latest.msg.finished:
                return "goal_line"
            if time.monotonic() >= deadline:
                return "time_limit"
            time.sleep(POLL_S)

    def _put_back(self, plan: TrialPlan) -> None:
        """The robot at the world's start before the trial: a simulated one by a new episode
        (then its first state from there is awaited, so the goal line is judged afresh), a
        real one by the experimenter."""
        if not self.episodes:
            self.prompter.reposition(plan)
            return
        try:
            for name in self.episodes:
                self.episodes[name] += 1
                self.params.set(name, "episode", self.episodes[name])  # answered once applied
        except (ParamRefused, ParamTimeout) as exc:
            raise TrialAborted(f"the robot was not put back at the start: {exc}") from None
        latest = self.robot.latest()
        applied = latest.msg.seq if latest is not None else -1
        deadline = time.monotonic() + RESET_TIMEOUT_S
        while True:
            latest = self.robot.latest()
            # + 1: a state from before the reset may still have been on its way when the set was answered
            if latest is not None and latest.msg.seq > applied + 1 and not latest.msg.finished:
                return
            if time.monotonic() > deadline:
                raise TrialAborted(f"no robot state from the start within {RESET_TIMEOUT_S:g} s of the reset")
            time.sleep(POLL_S)

    def _check_released(self, plan: TrialPlan) -> None:
        """No trial starts while an output service is latched or faulted: the experimenter is
        asked to release the e-stop (``lbg-net estop release``); a terminal waits for Enter and
        looks again, a script waits up to RELEASE_WAIT_S."""
        latched = self.halt.latched()
        if latched is None:
            return
        self.prompter.latched(plan, latched)
        deadline = time.monotonic() + RELEASE_WAIT_S
        while latched is not None and time.monotonic() < deadline:
            time.sleep(0.1)
            latched = self.halt.latched()
        if latched is not None:
            raise TrialAborted(f"not started: {latched} (release the e-stop first)")

    def run(self, plan: TrialPlan) -> TrialOutcome:
        self._check_released(plan)
        self._put_back(plan)
        started = time.monotonic()
        self._publish(plan, "start")
        try:
            reason = self._wait_end(started)
        except TrialAborted as exc:
            self._publish(plan, "aborted", exc.reason)
            raise
        except BaseException:
            self._publish(plan, "aborted", "interrupted")
            raise
        self._publish(plan, "end", reason)
        cut = self._cut(plan)
        metrics = {k: v for k, v in drive_metrics(cut).items() if k in COLUMNS["drive"]}
        return TrialOutcome(metrics, reason)

    def _cut(self, plan: TrialPlan):
        deadline = time.monotonic() + CUT_TIMEOUT_S
        while time.monotonic() < deadline:
            cut = cut_trial(self.mcap, self.rig, plan.subject, plan.index, end_seq=self._seq)
            if cut is not None:
                return cut
            time.sleep(0.25)
        raise TrialAborted(f"the end marker did not reach {self.mcap} within {CUT_TIMEOUT_S:g} s")
