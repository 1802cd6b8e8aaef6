"""Golden vectors drive every decoder (whole, byte by byte, with trailing data) and encoder."""

from __future__ import annotations

import json
from pathlib import Path

import msgpack
import pytest

from protocol import ascii, binary
from protocol.errors import LocalProtocolError, RemoteProtocolError
from protocol.messages import NEED_DATA, ConnectionClosed, Hello, Reply, Request, Welcome
from protocol.session import Dialect, Session, Side, State
from protocol.status import Status

VECTORS = Path(__file__).resolve().parents[2] / "protocol" / "vectors"
ASCII = json.loads((VECTORS / "ascii.json").read_text(encoding="utf-8"))
BINARY = json.loads((VECTORS / "binary.json").read_text(encoding="utf-8"))
ALL = [("ascii", v) for v in ASCII] + [("binary", v) for v in BINARY]
IDS = [f"{dialect}:{v['name']}" for dialect, v in ALL]

REQUEST = Request(7, 1.0, (0.0,) * 6, (0.4, 0.0, 0.3, 0.0, 3.14, 0.0), 0.25, 1.2, 1)
TRAILING_ERRORS = {Status.TRUNCATED}  # trailing bytes would complete the line or frame


def wire_bytes(dialect: str, vector: dict) -> bytes:
    if dialect == "ascii":
        return vector["wire"].encode("utf-8")
    return bytes.fromhex(vector["wire"])


def is_handshake(dialect: str, vector: dict) -> bool:
    wire = wire_bytes(dialect, vector)
    if dialect == "ascii":
        return wire.startswith(b"HELLO") or (wire.startswith(b"(") and wire.count(b",") == 2)
    try:
        body = msgpack.unpackb(wire[4:])
    except Exception:
        return False
    return isinstance(body, dict) and body.get("type") in ("hello", "welcome")


def make_session(dialect: str, vector: dict) -> Session:
    """A session ready for the vector: fresh for a handshake, else already running."""
    kind = Dialect.ASCII if dialect == "ascii" else Dialect.BINARY
    handshake = is_handshake(dialect, vector)
    if vector["direction"] == "robot_to_device":
        session = Session(Side.DEVICE)
        if not handshake:
            hello = b"HELLO 2\n" if kind is Dialect.ASCII else binary.encode(Hello())
            session.receive_data(hello, 0.0)
            assert isinstance(session.next_event(), Hello)
            session.send(Welcome())
        return session
    session = Session(Side.PEER, dialect=kind)
    session.send(Hello())
    if not handshake:
        welcome = b"(2, 0, 17)\n" if kind is Dialect.ASCII else binary.encode(Welcome())
        session.receive_data(welcome, 0.0)
        assert isinstance(session.next_event(), Welcome)
    assert session.state in (State.HANDSHAKE, State.RUNNING)
    return session


def drain(session: Session, outcomes: list) -> None:
    while True:
        try:
            event = session.next_event()
        except RemoteProtocolError as error:
            outcomes.append(("error", error.status))
            assert error.fatal == (session.state is State.CLOSED)
            continue
        if event is NEED_DATA:
            return
        if isinstance(event, ConnectionClosed):
            outcomes.append(("closed", event.status))
            return
        outcomes.append(("message", event.to_dict()))


def feed(session: Session, chunks: list[bytes]) -> list:
    outcomes: list = []
    for chunk in [*chunks, b""]:
        session.receive_data(chunk, 0.0)
        drain(session, outcomes)
        if outcomes and outcomes[-1][0] == "closed":
            break
    return outcomes


def expected_first(vector: dict) -> tuple:
    if vector["valid"]:
        return ("message", vector["message"])
    return ("error", Status(vector["error"]))


def assert_outcome(vector: dict, outcomes: list) -> None:
    assert outcomes[0] == expected_first(vector), outcomes
    assert outcomes[-1][0] == "closed", outcomes
    assert len(outcomes) == 2, outcomes


@pytest.mark.parametrize(("dialect", "vector"), ALL, ids=IDS)
def test_decoder_whole(dialect, vector):
    session = make_session(dialect, vector)
    assert_outcome(vector, feed(session, [wire_bytes(dialect, vector)]))


@pytest.mark.parametrize(("dialect", "vector"), ALL, ids=IDS)
def test_decoder_one_byte_at_a_time(dialect, vector):
    session = make_session(dialect, vector)
    wire = wire_bytes(dialect, vector)
    assert_outcome(vector, feed(session, [wire[i : i + 1] for i in range(len(wire))]))


def trailing_message(dialect: str, vector: dict) -> tuple[bytes, dict]:
    peer = vector["direction"] == "device_to_robot"
    message = Reply.safe(9, Status.SENSOR_STALE) if peer else REQUEST
    if dialect == "ascii":
        data = ascii.encode_tuple(message) if peer else ascii.encode_line(message)
    else:
        data = binary.encode(message)
    return data, message.to_dict()


# A truncated message is completed by whatever follows it: no trailing-data case for it.
TRAILABLE = [(d, v) for d, v in ALL if v["valid"] or Status(v["error"]) not in TRAILING_ERRORS]


@pytest.mark.parametrize(
    ("dialect", "vector"), TRAILABLE, ids=[f"{d}:{v['name']}" for d, v in TRAILABLE]
)
def test_decoder_with_trailing_data(dialect, vector):
    control = make_session(dialect, vector)
    control.receive_data(wire_bytes(dialect, vector), 0.0)
    drain(control, [])
    session = make_session(dialect, vector)
    trailing, trailing_dict = trailing_message(dialect, vector)
    outcomes = feed(session, [wire_bytes(dialect, vector) + trailing])
    assert outcomes[0] == expected_first(vector), outcomes
    if control.state is State.CLOSED:  # fatal error, bye or refusal: nothing more is read
        assert outcomes[1:] == [("closed", control.close_status)], outcomes
    elif control.state is State.HANDSHAKE:  # the device has not welcomed the peer yet
        assert outcomes[1] == ("error", Status.NOT_HANDSHAKEN), outcomes
    else:
        assert outcomes[1:] == [("message", trailing_dict), ("closed", Status.OK)], outcomes


def message_of(vector: dict):
    return binary.from_dict(vector["message"])


VALID = [(d, v) for d, v in ALL if v["valid"]]
CANONICAL = [(d, v) for d, v in VALID if v.get("canonical", True)]


@pytest.mark.parametrize(
    ("dialect", "vector"), CANONICAL, ids=[f"{d}:{v['name']}" for d, v in CANONICAL]
)
def test_encoder_output_equals_the_vector(dialect, vector):
    message = message_of(vector)
    if dialect == "binary":
        encoded = binary.encode(message)
    elif vector["direction"] == "robot_to_device":
        encoded = ascii.encode_line(message)
    else:
        encoded = ascii.encode_tuple(message)
    assert encoded == wire_bytes(dialect, vector)


@pytest.mark.parametrize(("dialect", "vector"), VALID, ids=[f"{d}:{v['name']}" for d, v in VALID])
def test_round_trip(dialect, vector):
    message = message_of(vector)
    if dialect == "binary":
        again = binary.decode(binary.encode(message)[4:])
    elif vector["direction"] == "robot_to_device":
        again = ascii.decode_line(ascii.encode_line(message)[:-1])
    else:
        again = ascii.decode_tuple(ascii.encode_tuple(message)[:-1])
    assert again == message
    assert again.to_dict() == vector["message"]


def test_the_vectors_cover_what_the_issue_asks():
    names = {v["name"] for v in ASCII}
    assert "request as to_str prints lists and poses" in names
    assert "reply with two waypoints" in names and "reply with no waypoint" in names
    assert "handshake" in names
    assert sum(not v["valid"] for v in ASCII if v["direction"] == "robot_to_device") >= 10
    assert {v["direction"] for v in BINARY} == {"robot_to_device", "device_to_robot"}


@pytest.mark.parametrize(
    ("encode", "message", "side"),
    [
        (ascii.encode_tuple, Hello(), "device"),
        (ascii.encode_tuple, REQUEST, "device"),
        (ascii.encode_line, Welcome(), "robot"),
    ],
)
def test_an_ascii_encoder_refuses_what_its_side_never_sends(encode, message, side):
    with pytest.raises(LocalProtocolError) as caught:
        encode(message)
    assert caught.value.status is Status.UNEXPECTED_MESSAGE
    assert f"{type(message).__name__} in ASCII" in str(caught.value)
    assert side in str(caught.value)
