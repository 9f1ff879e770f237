"""The base's lock-step bookkeeping: which image becomes a frame, and what its feedback says."""

import pytest

from semantic_exploration.base.frames import NO_ACTION, FrameGate, FrameReport, Phase

MS = 1_000_000


def test_frames_follow_moves_and_episodes_follow_each_other() -> None:
    gate = FrameGate(episode_steps=2, episodes=2, settle_ns=100 * MS)
    assert gate.offer_image(1 * MS) is None and not gate.accept_action()  # not started
    gate.begin(10 * MS)
    assert gate.offer_image(10 * MS) is None  # taken before the start
    first = gate.offer_image(20 * MS)
    assert first == FrameReport(0, 0, NO_ACTION, False, True, False)
    assert gate.offer_image(30 * MS) is None  # one frame per action
    assert gate.accept_action() and gate.phase is Phase.MOVING
    assert not gate.accept_action()  # a second action while moving is dropped
    assert gate.move_finished(4, False, 1000 * MS) == FrameReport(0, 1, 4, False, False, False)
    assert gate.offer_image(1050 * MS) is None  # the robot is still settling
    assert gate.offer_image(1100 * MS) is None  # exactly the settle time: not after it
    assert gate.offer_image(1101 * MS) == FrameReport(0, 1, 4, False, False, False)
    assert gate.last_frame_stamp_ns == 1101 * MS
    assert gate.accept_action()
    final = gate.move_finished(0, True, 2000 * MS)
    assert final == FrameReport(0, 2, 0, True, False, True)
    assert gate.offer_image(2200 * MS) == final
    # No action follows a final frame: the next image starts episode 1 where the robot stands.
    assert not gate.accept_action()
    assert gate.offer_image(2200 * MS) is None
    assert gate.offer_image(2300 * MS) == FrameReport(1, 0, NO_ACTION, False, True, False)
    for step in (1, 2):
        assert gate.accept_action()
        gate.move_finished(5, False, (3000 + 1000 * step) * MS)
        report = gate.offer_image((3200 + 1000 * step) * MS)
        assert report is not None and report.step == step
    assert report.episode_end and gate.finished  # the budget of two episodes is spent
    assert gate.offer_image(9000 * MS) is None and not gate.accept_action()


def test_no_budget_runs_forever() -> None:
    gate = FrameGate(episode_steps=1)
    gate.begin(0)
    for episode in range(5):
        assert gate.offer_image((10 * episode + 1) * MS).episode_start  # type: ignore[union-attr]
        assert gate.accept_action()
        gate.move_finished(1, False, (10 * episode + 2) * MS)
        assert gate.offer_image((10 * episode + 3) * MS).episode_end  # type: ignore[union-attr]
    assert not gate.finished


@pytest.mark.parametrize(("steps", "episodes", "settle"), [(0, 1, 0), (5, -1, 0), (5, 1, -1)])
def test_bad_arguments_are_refused(steps: int, episodes: int, settle: int) -> None:
    with pytest.raises(ValueError):
        FrameGate(steps, episodes, settle)


def test_misuse_is_refused() -> None:
    gate = FrameGate(3)
    with pytest.raises(RuntimeError, match="no move in progress"):
        gate.move_finished(0, False, 0)
    gate.begin(0)
    with pytest.raises(RuntimeError, match="already started"):
        gate.begin(1)
