"""The busy-polling selector (the same answers as the default one, it only sleeps later)
and the signal wait."""

from __future__ import annotations

import asyncio
import os
import selectors
import signal
import socket
import threading
import time

import pytest

from smartdevice.eventloop import BusyPollSelector, new_event_loop, wait_for_signal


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


def test_wait_for_signal_returns_the_signal_and_removes_its_handlers():
    async def scenario() -> tuple[int, bool, bool]:
        loop = asyncio.get_running_loop()
        loop.call_later(0.01, os.kill, os.getpid(), signal.SIGUSR2)
        signum = await wait_for_signal((signal.SIGUSR1, signal.SIGUSR2))
        # remove_signal_handler answers False when no handler is left to remove.
        return (
            signum,
            loop.remove_signal_handler(signal.SIGUSR1),
            loop.remove_signal_handler(signal.SIGUSR2),
        )

    assert asyncio.run(scenario()) == (signal.SIGUSR2, False, False)


def test_a_cancelled_wait_for_signal_removes_its_handlers():
    async def scenario() -> bool:
        loop = asyncio.get_running_loop()
        waiter = asyncio.ensure_future(wait_for_signal((signal.SIGUSR1,)))
        await asyncio.sleep(0.01)
        waiter.cancel()
        with pytest.raises(asyncio.CancelledError):
            await waiter
        return loop.remove_signal_handler(signal.SIGUSR1)

    assert asyncio.run(scenario()) is False
