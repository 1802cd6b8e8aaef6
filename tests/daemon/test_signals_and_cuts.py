"""Signals a service manager or an operator sends, truncated recordings, honest counts.

``serve --record`` as a real process with a robot doing cycles: SIGHUP, SIGINT and
SIGTERM end it with every answered cycle in the recording; SIGUSR1 starts a new file
and loses none. ``replay`` on files cut at several offsets says where, with exit 3.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import pytest
from daemon_helpers import AsciiRobot, end_process_group, make_config, request_line, running

from protocol import ascii
from protocol.status import Status
from smartdevice.cli import main
from smartdevice.recording import FLUSH_EVERY, Recorder, read_records

ROOT = Path(__file__).resolve().parents[2]

#: Cycles a robot does before the signal: fewer than FLUSH_EVERY records and more than
#: the file's 8 kB buffer, so the last few reach the disk only if the daemon flushes on
#: the way out (killed by SIGHUP, it lost 4 of these 20).
CYCLES = 20

#: Longest wait for the daemon to act on a signal [s] (exit, or a new file): generous,
#: the VM's speed varies; polled in bounded steps.
SIGNAL_TIMEOUT = 10.0

#: replay's exit status for a truncated file (``smartdevice.commands.replay``).
EXIT_TRUNCATED = 3


def cycles_of(path: Path) -> list[int]:
    """The seq of every cycle record in ``path``."""
    return [r["request"]["seq"] for r in read_records(path) if r["kind"] == "cycle"]


def start_serve(
    tmp_path: Path, *extra: str, env: dict[str, str] | None = None
) -> tuple[subprocess.Popen, int]:
    """A ``serve`` process on port 0 (``extra`` options, ``env`` added) and its robot port."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    command = [sys.executable, "-m", "smartdevice", "-v", "serve", "--port", "0", *extra]
    process = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        start_new_session=True,  # its own process group: stop() ends any orphaned worker
    )
    line = process.stdout.readline()
    assert line.startswith("serving robot port 127.0.0.1:"), (line, process.stderr.read())
    return process, int(line.split(":")[1].split()[0])


def do_cycles(robot: socket.socket, reader, seqs: range) -> None:
    """Cycles as the robot's script does them: each answered before the next."""
    for seq in seqs:
        robot.sendall(request_line(seq))
        assert reader.readline().startswith(f"({seq}, 0, ".encode())


def wait_until(condition, what: str) -> None:
    """Poll ``condition`` until it holds (bounded in steps and time)."""
    deadline = time.monotonic() + SIGNAL_TIMEOUT
    for _ in range(int(SIGNAL_TIMEOUT / 0.01)):
        if condition():
            return
        if time.monotonic() > deadline:
            break
        time.sleep(0.01)
    pytest.fail(f"never happened: {what}")


@pytest.mark.parametrize("signum", [signal.SIGHUP, signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_ends_serve_with_every_answered_cycle_recorded(tmp_path, signum):
    path = tmp_path / "flight.msgpack"
    process, port = start_serve(tmp_path, "--record", str(path))
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=5) as robot:
            reader = robot.makefile("rb")
            robot.sendall(b"HELLO 2\n")
            assert reader.readline() == b"(2, 0, 17)\n"
            do_cycles(robot, reader, range(CYCLES))
            process.send_signal(signum)
            assert process.wait(timeout=SIGNAL_TIMEOUT) == 0
            assert reader.readline() == b""  # the daemon closed the robot's connection
    finally:
        err = end_process_group(process)
    assert "Traceback" not in err
    assert f"{signal.Signals(signum).name} received" in err
    assert cycles_of(path) == list(range(CYCLES))
    assert main(["replay", str(path)]) == 0


def test_sigusr1_starts_a_new_recording_file_and_loses_no_cycle(tmp_path):
    path = tmp_path / "flight.msgpack"
    process, port = start_serve(tmp_path, "--record", str(path))

    def kept() -> list[Path]:
        return sorted(p for p in tmp_path.iterdir() if p != path)

    try:
        with socket.create_connection(("127.0.0.1", port), timeout=5) as robot:
            reader = robot.makefile("rb")
            robot.sendall(b"HELLO 2\n")
            assert reader.readline() == b"(2, 0, 17)\n"
            do_cycles(robot, reader, range(0, 10))
            process.send_signal(signal.SIGUSR1)
            wait_until(lambda: len(kept()) == 1, "a kept recording after SIGUSR1")
            # The kept file is complete the moment it appears under its new name.
            assert cycles_of(kept()[0]) == list(range(0, 10))
            do_cycles(robot, reader, range(10, 15))
            process.send_signal(signal.SIGUSR1)
            wait_until(lambda: len(kept()) == 2, "a second kept recording")
            do_cycles(robot, reader, range(15, 20))
            assert process.poll() is None  # SIGUSR1 never ends the daemon
            process.send_signal(signal.SIGHUP)
            assert process.wait(timeout=SIGNAL_TIMEOUT) == 0
    finally:
        err = end_process_group(process)
    assert "Traceback" not in err and err.count("SIGUSR1 received") == 2
    files = [*kept(), path]
    assert [seq for f in files for seq in cycles_of(f)] == list(range(CYCLES))
    assert all(next(iter(read_records(f)))["kind"] == "header" for f in files)
    assert all(main(["replay", str(f)]) == 0 for f in files)


def test_sigusr1_without_a_recording_is_logged_and_serving_goes_on(tmp_path):
    process, port = start_serve(tmp_path)
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=5) as robot:
            reader = robot.makefile("rb")
            robot.sendall(b"HELLO 2\n")
            assert reader.readline() == b"(2, 0, 17)\n"
            process.send_signal(signal.SIGUSR1)
            do_cycles(robot, reader, range(5))
            process.send_signal(signal.SIGTERM)
            assert process.wait(timeout=SIGNAL_TIMEOUT) == 0
    finally:
        err = end_process_group(process)
    assert "SIGUSR1 received: no recording to rotate" in err and "Traceback" not in err


def test_workers_take_sighup_and_sigusr1_without_orphans(tmp_path):
    process, port = start_serve(tmp_path, "--workers", "2")
    try:
        process.send_signal(signal.SIGUSR1)
        with socket.create_connection(("127.0.0.1", port), timeout=5) as robot:
            reader = robot.makefile("rb")
            robot.sendall(b"HELLO 2\n")
            assert reader.readline() == b"(2, 0, 17)\n"
            do_cycles(robot, reader, range(3))
            process.send_signal(signal.SIGHUP)
            assert process.wait(timeout=SIGNAL_TIMEOUT) == 0
            assert reader.readline() == b""  # its worker said goodbye and closed
    finally:
        err = end_process_group(process)
    assert "no recording to rotate" in err and "Traceback" not in err
    with pytest.raises(OSError):  # no worker left on the port
        socket.create_connection(("127.0.0.1", port), timeout=5).close()


def thread_kill(pid: int, tid: int, signum: int) -> None:
    """Send ``signum`` to one thread ``tid`` of process ``pid`` (Linux tgkill)."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.tgkill(pid, tid, signum) != 0:
        raise OSError(ctypes.get_errno(), f"tgkill({pid}, {tid}, {signum})")


def wait_taken(pid: int, tid: int, signum: int) -> None:
    """Wait until thread ``tid`` of ``pid`` has taken its pending ``signum`` (at most
    ``SIGNAL_TIMEOUT``), or until the thread is gone (a default action killed it).

    A signal sent to one thread waits for that thread to run: on a loaded machine a
    BLAS thread spinning for the CPU took it only after the next signal was sent.
    """
    bit = 1 << (signum - 1)
    deadline = time.monotonic() + SIGNAL_TIMEOUT
    while time.monotonic() < deadline:
        try:
            status = Path(f"/proc/{pid}/task/{tid}/status").read_text()
        except OSError:
            return  # the thread (or the whole process) is gone
        pending = next(line for line in status.splitlines() if line.startswith("SigPnd:"))
        if not int(pending.split()[1], 16) & bit:
            return
        time.sleep(0.01)
    raise AssertionError(f"thread {tid} of {pid} did not take signal {signum}")


def test_workers_parent_takes_a_signal_on_any_of_its_threads(tmp_path):
    # A process-directed signal goes to any thread that does not block it. The parent
    # blocked its signals for sigwait in the main thread only, so one that arrived while
    # the main thread was outside sigwait (under load: between announcing the port and
    # waiting) went to numpy's BLAS thread, and killed the parent (exit -10) with its
    # workers left serving: seen as an intermittent hang of the test above. tgkill
    # sends the signal to such a thread on purpose.
    # Two BLAS threads whatever the machine's cores: the parent then has another thread.
    process, port = start_serve(tmp_path, "--workers", "2", env={"OPENBLAS_NUM_THREADS": "2"})
    try:
        others = [int(t) for t in os.listdir(f"/proc/{process.pid}/task")]
        others.remove(process.pid)
        assert others, "the parent has no thread besides its main one (OPENBLAS_NUM_THREADS?)"
        for tid in others:
            thread_kill(process.pid, tid, signal.SIGUSR1)
            wait_taken(process.pid, tid, signal.SIGUSR1)
        with socket.create_connection(("127.0.0.1", port), timeout=5) as robot:
            reader = robot.makefile("rb")
            robot.sendall(b"HELLO 2\n")
            assert reader.readline() == b"(2, 0, 17)\n"
            do_cycles(robot, reader, range(3))
        with contextlib.suppress(ProcessLookupError):  # dead already: the exit says how
            thread_kill(process.pid, others[0], signal.SIGTERM)
        assert process.wait(timeout=SIGNAL_TIMEOUT) == 0
    finally:
        err = end_process_group(process)
    assert err.count("no recording to rotate") == len(others) and "Traceback" not in err
    assert "SIGTERM received: stopping the workers" in err
    with pytest.raises(OSError):  # no worker left on the port
        socket.create_connection(("127.0.0.1", port), timeout=5).close()


def children_of(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            with contextlib.suppress(OSError):  # gone meanwhile
                stat = Path(f"/proc/{entry}/stat").read_text()
                if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                    found.append(int(entry))
    return found


def refuses(port: int) -> bool:
    """Whether nothing listens on ``port`` any more."""
    try:
        socket.create_connection(("127.0.0.1", port), timeout=5).close()
    except OSError:
        return True
    return False


def test_workers_stop_when_their_parent_is_killed_outright(tmp_path):
    # A parent killed with SIGKILL cannot stop its workers: left alone they went on
    # serving the port for ever, and a restarted daemon found it taken.
    process, port = start_serve(tmp_path, "--workers", "2")
    try:
        workers = [c for c in children_of(process.pid) if "spawn_main" in cmdline(c)]
        assert len(workers) == 2, workers
        process.kill()
        assert process.wait(timeout=SIGNAL_TIMEOUT) == -signal.SIGKILL
        wait_until(lambda: refuses(port), "the port free after the parent's SIGKILL")
    finally:
        err = end_process_group(process)
    assert err.count("parent (pid") == 2 and "Traceback" not in err, err


def cmdline(pid: int) -> str:
    """The command line of ``pid`` ("" once it is gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


# ------------------------------------------------------------------ truncated recordings


@pytest.fixture(scope="module")
def recording(tmp_path_factory, core) -> tuple[Path, list[int]]:
    """A real recording of 6 cycles and the byte offset where each record ends."""
    path = tmp_path_factory.mktemp("cut") / "flight.msgpack"

    async def scenario():
        async with running(make_config(), core, record=str(path)) as server:
            robot = await AsciiRobot.connect(server.port)
            for seq in range(6):
                answer = ascii.decode_tuple((await robot.exchange(request_line(seq)))[:-1])
                assert (answer.seq, answer.status) == (seq, Status.OK)
            await robot.close()

    asyncio.run(scenario())
    ends, unpacker = [], msgpack.Unpacker(raw=False)
    unpacker.feed(path.read_bytes())
    for _ in unpacker:
        ends.append(unpacker.tell())
    return path, ends


@pytest.mark.parametrize("where", ["header+1", "header-1", "cycle-middle", "last-1"])
def test_replay_says_where_a_cut_file_ends_and_exits_3(recording, tmp_path, capsys, where):
    path, ends = recording
    data = path.read_bytes()
    assert ends[-1] == len(data) and len(ends) > 8  # header, session, cycles, close
    cycle_record = len(ends) // 2
    offset = {
        "header+1": 1,
        "header-1": ends[0] - 1,
        "cycle-middle": (ends[cycle_record - 1] + ends[cycle_record]) // 2,
        "last-1": len(data) - 1,
    }[where]
    cut = tmp_path / "cut.msgpack"
    cut.write_bytes(data[:offset])
    assert main(["replay", str(cut)]) == EXIT_TRUNCATED
    out, err = capsys.readouterr()
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert f"{cut}: truncated at byte {offset}" in err
    if where.startswith("header"):
        assert "inside the header: nothing to replay" in err and out == ""
        assert "empty recording" not in err
    else:
        complete = max(e for e in ends if e <= offset)
        assert f"the record from byte {complete} is incomplete" in err
        assert "0 differences" in out


def test_replay_json_carries_the_cut(recording, tmp_path, capsys):
    path, ends = recording
    cut = tmp_path / "cut.msgpack"
    cut.write_bytes(path.read_bytes()[: ends[-1] - 2])
    assert main(["replay", "--json", str(cut)]) == EXIT_TRUNCATED
    out, _ = capsys.readouterr()
    report = json.loads(out)
    assert (report["truncated_at"], report["complete_bytes"]) == (ends[-1] - 2, ends[-2])


def test_a_whole_recording_and_an_empty_file_are_not_truncated(recording, tmp_path, capsys):
    path, _ = recording
    assert main(["replay", str(path)]) == 0
    assert "truncated" not in capsys.readouterr().err
    empty = tmp_path / "empty.msgpack"
    empty.touch()
    assert main(["replay", str(empty)]) == 1
    assert "empty recording" in capsys.readouterr().err


def test_replay_help_documents_the_truncated_exit_status(capsys):
    with pytest.raises(SystemExit):
        main(["replay", "--help"])
    assert f"{EXIT_TRUNCATED} if the file is truncated" in " ".join(capsys.readouterr().out.split())


# ------------------------------------------------------------------ honest counts


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs Linux's /dev/full")
def test_a_stopped_recording_counts_only_what_reached_the_file(caplog):
    with caplog.at_level(logging.ERROR, logger="smartdevice.recording"):
        recorder = Recorder("/dev/full", "<defaults>", "none")
        for seq in range(2 * FLUSH_EVERY):
            recorder.write({"kind": "error", "at": 0.0, "peer": "p", "status": 10, "seq": seq})
    [message] = [r.getMessage() for r in caplog.records]
    # The header and FLUSH_EVERY - 1 records were buffered; the first flush failed.
    assert "recording stopped after 0 records written" in message
    assert f"({FLUSH_EVERY} buffered ones lost)" in message
    assert recorder.flushed == 0


def test_rotate_keeps_the_file_complete_and_starts_a_new_one(tmp_path):
    path = tmp_path / "flight.msgpack"
    recorder = Recorder(path, "<defaults>", "none")
    for i in range(3):
        recorder.write({"kind": "error", "at": float(i), "peer": "p", "status": 10})
    kept = recorder.rotate()
    recorder.write({"kind": "error", "at": 9.0, "peer": "p", "status": 10})
    recorder.close()
    assert kept is not None and kept == recorder.kept[0] and kept != path
    assert [r["kind"] for r in read_records(kept)] == ["header", "error", "error", "error"]
    assert [r["kind"] for r in read_records(path)] == ["header", "error"]
    assert recorder.flushed == recorder.records == 6


def test_sighup_ignored_at_start_stays_ignored_as_under_nohup(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(
        [sys.executable, "-m", "smartdevice", "serve", "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path,
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN),
    )  # fmt: skip
    try:
        line = process.stdout.readline()
        port = int(line.split(":")[1].split()[0])
        process.send_signal(signal.SIGHUP)
        with socket.create_connection(("127.0.0.1", port), timeout=5) as robot:
            reader = robot.makefile("rb")
            robot.sendall(b"HELLO 2\n")
            assert reader.readline() == b"(2, 0, 17)\n"
            do_cycles(robot, reader, range(3))
        assert process.poll() is None
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=SIGNAL_TIMEOUT) == 0
    finally:
        err = end_process_group(process)
    assert "SIGHUP received" not in err and "Traceback" not in err
