"""Tests of the grasp bandit (grasp_planner.planning.bandit): arms, sampling, persistence."""

from dataclasses import dataclass
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time

from grasp_planner.core import Contact, Grasp, GraspPlannerError, InvalidInputError
from grasp_planner.core.robust import summarize
from grasp_planner.planning.bandit import (
    BanditSession,
    BanditStateError,
    grasp_distance,
    GraspBandit,
    STATE_SCHEMA,
    STATE_VERSION,
)
import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def pair(x=0.05, y=0.0, z=0.0):
    """Two contacts facing each other along x, the pair shifted by (0, y, z)."""
    return Grasp([Contact([x, y, z], [-1.0, 0.0, 0.0]), Contact([-x, y, z], [1.0, 0.0, 0.0])])


def triple(offset=(0.0, 0.0, 0.0), order=(0, 1, 2)):
    points = np.array([[0.05, 0.0, 0.0], [-0.025, 0.04, 0.0], [-0.025, -0.04, 0.0]])
    points = points[list(order)] + np.asarray(offset)
    return Grasp([Contact(p, -p) for p in points])


@dataclass(frozen=True, eq=False)
class Candidate:
    """What select() reads: a grasp and its robust quality."""

    grasp: Grasp
    robust: object


def candidate(grasp, p, samples=100):
    hits = int(round(p * samples))
    closure = np.arange(samples) < hits
    return Candidate(grasp, summarize(closure, np.where(closure, 0.01, 0.0)))


def brute_force_distance(a, b):
    return min(max(np.linalg.norm(a[i] - b[j]) for i, j in enumerate(perm))
               for perm in itertools.permutations(range(len(a))))


def test_grasp_distance_is_the_bottleneck_over_permutations():
    rng = np.random.default_rng(0)
    for k in range(1, 6):
        for _ in range(20):
            a = rng.normal(scale=0.05, size=(k, 3))
            b = a[rng.permutation(k)] + rng.normal(scale=0.01, size=(k, 3))
            assert grasp_distance(a, b) == pytest.approx(brute_force_distance(a, b), abs=1e-15)
            assert grasp_distance(a, b) == pytest.approx(grasp_distance(b, a), abs=1e-15)
    # Two contacts of a near one of b, two of b near one of a: every row and column has a
    # near partner (the lower bound of the search is 0.01), yet any pairing moves one contact
    # about 1 m.
    a = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.01, 0.0, 0.0]])
    b = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [1.005, 0.0, 0.0]])
    assert grasp_distance(a, b) == pytest.approx(brute_force_distance(a, b), abs=1e-15)
    assert grasp_distance(a, b) == pytest.approx(0.99)
    assert grasp_distance(np.zeros((2, 3)), np.zeros((3, 3))) == math.inf
    assert grasp_distance(np.zeros((2, 3)), np.zeros((2, 2))) == math.inf


def test_same_contacts_in_any_order_within_tolerance_are_one_arm():
    bandit = GraspBandit(match_tolerance=0.005)
    first = bandit.register(triple(), 0.7)
    assert bandit.register(triple((0.003, -0.002, 0.001), order=(2, 0, 1)), 0.6) == first
    assert bandit.register(triple((0.006, 0.0, 0.0)), 0.6) != first
    assert bandit.register(pair(), 0.9) not in {arm.arm_id for arm in bandit.arms[:2]}
    assert len(bandit.arms) == 3
    assert bandit.match(triple(order=(1, 2, 0))) == first
    assert bandit.match(triple((0.0, 0.0, 0.02))) is None


def test_priors_come_from_the_probability_of_force_closure():
    bandit = GraspBandit(prior_strength=20.0)
    arm = bandit.register(pair(), 0.75)
    assert bandit.posterior(arm) == (pytest.approx(16.0), pytest.approx(6.0))
    bandit.record(arm, True)
    bandit.record(arm, False)
    bandit.record(arm, False)
    assert bandit.posterior(arm) == (pytest.approx(17.0), pytest.approx(8.0))
    # A later planning cycle refreshes the prior and keeps the evidence.
    assert bandit.register(pair(), 0.5) == arm
    assert bandit.posterior(arm) == (pytest.approx(12.0), pytest.approx(13.0))
    assert (bandit.arm(arm).successes, bandit.arm(arm).failures) == (1, 2)


def test_select_is_thompson_sampling_in_ranked_order():
    bandit = GraspBandit(prior_strength=10.0)
    pool = [candidate(pair(), 0.9), candidate(pair(y=0.02), 0.5), candidate(triple(), 0.7)]
    for seed in range(20):
        chosen = bandit.select(pool, np.random.default_rng(seed))
        rng = np.random.default_rng(seed)
        draws = [rng.beta(1 + 10 * p, 1 + 10 * (1 - p)) for p in (0.9, 0.5, 0.7)]
        assert chosen == int(np.argmax(draws))
    with pytest.raises(InvalidInputError, match='ranked'):
        bandit.select([], np.random.default_rng(0))


def test_select_moves_away_from_a_failing_favourite():
    bandit = GraspBandit(prior_strength=10.0)
    pool = [candidate(pair(), 0.95), candidate(pair(y=0.02), 0.8)]
    rng = np.random.default_rng(3)
    favourite = bandit.register(pool[0].grasp, 0.95)
    for _ in range(30):
        bandit.record(favourite, False)
    picks = [bandit.select(pool, rng) for _ in range(50)]
    assert picks.count(1) >= 48


def test_kernel_sharing_is_off_by_default_and_weights_neighbours():
    near = triple((0.008, 0.0, 0.0))
    for length, weight in ((0.0, 0.0), (0.01, math.exp(-0.008 ** 2 / (2 * 0.01 ** 2)))):
        bandit = GraspBandit(prior_strength=0.0, kernel_length=length)
        tried = bandit.register(triple(), 0.5)
        neighbour = bandit.register(near, 0.5)
        far = bandit.register(pair(), 0.5)
        bandit.record(tried, True)
        bandit.record(tried, False)
        bandit.record(tried, False)
        assert bandit.posterior(neighbour) == (pytest.approx(1 + weight),
                                               pytest.approx(1 + 2 * weight))
        assert bandit.posterior(tried) == (pytest.approx(2.0), pytest.approx(3.0))
        assert bandit.posterior(far) == (1.0, 1.0)


@pytest.mark.parametrize('kwargs, field', [
    ({'prior_strength': -1.0}, 'prior_strength'), ({'prior_strength': math.nan},
                                                   'prior_strength'),
    ({'match_tolerance': 0.0}, 'match_tolerance'), ({'kernel_length': -0.1}, 'kernel_length'),
])
def test_settings_are_validated(kwargs, field):
    with pytest.raises(InvalidInputError, match=field):
        GraspBandit(**kwargs)


def test_unknown_arms_and_bad_priors_are_rejected():
    bandit = GraspBandit()
    with pytest.raises(InvalidInputError, match='arm_id'):
        bandit.record('arm-99', True)
    with pytest.raises(InvalidInputError, match='p_force_closure'):
        bandit.register(pair(), 1.5)


def test_state_round_trips_through_the_file(tmp_path):
    path = str(tmp_path / 'mug.json')
    bandit = GraspBandit(state_file=path, object_id='mug')
    first = bandit.register(triple(), 0.8)
    second = bandit.register(pair(), 0.4)
    assert not os.path.exists(path)
    bandit.record(first, True)
    bandit.record(second, False)
    bandit.record(first, True)
    state = json.loads(open(path).read())
    assert (state['schema'], state['version']) == (STATE_SCHEMA, STATE_VERSION)
    restored = GraspBandit(state_file=path, object_id='mug')
    assert [(a.arm_id, a.prior_p, a.successes, a.failures) for a in restored.arms] == \
        [(first, 0.8, 2, 0), (second, 0.4, 0, 1)]
    np.testing.assert_array_equal(restored.arms[0].positions, triple().positions)
    assert restored.match(triple(order=(2, 1, 0))) == first
    third = restored.register(triple((0.0, 0.0, 0.05)), 0.5)
    assert third not in (first, second)
    assert os.listdir(tmp_path) == ['mug.json']


@pytest.mark.parametrize('content, reason', [
    (b'{"schema": "grasp_planner.bandit", "version": 1, "arms": [', 'not JSON'),
    (b'\xff\xfe\x00garbage', 'not JSON'),
    (b'{"type": "something else"}', 'schema'),
    (b'[1, 2, 3]', 'schema'),
    (b'{"schema": "grasp_planner.bandit", "version": 99, "arms": []}', 'version'),
    (b'{"schema": "grasp_planner.bandit", "version": 1, "next_arm": 1, "arms": '
     b'[{"id": "arm-1", "positions": [[0, 0, 0]], "prior_p": 0.5, "successes": -2, '
     b'"failures": 0}]}', 'successes'),
    (b'{"schema": "grasp_planner.bandit", "version": 1, "next_arm": 1, "arms": '
     b'[{"id": "arm-1", "positions": [[0, "x", 0]], "prior_p": 0.5, "successes": 0, '
     b'"failures": 0}]}', 'invalid'),
    (b'{"schema": "grasp_planner.bandit", "version": 1, "arms": []}', 'next_arm'),
    (b'{"schema": "grasp_planner.bandit", "version": 1, "next_arm": 2, "arms": '
     b'[{"id": "arm-1", "positions": [[0, 0, 0]], "prior_p": 0.5, "successes": 0, '
     b'"failures": 0}, {"id": "arm-1", "positions": [[1, 0, 0]], "prior_p": 0.5, '
     b'"successes": 0, "failures": 0}]}', r'arms\[1\]\.id must be a unique string'),
    (b'{"schema": "grasp_planner.bandit", "version": 1, "next_arm": 1, "arms": '
     b'[{"id": 7, "positions": [[0, 0, 0]], "prior_p": 0.5, "successes": 0, '
     b'"failures": 0}]}', r'arms\[0\]\.id must be a unique string'),
    (b'{"schema": "grasp_planner.bandit", "version": 1, "object_id": "box", "next_arm": 1, '
     b'"arms": []}', 'box'),
])
def test_a_corrupt_or_foreign_file_is_refused_and_kept(tmp_path, content, reason):
    path = tmp_path / 'state.json'
    path.write_bytes(content)
    with pytest.raises(BanditStateError, match=reason) as raised:
        GraspBandit(state_file=str(path), object_id='mug')
    assert isinstance(raised.value, GraspPlannerError)
    assert str(path) in str(raised.value)
    assert path.read_bytes() == content


def test_a_write_failure_is_reported(tmp_path):
    bandit = GraspBandit(state_file=str(tmp_path / 'missing' / 'state.json'))
    arm = bandit.register(pair(), 0.5)
    with pytest.raises(BanditStateError, match='cannot write'):
        bandit.record(arm, True)
    assert bandit.arm(arm).successes == 1


CHILD = """
import sys
from grasp_planner.planning.bandit import GraspBandit
from grasp_planner.core import Contact, Grasp
bandit = GraspBandit(state_file=sys.argv[1])
grasp = Grasp([Contact([0.05, 0, 0], [-1, 0, 0]), Contact([-0.05, 0, 0], [1, 0, 0])])
arm = bandit.register(grasp, 0.5)
update = bandit.arm(arm).trials
print('ready', flush=True)
while True:
    bandit.record(arm, update % 3 == 0)
    update += 1
"""


def test_state_survives_a_kill_between_updates(tmp_path):
    path = str(tmp_path / 'state.json')
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get('PYTHONPATH', ''))
    rng = np.random.default_rng(0)
    previous = 0
    for _ in range(3):
        child = subprocess.Popen([sys.executable, '-c', CHILD, path], env=env,
                                 stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout.readline().strip() == 'ready'
            time.sleep(float(rng.uniform(0.05, 0.3)))
        finally:
            os.kill(child.pid, signal.SIGKILL)
            child.wait(timeout=10)
            child.stdout.close()
        assert child.returncode == -signal.SIGKILL
        arms = GraspBandit(state_file=path).arms
        assert len(arms) == 1
        updates = arms[0].trials
        # A prefix of the child's updates: outcome i was a success exactly when i % 3 == 0.
        assert arms[0].successes == len(range(0, updates, 3))
        assert updates >= previous
        previous = updates
    assert previous > 0
    # Temporary files of writes cut short are removed when the state is next loaded.
    assert os.listdir(tmp_path) == ['state.json']


def test_a_session_keeps_its_choice_until_the_outcome_arrives():
    session = BanditSession(GraspBandit(prior_strength=0.0), np.random.default_rng(1))
    pool = [candidate(pair(y=0.01 * i), 0.5) for i in range(4)]
    assert session.report(True) is None
    first = session.choose(pool)
    committed = session.pending
    # Re-plans with the same grasps (in another order) keep publishing the committed arm.
    for _ in range(10):
        shuffled = pool[::-1]
        assert shuffled[session.choose(shuffled)] is pool[first]
    assert session.report(False) == committed and session.pending is None
    assert session.report(True) is None
    assert session.bandit.arm(committed).failures == 1
    assert session.bandit.arm(committed).successes == 0
    # Once the committed grasp leaves the pool, a new choice replaces it.
    session.choose(pool)
    remaining = [c for c in pool if session.bandit.match(c.grasp) != session.pending]
    session.choose(remaining)
    assert session.pending in {session.bandit.match(c.grasp) for c in remaining}
