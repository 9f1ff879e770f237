"""Closed-loop execution of the six discrete actions on a base that takes body-frame velocities.

:meth:`MoveExecutor.start` turns one action into a short plan of straight translations and turns in the
odom frame; :meth:`MoveExecutor.update` is then called with every odometry pose and answers with the
velocity to command, until it returns the move's :class:`MoveResult`:

* **Profile.** Each segment accelerates by at most ``*_accel`` per second, cruises at most at ``max_*``
  and brakes so as to stop on its target (speed <= sqrt(2 a d) for the distance d left after one more
  control period), never slower than ``min_*`` so that a base with a deadband still arrives.
* **Tracking.** Translations hold their heading; a holonomic base also corrects its lateral offset from
  the segment's line, a diff-drive base steers back onto it (a Stanley-like law, at most
  :data:`MAX_STEER_RAD`). A translation that ends off its heading by more than ``yaw_tolerance_rad`` is
  followed by a turn in place.
* **Done** within ``position_tolerance_m`` along the segment (``yaw_tolerance_rad`` for a turn).
* **Refused** when the bumper reports contact, when the distance (or angle) left has not shrunk for
  ``stall_time_s`` (a stall: a wall stops the wheels or they spin), or when the move runs past
  ``move_timeout_s``. A refused translation drives back to where it began (``return_on_refusal``) and
  turns back to the move's starting heading, so that, as in the discrete simulator, a refused move leaves
  the pose (nearly) unchanged; the mapper puts its bump penalty on the move's target from there.
* **Aborted** by the caller (stale odometry, shutdown): the plan is dropped, the command is zero.
* **Lattice.** A move's targets are composed on the previous move's *planned* end pose while odometry is
  within ``lattice_slack_*`` of it, so tolerances do not add up over an episode; otherwise (after an
  abort, a failed return, or a push) on the pose odometry reports.
* **Non-holonomic sideways moves** (``holonomic`` false): with ``sideways = 'turn'`` a LEFT/RIGHT move is
  a 90 deg turn towards that side, ``step_m`` forward and a 90 deg turn back (the same end pose, so the
  policy still sees six actions); with ``sideways = 'refuse'`` it is reported refused without moving
  (and the mapper marks its target as bumped).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

import numpy as np

from ..actions import Action, body_delta

SIDEWAYS_MODES = ("turn", "refuse")
"""Values of BaseConfig.sideways."""

MAX_STEER_RAD = 0.35
"""Largest heading offset a diff-drive translation takes to steer back onto its line (20 deg)."""

MAX_CONTROL_PERIOD_S = 0.2
"""Longer gaps between two updates are treated as this long (a late first sample must not jump the profile)."""


@dataclass(frozen=True)
class BaseConfig:
    """How the base executes one action: speeds, tolerances, failure detection and drive geometry."""

    holonomic: bool = True
    """The base can move sideways (linear.y); when false, sideways actions follow ``sideways``."""
    sideways: str = "turn"
    """Sideways actions of a non-holonomic base: 'turn' (turn 90 deg, move, turn back) or 'refuse'."""
    max_linear_mps: float = 0.25
    """Cruise speed of translations (m/s)."""
    max_angular_rps: float = 1.0
    """Cruise speed of turns (rad/s)."""
    linear_accel_mps2: float = 0.5
    """Acceleration and braking of translations (m/s^2)."""
    angular_accel_rps2: float = 2.0
    """Acceleration and braking of turns (rad/s^2)."""
    min_linear_mps: float = 0.02
    """Slowest commanded translation speed until the target is reached (m/s; a base's deadband)."""
    min_angular_rps: float = 0.1
    """Slowest commanded turn rate until the target is reached (rad/s)."""
    position_tolerance_m: float = 0.005
    """A translation is done this close to its target, along its direction (m)."""
    yaw_tolerance_rad: float = 0.01
    """A turn is done this close to its target heading (rad)."""
    heading_gain: float = 3.0
    """Turn rate per radian of heading error while translating (1/s)."""
    cross_track_gain: float = 3.0
    """Lateral correction per metre off the segment's line while translating (1/s)."""
    move_timeout_s: float = 15.0
    """A move still running after this long is refused (s); its drive back gets as long again."""
    stall_time_s: float = 0.6
    """A move whose remaining distance or angle has not shrunk for this long is refused (s)."""
    stall_distance_m: float = 0.01
    """Shrinking by less than this does not count as progress of a translation (m)."""
    stall_angle_rad: float = 0.03
    """Shrinking by less than this does not count as progress of a turn (rad)."""
    return_on_refusal: bool = True
    """After a refused translation, drive back to where it began and turn back to the starting heading."""
    lattice_slack_m: float = 0.05
    """A move starts from the previous move's planned end pose while odometry is this close to it (m)."""
    lattice_slack_rad: float = 0.1
    """... and its heading this close (rad)."""

    def __post_init__(self) -> None:
        if self.sideways not in SIDEWAYS_MODES:
            raise ValueError(f"sideways must be one of {SIDEWAYS_MODES}, got {self.sideways!r}")
        for item in dataclasses.fields(self):
            value = getattr(self, item.name)
            if item.type in ("float", float) and not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{item.name} must be a finite number >= 0, got {value!r}")
        for name in ("max_linear_mps", "max_angular_rps", "linear_accel_mps2", "angular_accel_rps2"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.min_linear_mps > self.max_linear_mps or self.min_angular_rps > self.max_angular_rps:
            raise ValueError("min_linear_mps / min_angular_rps must not exceed max_linear_mps / max_angular_rps")


class Outcome(enum.Enum):
    """How a move ended."""

    DONE = "done"
    """Reached its target within tolerance."""
    REFUSED = "refused"
    """Bumper, stall or timeout (the bump signal): the move did not happen."""
    ABORTED = "aborted"
    """Stopped by the caller (stale odometry, shutdown): where the robot is, odometry says."""


@dataclass(frozen=True)
class Velocity:
    """A body-frame velocity command (REP-103: x forward, y left, yaw counter-clockwise)."""

    linear_x: float = 0.0
    linear_y: float = 0.0
    angular_z: float = 0.0

    def is_zero(self) -> bool:
        """Is this the stop command?"""
        return self.linear_x == 0.0 and self.linear_y == 0.0 and self.angular_z == 0.0


STOP = Velocity()


@dataclass(frozen=True)
class MoveResult:
    """The end of one move."""

    action: int
    outcome: Outcome
    reason: str
    """Why it ended, for logs ('reached', 'stall', 'bumper', 'timeout', ...)."""
    pose: np.ndarray
    """The last odometry pose (x, y, yaw) the executor saw."""
    duration_s: float

    @property
    def refused(self) -> bool:
        """Is this the bump signal (MoveFeedback.collided)?"""
        return self.outcome is Outcome.REFUSED


def wrap(angle: float) -> float:
    """An angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def compose(pose: np.ndarray, forward: float, left: float, yaw: float) -> np.ndarray:
    """``pose`` moved by a body-frame displacement (translation first, in the pose's heading)."""
    cos, sin = math.cos(pose[2]), math.sin(pose[2])
    return np.array([pose[0] + cos * forward - sin * left, pose[1] + sin * forward + cos * left, wrap(pose[2] + yaw)])


def approach_speed(
    remaining: float, previous: float, max_speed: float, accel: float, min_speed: float, dt: float
) -> float:
    """Signed speed towards a target ``remaining`` away (m or rad), given the previous command: braking so as
    to stop on it, ramping up by at most ``accel * dt`` from ``previous``, never below ``min_speed``."""
    ahead = max(abs(remaining) - abs(previous) * dt, 0.0)  # left after one more period at the current speed
    speed = min(max_speed, math.sqrt(2.0 * accel * ahead))
    ramp = abs(previous) + accel * dt if previous * remaining > 0.0 else accel * dt
    speed = max(min(speed, ramp), min_speed)
    return math.copysign(speed, remaining)


@dataclass
class _Segment:
    """One straight translation or one turn in place, in the odom frame."""

    rotate: bool
    target: np.ndarray
    """(x, y, yaw); a turn uses the yaw only, a translation holds the yaw as its heading."""
    start_xy: np.ndarray
    direction: np.ndarray
    """Unit (x, y) of travel of a translation; zeros for a turn."""

    @staticmethod
    def turn_to(yaw: float) -> _Segment:
        zeros = np.zeros(2)
        return _Segment(True, np.array([0.0, 0.0, wrap(yaw)]), zeros, zeros)

    @staticmethod
    def line(start_xy: np.ndarray, target: np.ndarray) -> _Segment:
        delta = target[:2] - start_xy
        length = float(np.hypot(*delta))
        direction = delta / length if length > 0 else np.array([math.cos(target[2]), math.sin(target[2])])
        return _Segment(False, target.copy(), np.asarray(start_xy, np.float64).copy(), direction)

    def remaining(self, pose: np.ndarray) -> tuple[float, float]:
        """(distance or angle left, signed towards the target; lateral offset from the line (translations))."""
        if self.rotate:
            return wrap(float(self.target[2] - pose[2])), 0.0
        delta = self.target[:2] - pose[:2]
        normal = np.array([-self.direction[1], self.direction[0]])
        return float(delta @ self.direction), float(delta @ normal)


class MoveExecutor:
    """Executes one action at a time on a velocity-controlled base; see the module docstring."""

    def __init__(self, config: BaseConfig, step_m: float, turn_rad: float) -> None:
        self.config = config
        self.step_m = step_m
        self.turn_rad = turn_rad
        self.nominal: np.ndarray | None = None
        """Planned end pose of the last move, where the next one starts from; None: from the reported pose."""
        self._plan: list[_Segment] = []
        self._action = -1
        self._origin = np.zeros(3)
        self._planned_end = np.zeros(3)
        self._recovering = False
        self._drove_back = False
        self._refusal_reason = ""
        self._phase_start_s = 0.0
        self._move_start_s = 0.0
        self._last_update_s = 0.0
        self._speed = 0.0
        self._best = math.inf
        self._best_s = 0.0

    @property
    def busy(self) -> bool:
        """Is a move in progress?"""
        return bool(self._plan)

    @property
    def action(self) -> int | None:
        """The action in progress, if any."""
        return self._action if self.busy else None

    def reset(self) -> None:
        """Forget the planned pose (a new episode, or odometry was reset): the next move starts where odometry is."""
        self.nominal = None

    # -- starting ----------------------------------------------------------------------------------------
    def start(self, action: int, pose: np.ndarray, now_s: float) -> MoveResult | None:
        """Begin ``action`` from the reported ``pose``; returns its result at once when it is refused without
        moving (a sideways move of a non-holonomic base with ``sideways = 'refuse'``), else None."""
        if self.busy:
            raise RuntimeError(f"action {self._action} is still in progress")
        action = int(Action(action))
        pose = np.asarray(pose, np.float64)
        cfg = self.config
        origin = pose.copy() if not self._near_nominal(pose) else self.nominal.copy()  # type: ignore[union-attr]
        forward, left, yaw = body_delta(action, self.step_m, self.turn_rad)
        self._action, self._origin, self._recovering = action, origin, False
        if left != 0.0 and not cfg.holonomic:
            if cfg.sideways == "refuse":
                self.nominal = origin
                return MoveResult(action, Outcome.REFUSED, "sideways move on a non-holonomic base", pose, 0.0)
            side = math.copysign(math.pi / 2, left)
            turned = compose(origin, 0.0, 0.0, side)
            moved = compose(turned, abs(left), 0.0, 0.0)
            plan = [_Segment.turn_to(turned[2]), _Segment.line(turned[:2], moved), _Segment.turn_to(origin[2])]
            self._planned_end = compose(origin, 0.0, left, 0.0)
        elif yaw != 0.0:
            self._planned_end = compose(origin, 0.0, 0.0, yaw)
            plan = [_Segment.turn_to(self._planned_end[2])]
        else:
            self._planned_end = compose(origin, forward, left, 0.0)
            plan = [_Segment.line(origin[:2], self._planned_end)]
        self._plan = plan
        self._move_start_s = now_s
        self._last_update_s = now_s
        self._begin_segment(now_s, pose)
        return None

    def _near_nominal(self, pose: np.ndarray) -> bool:
        if self.nominal is None:
            return False
        cfg = self.config
        offset = float(np.hypot(*(pose[:2] - self.nominal[:2])))
        return offset <= cfg.lattice_slack_m and abs(wrap(float(pose[2] - self.nominal[2]))) <= cfg.lattice_slack_rad

    def _begin_segment(self, now_s: float, pose: np.ndarray) -> None:
        self._phase_start_s = now_s
        self._speed = 0.0
        self._best = abs(self._plan[0].remaining(pose)[0])
        self._best_s = now_s

    # -- running -----------------------------------------------------------------------------------------
    def update(self, pose: np.ndarray, now_s: float, bumped: bool = False) -> tuple[Velocity, MoveResult | None]:
        """One control step at odometry ``pose`` (time ``now_s``; ``bumped``: a bumper reports contact).
        Returns the velocity to command and, when the move has just ended, its result (the command is then
        the stop command)."""
        if not self.busy:
            return STOP, None
        pose = np.asarray(pose, np.float64)
        dt = min(max(now_s - self._last_update_s, 0.0), MAX_CONTROL_PERIOD_S)
        self._last_update_s = now_s
        cfg = self.config
        while self._plan:
            segment = self._plan[0]
            along, lateral = segment.remaining(pose)
            tolerance = cfg.yaw_tolerance_rad if segment.rotate else cfg.position_tolerance_m
            if abs(along) <= tolerance:
                self._plan.pop(0)
                heading_error = wrap(float(segment.target[2] - pose[2]))
                if not segment.rotate and abs(heading_error) > cfg.yaw_tolerance_rad:
                    self._plan.insert(0, _Segment.turn_to(float(segment.target[2])))
                if self._plan:
                    self._begin_segment(now_s, pose)
                continue
            failure = self._failure(segment, along, pose, now_s, bumped)
            if failure is None:
                return self._command(segment, along, lateral, pose, dt), None
            if self._recovering:  # the drive back failed too: stop where we are
                reason = f"{self._refusal_reason}; drive back: {failure}"
                return STOP, self._finish(Outcome.REFUSED, reason, pose, now_s, back_at_origin=False)
            self._refuse(segment, failure, pose, now_s)
        if self._recovering:
            back = self._drove_back
            return STOP, self._finish(Outcome.REFUSED, self._refusal_reason, pose, now_s, back_at_origin=back)
        return STOP, self._finish(Outcome.DONE, "reached", pose, now_s)

    def abort(self, reason: str, pose: np.ndarray, now_s: float) -> MoveResult | None:
        """Stop now (stale odometry, shutdown, an error); returns the result of the move in progress, if any."""
        if not self.busy:
            return None
        return self._finish(Outcome.ABORTED, reason, np.asarray(pose, np.float64), now_s)

    def _failure(self, segment: _Segment, along: float, pose: np.ndarray, now_s: float, bumped: bool) -> str | None:
        """Why the segment in progress has failed, or None."""
        cfg = self.config
        started = self._phase_start_s if self._recovering else self._move_start_s
        if now_s - started > cfg.move_timeout_s:
            return f"timeout after {now_s - started:.1f} s"
        if bumped and not self._recovering:  # backing off a wall, the bumper may still be pressed
            return "bumper"
        unit = cfg.stall_angle_rad if segment.rotate else cfg.stall_distance_m
        tolerance = cfg.yaw_tolerance_rad if segment.rotate else cfg.position_tolerance_m
        # Near the target less than a full stall unit is left to cover: any clear shrinking counts.
        threshold = min(unit, max(self._best - tolerance, 0.0) / 2.0)
        if abs(along) < self._best - threshold:
            self._best, self._best_s = abs(along), now_s
        elif now_s - self._best_s > cfg.stall_time_s:
            what = "angle" if segment.rotate else "distance"
            return f"stall ({what} left {abs(along):.3f} unchanged for {now_s - self._best_s:.2f} s)"
        return None

    def _refuse(self, segment: _Segment, reason: str, pose: np.ndarray, now_s: float) -> None:
        """Replace the plan by the drive back (or by nothing)."""
        self._recovering, self._refusal_reason = True, reason
        self._plan = []
        self._drove_back = self.config.return_on_refusal and not segment.rotate
        if self._drove_back:
            back = np.array([*segment.start_xy, segment.target[2]])
            self._plan.append(_Segment.line(pose[:2], back))
            if abs(wrap(float(self._origin[2] - segment.target[2]))) > self.config.yaw_tolerance_rad:
                self._plan.append(_Segment.turn_to(float(self._origin[2])))
        if self._plan:
            self._begin_segment(now_s, pose)

    def _finish(
        self, outcome: Outcome, reason: str, pose: np.ndarray, now_s: float, back_at_origin: bool = False
    ) -> MoveResult:
        if outcome is Outcome.DONE:
            self.nominal = self._planned_end.copy()
        elif back_at_origin:
            self.nominal = self._origin.copy()
        else:
            self.nominal = None
        self._plan = []
        self._recovering = False
        return MoveResult(self._action, outcome, reason, pose.copy(), now_s - self._move_start_s)

    # -- commands ----------------------------------------------------------------------------------------
    def _command(self, segment: _Segment, along: float, lateral: float, pose: np.ndarray, dt: float) -> Velocity:
        cfg = self.config
        if segment.rotate:
            self._speed = approach_speed(
                along, self._speed, cfg.max_angular_rps, cfg.angular_accel_rps2, cfg.min_angular_rps, dt
            )
            return Velocity(0.0, 0.0, self._speed)
        self._speed = approach_speed(
            along, self._speed, cfg.max_linear_mps, cfg.linear_accel_mps2, cfg.min_linear_mps, dt
        )
        heading = float(segment.target[2])
        yaw = float(pose[2])
        cos, sin = math.cos(yaw), math.sin(yaw)
        normal = np.array([-segment.direction[1], segment.direction[0]])
        if cfg.holonomic:
            correction = float(
                np.clip(cfg.cross_track_gain * lateral, -0.5 * cfg.max_linear_mps, 0.5 * cfg.max_linear_mps)
            )
            world = self._speed * segment.direction + correction * normal
            turn = cfg.heading_gain * wrap(heading - yaw)
            linear_x, linear_y = cos * world[0] + sin * world[1], -sin * world[0] + cos * world[1]
        else:
            # Travel along +-heading; steer the heading towards the line (sign works driving backwards too:
            # turning the body turns its direction of travel the same way).
            steer = math.atan2(cfg.cross_track_gain * lateral, max(abs(self._speed), cfg.min_linear_mps))
            steer = float(np.clip(steer, -MAX_STEER_RAD, MAX_STEER_RAD))
            turn = cfg.heading_gain * wrap(heading + steer - yaw)
            linear_x = self._speed * float(segment.direction @ np.array([cos, sin]))
            linear_y = 0.0
        turn = float(np.clip(turn, -cfg.max_angular_rps, cfg.max_angular_rps))
        return Velocity(float(linear_x), float(linear_y), turn)
