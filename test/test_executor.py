"""GraspPlannerExecutor: inline groups on the spinning thread, the rest on its pool."""

import threading
import time

from grasp_planner.ros import executor as executor_module
from grasp_planner.ros.executor import (
    GraspPlannerExecutor,
    InlineCallbackGroup,
    missing_private_names,
    RCLPY_PRIVATE_NAMES,
)
import pytest
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import Executor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_msgs.msg import Int64

WAIT = 10.0
#: Reliable and deep enough for every message of a test: none may be lost.
ALL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                 reliability=ReliabilityPolicy.RELIABLE)


def wait_until(condition, timeout=WAIT):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.002)
    return bool(condition())


@pytest.fixture
def ros():
    """Yield a node on a GraspPlannerExecutor, its spinning thread, in a Context of its own."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('executor_test', context=context)
    executor = GraspPlannerExecutor(num_threads=2, context=context)
    executor.add_node(node)
    errors = []

    def spin():
        try:
            executor.spin()
        except Exception as error:  # noqa: B902 - the test reads what spin raised
            errors.append(error)
    thread = threading.Thread(target=spin, daemon=True)
    yield node, executor, thread, errors
    executor.shutdown(timeout_sec=WAIT)
    node.destroy_node()
    rclpy.shutdown(context=context)
    thread.join(WAIT)


def test_inline_groups_run_on_the_spinning_thread_and_the_others_on_the_pool(ros):
    node, executor, thread, _ = ros
    seen = {'inline': [], 'pool': []}
    node.create_subscription(Int64, 'numbers', lambda m: seen['inline'].append(
        (m.data, threading.current_thread())), ALL, callback_group=InlineCallbackGroup())
    node.create_subscription(Int64, 'numbers', lambda m: seen['pool'].append(
        (m.data, threading.current_thread())), ALL,
        callback_group=MutuallyExclusiveCallbackGroup())
    publisher = node.create_publisher(Int64, 'numbers', ALL)
    thread.start()
    for number in range(300):
        publisher.publish(Int64(data=number))
    assert wait_until(lambda: len(seen['inline']) == len(seen['pool']) == 300)
    time.sleep(0.1)
    # Each message once, in order, on both kinds of group.
    assert [n for n, _ in seen['inline']] == list(range(300))
    assert [n for n, _ in seen['pool']] == list(range(300))
    assert {t for _, t in seen['inline']} == {thread}
    assert thread not in {t for _, t in seen['pool']}


def test_a_blocked_pool_callback_does_not_hold_up_inline_callbacks(ros):
    node, executor, thread, _ = ros
    release, entered = threading.Event(), threading.Event()
    ticks = []

    def blocking():
        entered.set()
        release.wait(WAIT)
    blocker = node.create_timer(0.01, blocking, callback_group=ReentrantCallbackGroup())
    node.create_timer(0.01, lambda: ticks.append(time.monotonic()),
                      callback_group=InlineCallbackGroup())
    thread.start()
    try:
        assert entered.wait(WAIT)
        blocker.cancel()
        before = len(ticks)
        assert wait_until(lambda: len(ticks) >= before + 10), 'the inline timer stopped'
    finally:
        release.set()


@pytest.mark.parametrize('group', [InlineCallbackGroup, MutuallyExclusiveCallbackGroup])
def test_what_a_callback_raises_comes_out_of_spin(ros, group):
    node, executor, thread, errors = ros

    def broken():
        raise RuntimeError('callback failed')
    node.create_timer(0.01, broken, callback_group=group())
    thread.start()
    assert wait_until(lambda: errors)
    assert isinstance(errors[0], RuntimeError) and str(errors[0]) == 'callback failed'


def test_a_coroutine_callback_is_resumed_once_what_it_awaits_is_done(ros):
    node, executor, thread, _ = ros
    awaited = Future()
    finished = threading.Event()
    calls = []

    async def waiting():
        calls.append(1)
        timer.cancel()
        await awaited
        finished.set()
    timer = node.create_timer(0.01, waiting, callback_group=ReentrantCallbackGroup())
    thread.start()
    assert wait_until(lambda: calls)
    assert not finished.wait(0.1)
    awaited.set_result(None)
    assert finished.wait(WAIT)
    assert len(calls) == 1


def test_spinning_survives_callbacks_that_destroy_and_create_entities(ros):
    # A lifecycle cleanup destroys publishers and subscriptions from a pool thread while the
    # spinning thread builds its wait set; rclpy's executors can stop with InvalidHandle then.
    node, executor, thread, errors = ros
    ticks = []
    churned = []
    entities = []
    # Held by a churn in progress; set, and taken, before the fixture destroys the node, which
    # would otherwise race with a churn still creating entities on a pool thread (rclpy's
    # destroy_node then fails on its own lists: a teardown error, not the executor's).
    churning = threading.Lock()
    stopped = threading.Event()

    def churn():
        with churning:
            if stopped.is_set():
                return
            for entity in entities:
                if hasattr(entity, 'publish'):
                    node.destroy_publisher(entity)
                else:
                    node.destroy_subscription(entity)
            entities.clear()
            for index in range(20):
                entities.append(node.create_publisher(Int64, f'churn_{index}', ALL))
                entities.append(node.create_subscription(Int64, f'churn_{index}',
                                                         lambda m: None, ALL))
            churned.append(1)
    node.create_timer(0.001, churn, callback_group=MutuallyExclusiveCallbackGroup())
    node.create_timer(0.001, lambda: ticks.append(1), callback_group=InlineCallbackGroup())
    thread.start()
    try:
        assert wait_until(lambda: len(churned) >= 200, 30.0)
        assert not errors and thread.is_alive()
        before = len(ticks)
        assert wait_until(lambda: len(ticks) > before + 20)
    finally:
        stopped.set()
        with churning:   # a churn in progress has finished; later ones return at once
            pass


def test_rclpy_still_has_the_private_names_the_executor_relies_on():
    """Fails once rclpy renames a private Executor attribute that GraspPlannerExecutor uses."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        executor = GraspPlannerExecutor(num_threads=2, context=context)
        assert RCLPY_PRIVATE_NAMES == ('_tasks', '_tasks_lock', '_cb_iter', '_guard')
        assert missing_private_names(executor) == []
        assert missing_private_names(Executor(context=context)) == []
        assert executor._can_hold_tasks
        executor.shutdown()
    finally:
        rclpy.shutdown(context=context)


def test_an_rclpy_without_the_private_names_falls_back_with_a_warning(monkeypatch):
    context = rclpy.Context()
    rclpy.init(context=context)
    warnings = []
    monkeypatch.setattr(executor_module, 'RCLPY_PRIVATE_NAMES', ('_no_such_rclpy_name',))
    monkeypatch.setattr(executor_module, 'get_logger', lambda name: type(
        'Logger', (), {'warning': staticmethod(warnings.append)})())
    try:
        executor = GraspPlannerExecutor(num_threads=2, context=context)
        assert not executor._can_hold_tasks
        assert len(warnings) == 1 and '_no_such_rclpy_name' in warnings[0]
        executor.shutdown()
    finally:
        rclpy.shutdown(context=context)
