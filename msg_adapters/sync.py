"""
Approximate time synchronization of object poses and contact candidates (ROS-free).

There is no message_filters here. :class:`ApproximateSync` keeps the last ``queue_size`` poses
and the latest candidates, and pairs the candidates with the pose whose stamp is nearest to
theirs, if within ``slop_ns``. Each candidates message yields at most one pair from the
``add_*`` methods (the moment it first finds a partner); :meth:`ApproximateSync.latest` gives
the best pair for the latest candidates at any time (for a plan-now service).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Any, Deque, Generic, Optional, Tuple, TypeVar

PoseT = TypeVar('PoseT')
CandidatesT = TypeVar('CandidatesT')


def stamp_to_ns(stamp: Any) -> int:
    """Return a builtin_interfaces/Time (``.sec``, ``.nanosec``) as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def seconds_to_ns(seconds: float) -> int:
    """
    Return a duration in seconds as integer nanoseconds (rounded).

    Raises
    ------
    ValueError
        for a negative or non-finite duration.

    """
    if not (math.isfinite(seconds) and seconds >= 0.0):
        raise ValueError(f'duration must be finite and >= 0, got {seconds!r}')
    return int(round(seconds * 1e9))


@dataclass(frozen=True)
class SyncedPair(Generic[PoseT, CandidatesT]):
    """A pose and candidates whose stamps [ns] differ by at most the slop."""

    pose_stamp_ns: int
    pose: PoseT
    candidates_stamp_ns: int
    candidates: CandidatesT

    @property
    def offset_ns(self) -> int:
        """Signed stamp difference candidates - pose [ns]."""
        return self.candidates_stamp_ns - self.pose_stamp_ns


def _check_ns(value: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f'{name} must be an int of nanoseconds, got {value!r}')
    return value


class ApproximateSync(Generic[PoseT, CandidatesT]):
    """
    Pair the latest candidates with the nearest-in-time pose.

    Parameters
    ----------
    slop_ns : largest accepted |stamp difference| [ns], >= 0
    queue_size : number of recent poses kept (memory is bounded by it), >= 1

    """

    def __init__(self, slop_ns: int, queue_size: int = 16) -> None:
        self.set_slop(slop_ns)
        if isinstance(queue_size, bool) or not isinstance(queue_size, int) or queue_size < 1:
            raise ValueError(f'queue_size must be an int >= 1, got {queue_size!r}')
        self._poses: Deque[Tuple[int, PoseT]] = deque(maxlen=queue_size)
        self._candidates: Optional[Tuple[int, CandidatesT]] = None
        self._paired = False

    @property
    def slop_ns(self) -> int:
        """Largest accepted |stamp difference| [ns]."""
        return self._slop_ns

    def set_slop(self, slop_ns: int) -> None:
        """Change the slop (a live parameter); applies to the next pairing."""
        if _check_ns(slop_ns, 'slop_ns') < 0:
            raise ValueError(f'slop_ns must be >= 0, got {slop_ns}')
        self._slop_ns = slop_ns

    def reset(self) -> None:
        """Forget every pose and candidates (e.g. after a jump back in time)."""
        self._poses.clear()
        self._candidates = None
        self._paired = False

    def _nearest_pose(self, stamp_ns: int) -> Optional[Tuple[int, PoseT]]:
        best: Optional[Tuple[int, PoseT]] = None
        best_gap = self._slop_ns
        for entry in self._poses:
            gap = abs(entry[0] - stamp_ns)
            if gap <= best_gap:  # ties go to the later arrival
                best, best_gap = entry, gap
        return best

    def latest(self) -> Optional[SyncedPair[PoseT, CandidatesT]]:
        """Return the best pair for the latest candidates, or None when there is none."""
        if self._candidates is None:
            return None
        pose = self._nearest_pose(self._candidates[0])
        if pose is None:
            return None
        return SyncedPair(pose[0], pose[1], self._candidates[0], self._candidates[1])

    def add_candidates(self, stamp_ns: int,
                       candidates: CandidatesT) -> Optional[SyncedPair[PoseT, CandidatesT]]:
        """Store new candidates (replacing older ones); return their pair if a pose matches."""
        self._candidates = (_check_ns(stamp_ns, 'stamp_ns'), candidates)
        pair = self.latest()
        self._paired = pair is not None
        return pair

    def add_pose(self, stamp_ns: int,
                 pose: PoseT) -> Optional[SyncedPair[PoseT, CandidatesT]]:
        """Store a pose; return a pair if it is the first match of the latest candidates."""
        self._poses.append((_check_ns(stamp_ns, 'stamp_ns'), pose))
        if self._candidates is None or self._paired:
            return None
        if abs(stamp_ns - self._candidates[0]) > self._slop_ns:
            return None
        self._paired = True
        return SyncedPair(stamp_ns, pose, self._candidates[0], self._candidates[1])
