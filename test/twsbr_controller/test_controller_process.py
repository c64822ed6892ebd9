"""A controller process (``python -m twsbr_controller.controller_node``): on wall time its
kernels run as plain Python, numba not even imported (the fast restart of issue 15,
twsbr_core.compilation); in lockstep they are compiled. It says which on /diagnostics and
commands either way."""

from __future__ import annotations

import subprocess
import sys

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from twsbr_common import topics
from twsbr_common.health import DIAGNOSTICS, DIAGNOSTICS_QOS, statuses_named, values_of
from twsbr_common.runtime import DATA_QOS, set_stamp
from twsbr_testing.nodes import NAMES, joint_state, spin_until


def _reference() -> JointTrajectory:
    msg = JointTrajectory(joint_names=NAMES, points=[JointTrajectoryPoint(
        positions=[0.0] * 3, velocities=[0.0] * 3, accelerations=[0.0] * 3)])
    set_stamp(msg.header.stamp, 0)
    return msg


@pytest.mark.parametrize(('sim_time', 'kernels'), [(False, 'plain Python'), (True, 'compiled')])
def test_a_controller_process_compiles_its_kernels_only_in_lockstep(
    context: Context, ros_env: dict[str, str], sim_time: bool, kernels: str
) -> None:
    probe = Node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    diagnostics: list[DiagnosticArray] = []
    efforts: list[JointState] = []
    probe.create_subscription(DiagnosticArray, DIAGNOSTICS, diagnostics.append, DIAGNOSTICS_QOS)
    probe.create_subscription(JointState, topics.CONTROL_EFFORT, efforts.append, DATA_QOS)
    est, slope, ref = (probe.create_publisher(JointState, topics.ESTIMATED_STATE, DATA_QOS),
                       probe.create_publisher(JointState, topics.ESTIMATED_SLOPE, DATA_QOS),
                       probe.create_publisher(JointTrajectory, topics.REFERENCE, DATA_QOS))
    proc = subprocess.Popen(
        [sys.executable, '-m', 'twsbr_controller.controller_node', '--ros-args',
         '-p', 'diagnostics_period:=0.2', '-p', f'use_sim_time:={str(sim_time).lower()}'],
        env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        def status() -> dict[str, str] | None:
            found = statuses_named(diagnostics, 'twsbr_controller')
            return values_of(found[-1]) if found else None

        assert spin_until(executor, lambda: status() is not None and min(
            p.get_subscription_count() for p in (est, slope, ref)) >= 1, timeout=60.0)
        assert status()['kernels'] == kernels
        slope.publish(joint_state(0, ['alpha'], (0.0,), effort=(1.0,)))
        ref.publish(_reference())
        est.publish(joint_state(0, NAMES, (0.0, 0.05, 0.0), (0.0, 0.0, 0.0)))
        assert spin_until(executor, lambda: bool(efforts), timeout=10.0)
        assert abs(efforts[0].effort[0]) > 0.1  # C_psi against a 0.05 rad lean
    finally:
        proc.terminate()
        _, stderr = proc.communicate(timeout=30)
        executor.shutdown()
        probe.destroy_node()
    assert proc.returncode == 0, stderr[-2000:]
