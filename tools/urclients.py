"""Small asyncio clients of UR's ports: RTDE (30004), dashboard (29999), script (30002).

They speak to a real controller and to the fake one alike (``python -m tools.fakeur
serve``), with a timeout on every read, and raise ``URClientError`` naming the port and
what went wrong. Used by ``tools.deploy`` and the port tests::

    async with RtdeClient("127.0.0.1") as rtde:
        await rtde.negotiate_protocol_version(2)
        recipe = await rtde.setup_outputs(["actual_q", "runtime_state"], frequency=125)
        await rtde.start()
        state = await rtde.receive()    # {"actual_q": [...], "runtime_state": 1}

    async with DashboardConnection("127.0.0.1") as dashboard:
        await dashboard.command("play")  # "Starting program"
"""

from __future__ import annotations

import asyncio
import contextlib
import struct
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Self, TypeVar

from tools.rtde_types import TYPE_FORMATS

#: How long a read may wait for the controller [s].
DEFAULT_TIMEOUT = 2.0

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
SECONDARY_PORT = 30002

#: Longest dashboard reply line [bytes]: UR's replies are one short line; the bound keeps
#: a peer that never sends a newline from growing the buffer without end.
MAX_REPLY_LINE = 65536

_HEADER = struct.Struct(">HB")

_T = TypeVar("_T")


class URClientError(Exception):
    """A UR port refused, closed, timed out or sent something unexpected."""


@dataclass(frozen=True, slots=True)
class RtdeRecipe:
    """A set-up recipe: id (0 = refused), the names and the types the controller gave."""

    recipe_id: int
    names: tuple[str, ...]
    types: tuple[str, ...]

    @property
    def valid(self) -> bool:
        """True if the controller accepted every name."""
        return self.recipe_id != 0 and not any(t in ("NOT_FOUND", "IN_USE") for t in self.types)

    def format(self) -> str:
        """The struct format of one package's values (no recipe id)."""
        return ">" + "".join(TYPE_FORMATS[t] for t in self.types)


async def open_stream(
    host: str, port: int, connect_timeout: float, where: str, limit: int = 2**16
) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    """Connect within ``connect_timeout`` [s]; URClientError prefixed by ``where`` if not."""
    try:
        return await asyncio.wait_for(
            asyncio.open_connection(host, port, limit=limit), connect_timeout
        )
    except TimeoutError:
        raise URClientError(
            f"{where}: cannot connect: no answer within {connect_timeout} s"
        ) from None
    except OSError as error:
        raise URClientError(f"{where}: cannot connect: {error}") from None


class _StreamClient:
    """One TCP connection to a UR port: connect, timed reads and writes, close.

    ``label`` names the port in every error ("RTDE", "dashboard"); ``timeout`` [s]
    bounds the connect, every read and every drain of the write buffer.
    """

    label = "UR port"

    def __init__(self, host: str, port: int, timeout: float, limit: int = 2**16) -> None:
        self.host, self.port, self.timeout = host, port, timeout
        self._limit = limit
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    @property
    def where(self) -> str:
        """``label host:port``, the prefix of every error message."""
        return f"{self.label} {self.host}:{self.port}"

    async def connect(self) -> Self:
        """Open the connection (``async with`` does it); return self."""
        self._reader, self._writer = await open_stream(
            self.host, self.port, self.timeout, self.where, self._limit
        )
        return self

    async def __aenter__(self) -> Self:
        return await self.connect()

    async def __aexit__(self, *exc) -> None:
        await self.close()

    async def close(self) -> None:
        """Close the connection (at most ``timeout`` [s] to flush; then it is aborted)."""
        writer, self._reader, self._writer = self._writer, None, None
        if writer is None:
            return
        writer.close()
        try:
            await asyncio.wait_for(writer.wait_closed(), self.timeout)
        except TimeoutError:
            writer.transport.abort()
        except OSError:
            pass  # a reset while closing: nothing left to deliver either way

    def _streams(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        if self._reader is None or self._writer is None:
            raise URClientError(f"{self.where}: not connected (use `async with` or connect())")
        return self._reader, self._writer

    async def _timed(self, operation: Awaitable[_T]) -> _T:
        """``operation`` within ``timeout``; URClientError on a timeout, EOF or reset."""
        try:
            return await asyncio.wait_for(operation, self.timeout)
        except TimeoutError:
            raise URClientError(f"{self.where}: no reply within {self.timeout} s") from None
        except asyncio.IncompleteReadError:
            raise URClientError(f"{self.where}: the controller closed the connection") from None
        except OSError as error:
            raise URClientError(f"{self.where}: {error}") from None

    async def _write(self, data: bytes) -> None:
        _, writer = self._streams()
        writer.write(data)
        await self._timed(writer.drain())


class RtdeClient(_StreamClient):
    """An asyncio RTDE client (protocol version 1 or 2); ``async with`` connects it."""

    label = "RTDE"

    def __init__(self, host: str, port: int = RTDE_PORT, timeout: float = DEFAULT_TIMEOUT):
        super().__init__(host, port, timeout)
        self.version = 1
        self.outputs: dict[int, RtdeRecipe] = {}
        self.output: RtdeRecipe | None = None
        self.messages: list[bytes] = []

    # -- wire ---------------------------------------------------------------------------
    async def send(self, kind: int, payload: bytes = b"") -> None:
        """Send one message."""
        await self._write(_HEADER.pack(_HEADER.size + len(payload), kind) + payload)

    async def read_message(self) -> tuple[int, bytes]:
        """The next message: (type, payload)."""
        reader, _ = self._streams()
        size, kind = _HEADER.unpack(await self._timed(reader.readexactly(_HEADER.size)))
        if size < _HEADER.size:
            raise URClientError(f"{self.where}: message size {size} < header")
        return kind, await self._timed(reader.readexactly(size - _HEADER.size))

    async def request(self, kind: int, payload: bytes = b"") -> bytes:
        """Send a request and return the payload of its reply (text messages are kept)."""
        await self.send(kind, payload)
        while True:
            reply_kind, reply = await self.read_message()
            if reply_kind == kind:
                return reply
            if reply_kind == ord("M"):
                self.messages.append(reply)
                continue
            if reply_kind == ord("U"):
                continue  # a data package of an earlier start
            raise URClientError(f"{self.where}: expected {chr(kind)!r}, got {reply_kind}")

    # -- requests -----------------------------------------------------------------------
    async def negotiate_protocol_version(self, version: int = 2) -> bool:
        """Ask for protocol ``version``; True if the controller accepted it."""
        reply = await self.request(ord("V"), struct.pack(">H", version))
        accepted = bool(reply[0])
        if accepted:
            self.version = version
        return accepted

    async def controller_version(self) -> tuple[int, int, int, int]:
        """(major, minor, bugfix, build)."""
        reply = await self.request(ord("v"))
        if len(reply) != 16:
            raise URClientError(f"{self.where}: controller version of {len(reply)} bytes")
        return struct.unpack(">IIII", reply)

    async def setup_outputs(self, names: list[str], frequency: float = 125.0) -> RtdeRecipe:
        """Set up an output recipe (the frequency only in version 2) [Hz]."""
        text = ",".join(names).encode()
        payload = struct.pack(">d", frequency) + text if self.version >= 2 else text
        reply = await self.request(ord("O"), payload)
        if self.version >= 2:
            recipe = RtdeRecipe(reply[0], tuple(names), tuple(reply[1:].decode().split(",")))
        else:
            recipe = RtdeRecipe(1, tuple(names), tuple(reply.decode().split(",")))
        if recipe.valid:
            self.outputs[recipe.recipe_id] = recipe
            self.output = recipe
        return recipe

    async def setup_inputs(self, names: list[str]) -> RtdeRecipe:
        """Set up an input recipe."""
        reply = await self.request(ord("I"), ",".join(names).encode())
        return RtdeRecipe(reply[0], tuple(names), tuple(reply[1:].decode().split(",")))

    async def start(self) -> bool:
        """Start the data packages."""
        return bool((await self.request(ord("S")))[0])

    async def pause(self) -> bool:
        """Pause the data packages."""
        return bool((await self.request(ord("P")))[0])

    async def send_inputs(self, recipe: RtdeRecipe, values: list) -> None:
        """Send one input package with ``values`` in the recipe's order."""
        flat: list = []
        for kind, value in zip(recipe.types, values, strict=True):
            flat.extend(value) if kind.startswith("VECTOR") else flat.append(value)
        body = struct.pack(recipe.format(), *flat)
        await self.send(ord("U"), struct.pack(">B", recipe.recipe_id) + body)

    async def receive(self) -> dict:
        """The next data package, as {name: value}; ``"recipe_id"`` names its recipe."""
        while True:
            kind, payload = await self.read_message()
            if kind == ord("M"):
                self.messages.append(payload)
                continue
            if kind != ord("U"):
                raise URClientError(f"{self.where}: expected a data package, got {kind}")
            if self.version >= 2:
                recipe = self.outputs.get(payload[0])
                body = payload[1:]
            else:
                recipe, body = self.output, payload
            if recipe is None:
                raise URClientError(f"{self.where}: data for an unknown recipe")
            flat = struct.unpack(recipe.format(), body)
            values: dict = {"recipe_id": recipe.recipe_id}
            index = 0
            for name, kind_name in zip(recipe.names, recipe.types, strict=True):
                fmt = TYPE_FORMATS[kind_name]
                count = int(fmt[0]) if fmt[0].isdigit() else 1
                chunk = flat[index : index + count]
                values[name] = list(chunk) if count > 1 else chunk[0]
                index += count
            return values


class DashboardConnection(_StreamClient):
    """An asyncio dashboard client: ``await command(text) -> reply line``.

    ``async with`` connects it and reads the greeting into ``greeting``.
    """

    label = "dashboard"

    def __init__(self, host: str, port: int = DASHBOARD_PORT, timeout: float = DEFAULT_TIMEOUT):
        super().__init__(host, port, timeout, limit=MAX_REPLY_LINE)
        self.greeting = ""

    async def connect(self) -> Self:
        """Open the connection and read the greeting; return self."""
        await super().connect()
        try:
            self.greeting = await self.read_line()
        except URClientError:
            await self.close()
            raise
        return self

    async def read_line(self) -> str:
        """One reply line (without its newline)."""
        reader, _ = self._streams()
        try:
            line = await self._timed(reader.readuntil(b"\n"))
        except asyncio.LimitOverrunError:
            raise URClientError(
                f"{self.where}: a reply line longer than {MAX_REPLY_LINE} bytes"
            ) from None
        return line[:-1].decode("utf-8", "replace").rstrip("\r")

    async def command(self, text: str) -> str:
        """Send one command and return its reply."""
        await self._write(text.encode("utf-8") + b"\n")
        return await self.read_line()

    async def wait_for(
        self,
        text: str,
        predicate: Callable[[str], bool],
        timeout: float,  # noqa: ASYNC109 (the error names the last reply; a caller's asyncio.timeout could not)
        poll: float = 0.05,
    ) -> str:
        """Repeat ``text`` until ``predicate(reply)``, every ``poll`` [s] for ``timeout`` [s].

        Returns the last reply; URClientError if the predicate still fails at the end.
        """
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            reply = await self.command(text)
            if predicate(reply):
                return reply
            if loop.time() >= deadline:
                raise URClientError(
                    f"{self.where}: `{text}` still answers {reply!r} after {timeout} s"
                )
            await asyncio.sleep(poll)


#: After sending a script, how long to keep reading the port before closing [s]: closing
#: with unread state messages resets the connection, and a reset can make the controller
#: drop script bytes it has not read yet.
SCRIPT_LINGER = 0.5


async def send_script(
    host: str,
    text: str,
    port: int = SECONDARY_PORT,
    timeout: float = DEFAULT_TIMEOUT,  # noqa: ASYNC109 (per step, as the clients' timeout: not one deadline)
) -> None:
    """Send a script as plain text to a script port, then close the connection cleanly.

    ``timeout`` [s] bounds the connect and the send; then the port is read (and its
    state messages dropped) until the controller closes its side or ``SCRIPT_LINGER``.
    """
    where = f"script port {host}:{port}"
    try:
        reader, writer = await asyncio.wait_for(asyncio.open_connection(host, port), timeout)
    except TimeoutError:
        raise URClientError(f"{where}: cannot connect: no answer within {timeout} s") from None
    except OSError as error:
        raise URClientError(f"{where}: {error}") from None
    try:
        writer.write(text.encode("utf-8"))
        await asyncio.wait_for(writer.drain(), timeout)
        writer.write_eof()
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(SCRIPT_LINGER):
                while await reader.read(65536):
                    pass  # until b"": the controller closed its side, it has read everything
    except TimeoutError:
        raise URClientError(f"{where}: the script was not sent within {timeout} s") from None
    except OSError as error:
        raise URClientError(f"{where}: {error}") from None
    finally:
        writer.close()
        with contextlib.suppress(OSError, TimeoutError):
            await asyncio.wait_for(writer.wait_closed(), SCRIPT_LINGER)
