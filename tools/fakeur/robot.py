"""``FakeRobot``: the fake UR controller's state behind its network ports.

One object holds what a UR controller knows and what its dashboard, script and RTDE
ports read and change: the robot mode (power, brakes), the safety mode, the loaded
program, the running URScript interpreter, the speed slider and the RTDE input
registers. All ports share one asyncio event loop with the interpreter; every change
takes effect at once (the interpreter sees a stop or a pause at its next frame).
The modes' codes and the controller generations are in ``tools.fakeur.controller``.

Decisions where UR's behaviour is not documented, or differs between versions (marked
*unverified* where no source settled it):

- The robot starts in ``POWER_OFF`` like a real one (``powered=True``: ``RUNNING``).
  ``power on`` goes straight to ``IDLE`` and ``brake release`` to ``RUNNING`` (a real
  arm passes through ``BOOTING``/``POWER_ON`` for seconds); ``brake release`` while off
  powers on too.
- Programs run only in ``RUNNING`` mode; a script sent otherwise is refused with a
  primary-port text message (*unverified*: what the controller says then).
- ``load NAME`` looks in ``programs_dir``: ``NAME.script`` directly, or for ``NAME.urp``
  the ``.script`` Polyscope saves beside every ``.urp`` (the fake cannot read ``.urp``).
  A name that resolves outside ``programs_dir`` (``..``, an absolute path elsewhere, a
  symlink that leads out) is refused, as UR's dashboard only loads from its programs
  folder; the loaded path is the resolved one.
- A script received on a script port runs at once and replaces the running program; its
  name (``programState``) is the name of its ``def``.
- ``pause`` holds the arm where it is at the next frame (no deceleration ramp) and holds
  the program's threads; ``play`` resumes the interrupted motion on its path.
- ``unlock protective stop`` is refused within ``UNLOCK_DELAY`` of simulated time after
  the stop, with UR's text.
- While no program runs, an idle ticker steps the arm on the wall clock so that time,
  the speed slider's ramp and a protective-stop recovery still advance.
- The speed slider (RTDE ``speed_slider_mask``/``speed_slider_fraction``) sets
  ``SimArm.speed_fraction``; a fraction of 0 is clamped to ``MIN_SPEED_FRACTION`` (the
  simulated arm needs a positive fraction).
"""

from __future__ import annotations

import asyncio
import collections
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from tools.fakeur.arm import Arm
from tools.fakeur.builtins.rtde import REGISTERS
from tools.fakeur.controller import RobotMode, RuntimeState, SafetyMode, controller_of
from tools.fakeur.errors import FakeURError
from tools.fakeur.interpreter import Interpreter, Popup, RunResult
from tools.fakeur.registers import RtdeRegisters
from urscript.errors import URScriptError
from urscript.include import expand, has_includes

logger = logging.getLogger(__name__)

#: Simulated time a protective stop must last before it can be unlocked [s]: UR's
#: dashboard refuses earlier unlocks ("Cannot unlock protective stop until 5s after
#: occurrence").
UNLOCK_DELAY = 5.0

#: Robot events kept for queries (listeners see every one).
EVENT_LOG_LENGTH = 1000

#: Smallest speed-slider fraction the simulated arm runs at [-]: it needs f > 0.
MIN_SPEED_FRACTION = 0.01

#: Wall-clock period of the idle ticker when no program runs [s]: the CB3 frame; e-Series
#: frames are grouped into it so an idle fake costs little CPU.
IDLE_TICK = 0.008


class ProgramOutsideError(FakeURError):
    """``load`` was given a path that resolves outside the programs folder (names both)."""


class _PausableArm(Arm):
    """The arm as the interpreter sees it: the simulated arm, plus the dashboard's pause.

    While paused, ``protective_stop_active()`` is true (the interpreter then holds every
    thread but keeps stepping) and ``step`` does not move the arm.
    """

    def __init__(self, inner: Arm, robot: FakeRobot) -> None:
        self.inner = inner
        self.robot = robot
        self.paused = False

    def actual_q(self) -> list[float]:
        """Measured joint positions [rad]."""
        return self.inner.actual_q()

    def target_q(self) -> list[float]:
        """Commanded joint positions [rad]."""
        return self.inner.target_q()

    def actual_qd(self) -> list[float]:
        """Measured joint velocities [rad/s]."""
        return self.inner.actual_qd()

    def actual_tcp_pose(self) -> list[float]:
        """Measured TCP pose [m, rad]."""
        return self.inner.actual_tcp_pose()

    def target_tcp_pose(self) -> list[float]:
        """Commanded TCP pose [m, rad]."""
        return self.inner.target_tcp_pose()

    def actual_tcp_speed(self) -> list[float]:
        """TCP twist [m/s, rad/s]."""
        return self.inner.actual_tcp_speed()

    def set_tcp(self, tcp_pose: Sequence[float]) -> None:
        """Set the flange -> TCP offset [m, rad]."""
        self.inner.set_tcp(tcp_pose)

    def forward_kin(self, q=None, tcp=None) -> list[float]:
        """TCP pose at ``q`` [m, rad]."""
        return self.inner.forward_kin(q, tcp)

    def inverse_kin(self, pose, qnear=None, max_position_error=1e-10,
                    max_orientation_error=1e-10, tcp=None) -> list[float]:  # fmt: skip
        """Joint positions reaching ``pose`` [rad]."""
        return self.inner.inverse_kin(pose, qnear, max_position_error, max_orientation_error, tcp)

    def movej(self, q, a, v, t, r) -> None:
        """Start a joint move [rad, rad/s^2, rad/s]."""
        self.inner.movej(q, a, v, t, r)

    def movel(self, pose, a, v, t, r) -> None:
        """Start a linear move [m, m/s^2, m/s]."""
        self.inner.movel(pose, a, v, t, r)

    def movec(self, pose_via, pose_to, a, v, r, mode) -> None:
        """Start a circular move [m, m/s^2, m/s]."""
        self.inner.movec(pose_via, pose_to, a, v, r, mode)

    def servoj(self, q, t, lookahead_time, gain) -> None:
        """Track a joint target [rad] for ``t`` [s]."""
        self.inner.servoj(q, t, lookahead_time, gain)

    def speedj(self, qd, a, t) -> None:
        """Joint speed [rad/s]."""
        self.inner.speedj(qd, a, t)

    def speedl(self, xd, a, t) -> None:
        """Tool twist [m/s, rad/s]."""
        self.inner.speedl(xd, a, t)

    def stopj(self, a) -> None:
        """Brake in joint space [rad/s^2]."""
        self.inner.stopj(a)

    def stopl(self, a) -> None:
        """Brake along the tool path [m/s^2]."""
        self.inner.stopl(a)

    def halt_motion(self) -> None:
        """Stop at once."""
        self.inner.halt_motion()

    def motion_done(self) -> bool:
        """True when the arm is at rest."""
        return self.inner.motion_done()

    def step(self, dt: float) -> None:
        """Advance one frame [s], unless paused (the arm holds where it is)."""
        if not self.paused:
            self.inner.step(dt)
        self.robot.after_step(dt)

    def protective_stop_active(self) -> bool:
        """True while a protective stop or the dashboard's pause holds the program."""
        return self.paused or self.inner.protective_stop_active()


@dataclass(frozen=True, slots=True)
class RobotEvent:
    """Something the primary port reports: a text, a runtime error, a popup, a version.

    ``kind`` is ``text``, ``runtime_error``, ``popup`` or ``safety``; ``line``/``col``
    (1-based) locate a runtime error in the program.
    """

    kind: str
    text: str
    line: int = 0
    col: int = 0


def _program_name(source: str, fallback: str) -> str:
    for raw in source.splitlines():
        if raw.startswith(("def ", "sec ")) and "(" in raw:
            return raw[4 : raw.index("(")].strip() or fallback
    return fallback


class FakeRobot:
    """A fake UR controller around a simulated arm (see the module docstring).

    arm: the simulated arm (``tools.sim.SimArm`` or any ``Arm``; ``speed_fraction``,
    ``release_protective_stop``, ``time`` and ``ur`` are used when it has them);
    model: the family name the dashboard reports ("UR5", "UR5e", ...); realtime: run
    programs on the wall clock (a real robot) or as fast as they go (lockstep);
    programs_dir: where ``load`` looks; powered: start in ``RUNNING`` instead of
    ``POWER_OFF``; overrides: first-level constants applied to every program, like
    Polyscope installation variables (name -> value: bool, number, string or list, see
    ``Interpreter``).
    """

    def __init__(
        self,
        arm: Arm,
        model: str = "UR5",
        *,
        realtime: bool = True,
        programs_dir: str | os.PathLike | None = None,
        powered: bool = False,
        overrides: dict[str, object] | None = None,
    ) -> None:
        self.model = model
        self.controller = controller_of(model)
        self.step = self.controller.step
        self.arm = arm
        self._arm = _PausableArm(arm, self)
        self.realtime = realtime
        self.programs_dir = os.fspath(programs_dir) if programs_dir is not None else os.getcwd()
        self.overrides = dict(overrides or {})
        self._mode = RobotMode.RUNNING if powered else RobotMode.POWER_OFF
        self.loaded_program: str | None = None  # path of the loaded .script
        self.loaded_name: str | None = None  # the name `load` was given
        self.program_name: str | None = None  # the running (or last) program's name
        self.interpreter: Interpreter | None = None
        self._task: asyncio.Task | None = None
        self._pending: asyncio.Task | None = None
        self._ticker: asyncio.Task | None = None
        self.listeners: list[Callable[[RobotEvent], None]] = []
        self.events: collections.deque[RobotEvent] = collections.deque(maxlen=EVENT_LOG_LENGTH)
        self.popup: Popup | None = None
        #: RTDE registers, shared by RTDE clients and every program this robot runs.
        self.registers = RtdeRegisters()
        self.speed_slider = 1.0
        self._pstop_since: float | None = None
        self._was_pstop = False
        self._start_wall = time.monotonic()
        self.started_programs = 0

    # -- life cycle ------------------------------------------------------------------
    async def start(self) -> None:
        """Start the idle ticker (call from the event loop that runs the ports)."""
        if self._ticker is None:
            self._ticker = asyncio.get_running_loop().create_task(self._idle())

    async def close(self) -> None:
        """Stop the program and the ticker."""
        await self.stop_program()
        if self._ticker is not None:
            self._ticker.cancel()
            try:
                await self._ticker
            except asyncio.CancelledError:
                pass
            self._ticker = None

    async def _idle(self) -> None:
        frames = max(1, round(IDLE_TICK / self.step))
        while True:
            await asyncio.sleep(IDLE_TICK)
            if not self.program_running:
                for _ in range(frames):
                    self._arm.step(self.step)

    # -- time and events ---------------------------------------------------------------
    @property
    def timestamp(self) -> float:
        """Time since the controller started [s] (RTDE ``timestamp``): the wall clock."""
        return time.monotonic() - self._start_wall

    @property
    def sim_time(self) -> float:
        """The arm's simulated time [s] (0 if the arm keeps none)."""
        return float(getattr(self.arm, "time", 0.0))

    def after_step(self, dt: float) -> None:
        """Called after every arm step: notice protective stops as they start."""
        active = self.arm.protective_stop_active()
        if active and not self._was_pstop:
            self._pstop_since = self.sim_time
            fault = getattr(self.arm, "fault", None)
            self.emit(RobotEvent("safety", f"Protective stop{': ' + fault if fault else ''}"))
        if not active:
            self._pstop_since = None
        self._was_pstop = active

    def emit(self, event: RobotEvent) -> None:
        """Record ``event`` and hand it to every listener (the primary ports)."""
        self.events.append(event)
        for listener in list(self.listeners):
            listener(event)

    # -- state -------------------------------------------------------------------------
    @property
    def robot_mode(self) -> RobotMode:
        """The robot mode."""
        return self._mode

    @property
    def safety_mode(self) -> SafetyMode:
        """``PROTECTIVE_STOP`` while the arm holds one (a contact or a fault), else NORMAL."""
        if self.arm.protective_stop_active():
            return SafetyMode.PROTECTIVE_STOP
        return SafetyMode.NORMAL

    @property
    def protective_stop_age(self) -> float | None:
        """Simulated time since the current protective stop began [s] (None: no stop)."""
        if self._pstop_since is None:
            return None
        return self.sim_time - self._pstop_since

    @property
    def program_running(self) -> bool:
        """True while a program runs (paused or not)."""
        return (self._task is not None and not self._task.done()) or (
            self._pending is not None and not self._pending.done()
        )

    @property
    def paused(self) -> bool:
        """True while the dashboard's pause, a protective stop or a blocking popup holds
        the running program."""
        interpreter = self.interpreter
        return self.program_running and (
            self._arm.paused or (interpreter is not None and interpreter.paused)
        )

    @property
    def runtime_state(self) -> RuntimeState:
        """STOPPED, PLAYING or PAUSED."""
        if not self.program_running:
            return RuntimeState.STOPPED
        return RuntimeState.PAUSED if self.paused else RuntimeState.PLAYING

    @property
    def speed_scaling(self) -> float:
        """The trajectory scaling in effect [-]: the slider's effective value while the
        program moves, 0 while it is paused or stopped by safety."""
        if self.arm.protective_stop_active() or self._arm.paused:
            return 0.0
        return float(getattr(self.arm, "effective_speed_fraction", self.speed_slider))

    @property
    def display_name(self) -> str:
        """The program name the dashboard shows (``<unnamed>`` if none)."""
        if self.program_running and self.program_name:
            return self.program_name
        return self.loaded_name or self.program_name or "<unnamed>"

    # -- power -------------------------------------------------------------------------
    def power_on(self) -> None:
        """Power the arm on (brakes stay engaged): IDLE."""
        if self._mode in (RobotMode.POWER_OFF, RobotMode.POWER_ON, RobotMode.BOOTING):
            self._mode = RobotMode.IDLE

    def brake_release(self) -> None:
        """Release the brakes (powering on first if needed): RUNNING."""
        self._mode = RobotMode.RUNNING

    def power_off(self) -> None:
        """Power off; a running program stops."""
        self._mode = RobotMode.POWER_OFF
        self._request_stop()

    # -- safety ------------------------------------------------------------------------
    def unlock_protective_stop(self) -> str | None:
        """Release a protective stop; the refusal text, or None when it was released."""
        if not self.arm.protective_stop_active():
            return None
        age = self.protective_stop_age
        if age is not None and age < UNLOCK_DELAY:
            return (
                "Cannot unlock protective stop until 5s after occurrence. "
                "Always inspect cause of protective stop before unlocking"
            )
        release = getattr(self.arm, "release_protective_stop", None)
        if release is None:
            raise FakeURError("this arm cannot release a protective stop")
        release()
        return None

    def close_popup(self) -> None:
        """Dismiss the program's popup (a blocking one lets the program go on)."""
        self.popup = None
        if self.interpreter is not None:
            self.interpreter.dismiss_popup()

    def set_speed_slider(self, fraction: float) -> None:
        """The speed slider [-] in [0, 1] (RTDE ``speed_slider_fraction``)."""
        fraction = min(1.0, max(0.0, float(fraction)))
        self.speed_slider = fraction
        if hasattr(self.arm, "speed_fraction"):
            self.arm.speed_fraction = max(MIN_SPEED_FRACTION, fraction)

    # -- programs ----------------------------------------------------------------------
    def resolve_program(self, name: str) -> str | None:
        """The ``.script`` that ``load name`` runs, or None if there is none.

        The path is resolved (``..`` and symlinks) before it is checked: anything that
        lands outside ``programs_dir`` raises ``ProgramOutsideError``, whether it exists
        or not, so ``load`` reads nothing else and tells nothing about other files.
        """
        path = name if os.path.isabs(name) else os.path.join(self.programs_dir, name)
        stem, ext = os.path.splitext(path)
        candidates = [path] if ext == ".script" else [stem + ".script"] if ext == ".urp" else []
        if not ext:
            candidates = [path + ".script"]
        root = os.path.realpath(self.programs_dir)
        for candidate in candidates:
            real = os.path.realpath(candidate)
            if os.path.commonpath([root, real]) != root:
                raise ProgramOutsideError(
                    f"program {name!r} resolves to {real}, outside the programs folder {root}"
                )
            if os.path.isfile(real):
                return real
        return None

    def load(self, name: str) -> str | None:
        """Load program ``name``; return its path, or None if not found. Stops a running one.

        ProgramOutsideError if ``name`` resolves outside ``programs_dir``.
        """
        path = self.resolve_program(name)
        if path is None:
            return None
        self._request_stop()
        self.loaded_program = path
        self.loaded_name = name
        return path

    def play(self) -> bool:
        """Start the loaded program, or resume a paused one; False if it cannot start."""
        if self._mode != RobotMode.RUNNING:
            return False
        if self.program_running:
            if self._arm.paused:
                self._arm.paused = False
            return True
        if self.loaded_program is None:
            return False
        try:
            with open(self.loaded_program, encoding="utf-8") as handle:
                source = handle.read()
        except OSError as error:
            self.emit(RobotEvent("text", f"Cannot read {self.loaded_program}: {error.strerror}"))
            return False
        return self.run_script(source, self.loaded_program, name=self.loaded_name)

    def pause(self) -> bool:
        """Pause the running program; False if none runs or it is paused already."""
        if not self.program_running or self._arm.paused:
            return False
        self._arm.paused = True
        return True

    async def stop_program(self) -> bool:
        """Stop the running program and wait until it has ended; False if none ran."""
        was_running = self._request_stop()
        for task in (self._pending, self._task):
            if task is not None and not task.done():
                await asyncio.wait({task})
        return was_running

    async def join(self) -> RunResult | None:
        """Wait until the running program ends; how it ended (None if none ran)."""
        if self._pending is not None and not self._pending.done():
            await asyncio.wait({self._pending})
        if self._task is None:
            return None
        if not self._task.done():
            await asyncio.wait({self._task})
        return None if self._task.cancelled() else self._task.result()

    def stop(self) -> bool:
        """Ask the running program to stop (at the next frame); False if none runs."""
        return self._request_stop()

    def _request_stop(self) -> bool:
        running = self.program_running
        if self._pending is not None and not self._pending.done():
            self._pending.cancel()
        if self.interpreter is not None:
            self.interpreter.stop()
        self._arm.paused = False
        return running

    def run_script(self, source: str, origin: str = "<script>", name: str | None = None) -> bool:
        """Run ``source`` at once, replacing the running program; False if refused.

        ``name`` is what the dashboard calls it (default: the name of its ``def``).

        A program that does not compile is reported as a runtime error event (and not
        started); the running one is stopped all the same, as UR does.
        """
        if self._mode != RobotMode.RUNNING:
            self.emit(RobotEvent("text", f"Program not started: robot mode {self._mode.name}"))
            return False
        if has_includes(source):
            source = expand(source, origin).text
        previous = self._task
        self._request_stop()
        try:
            interpreter = Interpreter.from_source(
                source,
                origin,
                self._arm,
                step=self.step,
                realtime=self.realtime,
                on_textmsg=self._on_textmsg,
                on_popup=self._on_popup,
                overrides=self.overrides,
            )
        except (URScriptError, FakeURError) as error:
            line = getattr(error, "line", 0)
            col = getattr(error, "col", 0)
            message = getattr(error, "message", str(error))
            self.emit(RobotEvent("runtime_error", message, line, col))
            return False
        interpreter.states[REGISTERS] = self.registers
        self.program_name = name or _program_name(source, os.path.basename(origin))
        self.started_programs += 1
        self._pending = asyncio.get_running_loop().create_task(self._replace(previous, interpreter))
        return True

    async def _replace(self, previous: asyncio.Task | None, interpreter: Interpreter) -> None:
        if previous is not None and not previous.done():
            await asyncio.wait({previous})
        self.interpreter = interpreter
        self._arm.paused = False
        self._task = interpreter.start()
        self._task.add_done_callback(lambda task: self._ended(interpreter, task))

    def _ended(self, interpreter: Interpreter, task: asyncio.Task) -> None:
        if task.cancelled():
            return
        error = task.exception()
        if error is not None:
            logger.error("program %s crashed the interpreter: %r", self.program_name, error)
            self.emit(RobotEvent("runtime_error", f"interpreter failure: {error!r}"))
            return
        result = task.result()
        logger.info("program %s: %s after %.3f s", self.program_name, result.status,
                    result.sim_time)  # fmt: skip
        if result.status == "error" and result.error is not None:
            err = result.error
            self.emit(RobotEvent("runtime_error", err.message, err.line, err.col))

    def _on_textmsg(self, line: str) -> None:
        self.emit(RobotEvent("text", line))

    def _on_popup(self, popup: Popup) -> None:
        self.popup = popup
        self.emit(RobotEvent("popup", f"{popup.title}: {popup.message}"))
