"""``twsbr-container``: twsbr nodes composed in one process, spun by one executor.

The rclpy counterpart of an rclcpp component container: the nodes named on the command line
are built in one process, in one rclpy context, and spun by one
:func:`~twsbr_common.executors.make_executor` executor (the EventsExecutor by default), and a
message between two of them is handed over in the process while nobody else listens
(:mod:`twsbr_common.intraprocess`) instead of a round trip through the loopback and a second
Python process::

    twsbr-container sim observer reference controller --ros-args -p use_sim_time:=true \\
        -p twsbr_sim:duration:=5.0 -p twsbr_observer:rate:=200.0

(``ros2 run twsbr_bringup twsbr-container ...`` in a colcon install). The topic contract is
the one of the separate processes: a topic that recorders, other processes or other RMWs
subscribe to goes through the middleware, to every subscriber. Each node keeps its own entry
point and runs alone as before.

Parameters: ``-p name:=value`` goes to every node of the process, and a node refuses a
parameter it does not declare (:func:`twsbr_common.params.refuse_unknown`), so a parameter
only some of the nodes take is given as ``-p <node name>:name:=value`` (rcl's node-targeted
form; :func:`container_command` builds it from tunable values), or in a params file under the
node's name. The node names are those of the separate processes (:data:`COMPONENTS`).

Exit status: the simulator's (0 at the end of the run) when it is composed, 0 on SIGINT /
SIGTERM, 2 on a bad node name or configuration.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from twsbr_common.params import node_executable, node_parameters, ros_arguments, route
from twsbr_common.runtime import EXIT_CONFIG_ERROR, run_nodes
from twsbr_core.params import ConfigError
from twsbr_core.tunables import tunable

PROG = 'twsbr-container'

#: Composable nodes: name -> (module ``<package>.<executable>``, node class, ROS node name).
#: Built in this order whatever the order of the command line: the simulator first, so its
#: start-up barrier sees the others arrive like separate processes would.
COMPONENTS: dict[str, tuple[str, str, str]] = {
    'sim': ('twsbr_sim.sim_node', 'SimNode', 'twsbr_sim'),
    'observer': ('twsbr_observer.observer_node', 'ObserverNode', 'twsbr_observer'),
    'reference': ('twsbr_reference.reference_node', 'ReferenceNode', 'twsbr_reference'),
    'controller': ('twsbr_controller.controller_node', 'ControllerNode', 'twsbr_controller'),
}
#: The four nodes of the model graph (``twsbr-launch --composed``).
GRAPH = ('sim', 'observer', 'reference', 'controller')


def component_names(words: Sequence[str]) -> list[str]:
    """The node names of a container command line, in :data:`COMPONENTS` order.

    Raises:
        ConfigError: no name, an unknown one, or one given twice.
    """
    unknown = [w for w in words if w not in COMPONENTS]
    if unknown:
        raise ConfigError(f'unknown node {unknown[0]!r}; choose from {list(COMPONENTS)}')
    if not words:
        raise ConfigError(f'name at least one node to compose: {list(COMPONENTS)}')
    twice = sorted({w for w in words if list(words).count(w) > 1})
    if twice:
        raise ConfigError(f'node {twice[0]!r} given twice (one instance per node name)')
    return [name for name in COMPONENTS if name in words]


def component_factory(name: str) -> Callable[[], Node]:
    """The class of component ``name``, imported (a node of the default context)."""
    module, cls, _ = COMPONENTS[name]
    return getattr(importlib.import_module(module), cls)


def container_command(
    names: Sequence[str], values: Mapping[str, Any], python: str = sys.executable
) -> list[str]:
    """The ``twsbr-container`` command composing ``names`` with tunable ``values``.

    Each value goes, node-targeted (``-p twsbr_sim:rate:=200.0``), to every composed node
    that declares it (:func:`twsbr_common.params.route`, as the separate processes get
    them); ``use_sim_time`` to all in lockstep (``values['mode']``, default lockstep).

    Raises:
        ConfigError: a value none of the nodes declares.
    """
    modules = [(name, COMPONENTS[name][0]) for name in names]
    routed = route(values, node_parameters(modules))
    lockstep = values.get('mode', tunable('mode').default) == 'lockstep'
    args = ['-p', 'use_sim_time:=true'] if lockstep else []
    for name in names:
        node = COMPONENTS[name][2]
        rules = ros_arguments(routed[name])
        args += [f'{node}:{rule}' if rule != '-p' else rule for rule in rules]
    return [*node_executable('twsbr_bringup.container', python), *names, '--ros-args', *args]


def compose(context: Context, names: Sequence[str], values: Mapping[str, Any]) -> list[Node]:
    """Build the components ``names`` in ``context`` with tunable ``values`` (routed as by
    :func:`container_command`, given as ``parameter_overrides``), in :data:`COMPONENTS` order.

    The caller adds them to one executor and destroys them.

    Raises:
        ConfigError: a value none of the nodes declares; a node's own configuration error
            (see :data:`twsbr_common.runtime.CONFIG_ERRORS`) propagates after the nodes
            built so far are destroyed.
    """
    names = component_names(names)
    routed = route(values, node_parameters([(n, COMPONENTS[n][0]) for n in names]))
    lockstep = values.get('mode', tunable('mode').default) == 'lockstep'
    nodes: list[Node] = []
    try:
        for name in names:
            overrides = [Parameter(k, value=list(v) if isinstance(v, tuple) else v)
                         for k, v in routed[name].items()]
            if lockstep:
                overrides.append(Parameter('use_sim_time', value=True))
            nodes.append(component_factory(name)(context=context, parameter_overrides=overrides))
    except BaseException:
        for node in reversed(nodes):
            node.destroy_node()
        raise
    return nodes


class BagRecorder:
    """``twsbr-record``'s :class:`~twsbr_tools.record.Recorder` composed into a process:
    an MCAP bag at ``path`` of the default topics, for the executor of the graph.

    In the graph's executor its callbacks run in arrival order between the graph's, so a
    lockstep graph cannot outrun it (a recorder process falls behind a composed graph, and
    the keep-last queues then drop samples). ``ready_topic``: the start-up handshake topic.
    """

    def __init__(
        self, context: Context, path: Path, ready_topic: str | None = None,
        lockstep: bool = True,
    ) -> None:
        from rclpy.clock import Clock, ClockType

        from twsbr_tools import bagwriter
        from twsbr_tools.record import DEFAULT_TOPICS, Recorder

        self.path = path
        self.writer = bagwriter.BagWriter(
            path, 'mcap', custom_data={'recorder': f'{PROG} (composed twsbr-record)'},
            library=PROG,
        )
        # As twsbr-record: sim time and the stamp audit in lockstep (one message per sample
        # stamp on every sample topic); no message info, which the graph's EventsExecutor
        # cannot pass (so no sequence-number count: the stamp audit and DDS's lost events are
        # the loss accounting here).
        self.node = Recorder(context, self.writer, [t for t, _ in DEFAULT_TOPICS],
                             use_sim_time=lockstep, ready_topic=ready_topic,
                             check_stamps=lockstep, message_info=False)
        self.writer.open()
        # What a SIGKILL can lose stays bounded by the writer's flush period, as in the tool.
        self.node.create_timer(bagwriter.FLUSH_PERIOD_S / 2, self.writer.flush_if_due,
                               clock=Clock(clock_type=ClockType.STEADY_TIME))

    def close(self) -> str | None:
        """Stop recording and close the bag; what was lost or not written (one line), or None."""
        from twsbr_tools.record import loss_lines

        self.node.stop()
        self.node.finish_audit()
        self.writer.close()
        problems = loss_lines(self.node.stats, self.node.unrecorded)
        self.node.destroy_node()
        return f'{self.path}: ' + '; '.join(problems) if problems else None


def _split(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(node names, the rest from ``--ros-args`` on) of ``argv`` without the program name."""
    words = list(argv)
    cut = words.index('--ros-args') if '--ros-args' in words else len(words)
    return words[:cut], words[cut:]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-container``; returns the exit status."""
    args = list(sys.argv if argv is None else argv)
    words, ros_args = _split(args[1:])
    if any(w in ('-h', '--help') for w in words):
        print(__doc__)
        return 0
    try:
        names = component_names(words)
    except ConfigError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return EXIT_CONFIG_ERROR
    factories = [component_factory(name) for name in names]
    return run_nodes(factories, PROG, [args[0], *ros_args])


if __name__ == '__main__':
    raise SystemExit(main())
