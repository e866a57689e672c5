"""Session-wide test settings: every run gets a ROS 2 graph of its own."""

import os

from hypothesis import settings
import pytest

# A DDS domain per run (1..100, never the default 0), so that concurrent runs and other ROS
# graphs on the machine don't discover each other; `make test` sets one already, and a
# ROS_DOMAIN_ID from the environment is kept. This runs before any test module imports rclpy.
if not os.environ.get('ROS_DOMAIN_ID'):
    os.environ['ROS_DOMAIN_ID'] = str(os.getpid() % 100 + 1)
# Jazzy's localhost-only discovery (ROS_LOCALHOST_ONLY is deprecated there).
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

# Property tests draw the same examples on every run (a hash of each test seeds them), so that
# `make test` cannot pass or fail by the luck of the draw; HYPOTHESIS_PROFILE=explore draws new
# ones (then a failure is kept in .hypothesis/ and replayed first).
settings.register_profile('repeatable', derandomize=True)
settings.register_profile('explore', derandomize=False)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'repeatable'))


@pytest.fixture(scope='session', autouse=True)
def compiled_wrench_hull():
    """
    Load the compiled wrench hull before the first test.

    Until it is loaded evaluate_grasp answers from qhull (the same answers to roundoff); a test
    comparing two evaluations bit for bit must not see the switch between them.
    """
    from grasp_planner.core import _fast_hull

    _fast_hull.KERNELS.wait()
    # The search's compiled refinement loads next on the same thread: tests of the search
    # then run the compiled path, whose oracle test/test_core_search.py checks it against.
    _fast_hull.KERNELS.wait_search()


@pytest.fixture
def harness(request):
    """
    Yield a factory of in-process nodes with a peer, called as (overrides, **kwargs).

    It builds test_node's ``Harness`` (a node in-process on its own executor and context, and a
    peer node), or the requesting test module's own ``Harness`` when it has one, and closes
    every harness it made when the test ends.
    """
    from test_node import Harness
    made = []
    harness_class = getattr(request.module, 'Harness', Harness)

    def make(overrides=None, **kwargs):
        made.append(harness_class(overrides, **kwargs))
        return made[-1]
    yield make
    for item in made:
        item.close()
