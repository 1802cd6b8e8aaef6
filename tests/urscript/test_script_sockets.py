"""URScript sockets against real asyncio servers on loopback (port 0).

Fast mode is lockstep: a read waits for real bytes without moving simulated time, a
timeout costs its length in simulated time, a refused ``socket_open`` costs UR's 2 s.
"""

from __future__ import annotations

import asyncio
import math
import socket
import struct

from tools.fakeur.builtins.sockets import SOCKET_OPEN_TIMEOUT
from tools.fakeur.interpreter import STEP_CB3, Interpreter
from tools.fakeur.still_arm import StillArm

#: Wall time a timed-out read waits here [s]: loopback bytes arrive well within it, and
#: the interpreter's own 2 s (FAST_MODE_MIN_WALL_WAIT) would be each timeout's cost.
READ_WALL_WAIT = 0.5


def _program(body: str, port: int) -> str:
    lines = [f"  {line}" if line else "" for line in body.strip("\n").splitlines()]
    text = "\n".join(lines).replace("PORT", str(port))
    return f"def main():\n{text}\nend\n"


def _exchange(handler, body: str, **options):
    """Serve ``handler`` on loopback, run ``body`` against it; (result, lines)."""

    async def scenario():
        writers = []

        async def tracked(reader, writer):
            writers.append(writer)
            try:
                await handler(reader, writer)
            finally:
                writer.close()

        server = await asyncio.start_server(tracked, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        lines: list[str] = []
        interpreter = Interpreter.from_source(
            _program(body, port), "<sockets>", StillArm(), on_textmsg=lines.append, **options
        )
        try:
            result = await asyncio.wait_for(interpreter.run(), 20)
        finally:
            server.close()
            for writer in writers:
                writer.close()
            await server.wait_closed()
        return result, lines

    return asyncio.run(scenario())


def test_a_reply_split_over_packets_is_read_whole_without_simulated_time():
    received = []

    async def handler(reader, writer):
        received.append(await reader.readline())
        writer.write(b"(1.5, 2")
        await writer.drain()
        await asyncio.sleep(0.05)
        writer.write(b", -3)\n")
        await writer.drain()
        await reader.read()  # until the robot closes

    result, lines = _exchange(
        handler,
        """
textmsg(socket_open("127.0.0.1", PORT))
socket_send_line("hello")
r = socket_read_ascii_float(3)
textmsg(r)
socket_close()
""",
    )
    assert result.status == "finished", result.error
    assert lines == ["True", "[3, 1.5, 2, -3]"]
    assert received == [b"hello\n"]
    assert result.frames == 0  # lockstep: waiting for the peer is not simulated time


def test_a_read_timeout_returns_zero_and_nans_and_costs_its_timeout():
    async def handler(reader, writer):
        await reader.read()

    result, lines = _exchange(
        handler,
        """
socket_open("127.0.0.1", PORT, "dev")
r = socket_read_ascii_float(2, "dev", 0.3)
textmsg(r)
textmsg(r[0] == 0)
""",
        fast_read_wall_wait=READ_WALL_WAIT,
    )
    assert lines == ["[0, nan, nan]", "True"]
    assert result.frames == math.ceil(0.3 / STEP_CB3)


def test_bytes_received_before_a_timeout_are_kept_for_the_next_read():
    async def handler(reader, writer):
        writer.write(b"(1, 2")
        await writer.drain()
        await reader.readline()  # the robot asks for the rest
        writer.write(b")\n")
        await writer.drain()
        await reader.read()

    _, lines = _exchange(
        handler,
        """
socket_open("127.0.0.1", PORT)
textmsg(socket_read_ascii_float(2, "socket_0", 0.1))
socket_send_line("more")
textmsg(socket_read_ascii_float(2, "socket_0", 2))
""",
        fast_read_wall_wait=READ_WALL_WAIT,
    )
    assert lines == ["[0, nan, nan]", "[2, 1, 2]"]


def test_the_server_closing_makes_reads_fail_at_once():
    async def handler(reader, writer):
        writer.close()

    result, lines = _exchange(
        handler,
        """
textmsg(socket_open("127.0.0.1", PORT))
textmsg(socket_read_ascii_float(1, "socket_0", 5))
textmsg(socket_read_line("socket_0", 5))
textmsg(str_len(socket_read_string("socket_0", timeout=5)))
""",
    )
    assert lines == ["True", "[0, nan]", "", "0"]
    assert result.frames == 0


def test_socket_open_to_a_closed_port_returns_false_after_two_simulated_seconds():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        closed_port = probe.getsockname()[1]
    lines: list[str] = []
    source = f'def main():\n  textmsg(socket_open("127.0.0.1", {closed_port}))\nend\n'
    interpreter = Interpreter.from_source(source, "<open>", StillArm(), on_textmsg=lines.append)
    result = asyncio.run(interpreter.run())
    assert lines == ["False"]
    assert result.frames == round(SOCKET_OPEN_TIMEOUT / STEP_CB3)


def test_sends_use_urs_encodings():
    received = []
    expected = b"abc" + struct.pack(">ii", 258, -2) + b"\x07" + b"x\n" + b"[1, 2]"

    async def handler(reader, writer):
        received.append(await reader.readexactly(len(expected)))

    _, lines = _exchange(
        handler,
        """
socket_open("127.0.0.1", PORT)
socket_send_string("abc")
socket_send_int(258)
socket_send_int(-2)
socket_send_byte(7)
socket_send_line("x")
textmsg(socket_send_string([1, 2]))
textmsg(socket_send_string("x", "not_open"))
sleep(0.05)
""",
    )
    assert received == [expected]
    assert lines == ["True", "False"]


def test_binary_integers_and_byte_lists():
    async def handler(reader, writer):
        writer.write(struct.pack(">3i", 1, -2, 3) + bytes([9, 8]))
        await writer.drain()
        await reader.read()

    _, lines = _exchange(
        handler,
        """
socket_open("127.0.0.1", PORT)
textmsg(socket_read_binary_integer(3))
textmsg(socket_read_byte_list(2))
textmsg(socket_read_binary_integer(2, "socket_0", 0.05))
textmsg(socket_read_byte_list(1, "socket_0", 0.05))
""",
        fast_read_wall_wait=READ_WALL_WAIT,
    )
    assert lines == ["[3, 1, -2, 3]", "[2, 9, 8]", "[0, -1, -1]", "[0]"]


def test_strings_lines_prefixes_and_suffixes():
    async def handler(reader, writer):
        writer.write(b"first line\r\nnoise<msg>payload</msg>tail\\tend\n")
        await writer.drain()
        await reader.read()

    _, lines = _exchange(
        handler,
        """
socket_open("127.0.0.1", PORT)
textmsg(socket_read_line())
textmsg(socket_read_string(prefix="<msg>", suffix="</msg>"))
textmsg(socket_read_string(suffix="\\n", interpret_escape=True))
""",
    )
    assert lines == ["first line", "payload", "tail\tend"]


def test_a_reply_with_the_wrong_count_or_a_non_number_fails():
    async def handler(reader, writer):
        writer.write(b"(1, 2, 3)\n(1, x)\n(4, 5)\n")
        await writer.drain()
        await reader.read()

    _, lines = _exchange(
        handler,
        """
socket_open("127.0.0.1", PORT)
textmsg(socket_read_ascii_float(2))
textmsg(socket_read_ascii_float(2))
textmsg(socket_read_ascii_float(2))
""",
    )
    assert lines == ["[0, nan, nan]", "[0, nan, nan]", "[2, 4, 5]"]


def test_reads_on_a_socket_that_was_never_opened_fail_at_once(run):
    result, lines = run(
        'def main():\n  textmsg(socket_read_ascii_float(2, "none", 1))\n'
        '  textmsg(socket_read_line("none"))\nend\n'
    )
    assert lines == ["[0, nan, nan]", ""]
    assert result.frames == 0


def test_a_lockstep_exchange_per_frame():
    cycles = 20

    async def handler(reader, writer):
        while line := await reader.readline():
            seq = int(line.decode().split(",")[0])
            writer.write(f"({seq}, {seq * 0.5:.3f})\n".encode())
            await writer.drain()

    result, lines = _exchange(
        handler,
        f"""
socket_open("127.0.0.1", PORT)
seq = 0
good = 0
while seq < {cycles}:
  socket_send_line(str_cat(seq, ",request"))
  r = socket_read_ascii_float(2)
  if r[0] == 2 and r[1] == seq and r[2] == seq * 0.5:
    good = good + 1
  end
  seq = seq + 1
  sync()
end
textmsg(good)
""",
    )
    assert lines == [str(cycles)]
    assert result.frames == cycles


def test_in_realtime_mode_other_threads_run_while_a_read_waits():
    async def handler(reader, writer):
        await asyncio.sleep(0.1)
        writer.write(b"(7)\n")
        await writer.drain()
        await reader.read()

    result, lines = _exchange(
        handler,
        """
global ticks = 0
thread ticker():
  while True:
    ticks = ticks + 1
    sync()
  end
end
socket_open("127.0.0.1", PORT)
run ticker()
r = socket_read_ascii_float(1, "socket_0", 5)
textmsg(r)
textmsg(ticks > 0)
""",
        realtime=True,
    )
    assert lines == ["[1, 7]", "True"]
    assert result.frames > 0


def test_a_read_with_timeout_zero_waits_for_the_data_while_other_threads_run():
    # A timeout of 0 or less reads until the read completes: UR's
    # external_control.urscript starts with such a read ("First read is blocking").
    async def handler(reader, writer):
        await reader.readline()
        await asyncio.sleep(0.5)  # well past the fast mode's wall wait below
        writer.write((42).to_bytes(4, "big"))
        await writer.drain()
        await reader.read()

    result, lines = _exchange(
        handler,
        """
global frames = 0
thread counter():
  while True:
    frames = frames + 1
    sync()
  end
end
socket_open("127.0.0.1", PORT)
t = run counter()
socket_send_line("go")
textmsg(socket_read_binary_integer(1, timeout=0))
textmsg(frames > 0)
kill t
""",
        fast_read_wall_wait=0.05,
    )
    assert result.error is None, result.error and result.error.render()
    assert lines == ["[1, 42]", "True"]
