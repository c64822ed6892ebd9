"""The controller process (``ros2 run twsbr_controller controller_node``): the node of
:mod:`twsbr_controller.node` (topics, safety, recovery: see there) in a process built to start
fast, since a controller restarted on a running robot must command again within 1 s (issue 15;
``bench/controller_startup.py``):

* its DDS participant opens first, before the node's module is imported (numpy, the law),
  so discovery runs meanwhile and the node is matched by the time it is built;
* on wall time the law's kernels run as plain Python (:mod:`twsbr_core.compilation`): numba's
  import and first dispatch would cost about 0.6 s more.

Importing this module is cheap: ``ControllerNode`` and ``PARAMETERS`` are
:mod:`twsbr_controller.node`'s, imported on first use.
"""

from __future__ import annotations

from typing import Any

from twsbr_common.runtime import run_node
from twsbr_core import compilation


def __getattr__(name: str) -> Any:
    """:mod:`twsbr_controller.node`'s names (``ControllerNode``, ``PARAMETERS``), imported
    on first use (PEP 562), so that :func:`main` runs before that import."""
    from . import node

    return getattr(node, name)


def _build(**kwargs: Any) -> Any:
    from .node import ControllerNode  # after the participant is open: see the module doc

    return ControllerNode(**kwargs)


def main(argv: list[str] | None = None) -> int:
    """Run the controller node; exit status 2 on a bad configuration."""
    compilation.defer()  # no effect where the kernels are imported already (a test, a container)
    return run_node(_build, 'twsbr_controller', argv, open_participant_first=True)


if __name__ == '__main__':
    raise SystemExit(main())
