"""``twsbr-reset``: call the ``~/reset`` services (``std_srvs/Trigger``) of the twsbr nodes.

::

    twsbr-reset                      # observer, reference, then controller
    twsbr-reset twsbr_controller     # only the controller (clears its latched fault)
    twsbr-reset --observer           # also the observer of a running, healthy loop
    twsbr-reset --namespace /robot1

ros2cli is not on PyPI; this is ``ros2 service call /twsbr_controller/reset
std_srvs/srv/Trigger`` for each node. The observer goes first so that the controller, when its
fault is cleared, pairs fresh estimates. The observer refuses its ``~/reset`` while the loop
runs and it is healthy (a reset mid-run throws the estimate away and topples the robot; a
restarted driver needs none: the nodes follow its new time base); ``--observer`` calls its
``~/force_reset`` instead. Exit status 0 when every reset succeeded, 1 when one was refused or
a service did not answer within ``--timeout`` seconds.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from twsbr_common.runtime import startup_error

#: Nodes reset by default, in this order.
DEFAULT_NODES = ("twsbr_observer", "twsbr_reference", "twsbr_controller")
#: The node whose reset refuses on a healthy loop unless forced.
OBSERVER = "twsbr_observer"


def reset_nodes(
    node: Node, names: Sequence[str], namespace: str, timeout: float, *, force_observer: bool
) -> int:
    """Call ``<namespace>/<name>/reset`` for each name (the observer's ``force_reset`` with
    ``force_observer``); print each answer; 0 if all succeeded."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    status = 0
    for name in names:
        verb = "force_reset" if force_observer and name == OBSERVER else "reset"
        service = f"{namespace.rstrip('/')}/{name}/{verb}"
        client = node.create_client(Trigger, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                print(f"{service}: not available within {timeout:g} s", file=sys.stderr)
                status = 1
                continue
            future = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=timeout)
            response = future.result()
            if response is None:
                print(f"{service}: no answer within {timeout:g} s", file=sys.stderr)
                status = 1
                continue
            print(f"{service}: {'ok' if response.success else 'REFUSED'}: {response.message}")
            if not response.success:
                status = 1
        finally:
            node.destroy_client(client)
    executor.shutdown()
    return status


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``twsbr-reset``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="twsbr-reset", description="Reset twsbr nodes through their ~/reset services."
    )
    parser.add_argument(
        "nodes", nargs="*", default=list(DEFAULT_NODES), help="node names (default: %(default)s)"
    )
    parser.add_argument(
        "--observer", action="store_true",
        help="reset the observer even while the loop runs healthily (it refuses otherwise)",
    )
    parser.add_argument("--namespace", default="/", help="namespace of the nodes")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds per service")
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    problem = startup_error([])
    if problem is not None:
        print(f"twsbr-reset: error: {problem}", file=sys.stderr)
        return 2
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node("twsbr_reset", context=context)
        try:
            names = list(args.nodes)
            if args.observer and OBSERVER not in names:
                names.insert(0, OBSERVER)
            return reset_nodes(node, names, args.namespace, args.timeout,
                               force_observer=args.observer)
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
