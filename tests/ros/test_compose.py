"""The composed process's own settings (its graph's behaviour is tested against the four processes in test_graph)."""

from __future__ import annotations

import os

import pytest

from semantic_exploration.ros import compose

pytestmark = pytest.mark.ros


@pytest.mark.parametrize(("given", "expected"), [(None, "ASYNCHRONOUS"), ("SYNCHRONOUS", "SYNCHRONOUS")])
def test_the_composed_process_sends_asynchronously_unless_told_otherwise(
    monkeypatch: pytest.MonkeyPatch, given: str | None, expected: str
) -> None:
    name = compose.PUBLICATION_MODE[0]
    if given is None:
        monkeypatch.delenv(name, raising=False)
    else:
        monkeypatch.setenv(name, given)
    seen: list[str | None] = []
    # Recorded when the nodes would be made, which is when Fast DDS reads it.
    monkeypatch.setattr(compose, "run_nodes", lambda *args, **kwargs: seen.append(os.environ.get(name)))
    compose.main([])
    assert seen == [expected]
