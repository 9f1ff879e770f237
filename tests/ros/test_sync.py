"""Exact-stamp synchronisation."""

from semantic_exploration.ros.sync import ExactStampSync


def test_completes_when_every_topic_has_the_stamp() -> None:
    sync = ExactStampSync(("a", "b"))
    assert sync.add("a", 10, 1) == (None, None)
    assert sync.received(10) == {"a": 1} and sync.received(11) == {}
    frame, warning = sync.add("b", 10, 2)
    assert frame == {"a": 1, "b": 2} and warning is None
    assert sync.received(10) == {}


def test_old_and_repeated_stamps_are_reported() -> None:
    sync = ExactStampSync(("a",))
    sync.add("a", 10, 1)
    frame, warning = sync.add("a", 10, 1)
    assert frame is None and "repeats" in warning
    frame, warning = sync.add("a", 5, 1)
    assert frame is None and "older" in warning


def test_incomplete_stamps_do_not_pile_up() -> None:
    sync = ExactStampSync(("a", "b"), max_pending=3)
    warnings = [sync.add("a", stamp, stamp)[1] for stamp in range(5)]
    assert len(sync.pending) <= 3
    assert any(w and "never completed" in w for w in warnings)
    frame, _ = sync.add("b", 4, "x")
    assert frame == {"a": 4, "b": "x"} and not sync.pending
