"""The ASCII dialect: what URScript can send and what ``socket_read_ascii_float`` reads.

Robot -> device: one line per message, ``TAG value value ...`` ending in ``\\n`` (a
``\\r`` before it is ignored). Tags: ``HELLO`` (handshake), ``REQ`` (cycle request),
``BYE``. Values are separated by spaces and/or commas; a multi-value field may be
grouped the way ``to_str`` prints lists and poses (``[a, b]``, ``p[a, b]``), and a group
must then hold exactly that field's values. Numbers may carry exponents (``1e-05``).

Device -> robot: one tuple per message, ``(v1, v2, ...)\\n``, with fixed decimals (0 for
integer fields, ``ASCII_DECIMALS`` otherwise), never an exponent, nan or inf. The
handshake answer has ``WELCOME_VALUES`` (3) values, a cycle reply ``REPLY_VALUES`` (17):
a peer tells them apart by their count.

Decoders raise ``RemoteProtocolError`` with the status code to send back; they never
raise anything else for any input bytes.
"""

from __future__ import annotations

import math
import re

from protocol import limits
from protocol.errors import LocalProtocolError, RemoteProtocolError
from protocol.fields import (
    HELLO_FIELDS,
    REPLY_FIELDS,
    REPLY_VALUES,
    REQUEST_FIELDS,
    REQUEST_VALUES,
    WELCOME_FIELDS,
    WELCOME_VALUES,
    Field,
    offsets,
)
from protocol.messages import Bye, Hello, Reply, Request, Welcome
from protocol.status import Status

HELLO_TAG = "HELLO"
REQUEST_TAG = "REQ"
BYE_TAG = "BYE"

_TOKEN = re.compile(
    r"""(?P<sep>[ \t,]+)
      | (?P<open>p?\[)
      | (?P<close>\])
      | (?P<num>[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)
      | (?P<word>[-+]?[A-Za-z_][A-Za-z_0-9]*)""",
    re.VERBOSE,
)
_NON_FINITE_WORDS = frozenset({"nan", "inf", "infinity"})
_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_SEP = r"[ \t,]+"
_FLAT_SIX = rf"{_NUMBER}(?:{_SEP}{_NUMBER}){{5}}"
_SIX = rf"(?:p?\[[ \t,]*{_FLAT_SIX}[ \t,]*\]|{_FLAT_SIX})"
#: A well-formed request line in one match: the fast path; any other line goes through
#: the tokenizer, which names what is wrong and where.
_REQUEST_LINE = re.compile(
    rf"REQ{_SEP}{_NUMBER}{_SEP}{_NUMBER}{_SEP}{_SIX}{_SEP}{_SIX}"
    rf"{_SEP}{_NUMBER}{_SEP}{_NUMBER}{_SEP}{_NUMBER}[ \t,]*"
)
_NUMBERS = re.compile(_NUMBER)
_REPLY_NUMBER = re.compile(r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?\Z")
_REQUEST_OFFSETS = offsets(REQUEST_FIELDS)


# ---------------------------------------------------------------------------- encoding


def format_to_str(value: float) -> str:
    """A number as URScript's ``to_str`` prints it: up to 6 decimals, zeros stripped."""
    if isinstance(value, int):
        return str(value)
    text = f"{value:.{limits.ASCII_DECIMALS}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _format_fixed(value: float, f: Field) -> str:
    if f.kind == "int":
        return str(int(value))
    text = f"{value:.{limits.ASCII_DECIMALS}f}"
    # -1e-9 would print as -0.000000: the robot must never see a negative zero.
    return text[1:] if text.startswith("-") and not text.strip("-0.") else text


def _fields_values(message: object, fields: tuple[Field, ...]) -> list[tuple[float, Field]]:
    values = []
    for f in fields:
        value = getattr(message, f.name)
        if f.count == 1:
            values.append((value, f))
        else:
            values.extend((v, f) for v in value)
    return values


def _template(fields: tuple[Field, ...]) -> str:
    parts = []
    for f in fields:
        spec = "{}" if f.kind == "int" else f"{{:.{limits.ASCII_DECIMALS}f}}"
        parts.extend([spec] * f.count)
    return "(" + ", ".join(parts) + ")\n"


_REPLY_TEMPLATE = _template(REPLY_FIELDS)
_NEGATIVE_ZERO = " -" + "0." + "0" * limits.ASCII_DECIMALS


def _encode_reply(reply: Reply) -> bytes:
    text = _REPLY_TEMPLATE.format(
        reply.seq,
        int(reply.status),
        reply.delta,
        reply.mode,
        *reply.dodge_dq,
        *reply.wp2,
        reply.dodge_speed,
    )
    # -1e-9 prints as -0.000000: the robot must never see a negative zero.
    return text.replace(_NEGATIVE_ZERO, _NEGATIVE_ZERO[0] + _NEGATIVE_ZERO[2:]).encode("ascii")


def encode_tuple(message: Reply | Welcome) -> bytes:
    """Device -> robot: ``(v1, ..., vn)\\n`` with fixed decimals."""
    if isinstance(message, Reply):
        return _encode_reply(message)
    if not isinstance(message, Welcome):
        raise LocalProtocolError(
            Status.UNEXPECTED_MESSAGE, f"the device sends no {type(message).__name__} in ASCII"
        )
    text = ", ".join(_format_fixed(v, f) for v, f in _fields_values(message, WELCOME_FIELDS))
    return f"({text})\n".encode("ascii")


def encode_line(message: Hello | Request | Bye) -> bytes:
    """Robot -> device: the line URScript would send (``to_str`` forms, ``\\n``)."""
    if isinstance(message, Hello):
        return f"{HELLO_TAG} {message.version}\n".encode("ascii")
    if isinstance(message, Bye):
        return f"{BYE_TAG}\n".encode("ascii")
    if not isinstance(message, Request):
        raise LocalProtocolError(
            Status.UNEXPECTED_MESSAGE, f"a robot sends no {type(message).__name__} in ASCII"
        )
    parts = [REQUEST_TAG]
    for f in REQUEST_FIELDS:
        value = getattr(message, f.name)
        if f.count == 1:
            parts.append(format_to_str(value))
        else:
            opener = "p[" if f.kind == "pose" else "["
            parts.append(opener + ", ".join(format_to_str(v) for v in value) + "]")
    return (" ".join(parts) + "\n").encode("ascii")


# ---------------------------------------------------------------------------- decoding


def _text(line: bytes) -> str:
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError as error:
        raise RemoteProtocolError(
            Status.MALFORMED, f"non-ASCII byte {line[error.start]:#04x} at column {error.start + 1}"
        ) from None
    return text[:-1] if text.endswith("\r") else text


def _tokenize(text: str, values: list[float]) -> tuple[str, list[tuple[int, int]]]:
    """Split a robot line into its tag, its numbers (into ``values``) and its groups."""
    groups: list[tuple[int, int]] = []
    tag = ""
    group_start: int | None = None
    after_value = False  # two values need a separator between them
    position = 0
    end = len(text)
    while position < end:
        match = _TOKEN.match(text, position)
        column = position + 1
        if match is None:
            raise RemoteProtocolError(
                Status.MALFORMED, f"unexpected character {text[position]!r} at column {column}"
            )
        kind = match.lastgroup
        token = match.group()
        position = match.end()
        if kind == "sep":
            after_value = False
            continue
        if after_value and kind != "close":
            raise RemoteProtocolError(
                Status.MALFORMED, f"missing separator before {token!r} at column {column}"
            )
        if kind == "word":
            if token.lstrip("+-").lower() in _NON_FINITE_WORDS:
                raise RemoteProtocolError(
                    Status.NON_FINITE, f"value {len(values)} is {token!r} (column {column})"
                )
            if tag or values or column != 1:
                raise RemoteProtocolError(
                    Status.MALFORMED, f"unexpected word {token!r} at column {column}"
                )
            tag = token
            after_value = True
        elif kind == "num":
            number = float(token)
            if not math.isfinite(number):
                raise RemoteProtocolError(
                    Status.NON_FINITE, f"value {len(values)} {token!r} overflows (column {column})"
                )
            values.append(number)
            after_value = True
        elif kind == "open":
            if group_start is not None:
                raise RemoteProtocolError(Status.MALFORMED, f"nested {token!r} at column {column}")
            group_start = len(values)
        else:  # close
            if group_start is None:
                raise RemoteProtocolError(Status.MALFORMED, f"unmatched ']' at column {column}")
            groups.append((group_start, len(values) - group_start))
            group_start = None
            after_value = True
    if group_start is not None:
        raise RemoteProtocolError(Status.MALFORMED, "a '[' is never closed")
    return tag, groups


def _integral(value: float, where: str, seq: int | None) -> int:
    if not value.is_integer():
        raise RemoteProtocolError(
            Status.OUT_OF_RANGE, f"{where}: expected an integer, got {value!r}", seq=seq
        )
    return int(value)


def _build(cls: type, kwargs: dict, seq: int | None) -> object:
    try:
        return cls(**kwargs)
    except LocalProtocolError as error:
        raise RemoteProtocolError(error.status, error.message, seq=seq) from None


def _readable_seq(values: list[float]) -> int | None:
    """The seq an error reply can echo, when the first value is one."""
    if values and values[0].is_integer() and 0 <= values[0] <= limits.MAX_SEQ:
        return int(values[0])
    return None


def _request(values: list[float], groups: list[tuple[int, int]]) -> Request:
    seq = _readable_seq(values)
    if len(values) != REQUEST_VALUES:
        raise RemoteProtocolError(
            Status.WRONG_COUNT,
            f"REQ carries {len(values)} values, expected {REQUEST_VALUES}",
            seq=seq,
        )
    for start, length in groups:
        f = next((f for f in REQUEST_FIELDS if _REQUEST_OFFSETS[f.name][0] == start), None)
        if f is None or f.count != length:
            raise RemoteProtocolError(
                Status.WRONG_COUNT,
                f"a [..] group of {length} values starts at value {start}, which is no "
                "list field's start or length",
                seq=seq,
            )
    kwargs: dict = {}
    for f in REQUEST_FIELDS:
        first, stop = _REQUEST_OFFSETS[f.name]
        if f.count > 1:
            kwargs[f.name] = tuple(values[first:stop])
        elif f.kind == "int":
            kwargs[f.name] = _integral(values[first], f.name, seq)
        else:
            kwargs[f.name] = values[first]
    return _build(Request, kwargs, seq)  # type: ignore[return-value]


def decode_line(line: bytes) -> Hello | Request | Bye:
    """Decode one robot line (its ``\\n`` removed) into a message; raise on anything else."""
    text = _text(line)
    if _REQUEST_LINE.fullmatch(text):
        numbers = [float(v) for v in _NUMBERS.findall(text, 3)]
        if all(map(math.isfinite, numbers)):
            return _request(numbers, [])  # groups, if any, are aligned by the pattern
    return decode_tokens(text)


def decode_tokens(text: str) -> Hello | Request | Bye:
    """The general path of ``decode_line`` (any line; exact error positions)."""
    values: list[float] = []
    try:
        tag, groups = _tokenize(text, values)
    except RemoteProtocolError as error:
        if text.startswith(REQUEST_TAG):
            error.seq = _readable_seq(values)
        raise
    if tag == REQUEST_TAG:
        return _request(values, groups)
    if tag == HELLO_TAG:
        if len(values) != len(HELLO_FIELDS) or groups:
            raise RemoteProtocolError(
                Status.WRONG_COUNT, f"HELLO carries {len(values)} values, expected 1 (version)"
            )
        return _build(Hello, {"version": _integral(values[0], "version", None)}, None)  # type: ignore[return-value]
    if tag == BYE_TAG:
        if values or groups:
            raise RemoteProtocolError(Status.WRONG_COUNT, "BYE carries no values")
        return Bye()
    if not tag:
        raise RemoteProtocolError(Status.MALFORMED, "the line has no tag (HELLO, REQ or BYE)")
    raise RemoteProtocolError(Status.MALFORMED, f"unknown tag {tag!r}")


def decode_tuple(line: bytes) -> Welcome | Reply:
    """Decode one device tuple (its ``\\n`` removed): 3 values = Welcome, 17 = Reply."""
    text = _text(line).strip(" \t")
    if not (text.startswith("(") and text.endswith(")")):
        raise RemoteProtocolError(Status.MALFORMED, f"expected '(v1, ..., vn)', got {text[:40]!r}")
    inner = text[1:-1].strip(" \t")
    items = [item.strip(" \t") for item in inner.split(",")] if inner else []
    values = []
    for index, item in enumerate(items):
        if item.lstrip("+-").lower() in _NON_FINITE_WORDS:
            raise RemoteProtocolError(Status.NON_FINITE, f"value {index} is {item!r}")
        if not _REPLY_NUMBER.match(item):
            raise RemoteProtocolError(Status.MALFORMED, f"value {index} {item[:40]!r} is no number")
        number = float(item)
        if not math.isfinite(number):
            raise RemoteProtocolError(Status.NON_FINITE, f"value {index} {item!r} overflows")
        values.append(number)
    if len(values) == WELCOME_VALUES:
        cls, fields = Welcome, WELCOME_FIELDS
    elif len(values) == REPLY_VALUES:
        cls, fields = Reply, REPLY_FIELDS
    else:
        raise RemoteProtocolError(
            Status.WRONG_COUNT,
            f"{len(values)} values, expected {WELCOME_VALUES} (welcome) or {REPLY_VALUES} (reply)",
        )
    seq = None
    if cls is Reply and values[0].is_integer():
        seq = int(values[0])
    kwargs: dict = {}
    position = 0
    for f in fields:
        chunk = values[position : position + f.count]
        position += f.count
        if f.count > 1:
            kwargs[f.name] = tuple(chunk)
        elif f.kind == "int":
            kwargs[f.name] = _integral(chunk[0], f.name, seq)
        else:
            kwargs[f.name] = chunk[0]
    return _build(cls, kwargs, seq)  # type: ignore[return-value]


class LineBuffer:
    """Bytes in, complete lines out; a line longer than ``max_length`` is skipped.

    ``pop_line()`` returns one line without its ``\\n``, or None when no complete line is
    buffered; an overlong line raises ``LINE_TOO_LONG`` once and is dropped up to its
    newline, so the buffer never holds more than ``max_length`` bytes after a pop.
    """

    def __init__(self, max_length: int = limits.MAX_LINE_LENGTH) -> None:
        self._buffer = bytearray()
        self._skipping = False
        self.max_length = max_length

    def __len__(self) -> int:
        """Buffered bytes not yet returned [bytes]."""
        return len(self._buffer)

    def feed(self, data: bytes) -> None:
        """Append received bytes."""
        self._buffer += data

    def pop_line(self) -> bytes | None:
        """The next complete line, None for "need more data"; raises LINE_TOO_LONG."""
        buffer = self._buffer
        if self._skipping:
            end = buffer.find(b"\n")
            if end < 0:
                buffer.clear()
                return None
            del buffer[: end + 1]
            self._skipping = False
        end = buffer.find(b"\n", 0, self.max_length + 2)
        if end >= 0 and (end <= self.max_length or buffer[end - 1] == 0x0D):
            line = bytes(buffer[:end])
            del buffer[: end + 1]
            return line
        if len(buffer) <= self.max_length:
            return None
        end = buffer.find(b"\n")
        if end < 0:
            buffer.clear()
            self._skipping = True
        else:
            del buffer[: end + 1]
        raise RemoteProtocolError(
            Status.LINE_TOO_LONG,
            f"a line exceeds {self.max_length} bytes; skipped to its newline",
        )
