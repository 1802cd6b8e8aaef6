"""Cells at scale (issue 18 item 3): serial, --jobs and a Dask LocalCluster agree."""

from __future__ import annotations

import sys

import pytest
from distributed import LocalCluster

from tools.bench.__main__ import main
from tools.bench.jobs import (
    NO_DISTRIBUTED,
    CellJob,
    JobsError,
    run_jobs,
    without_wall_clock,
)
from tools.bench.paper import parse_sweep, pooled

#: A tiny run of every kind of cell: PFL, a strategy, a sweep value (one cycle each).
JOBS = [
    CellJob("pfl", 1, 3),
    CellJob("smart", 1, 3, "tracked"),
    CellJob("smart", 1, 3, "reachable", parse_sweep("SD_DELTA_THRESHOLD=0.2"), 0.2),
]


def test_jobs_and_a_dask_cluster_give_the_serial_results_in_order_with_progress():
    said: dict[str, list[str]] = {"serial": [], "jobs": [], "dask": []}
    serial = run_jobs(JOBS, 1, progress=said["serial"].append)
    parallel = run_jobs(JOBS, 2, progress=said["jobs"].append)
    # The scheduler's HTTP server listens even without a dashboard, on 8787 unless told:
    # a free loopback port, as every server in the tests.
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address="127.0.0.1:0"
    ) as cluster:
        on_dask = run_jobs(JOBS, dask=cluster, progress=said["dask"].append)
    assert all("error" not in summary for summary in serial), serial
    assert [s["mode"] for s in serial] == ["pfl", "smart", "smart"]
    assert without_wall_clock(parallel) == without_wall_clock(serial)
    assert without_wall_clock(on_dask) == without_wall_clock(serial)
    assert "sim_seconds_per_wall_second" in serial[0]  # what is dropped is only the clock
    for lines in said.values():  # one line per finished cell, counted up
        assert sorted(line.split(" ", 1)[0] for line in lines) == ["1/3", "2/3", "3/3"]
        assert any("smart tracked seed 3" in line for line in lines)


def test_dask_without_the_scale_extra_is_a_usage_error_naming_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(JobsError) as caught:
        run_jobs(JOBS[:1], dask="tcp://127.0.0.1:1")
    assert str(caught.value) == NO_DISTRIBUTED
    assert "pip install -e '.[scale]'" in NO_DISTRIBUTED
    assert main(["paper", "--cycles", "2", "--dask", "tcp://127.0.0.1:1"]) == 2
    assert "pip install -e '.[scale]'" in capsys.readouterr().err


def test_strategies_are_checked_before_any_run(capsys):
    with pytest.raises(SystemExit) as caught:
        main(["paper", "--strategies", "worst_case,trackd"])
    assert caught.value.code == 2
    assert "'trackd' is none" in capsys.readouterr().err


def _summary(seed: int, times: list[float], contacts: int, closest: float | None):
    return {
        "mode": "smart", "seed": seed, "cycles": [{"time_s": t} for t in times],
        "mean_cycle_s": sum(times) / len(times), "sd_cycle_s": 0.0, "contacts": contacts,
        "protective_stops": contacts, "dodges": 1, "min_separation_m": closest,
        "sim_seconds": sum(times), "sim_seconds_per_wall_second": 2.0, "script_sha256": "x",
    }  # fmt: skip


def test_seeds_pool_their_cycles_in_seed_order_and_a_failed_seed_fails_the_pool():
    first, second = _summary(0, [10.0, 12.0], 0, 0.03), _summary(1, [8.0, 10.0], 1, None)
    pool = pooled([first, second])
    assert [c["time_s"] for c in pool["cycles"]] == [10.0, 12.0, 8.0, 10.0]
    assert pool["mean_cycle_s"] == 10.0 and pool["sd_cycle_s"] == pytest.approx(1.63299, 1e-5)
    assert (pool["contacts"], pool["dodges"], pool["min_separation_m"]) == (1, 2, 0.03)
    assert pool["seed"] == [0, 1] and pool["sim_seconds_per_wall_second"] == 2.0
    assert pooled([first, {"error": "stuck"}]) == {"error": "stuck"}
