"""The busy-polling selector: the same answers as the default one, it only sleeps later."""

from __future__ import annotations

import asyncio
import selectors
import socket
import threading
import time

import pytest

from smartdevice.eventloop import BusyPollSelector, new_event_loop


@pytest.fixture
def pair():
    """A connected socket pair, our end registered for reading."""
    ours, theirs = socket.socketpair()
    selector = BusyPollSelector(0.005)
    selector.register(ours, selectors.EVENT_READ)
    yield selector, ours, theirs
    selector.close()
    ours.close()
    theirs.close()


def test_nothing_ready_times_out_after_the_timeout(pair):
    selector, _, _ = pair
    start = time.monotonic()
    assert selector.select(0.02) == []
    assert time.monotonic() - start >= 0.02 - 1e-3  # epoll rounds to whole milliseconds
    assert selector.select(0) == []


def test_ready_data_is_reported_while_polling_and_after_blocking(pair):
    selector, ours, theirs = pair
    theirs.send(b"x")
    (key, mask), *rest = selector.select(None)
    assert key.fileobj is ours and mask == selectors.EVENT_READ and rest == []
    ours.recv(1)
    # Data that comes after the busy period is found by the blocking select.
    timer = threading.Timer(0.03, theirs.send, args=(b"y",))
    timer.start()
    try:
        events = selector.select(2.0)
    finally:
        timer.join()
    assert [key.fileobj for key, _ in events] == [ours]


def test_the_loop_factory_runs_coroutines_and_timers():
    assert not isinstance(getattr(new_event_loop(0.0), "_selector", None), BusyPollSelector)
    loop = new_event_loop(0.002)
    try:
        assert isinstance(loop._selector, BusyPollSelector)  # type: ignore[attr-defined]

        async def nap() -> float:
            start = loop.time()
            await asyncio.sleep(0.01)
            return loop.time() - start

        assert loop.run_until_complete(nap()) >= 0.01 - 1e-3
    finally:
        loop.close()
