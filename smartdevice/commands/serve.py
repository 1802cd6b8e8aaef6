"""``smartdevice serve``: run the device daemon until SIGINT, SIGTERM or SIGHUP.

    smartdevice serve [--config cell.yaml] [--host 0.0.0.0] [--port 50010]
                      [--sensor-port 50011] [--record flight.msgpack]

Signals: SIGINT, SIGTERM and SIGHUP end it gracefully (clients closed, the recording
flushed and closed; a SIGHUP ignored at start, as under ``nohup``, stays ignored).
SIGUSR1 closes the recording file, keeps it under its time and goes on in a new one
(without ``--record`` it is logged and ignored). With ``--workers`` the main process
takes these signals: the stop signals stop every worker, SIGUSR1 is logged; a worker
whose parent is killed outright closes gracefully on its own.

Prints one line to stdout once listening (``serving robot port HOST:PORT`` and, with a
skeleton stream, ``sensor port PORT``), so scripts can use ``--port 0``.

``--workers N`` runs N processes that share the robot port (SO_REUSEPORT; the kernel
spreads the connections), each with its own core: one Python process computes on one
core. Limits of this mode: no live skeleton stream (a camera's frames would reach one
worker only) and no recording; a monitor sees the cycles of its own worker; max_clients
applies per worker.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import logging
import multiprocessing
import os
import queue
import signal
import socket
import sys

from smartdevice.commands import integer_in, number_in, port_number
from smartdevice.config import CellConfig, SensorSource, load_config
from smartdevice.cpulatency import CPU_LATENCY_DEVICE, CpuLatencyError, CpuLatencyRequest
from smartdevice.device import Device
from smartdevice.errors import ServerError, SmartDeviceError
from smartdevice.eventloop import ROTATE_SIGNAL, STOP_SIGNALS, new_event_loop
from smartdevice.recording import Recorder, config_text_of
from smartdevice.server import DeviceServer


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``serve`` on the CLI's subparsers."""
    parser = subparsers.add_parser(
        "serve",
        help="run the device daemon (robot port, optional skeleton stream)",
        description=(
            "Serve robot controllers until SIGINT, SIGTERM or SIGHUP (each a graceful exit: "
            "clients closed, the recording flushed). SIGUSR1 starts a new recording file, "
            "the current one kept under its time. Exit status 0 after such an exit; 1 if "
            "the cell file, the recording or the port cannot be used (one line on stderr "
            "naming the file, key and reason); 2 on a usage error."
        ),
    )
    parser.add_argument("--config", help="cell file (YAML); default: the packaged UR5 cell")
    parser.add_argument("--host", help="address to listen on (default: network.host)")
    parser.add_argument(
        "--port", type=port_number, help="robot port (default: network.port; 0 = any)"
    )
    parser.add_argument(
        "--sensor-port",
        type=port_number,
        help="skeleton stream port (default: sensor.stream_port; 0 = any)",
    )
    parser.add_argument(
        "--record",
        metavar="FILE",
        help="flight recording (msgpack); a file already there is renamed, not overwritten",
    )
    parser.add_argument(
        "--record-max-mb",
        type=number_in(0.001, 1e6, unit="MB"),
        metavar="MB",
        help="start a new recording file (the full one renamed) at this size [MB]",
    )
    parser.add_argument(
        "--workers",
        type=integer_in(1),
        default=1,
        help="processes sharing the robot port (default 1)",
    )
    parser.set_defaults(func=run)
    return parser


logger = logging.getLogger(__name__)


#: Longest wait for the worker processes to listen [s]: each imports and builds its core.
WORKER_STARTUP_TIMEOUT = 60.0

#: Longest wait for the workers to exit after SIGTERM [s]: the whole exit fits in 2 s.
WORKER_EXIT_TIMEOUT = 1.8

#: What the ``--workers`` parent waits for: a stop signal ends every worker (each closes
#: its clients), SIGUSR1 is answered in the log. Unhandled, SIGHUP or SIGUSR1 would kill
#: the parent and leave the workers serving, orphaned.
_PARENT_SIGNALS = (*STOP_SIGNALS, ROTATE_SIGNAL)


class _ParentSignals:
    """The ``--workers`` parent's signals, caught whichever thread the kernel gives them to.

    Blocking them for ``sigwait`` blocks them in the calling thread only, and the parent
    has others (numpy's BLAS pool starts at import): a signal that arrived while the main
    thread was outside ``sigwait`` (logging the SIGUSR1 before) went to such a thread,
    whose default action killed the parent (exit -10) and orphaned the workers. A Python
    handler is process-wide, and the interpreter's wake-up file descriptor carries the
    signal's number to the main thread from any thread.
    """

    def __init__(self) -> None:
        self._read_fd, self._write_fd = os.pipe()
        os.set_blocking(self._write_fd, False)
        # SIGHUP ignored at start (nohup) stays ignored, as in a single process.
        ignored = signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
        self._signals = tuple(s for s in _PARENT_SIGNALS if not (ignored and s == signal.SIGHUP))
        self._previous = {s: signal.signal(s, self._note) for s in self._signals}
        self._previous_fd = signal.set_wakeup_fd(self._write_fd)

    @staticmethod
    def _note(signum: int, frame: object) -> None:
        """The Python-level handler: the wake-up fd already carries ``signum``."""

    def wait(self) -> int:
        """Block until one of the signals arrives; its number."""
        while True:
            data = os.read(self._read_fd, 1)
            if data and data[0] in self._signals:
                return data[0]

    def close(self) -> None:
        """Restore the handlers and the wake-up fd of before."""
        signal.set_wakeup_fd(self._previous_fd)
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        os.close(self._read_fd)
        os.close(self._write_fd)


async def serve(
    args: argparse.Namespace, config: CellConfig, ready: multiprocessing.Queue | None = None
) -> None:
    """Start on ``config``, announce (or report to the parent), serve until signalled."""
    loop = asyncio.get_running_loop()
    recorder = None
    if args.record:
        text = config_text_of(config.source)
        max_bytes = None if args.record_max_mb is None else int(args.record_max_mb * 1e6)
        recorder = Recorder(
            args.record, config.source, config.sensor.source, text, max_bytes=max_bytes
        )
    # From the start: SIGUSR1's default action would kill the daemon unflushed.
    loop.add_signal_handler(ROTATE_SIGNAL, _rotate, recorder)
    device = Device(config, now=loop.time(), recorder=recorder)
    # The arm model and imports are long-lived: keep them out of every later collection,
    # so a full collection in the middle of a cycle walks only the cycle's garbage.
    gc.freeze()
    server = DeviceServer(
        config,
        device,
        host=args.host,
        port=args.port,
        sensor_port=args.sensor_port,
        reuse_port=ready is not None,
    )
    await server.start()
    if ready is not None:
        ready.put(server.port)
        parent = multiprocessing.parent_process()
        if parent is not None:  # readable once the parent is gone
            loop.add_reader(parent.sentinel, _orphaned, loop, parent)
    else:
        sensor = f" sensor port {server.sensor_port}" if server.sensor_port else ""
        print(f"serving robot port {server.host}:{server.port}{sensor}", flush=True)
    await server.serve_until_signalled()


def _orphaned(loop: asyncio.AbstractEventLoop, parent: multiprocessing.process.BaseProcess) -> None:
    """A ``--workers`` worker whose parent is gone: SIGTERM to itself, the graceful close.

    A parent killed outright (SIGKILL, a crash) cannot stop its workers, and left alone
    they would go on serving the port, so that a restarted daemon finds it taken.
    """
    loop.remove_reader(parent.sentinel)
    logger.warning("the --workers parent (pid %d) is gone: stopping this worker", parent.pid)
    os.kill(os.getpid(), signal.SIGTERM)


def _rotate(recorder: Recorder | None) -> None:
    """SIGUSR1: a new recording file (logged by the recorder), or a note that none runs."""
    if recorder is None:
        logger.warning("SIGUSR1 received: no recording to rotate (serve runs without --record)")
        return
    logger.info("SIGUSR1 received: starting a new recording file")
    recorder.rotate()


def _run_loop(
    args: argparse.Namespace, config: CellConfig, ready: multiprocessing.Queue | None = None
) -> None:
    """``serve`` on the event loop the cell file asks for (``network.busy_poll``)."""
    busy_poll = config.network.busy_poll
    with asyncio.Runner(loop_factory=lambda: new_event_loop(busy_poll)) as runner:
        runner.run(serve(args, config, ready))


def _worker(args: argparse.Namespace, ready: multiprocessing.Queue, log_level: int) -> None:
    """One worker process of ``--workers N`` (spawned: imports and builds its own core)."""
    logging.basicConfig(
        level=log_level, format="%(asctime)s %(levelname)s %(processName)s %(name)s: %(message)s"
    )
    try:
        _run_loop(args, load_config(args.config), ready)
    except SmartDeviceError as error:
        ready.put(str(error))


def _bind_error(host: str, port: int, error: OSError) -> ServerError:
    """``error`` of binding ``(host, port)``, worded as a single process's server words
    it (asyncio's message), so that ``--workers`` does not change what the log says."""
    if isinstance(error, socket.gaierror):
        return ServerError(f"cannot listen on {host}: {error.strerror}")
    reason = (error.strerror or str(error)).lower()
    return ServerError(
        f"cannot listen on {host}: error while attempting to bind on address "
        f"{(host, port)!r}: {reason}"
    )


def _reserve_port(host: str, port: int) -> socket.socket:
    """The robot port of ``--workers``, held until the workers listen on it: a socket
    bound with SO_REUSEPORT (never listening, so it takes no clients; port 0 picks one
    free port for all workers). ServerError if the address is in use, as a single
    process's bind would say, even if its listeners share it with SO_REUSEPORT.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        # SO_REUSEPORT alone would join another daemon's workers on this port without a
        # word, and the kernel would then split the robots between two daemons. So the
        # address is first bound as a single process binds it (asyncio: SO_REUSEADDR, so
        # an earlier run's connections in TIME_WAIT do not count; IPv6 only on an IPv6
        # address), which fails if anyone listens there. It must be closed before the
        # probe binds: the probe and the workers could not share the port with it.
        with socket.socket(family) as check:
            check.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if family == socket.AF_INET6:
                check.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            check.bind((host, port))
            port = check.getsockname()[1]  # port 0: the free port found, for the probe
        # From here the probe holds the port: the probe has no SO_REUSEADDR, so another
        # daemon's check fails on it too. Only a second daemon checking in the
        # microseconds between the two binds could still get in.
        probe = socket.socket(family)
    except OSError as error:
        raise _bind_error(host, port, error) from None
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        probe.bind((host, port))
    except OSError as error:
        probe.close()
        raise _bind_error(host, port, error) from None
    return probe


def _run_workers(args: argparse.Namespace, config: CellConfig) -> int:
    """Spawn the workers on one shared port, wait for a signal, stop them."""
    if config.sensor.source == SensorSource.STREAM or args.record:
        print(
            "smartdevice serve: --workers > 1 works with sensor.source none or playback and "
            "without --record",
            file=sys.stderr,
        )
        return 2
    host = args.host if args.host is not None else config.network.host
    port = args.port if args.port is not None else config.network.port
    probe = _reserve_port(host, port)
    args.port = probe.getsockname()[1]
    context = multiprocessing.get_context("spawn")
    ready = context.Queue()
    level = logging.getLogger().getEffectiveLevel()
    workers = [
        context.Process(target=_worker, args=(args, ready, level), name=f"worker-{i}")
        for i in range(args.workers)
    ]
    # Caught before the first worker starts: from then on a stop signal must reach them.
    signals = _ParentSignals()
    for worker in workers:
        worker.start()
    try:
        for _ in workers:
            answer = ready.get(timeout=WORKER_STARTUP_TIMEOUT)
            if not isinstance(answer, int):
                print(f"smartdevice serve: a worker failed: {answer}", file=sys.stderr)
                return 1
        probe.close()
        print(f"serving robot port {host}:{args.port} with {args.workers} workers", flush=True)
        while (signum := signals.wait()) == ROTATE_SIGNAL:
            logger.warning("SIGUSR1 received: no recording to rotate (--workers records none)")
        logger.info("%s received: stopping the workers", signal.Signals(signum).name)
        return 0
    except queue.Empty:
        print("smartdevice serve: the workers did not start", file=sys.stderr)
        return 1
    finally:
        for worker in workers:
            if worker.is_alive():
                worker.terminate()  # SIGTERM: each worker closes its clients and exits
        for worker in workers:
            worker.join(timeout=WORKER_EXIT_TIMEOUT / len(workers))
            if worker.is_alive():
                worker.kill()
        probe.close()
        signals.close()


def hold_cpu_wakeup_latency(
    config: CellConfig, path: str = CPU_LATENCY_DEVICE
) -> CpuLatencyRequest | None:
    """The cell's ``network.cpu_wakeup_latency`` request, held; None when the cell asks
    for none or it cannot be had (logged: the device serves on, only slower to wake).
    """
    limit = config.network.cpu_wakeup_latency
    if limit is None:
        return None
    try:
        request = CpuLatencyRequest(limit, path)
    except CpuLatencyError as error:
        logger.warning(
            "network.cpu_wakeup_latency: %s; serving without the limit (run as root, or "
            "give the daemon's user write access to %s)",
            error,
            path,
        )
        return None
    logger.info("holding a CPU wake-up latency limit of %d us (%s)", request.microseconds, path)
    return request


def run(args: argparse.Namespace) -> int:
    """Entry point of ``smartdevice serve``."""
    latency = None
    try:
        # Held by this process for the whole service, workers included: the limit is
        # the machine's.
        config = load_config(args.config)
        latency = hold_cpu_wakeup_latency(config)
        if args.workers > 1:
            return _run_workers(args, config)
        _run_loop(args, config)
    except SmartDeviceError as error:
        print(f"smartdevice serve: {error}", file=sys.stderr)
        return 1
    finally:
        if latency is not None:
            latency.close()
    return 0
