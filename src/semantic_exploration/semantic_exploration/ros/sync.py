"""Exact-stamp synchronisation of several topics, like message_filters' ExactTime policy.

Lock-step frames carry one stamp across all topics; a set is complete when every topic has a message
with that stamp. Stamps that go backwards or repeat are reported, so nodes can log and drop them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any


@dataclass
class ExactStampSync:
    """Collect messages per stamp until every topic has one."""

    topics: Sequence[str]
    max_pending: int = 32
    """Incomplete stamps kept; older ones are dropped (a lost message must not stall the node forever)."""
    pending: dict[int, dict[str, Any]] = field(default_factory=dict)
    last_complete: int = -1

    def add(self, topic: str, stamp: int, msg: Any) -> tuple[dict[str, Any] | None, str | None]:
        """Add one message; returns (the complete set or None, a warning or None)."""
        if stamp <= self.last_complete:
            kind = "repeats" if stamp == self.last_complete else "is older than"
            return None, f"{topic}: stamp {stamp} {kind} the last processed stamp {self.last_complete}; dropped"
        slot = self.pending.setdefault(stamp, {})
        warning = f"{topic}: second message for stamp {stamp}; kept the newer" if topic in slot else None
        slot[topic] = msg
        if len(slot) < len(self.topics):
            if len(self.pending) > self.max_pending:
                oldest = min(self.pending)
                del self.pending[oldest]
                warning = f"stamp {oldest} never completed ({len(self.topics)} topics expected); dropped"
            return None, warning
        del self.pending[stamp]
        for older in [s for s in self.pending if s < stamp]:
            del self.pending[older]
        self.last_complete = stamp
        return slot, warning

    def received(self, stamp: int) -> dict[str, Any]:
        """The messages of ``stamp``'s incomplete set so far, by topic (empty if none or if it completed)."""
        return self.pending.get(stamp, {})

    def is_repeat(self, stamp: int) -> bool:
        """Whether ``stamp`` is the frame last completed: the upstream re-sent it because our answer to it was
        lost, so the node answers it again (unchanged) instead of processing it."""
        return stamp == self.last_complete

    def reset(self) -> None:
        """Forget everything (e.g. the upstream restarted its clock)."""
        self.pending.clear()
        self.last_complete = -1
