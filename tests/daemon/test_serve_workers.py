"""``smartdevice serve --workers N`` and a robot port someone else has: the same one-line
error and exit status as a single process, never a second daemon on the port."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def serve(*options: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "smartdevice", "serve", *options],
        capture_output=True, text=True, timeout=60, env=ENV,
    )  # fmt: skip


def test_a_port_in_use_reads_the_same_with_and_without_workers():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        single = serve("--port", port)
        workers = serve("--port", port, "--workers", "2")
    expected = (
        f"smartdevice serve: cannot listen on 127.0.0.1: error while attempting to bind on "
        f"address ('127.0.0.1', {port}): address already in use\n"
    )
    assert (single.returncode, single.stdout, single.stderr) == (1, "", expected)
    assert (workers.returncode, workers.stdout, workers.stderr) == (1, "", expected)
