"""A path as the reference generator follows it: anchoring, progress by projection,
replacement and the goal, without ROS (nodes/reference_generator.py is the ROS side).

:class:`PathFollower` holds the path being followed and its :class:`~.paths.ProgressClock`.
Each :meth:`PathFollower.reference` call is one reference of the stream, at a stamp no
earlier than the previous one's, with the robot's position the progress is measured from (or
None: no pose yet, and the reference waits where it is). A new path (:meth:`PathFollower.take`)
starts from rest where the robot stands (``anchor: robot``) or where its poses say (``anchor:
path``) when none runs yet, and otherwise continues the last reference given out
(:func:`~.paths.join_path`), so position, heading and speed do not jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .geometry import Pose2D
from .paths import PathError, PathPoints, PathTrajectory, ProgressClock, SpeedLimits, anchor, build_path, join_path
from .timebase import NS_PER_S
from .trajectories import ReferenceRates, ReferenceSample


@dataclass(frozen=True)
class PathSettings:
    """How paths are followed (the reference generator's ``path.*`` parameters)."""

    limits: SpeedLimits
    max_lead: float
    window: float
    anchor: str
    join_length: float
    goal_tolerance: float


class PathFollower:
    """The path being followed; see the module docstring."""

    def __init__(self, settings: PathSettings) -> None:
        self.settings = settings
        self.trajectory: PathTrajectory | None = None
        self._clock: ProgressClock | None = None
        self._stamp_ns: int | None = None
        self._last: ReferenceSample | None = None
        self._rates = ReferenceRates(0.0, 0.0)

    @property
    def last(self) -> ReferenceSample | None:
        """The last reference given out, which a new path continues."""
        return self._last

    @property
    def rates(self) -> ReferenceRates:
        """dv_r/dt and domega_r/dt of the path at the last reference's point (like its v_r and
        omega_r, the path's own while the reference waits for the robot)."""
        return self._rates

    @property
    def ended(self) -> bool:
        """The reference has come to rest at the final pose."""
        return self._clock is not None and self._clock.time >= self._clock.path.duration

    @property
    def waiting(self) -> bool:
        """The last reference was held back by the lead limit."""
        return self._clock is not None and self._clock.waiting

    def take(self, points: PathPoints, robot: Pose2D | None, name: str = "path") -> PathTrajectory:
        """Follow ``points`` from the next reference on.

        Raises:
            PathError: the path cannot be followed from here (anchored at the robot without a
                pose, a cusp at the join, too short to stop from the current speed); the path
                being followed, if any, stays.
        """
        if self.settings.anchor == "robot":
            if robot is None:
                raise PathError(f"{name}: anchor 'robot' needs the robot's pose, and no odometry has arrived yet")
            points = anchor(points, "robot", robot)
        if self._last is None:
            branch = robot.yaw if robot is not None else 0.0
            trajectory = build_path(points, self.settings.limits, yaw_branch=branch, name=name)
        else:
            trajectory = join_path(self._last, points, self.settings.limits, self.settings.join_length, name=name)
        self.trajectory = trajectory
        # A replacement's time 0 is the last reference's stamp (kept): the next reference is one
        # step along it.
        self._clock = ProgressClock(trajectory, self.settings.max_lead, self.settings.window)
        return trajectory

    def reset(self) -> None:
        """Forget the path and the stream (a clock that went back): the next path starts afresh."""
        self.trajectory = None
        self._clock = None
        self._stamp_ns = None
        self._last = None
        self._rates = ReferenceRates(0.0, 0.0)

    def reference(self, stamp_ns: int, robot: tuple[float, float] | None) -> ReferenceSample | None:
        """The reference for ``stamp_ns`` with the robot at ``robot`` (x, y in m), or None
        without a path. A stamp before the previous one gives the previous reference again."""
        clock = self._clock
        if clock is None:
            return None
        previous = self._stamp_ns
        self._stamp_ns = stamp_ns if previous is None else max(previous, stamp_ns)
        if robot is not None:
            dt = 0.0 if previous is None else max(stamp_ns - previous, 0) / NS_PER_S
            clock.advance(dt, robot[0], robot[1])
        sample = clock.path.sample_with_derivatives(clock.time)
        self._last = sample.reference
        self._rates = ReferenceRates(sample.dv, sample.domega)
        return self._last

    def at_goal(self, robot: tuple[float, float] | None) -> bool:
        """The reference has ended and the robot is within the goal tolerance of the final pose."""
        if robot is None or not self.ended or self.trajectory is None:
            return False
        goal = self.trajectory.final_pose
        return math.hypot(robot[0] - goal.x, robot[1] - goal.y) <= self.settings.goal_tolerance
