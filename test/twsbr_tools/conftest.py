"""Fixtures of the twsbr_tools tests."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from twsbr_testing.tools import Graph


@pytest.fixture
def graph_factory(ros_env: dict[str, str]) -> Iterator[Callable[..., Graph]]:
    made: list[Graph] = []

    def make(pubs: dict[str, type] | None = None, qos: Any = None) -> Graph:
        made.append(Graph(ros_env, pubs, qos))
        return made[-1]

    yield make
    for g in made:
        g.close()
