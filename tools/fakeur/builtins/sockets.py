"""The Script Manual's interfaces module, its network peers: sockets, socket variables,
XML-RPC and the primary client's requests.

Decisions where the manual is silent (each is tested):

- A socket read in fast mode awaits real bytes on the wall clock without moving
  simulated time; on a timeout simulated time advances by the timeout. A read on a
  closed connection fails at once (no time passes). ``socket_open`` to a closed port
  returns False after 2 s of simulated time (no wall-clock wait in fast mode).
- ``socket_read_ascii_float`` reads up to the next ``)``, takes the values after the
  last ``(`` before it, and fails (``[0, nan, ...]``) if their count differs from the
  one asked for, a value is not a number, or the peer closed.
- ``socket_send_line`` ends the line with ``\\n``.
- ``socket_open`` on a name that is already open closes the old connection first.
- ``socket_read_string`` with a suffix reads up to it and returns the text between the
  prefix (when given; what precedes it is dropped) and the suffix; without a suffix it
  returns what has arrived (waiting for at least one byte).
- ``socket_read_binary_integer`` fails as ``[0, -1, ...]``, ``socket_read_byte_list``
  as ``[0]``, ``socket_read_string``/``socket_read_line`` as ``""``.

Simplified behaviour:

- ``socket_set_var``/``socket_get_var`` speak UR's ``SET name value``/``GET name``
  lines; ``socket_get_var`` returns 0 on no, late or malformed replies.
- ``rpc_factory("xmlrpc", url)`` returns an ``XmlRpcProxy`` that calls the server
  over the stdlib's ``xmlrpc.client`` (blocking, at most ``RPC_TIMEOUT``).
- ``request_*_from_primary_client`` show a blocking popup, then return the type's zero
  value with one warning (no primary client answers the fake).
"""

from __future__ import annotations

import asyncio
import math
import struct
import xmlrpc.client

from tools.fakeur.builtins.common import accepted, as_string, frames_for
from tools.fakeur.builtins.registry import implements
from tools.fakeur.errors import ValueProblem
from tools.fakeur.runtime import TIMED_OUT, Await, Popup
from tools.fakeur.sockets import FAILED, open_socket
from tools.fakeur.values import Pose, as_bool, as_int, as_number, to_text, type_name

#: UR's ``socket_open`` gives up after about this long [s] when nobody answers.
SOCKET_OPEN_TIMEOUT = 2.0

#: Most values ``socket_read_ascii_float`` and ``socket_read_binary_integer`` read.
MAX_READ_VALUES = 30

#: Most bytes ``socket_read_byte_list`` reads.
MAX_READ_BYTES = 2048


# -- sockets -----------------------------------------------------------------------
def _wait_io(rt, coroutine, timeout: float | None):
    """Await ``coroutine`` for at most ``timeout`` [s] (None: until it completes); its
    result or TIMED_OUT.

    No timeout: the thread waits frame by frame while the others run, in either mode.

    Fast mode: awaited inline (other threads wait, simulated time stands still while
    bytes arrive) for at least ``rt.fast_read_wall_wait`` of wall time, so that a slow
    host never looks like a silent peer; a timeout then costs ``timeout`` of simulated
    time. Realtime mode: the thread waits frame by frame while the others run.
    """
    if timeout is None:  # no timeout: wait frame by frame, the other threads run on
        task = asyncio.ensure_future(coroutine)
        try:
            while not task.done():
                yield None
            return task.result()
        finally:
            if not task.done():
                task.cancel()
    if not rt.realtime:
        result = yield Await(coroutine, max(timeout, rt.fast_read_wall_wait))
        if result is TIMED_OUT:
            frames = frames_for(rt, timeout)
            if frames:
                yield frames
        return result
    task = asyncio.ensure_future(coroutine)
    deadline = rt.frame + frames_for(rt, timeout)
    try:
        while not task.done():
            if rt.frame >= deadline:
                return TIMED_OUT
            yield None
        return task.result()
    finally:
        if not task.done():
            task.cancel()


def _socket(rt, name):
    return rt.sockets.get(as_string(name, "socket_name"))


def _timeout(value) -> float | None:
    # A timeout of 0 or less reads until the read completes: UR's external_control
    # relies on it ("First read is blocking", with timeout 0). None: no timeout.
    seconds = as_number(value, "timeout")
    return seconds if seconds > 0 else None


@implements("socket_open")
def _socket_open(rt, th, address, port, name):
    address = as_string(address, "address")
    port = as_int(port, "port")
    name = as_string(name, "socket_name")
    old = rt.sockets.pop(name, None)
    if old is not None:
        yield Await(old.close(), None)
    start = rt.frame
    result = yield from _wait_io(rt, open_socket(name, address, port), SOCKET_OPEN_TIMEOUT)
    if result is TIMED_OUT or result is FAILED:
        # A refused connection fails at once on the wire; UR still reports it only
        # after its timeout: spend the rest of it in simulated time.
        remaining = frames_for(rt, SOCKET_OPEN_TIMEOUT) - (rt.frame - start)
        if remaining > 0:
            yield remaining
        return False
    rt.sockets[name] = result
    return True


@implements("socket_close")
def _socket_close(rt, th, name):
    sock = rt.sockets.pop(as_string(name, "socket_name"), None)
    if sock is not None:
        yield Await(sock.close(), None)


def _send(rt, name, data: bytes) -> bool:
    sock = _socket(rt, name)
    return sock is not None and sock.send(data)


@implements("socket_send_string")
def _socket_send_string(rt, th, text, name):
    return _send(rt, name, to_text(text).encode("utf-8"))


@implements("socket_send_line")
def _socket_send_line(rt, th, text, name):
    return _send(rt, name, to_text(text).encode("utf-8") + b"\n")


@implements("socket_send_int")
def _socket_send_int(rt, th, value, name):
    return _send(rt, name, struct.pack(">i", as_int(value, "value")))


@implements("socket_send_byte")
def _socket_send_byte(rt, th, value, name):
    return _send(rt, name, bytes([as_int(value, "value") & 0xFF]))


def _count(value, limit: int) -> int:
    count = as_int(value, "number")
    if not 0 <= count <= limit:
        raise ValueProblem(f"number must be between 0 and {limit}, not {count}")
    return count


def _parse_ascii_floats(data: bytes, count: int) -> list | None:
    text = data.decode("ascii", "replace")
    start = text.rfind("(")
    if start < 0:
        return None
    fields = text[start + 1 : -1].split(",")
    if len(fields) != count:
        return None
    try:
        numbers = [float(field) for field in fields]
    except ValueError:
        return None
    if not all(math.isfinite(v) for v in numbers):
        return None
    return [count, *numbers]


@implements("socket_read_ascii_float")
def _socket_read_ascii_float(rt, th, number, name, timeout):
    count = _count(number, MAX_READ_VALUES)
    failure = [0] + [math.nan] * count
    sock = _socket(rt, name)
    if sock is None:
        return failure
    data = yield from _wait_io(rt, sock.read_until(b")"), _timeout(timeout))
    if data is TIMED_OUT or data is FAILED:
        return failure
    parsed = _parse_ascii_floats(data, count)
    return failure if parsed is None else parsed


@implements("socket_read_binary_integer")
def _socket_read_binary_integer(rt, th, number, name, timeout):
    count = _count(number, MAX_READ_VALUES)
    failure = [0] + [-1] * count
    sock = _socket(rt, name)
    if sock is None:
        return failure
    data = yield from _wait_io(rt, sock.read_exactly(4 * count), _timeout(timeout))
    if data is TIMED_OUT or data is FAILED:
        return failure
    return [count, *struct.unpack(f">{count}i", data)]


@implements("socket_read_byte_list")
def _socket_read_byte_list(rt, th, number, name, timeout):
    count = _count(number, MAX_READ_BYTES)
    sock = _socket(rt, name)
    if sock is None:
        return [0]
    data = yield from _wait_io(rt, sock.read_exactly(count), _timeout(timeout))
    if data is TIMED_OUT or data is FAILED:
        return [0]
    return [count, *data]


def _unescape(text: str) -> str:
    replacements = {"\\n": "\n", "\\r": "\r", "\\t": "\t", "\\\\": "\\"}
    out = []
    i = 0
    while i < len(text):
        pair = text[i : i + 2]
        if pair in replacements:
            out.append(replacements[pair])
            i += 2
        else:
            out.append(text[i])
            i += 1
    return "".join(out)


@implements("socket_read_string")
def _socket_read_string(rt, th, name, prefix, suffix, interpret_escape, timeout):
    prefix = as_string(prefix, "prefix")
    suffix = as_string(suffix, "suffix")
    sock = _socket(rt, name)
    if sock is None:
        return ""
    if suffix:
        read = sock.read_until(suffix.encode("utf-8"))
    else:
        read = sock.read_some()
    data = yield from _wait_io(rt, read, _timeout(timeout))
    if data is TIMED_OUT or data is FAILED:
        return ""
    text = data.decode("utf-8", "replace")
    if suffix:
        text = text[: -len(suffix)]
    if prefix:
        at = text.find(prefix)
        text = "" if at < 0 else text[at + len(prefix) :]
    return _unescape(text) if as_bool(interpret_escape, "interpret_escape") else text


@implements("socket_read_line")
def _socket_read_line(rt, th, name, timeout):
    sock = _socket(rt, name)
    if sock is None:
        return ""
    data = yield from _wait_io(rt, sock.read_until(b"\n"), _timeout(timeout))
    if data is TIMED_OUT or data is FAILED:
        return ""
    return data.decode("utf-8", "replace").rstrip("\r\n")


# -- socket variables ------------------------------------------------------------------
#: How long ``socket_get_var`` waits for the reply [s] (UR's socket read default).
SOCKET_GET_VAR_TIMEOUT = 2.0


def _var_name(name) -> str:
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise ValueProblem(f"a variable name is one word, not {to_text(name)}")
    return name


@implements("socket_set_var")
def _socket_set_var(rt, th, name, value, socket_name):
    line = f"SET {_var_name(name)} {as_int(value, 'value')}\n"
    sock = _socket(rt, socket_name)
    if sock is not None:
        sock.send(line.encode("ascii"))


@implements("socket_get_var")
def _socket_get_var(rt, th, name, socket_name):
    """``GET name`` on the socket; the integer of the reply ``name value``, else 0."""
    name = _var_name(name)
    sock = _socket(rt, socket_name)
    if sock is None or not sock.send(f"GET {name}\n".encode("ascii")):
        return 0
    data = yield from _wait_io(rt, sock.read_until(b"\n"), SOCKET_GET_VAR_TIMEOUT)
    if data is TIMED_OUT or data is FAILED:
        return 0
    words = data.decode("ascii", "replace").split()
    if len(words) != 2 or words[0] != name:
        return 0
    try:
        return int(words[1])
    except ValueError:
        return 0


# -- XML-RPC -----------------------------------------------------------------------------
#: How long one XML-RPC call may take [s]: it blocks the program (and, in ``serve``,
#: the fake's event loop) while it runs, so it is kept short.
RPC_TIMEOUT = 2.0

_POSE_KEYS = ("x", "y", "z", "rx", "ry", "rz")


def _to_xmlrpc(value):
    if type(value) is Pose:
        return dict(zip(_POSE_KEYS, (float(v) for v in value), strict=True))
    if isinstance(value, list):
        return [_to_xmlrpc(v) for v in value]
    if isinstance(value, bool | int | float | str):
        return value
    raise ValueProblem(f"cannot send {type_name(value)} over XML-RPC")


def _from_xmlrpc(value):
    if isinstance(value, dict) and tuple(sorted(value)) == tuple(sorted(_POSE_KEYS)):
        return Pose([float(value[k]) for k in _POSE_KEYS])
    if isinstance(value, list | tuple):
        return [_from_xmlrpc(v) for v in value]
    if isinstance(value, bool | int | float | str):
        return value
    raise ValueProblem(f"an XML-RPC reply of type {type(value).__name__} has no URScript value")


class _TimeoutTransport(xmlrpc.client.Transport):
    """The stdlib transport with a connection timeout of ``RPC_TIMEOUT``."""

    def make_connection(self, host):
        connection = super().make_connection(host)
        connection.timeout = RPC_TIMEOUT
        return connection


class XmlRpcProxy:
    """What ``rpc_factory("xmlrpc", url)`` returns: ``proxy.name(args)`` calls ``name``.

    Poses go as structs ``{x, y, z, rx, ry, rz}`` and come back as poses, as UR's do.
    """

    def __init__(self, url: str) -> None:
        self.url = url
        self._server = xmlrpc.client.ServerProxy(url, transport=_TimeoutTransport())

    def call_method(self, name: str, args) -> object:
        """Call ``name(*args)`` on the server; its reply, or a ValueProblem saying why not."""
        try:
            reply = getattr(self._server, name)(*[_to_xmlrpc(a) for a in args])
        except xmlrpc.client.Fault as fault:
            raise ValueProblem(f"XML-RPC {self.url} {name}: fault {fault.faultString}") from None
        except (OSError, xmlrpc.client.ProtocolError) as problem:
            raise ValueProblem(f"XML-RPC {self.url} {name}: {problem}") from None
        except OverflowError as problem:  # an int beyond XML-RPC's 32 bits
            raise ValueProblem(f"XML-RPC {self.url} {name}: {problem}") from None
        return _from_xmlrpc(reply)

    def __repr__(self) -> str:
        return f"XmlRpcProxy({self.url!r})"


@implements("rpc_factory")
def _rpc_factory(rt, th, type, url):
    if type != "xmlrpc":
        raise ValueProblem(f'rpc_factory knows the type "xmlrpc" only, not {to_text(type)}')
    if not isinstance(url, str) or not url.startswith(("http://", "https://")):
        raise ValueProblem(f"rpc_factory needs an http(s) URL, not {to_text(url)}")
    return XmlRpcProxy(url)


# -- the primary client's requests -----------------------------------------------------
#: What each ``request_*_from_primary_client`` returns: no primary client answers the
#: fake's requests, so the type's zero value (never a value read as an operator's).
_REQUEST_ANSWERS = {"boolean": False, "float": 0.0, "integer": 0, "string": ""}


def _request(kind: str) -> None:
    name = f"request_{kind}_from_primary_client"

    def impl(rt, th, message):
        text = as_string(message, "message")
        # Shown like a blocking popup: the program waits while the fake's popup is up
        # (dismissed from the dashboard), then gets the zero value with one warning.
        popup = Popup(text, name, False, False, True)
        rt.show_popup(popup)
        while rt.popup_blocking:
            yield None
        accepted(rt, name, f"no primary client answers: returns {to_text(_REQUEST_ANSWERS[kind])}")
        return _REQUEST_ANSWERS[kind]

    impl.__doc__ = f"``{name}(message)``: a blocking popup, then {kind}'s zero value."
    implements(name)(impl)


for _kind in _REQUEST_ANSWERS:
    _request(_kind)
