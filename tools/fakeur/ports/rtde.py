"""RTDE (port 30004): UR's Real-Time Data Exchange, protocol versions 1 and 2.

Every message is ``uint16 size`` (header included), ``uint8 type``, payload, big-endian.
``RtdeConnection`` is the protocol without I/O: ``receive_data(bytes)`` returns the
reply bytes (every request is answered at once, so replies always precede the data
packages that follow them), ``due_packages(now)`` the data packages whose time has come.
``RtdeServer`` is the asyncio adapter: one ticker per connection writes the packages.
The variables a recipe may name are in ``tools.fakeur.ports.rtde_variables``.

Requests: ``V`` protocol version (1 or 2 accepted), ``v`` controller version, ``O``
output setup (v2: ``double frequency`` then names; v1: names only, at the controller's
rate), ``I`` input setup, ``S`` start, ``P`` pause, ``U`` input data, ``M`` text.
Decisions (*unverified* where no source settled them):

- Names are comma separated, surrounding spaces and a trailing comma tolerated.
- An unknown name answers ``NOT_FOUND`` in its place, an input another connection owns
  ``IN_USE``; such a recipe gets id 0 and is not kept.
- Output recipe ids count from 1 per connection, as do input recipe ids; several output
  recipes may run at once, each at its own frequency.
- v1: the output-setup reply and the data packages carry no recipe id (ids came with
  v2); the input-setup reply has one in both versions.
- A frequency above the controller's (125 Hz CB3, 500 Hz e-Series) is clamped to it; a
  frequency that is not positive is refused (id 0, a text message says why).
- A data package for an unknown input recipe is dropped with a warning text message.
- RTDE's failure answer to a setup request is recipe id 0 (the guide: NOT_FOUND or
  IN_USE make "the recipe invalid"); the fake also gives it, with an error text message
  before it saying why, to a recipe it cannot serve: the ``MAX_RECIPES + 1``-th output
  or input recipe of one connection (ids are one byte and 0 is the failure), and a
  recipe whose package would exceed the 16-bit message size (``MAX_MESSAGE``). Such a
  recipe is not kept. v1 output replies carry no id: there the text message is the
  only sign (*unverified*: UR's own limit on recipes per connection may be lower).
- Work per read is bounded (``MESSAGES_PER_TURN``, ``BYTES_PER_TURN``): the rest of a
  burst is answered in later loop turns, in order, reading paused meanwhile; a client
  that does not read its replies or data packages is dropped (``ports.flow``). A tick
  builds at most ``PACKAGE_BYTES_PER_TICK`` of data packages; a due recipe past it
  skips that package (the guide: a controller short of resources skips packages and
  sends the most recent data), in turn, so none starves.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import struct
from dataclasses import dataclass

from tools.fakeur.errors import FakeURError
from tools.fakeur.ports.flow import PortProtocol, close_all
from tools.fakeur.ports.rtde_variables import INPUTS, OUTPUTS
from tools.fakeur.robot import FakeRobot
from tools.rtde_types import TYPE_FORMATS

logger = logging.getLogger(__name__)

#: Message types.
REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
CONTROL_PACKAGE_SETUP_OUTPUTS = ord("O")
CONTROL_PACKAGE_SETUP_INPUTS = ord("I")
CONTROL_PACKAGE_START = ord("S")
CONTROL_PACKAGE_PAUSE = ord("P")

HEADER = struct.Struct(">HB")

#: Protocol versions the fake speaks.
SUPPORTED_VERSIONS = (1, 2)

#: Largest message [bytes]: the size field is 16 bits.
MAX_MESSAGE = 0xFFFF

#: Output recipes, and input recipes, one connection may set up [-]: recipe ids are one
#: byte and 0 is RTDE's failure answer, so 255 is the most a connection can address.
MAX_RECIPES = 255

#: Requests handled per loop turn for one connection [-], and their payload bytes
#: [bytes] (an output setup of 65 kB of names costs milliseconds): a client's burst
#: waits for itself, not for the other connections.
MESSAGES_PER_TURN = 64
BYTES_PER_TURN = 16 * 1024

#: Data package bytes built per tick for one connection [bytes] (at least one package):
#: 255 recipes of 65 kB each would be 16 MB per tick, a stall of the whole fake.
PACKAGE_BYTES_PER_TICK = 256 * 1024

#: Most bytes of a client's text message that reach the log [bytes].
LOGGED_TEXT = 200

#: Text message levels (v2).
LEVEL_EXCEPTION, LEVEL_ERROR, LEVEL_WARNING, LEVEL_INFO = 0, 1, 2, 3


class RtdeProtocolError(FakeURError):
    """The peer sent something RTDE cannot parse (the connection is closed)."""


def pack(kind: int, payload: bytes = b"") -> bytes:
    """One RTDE message: header and payload."""
    size = HEADER.size + len(payload)
    if size > MAX_MESSAGE:
        raise ValueError(f"RTDE message of {size} bytes exceeds {MAX_MESSAGE}")
    return HEADER.pack(size, kind) + payload


def split_names(payload: bytes) -> list[str]:
    """Comma-separated variable names (spaces and a trailing comma tolerated)."""
    text = payload.decode("utf-8", "replace")
    return [name.strip() for name in text.split(",") if name.strip()]


@dataclass(slots=True)
class Recipe:
    """One set-up recipe: its id, names, types, struct and (outputs) period [s]."""

    recipe_id: int
    names: list[str]
    types: list[str]
    layout: struct.Struct
    period: float = 0.0  # [s] between two data packages (outputs)
    next_due: float = 0.0  # [s] loop time of the next package (outputs)


def _layout(types: list[str]) -> struct.Struct:
    return struct.Struct(">" + "".join(TYPE_FORMATS[t] for t in types))


def _layout_size(types: list[str]) -> int:
    """Bytes of the values of ``types`` (NOT_FOUND and IN_USE count 0) [bytes]."""
    return sum(struct.calcsize(">" + TYPE_FORMATS[t]) for t in types if t in TYPE_FORMATS)


def _flatten(types: list[str], values: list) -> list:
    flat: list = []
    for kind, value in zip(types, values, strict=True):
        if kind.startswith("VECTOR"):
            flat.extend(value)
        else:
            flat.append(value)
    return flat


def _unflatten(types: list[str], flat: tuple) -> list:
    values: list = []
    index = 0
    for kind in types:
        count = int(TYPE_FORMATS[kind][0]) if TYPE_FORMATS[kind][0].isdigit() else 1
        values.append(list(flat[index : index + count]) if count > 1 else flat[index])
        index += count
    return values


class InputOwners:
    """Which connection owns each input variable (UR answers ``IN_USE`` to others)."""

    def __init__(self) -> None:
        self.owner: dict[str, object] = {}

    def claim(self, names: list[str], connection: object) -> list[bool]:
        """Whether each name is free for ``connection`` (claims nothing)."""
        return [self.owner.get(n, connection) is connection for n in names]

    def take(self, names: list[str], connection: object) -> None:
        """Record ``connection`` as the owner of ``names``."""
        for name in names:
            self.owner[name] = connection

    def release(self, connection: object) -> None:
        """Free every input ``connection`` owns."""
        for name in [n for n, c in self.owner.items() if c is connection]:
            del self.owner[name]


class RtdeConnection:
    """One RTDE session without I/O (see the module docstring).

    ``now`` arguments are seconds on any monotonic clock (the event loop's).
    """

    def __init__(self, robot: FakeRobot, owners: InputOwners, peer: str = "?") -> None:
        self.robot = robot
        self.owners = owners
        self.peer = peer
        self.version = 1
        self.started = False
        self.outputs: dict[int, Recipe] = {}
        self.inputs: dict[int, Recipe] = {}
        self._next_output_id = 1
        self._next_input_id = 1
        self._rotation = 0  # where the next tick starts among the output recipes
        self._buffer = bytearray()
        self.max_frequency = 1.0 / robot.step  # [Hz]

    # -- input ------------------------------------------------------------------------
    def receive_data(self, data: bytes, now: float) -> bytes:
        """Feed received bytes; return every reply they call for (no budget)."""
        self.feed(data)
        return self.process(now)

    def feed(self, data: bytes) -> None:
        """Buffer received bytes (``process`` handles them)."""
        self._buffer += data

    @property
    def ready(self) -> bool:
        """True if a complete message (or a bad size) waits in the buffer."""
        if len(self._buffer) < HEADER.size:
            return False
        size, _ = HEADER.unpack_from(self._buffer)
        return size < HEADER.size or len(self._buffer) >= size

    def process(
        self, now: float, max_messages: int | None = None, max_bytes: int | None = None
    ) -> bytes:
        """Handle buffered messages, within the budgets (at least one message if ready).

        Returns the replies; RtdeProtocolError if the peer broke the framing.
        """
        out = bytearray()
        messages = taken = 0
        while len(self._buffer) >= HEADER.size:
            if max_messages is not None and messages >= max_messages:
                break
            if max_bytes is not None and messages and taken >= max_bytes:
                break
            size, kind = HEADER.unpack_from(self._buffer)
            if size < HEADER.size:
                raise RtdeProtocolError(f"message size {size} is smaller than the header")
            if len(self._buffer) < size:
                break
            payload = bytes(self._buffer[HEADER.size : size])
            del self._buffer[:size]
            messages += 1
            taken += size
            out += self._handle(kind, payload, now)
        return bytes(out)

    def _handle(self, kind: int, payload: bytes, now: float) -> bytes:
        if kind == REQUEST_PROTOCOL_VERSION:
            if len(payload) != 2:
                raise RtdeProtocolError(f"protocol version request of {len(payload)} bytes")
            (version,) = struct.unpack(">H", payload)
            accepted = version in SUPPORTED_VERSIONS
            if accepted:
                self.version = version
            return pack(kind, struct.pack(">B", accepted))
        if kind == GET_URCONTROL_VERSION:
            return pack(kind, struct.pack(">IIII", *self.robot.controller.version))
        if kind == CONTROL_PACKAGE_SETUP_OUTPUTS:
            return self._setup_outputs(payload, now)
        if kind == CONTROL_PACKAGE_SETUP_INPUTS:
            return self._setup_inputs(payload)
        if kind == CONTROL_PACKAGE_START:
            self.started = True
            for recipe in self.outputs.values():
                recipe.next_due = now
            return pack(kind, b"\x01")
        if kind == CONTROL_PACKAGE_PAUSE:
            self.started = False
            return pack(kind, b"\x01")
        if kind == DATA_PACKAGE:
            return self._input_data(payload)
        if kind == TEXT_MESSAGE:
            logger.info("rtde %s says: %r%s", self.peer, payload[:LOGGED_TEXT],
                        " (cut)" if len(payload) > LOGGED_TEXT else "")  # fmt: skip
            return b""
        return self.text(f"unknown RTDE command {kind}", LEVEL_ERROR)

    def _setup_outputs(self, payload: bytes, now: float) -> bytes:
        if self.version >= 2:
            if len(payload) < 8:
                raise RtdeProtocolError("output setup without a frequency")
            (frequency,) = struct.unpack_from(">d", payload)
            names = split_names(payload[8:])
        else:
            frequency = self.max_frequency
            names = split_names(payload)
        types = [OUTPUTS[n][0] if n in OUTPUTS else "NOT_FOUND" for n in names]
        good = bool(names) and "NOT_FOUND" not in types
        refusal = ""
        if not (frequency > 0.0 and math.isfinite(frequency)):
            good = False
            refusal = f"output frequency must be positive, not {frequency}"
        # The data package: header, the recipe id (v2), the values.
        package = HEADER.size + (1 if self.version >= 2 else 0) + _layout_size(types)
        if good:
            refusal = self._refusal("output", self._next_output_id, package, types)
            good = not refusal
        recipe_id = 0
        if good:
            recipe_id = self._next_output_id
            self._next_output_id += 1
            frequency = min(frequency, self.max_frequency)
            self.outputs[recipe_id] = Recipe(
                recipe_id, names, types, _layout(types), 1.0 / frequency, now
            )
        return self._setup_reply(CONTROL_PACKAGE_SETUP_OUTPUTS, recipe_id, types, refusal)

    def _setup_inputs(self, payload: bytes) -> bytes:
        names = split_names(payload)
        free = self.owners.claim(names, self)
        types = [
            ("IN_USE" if not ok else INPUTS[n][0]) if n in INPUTS else "NOT_FOUND"
            for n, ok in zip(names, free, strict=True)
        ]
        good = bool(names) and not any(t in ("NOT_FOUND", "IN_USE") for t in types)
        refusal = ""
        if good:
            # The client's data package: header, recipe id, values.
            package = HEADER.size + 1 + _layout_size(types)
            refusal = self._refusal("input", self._next_input_id, package, types)
            good = not refusal
        recipe_id = 0
        if good:
            recipe_id = self._next_input_id
            self._next_input_id += 1
            self.inputs[recipe_id] = Recipe(recipe_id, names, types, _layout(types))
            self.owners.take(names, self)
        return self._setup_reply(CONTROL_PACKAGE_SETUP_INPUTS, recipe_id, types, refusal)

    def _refusal(self, side: str, recipe_id: int, package: int, types: list[str]) -> str:
        """Why a recipe of known variables cannot be set up ("" if it can)."""
        if recipe_id > MAX_RECIPES:
            return f"{side} recipe refused: a connection has at most {MAX_RECIPES} {side} recipes"
        if package > MAX_MESSAGE:
            return (
                f"{side} recipe refused: its data package would be {package} bytes, "
                f"more than the {MAX_MESSAGE} an RTDE message holds"
            )
        if not self._fits(types):
            return f"{side} recipe refused: the list of its {len(types)} types would not fit"
        return ""

    @staticmethod
    def _fits(types: list[str]) -> bool:
        """Whether a setup reply can list ``types`` (header, recipe id, the list)."""
        return HEADER.size + 1 + len(",".join(types)) <= MAX_MESSAGE

    def _setup_reply(self, kind: int, recipe_id: int, types: list[str], refusal: str) -> bytes:
        """The reply to a setup request: the types (and the id in v2 and for inputs),
        after an error text message if ``refusal`` says why the recipe was refused."""
        with_id = kind == CONTROL_PACKAGE_SETUP_INPUTS or self.version >= 2
        prefix = struct.pack(">B", recipe_id) if with_id else b""
        listed = ",".join(types).encode()
        if not self._fits(types):
            # Short names can have longer types (NOT_FOUND): the list cannot be sent. Only
            # a refused recipe gets here (``_refusal``); the text message says so.
            refusal = refusal or "recipe refused"
            refusal += f"; the list of its {len(types)} types would not fit in the reply"
            listed = b""
        notice = self.text(refusal, LEVEL_ERROR) if refusal else b""
        return notice + pack(kind, prefix + listed)

    def _input_data(self, payload: bytes) -> bytes:
        if not payload:
            raise RtdeProtocolError("empty data package")
        recipe = self.inputs.get(payload[0])
        if recipe is None:
            return self.text(f"data package for unknown input recipe {payload[0]}")
        body = payload[1:]
        if len(body) != recipe.layout.size:
            return self.text(
                f"input recipe {recipe.recipe_id}: {len(body)} bytes, expected {recipe.layout.size}"
            )
        values = _unflatten(recipe.types, recipe.layout.unpack(body))
        state: dict = {}
        for name, value in zip(recipe.names, values, strict=True):
            INPUTS[name][1](self.robot, state, value)
        if state.get("speed_slider_mask", 0) & 1 and "speed_slider_fraction" in state:
            self.robot.set_speed_slider(state["speed_slider_fraction"])
        return b""

    def text(self, message: str, level: int = LEVEL_WARNING, source: str = "RTDE") -> bytes:
        """A text message to the client, in this session's protocol version."""
        text = message.encode("utf-8")[:200]
        if self.version >= 2:
            src = source.encode()
            body = struct.pack(">B", len(text)) + text + struct.pack(">B", len(src)) + src
            return pack(TEXT_MESSAGE, body + struct.pack(">B", level))
        return pack(TEXT_MESSAGE, struct.pack(">B", level) + text)

    # -- output -------------------------------------------------------------------------
    def data_package(self, recipe: Recipe) -> bytes:
        """The current values of ``recipe``'s variables, packed."""
        robot = self.robot
        values = [OUTPUTS[name][1](robot) for name in recipe.names]
        body = recipe.layout.pack(*_flatten(recipe.types, values))
        prefix = struct.pack(">B", recipe.recipe_id) if self.version >= 2 else b""
        return pack(DATA_PACKAGE, prefix + body)

    def next_deadline(self) -> float | None:
        """When the next data package is due (loop time [s]), None if none will be."""
        if not self.started or not self.outputs:
            return None
        return min(r.next_due for r in self.outputs.values())

    def due_packages(self, now: float) -> bytes:
        """The data packages due at ``now``; a late tick sends one, not a burst.

        At most ``PACKAGE_BYTES_PER_TICK`` are built (at least one package): a due
        recipe past it skips this package, as UR's controller skips packages it lacks
        the resources for, and the next tick starts after the last one served, so every
        recipe gets its turn.
        """
        if not self.started:
            return b""
        out = bytearray()
        recipes = list(self.outputs.values())
        first = self._rotation % len(recipes) if recipes else 0
        for index in range(len(recipes)):
            recipe = recipes[(first + index) % len(recipes)]
            if now + 1e-4 < recipe.next_due:
                continue
            if not out or len(out) < PACKAGE_BYTES_PER_TICK:
                out += self.data_package(recipe)
                self._rotation = first + index + 1
            recipe.next_due += recipe.period
            if recipe.next_due < now:
                recipe.next_due = now + recipe.period
        return bytes(out)

    def close(self) -> None:
        """Release the inputs this session owns."""
        self.owners.release(self)


class _RtdeProtocol(PortProtocol):
    port = "rtde"

    def __init__(self, server: RtdeServer) -> None:
        super().__init__(server)
        self.session: RtdeConnection | None = None
        self.ticker: asyncio.Task | None = None
        self.wake = asyncio.Event()

    def opened(self) -> None:
        self.session = RtdeConnection(self.server.robot, self.server.owners, self.peer)
        self.ticker = asyncio.get_running_loop().create_task(self._tick())
        self.ticker.add_done_callback(self._ticker_ended)

    def feed(self, data: bytes) -> None:
        assert self.session is not None
        self.session.feed(data)

    def work(self) -> bool:
        session = self.session
        assert session is not None
        loop = asyncio.get_running_loop()
        try:
            reply = session.process(loop.time(), MESSAGES_PER_TURN, BYTES_PER_TURN)
        except RtdeProtocolError as error:
            logger.warning("rtde %s: %s; closing", session.peer, error)
            self.close()
            return False
        if reply:
            self.send(reply)
        self.wake.set()
        return session.ready

    def closed(self) -> None:
        if self.session is not None:
            self.session.close()
        if self.ticker is not None:
            self.ticker.cancel()

    def _ticker_ended(self, task: asyncio.Task) -> None:
        if task.cancelled():
            return
        error = task.exception()
        if error is not None:  # never silently: the client would wait for data forever
            logger.error("rtde %s: the data packages failed: %r; closing", self.peer, error)
            self.close()

    async def _tick(self) -> None:
        loop = asyncio.get_running_loop()
        session = self.session
        assert session is not None
        while True:
            deadline = session.next_deadline()
            if deadline is None:
                self.wake.clear()
                await self.wake.wait()
                continue
            delay = deadline - loop.time()
            if delay > 0:
                self.wake.clear()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self.wake.wait(), delay)
                continue
            data = session.due_packages(loop.time())
            if data:
                self.send(data)


class RtdeServer:
    """The RTDE port of a ``FakeRobot`` (asyncio)."""

    def __init__(self, robot: FakeRobot) -> None:
        self.robot = robot
        self.owners = InputOwners()
        self.connections: set[_RtdeProtocol] = set()

    def protocol(self) -> asyncio.Protocol:
        """A protocol instance for one accepted connection."""
        return _RtdeProtocol(self)

    def close_connections(self) -> None:
        """Close every connection."""
        close_all(self.connections)
