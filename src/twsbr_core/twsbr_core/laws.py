"""Control laws that other packages provide, found by name (Python entry points).

A law of :data:`~twsbr_core.control.LAWS` that is not implemented here (``mpc``: the
constrained MPC of ``twsbr_mpc``, which needs a QP solver) is provided by another package
through an entry point of group :data:`GROUP`, named after the law, whose object builds the
controller from a :class:`~twsbr_core.scenario.Scenario`::

    entry_points={"twsbr_core.control_laws": ["mpc = twsbr_mpc.controller:build"]}

:func:`twsbr_core.loop.build_controller` calls :func:`provided_law` for such a law, so every
user of the builder (the controller node, the offline loop, the benchmarks) runs it while the
dependency points from the provider to the core, never back.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

from .params import ConfigError

#: Entry-point group of the provided laws.
GROUP = "twsbr_core.control_laws"
#: Provided law -> the package (distribution) that provides it.
PROVIDERS = {"mpc": "twsbr_mpc"}


def provided_law(law: str) -> Callable[[Any], Any]:
    """The builder (``scenario -> controller``) of ``law``, from its provider's entry point.

    Raises:
        ConfigError: no installed package provides ``law`` (naming the one that would).
    """
    found = entry_points(group=GROUP, name=law)
    if not found:
        provider = PROVIDERS.get(law, "a package")
        raise ConfigError(
            f"control law '{law}' is provided by {provider}, which is not installed "
            f"(no '{GROUP}' entry point named '{law}')"
        )
    return next(iter(found)).load()
