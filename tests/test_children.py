"""Jobs in child processes (``fmi_pd.children``): every job gets an exit, whatever became of
its process, and no child outlives its job."""

from __future__ import annotations

import time

import pytest

from fmi_pd.children import Exit, run_in_children
from helpers import child_jobs


def test_returned_values_come_back_in_the_order_of_the_jobs():
    exits = run_in_children(child_jobs.double, [(1,), (2,), (3,)], workers=2)
    assert [e.kind for e in exits] == ["returned"] * 3 and [e.value for e in exits] == [2, 4, 6]


def test_a_raised_error_comes_back_as_one_line_with_its_exit_code():
    refused, failed = run_in_children(child_jobs.refuse, [("x.toml",)]) + \
        run_in_children(child_jobs.fail, [()])
    assert (refused.kind, refused.value, refused.exit_code) == \
        ("raised", "x.toml: refused on two lines", 2)
    assert (failed.kind, failed.value, failed.exit_code) == \
        ("raised", "ZeroDivisionError: division by zero", 1)


def test_a_process_that_dies_is_named_by_its_signal_or_exit_code():
    (crashed,) = run_in_children(child_jobs.segfault, [()])
    (exited,) = run_in_children(child_jobs.exit_3, [()])
    assert (crashed.kind, crashed.status) == ("died", "SIGSEGV")
    assert (exited.kind, exited.status) == ("died", "exit code 3")
    assert "its process died (SIGSEGV)" in str(crashed.error("the run"))


def test_a_job_past_its_time_limit_is_killed_and_the_others_finish():
    start = time.monotonic()
    slow, quick = run_in_children(child_jobs.sleep, [(60.0,), (0.1,)], workers=2, timeout=1.0)
    assert time.monotonic() - start < 10.0
    assert (slow.kind, slow.status) == ("timed out", "after 1 s")
    assert quick == Exit("returned", 0.1, seconds=quick.seconds)


def test_any_positive_time_limit_is_accepted():
    """A limit beyond what the OS can wait for at once (1e300 s) is waited for in parts."""
    (ended,) = run_in_children(child_jobs.double, [(4,)], timeout=1e300)
    assert ended.value == 8


@pytest.mark.parametrize("workers", [1, 3])
def test_done_is_told_of_every_job_as_it_ends(workers):
    seen = []
    run_in_children(child_jobs.double, [(i,) for i in range(4)], workers=workers,
                    done=lambda index, ended: seen.append((index, ended.value)))
    assert sorted(seen) == [(i, 2 * i) for i in range(4)]


def test_a_stop_event_set_by_another_thread_ends_every_child():
    """A caller running jobs in worker threads (``reproduce``) stops them with an event: only
    the main thread receives SIGINT."""
    import threading

    from fmi_pd.children import Interrupted

    stop = threading.Event()
    threading.Timer(0.5, stop.set).start()
    start = time.monotonic()
    with pytest.raises(Interrupted) as raised:
        run_in_children(child_jobs.sleep, [(60.0,), (60.0,), (0.01,)], workers=2, stop=stop)
    assert time.monotonic() - start < 10.0
    assert [e.kind for e in raised.value.exits][:2] == ["interrupted", "interrupted"]
