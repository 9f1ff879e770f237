"""Which camera image becomes the graph's next frame, and what its move feedback says.

A real camera streams images whether the robot moves or not; the graph must map one image per action,
taken once the action is over. :class:`FrameGate` is the base's side of the lock-step loop: after a move
has ended (its end time, the stamp of the base's feedback) it accepts the first image stamped more than
``settle_ns`` later as the next frame, then waits for the policy's next action. It also numbers episodes
and steps as the discrete simulator does: each episode starts with a frame of no action, and its
``episode_steps``-th action's frame ends it (mapped and scored, no action follows); the next episode
starts from wherever the robot stands, with the next image.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

NO_ACTION = 255
"""``FrameReport.action`` of an episode's first frame (exploration_msgs/MoveFeedback.NO_ACTION)."""


class Phase(enum.Enum):
    """Where the lock-step loop stands."""

    IDLE = "idle"
    """Not started."""
    AWAIT_FRAME = "await_frame"
    """The next camera image after ``not_before_ns`` becomes a frame."""
    AWAIT_ACTION = "await_action"
    """A frame is out; the policy's action is awaited."""
    MOVING = "moving"
    """An action is being executed."""
    FINISHED = "finished"
    """The episode budget is spent."""


@dataclass(frozen=True)
class FrameReport:
    """What a frame says about the move before it: the fields of exploration_msgs/MoveFeedback."""

    episode: int
    step: int
    """Actions taken in this episode, up to and including the one this frame follows."""
    action: int
    """The action this frame follows, or NO_ACTION on an episode's first frame."""
    collided: bool
    """That action was refused (the bump signal)."""
    episode_start: bool
    episode_end: bool


class FrameGate:
    """The lock-step bookkeeping of a base that streams images; see the module docstring."""

    def __init__(self, episode_steps: int, episodes: int = 0, settle_ns: int = 0) -> None:
        if episode_steps < 1:
            raise ValueError(f"episode_steps must be >= 1, got {episode_steps}")
        if episodes < 0 or settle_ns < 0:
            raise ValueError("episodes and settle_ns must be >= 0")
        self.episode_steps = episode_steps
        self.episodes = episodes
        """Episode budget; 0 = no end."""
        self.settle_ns = settle_ns
        self.phase = Phase.IDLE
        self.not_before_ns = 0
        self._next = FrameReport(0, 0, NO_ACTION, False, True, False)
        self.last_frame: FrameReport | None = None
        self.last_frame_stamp_ns: int | None = None

    def begin(self, now_ns: int) -> None:
        """Start the first episode: the next image stamped after ``now_ns`` is its first frame."""
        if self.phase is not Phase.IDLE:
            raise RuntimeError(f"already started ({self.phase.value})")
        self.phase, self.not_before_ns = Phase.AWAIT_FRAME, now_ns

    def offer_image(self, stamp_ns: int) -> FrameReport | None:
        """An image stamped ``stamp_ns`` arrived: its report if it is the next frame, else None."""
        if self.phase is not Phase.AWAIT_FRAME or stamp_ns <= self.not_before_ns:
            return None
        report = self._next
        self.last_frame, self.last_frame_stamp_ns = report, stamp_ns
        if not report.episode_end:
            self.phase = Phase.AWAIT_ACTION
        elif self.episodes and report.episode + 1 >= self.episodes:
            self.phase = Phase.FINISHED
        else:  # no action follows a final frame: the next image starts the next episode
            self._next = FrameReport(report.episode + 1, 0, NO_ACTION, False, True, False)
            self.not_before_ns = stamp_ns
        return report

    def accept_action(self) -> bool:
        """A policy action arrived: True (and now moving) if a frame awaits one, else False (drop it)."""
        if self.phase is not Phase.AWAIT_ACTION:
            return False
        self.phase = Phase.MOVING
        return True

    def move_finished(self, action: int, collided: bool, end_ns: int) -> FrameReport:
        """The action ended at ``end_ns``; returns the report the next frame will carry."""
        if self.phase is not Phase.MOVING:
            raise RuntimeError(f"no move in progress ({self.phase.value})")
        previous = self.last_frame
        assert previous is not None
        step = previous.step + 1
        self._next = FrameReport(previous.episode, step, int(action), bool(collided), False, step >= self.episode_steps)
        self.phase, self.not_before_ns = Phase.AWAIT_FRAME, end_ns + self.settle_ns
        return self._next

    @property
    def finished(self) -> bool:
        """Is the episode budget spent (the last final frame handed out)?"""
        return self.phase is Phase.FINISHED
