"""The worker pool every stage shares (pipelines.stages.scheduler), on tasks whose answer is
known: stdlib functions, so spawned workers need nothing of the test module."""

from __future__ import annotations

import operator
import time

import pytest

from pipelines.stages.scheduler import Scheduler, Task, run_tasks


def test_priorities_order_the_queue_and_the_limit_bounds_what_runs():
    with Scheduler(2, limit=1) as sched:
        a, b, c = sched.submit([Task("a", time.sleep, (0.3,), priority=1), Task("b", time.monotonic_ns, priority=1),
                                Task("c", time.monotonic_ns, priority=0)])
        t_c, t_b = c.result(timeout=120), b.result(timeout=120)
        assert a.result() is None
    # c (priority 0) ran first; b waited for a's 0.3 s sleep: one task in flight at a time
    assert t_b - t_c >= 0.3e9


def test_limit_zero_holds_the_queue_until_raised_and_withdraw_cancels():
    with Scheduler(1, limit=1) as sched:
        sched.set_limit(0)
        f, g = sched.submit([Task("x", operator.add, (2, 3)), Task("y", operator.add, (1, 1))])
        time.sleep(0.3)
        assert sched.pending(["x", "y"]) == ["x", "y"] and not f.done()
        assert sched.withdraw(["y"]) == ["y"] and g.cancelled()
        sched.set_limit(1)
        assert f.result(timeout=120) == 5
        assert sched.collect(["x", "y", "never"]) == ({"x": 5}, {})


def test_a_failing_task_is_collected_not_raised_and_others_run():
    with Scheduler(2) as sched:
        sched.submit([Task("bad", operator.truediv, (1, 0)), Task("good", operator.mul, (6, 7))])
        results, errors = sched.collect(["bad", "good"])
    assert results == {"good": 42} and errors == {"bad": "ZeroDivisionError: division by zero"}


def test_run_tasks_keeps_the_order_given_in_process_or_on_workers():
    tasks = [Task(f"t{k}", operator.pow, (2, k)) for k in range(5)]
    assert run_tasks(tasks, 1) == [1, 2, 4, 8, 16]
    assert run_tasks(tasks, 2) == [1, 2, 4, 8, 16]


def test_bad_use_is_refused():
    with pytest.raises(ValueError, match="at least one process"):
        Scheduler(0)
    with Scheduler(1, limit=0) as sched:
        sched.set_limit(0)
        sched.submit([Task("k", operator.neg, (1,))])
        with pytest.raises(ValueError, match="submitted twice"):
            sched.submit([Task("k", operator.neg, (2,))])
