"""twsbr-launch without starting a graph: flags from the tunables table, each value to the
node processes that declare it, one-line errors (exit status 2) on bad input, and the
monitor fed by a publisher in the test's own process."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.context import Context

from twsbr_bringup import launch


def _params(argv: list[str]) -> dict[str, dict[str, str]]:
    """Per process: the ``-p name:=text`` it is started with."""
    commands = launch.graph_commands(launch.build_parser().parse_args([*argv, '--out', 'x']))
    out = {}
    for key, cmd in commands.items():
        pairs = [cmd[i + 1] for i, token in enumerate(cmd) if token == '-p']
        out[key] = dict(pair.split(':=', 1) for pair in pairs)
    return out


def test_each_value_goes_to_the_nodes_that_declare_it() -> None:
    p = _params(['--rate', '100', '--observer-theta', '12', '--control-model', 'paper',
                 '--mode', 'realtime'])
    # The observer sizes its dropout monitor from the rate: it must get the simulator's.
    assert p['sim']['rate'] == p['observer']['rate'] == '100.0'
    assert 'rate' not in p['reference'] and 'rate' not in p['controller']
    assert p['observer']['observer.theta'] == '12.0' and 'observer.theta' not in p['sim']
    assert {k for k in p if p[k].get('control.model') == 'paper'} == {
        'observer', 'reference', 'controller'}
    assert p['sim']['mode'] == 'realtime' and 'use_sim_time' not in p['sim']
    assert p['sim']['wait_for_monitor'] == 'true'
    assert all(v['scenario'] == 'paper_scenario_1' for v in p.values())


def test_plant_sets_both_models_and_lockstep_sets_sim_time() -> None:
    p = _params(['--plant', 'paper'])
    assert p['sim']['plant.model'] == 'paper' and 'plant.model' not in p['observer']
    assert p['controller']['control.model'] == 'paper'
    assert all(v['use_sim_time'] == 'true' for v in p.values())


def test_a_scenario_file_is_passed_as_an_absolute_path(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / 'mine.yaml').write_text('name: mine\nduration: 1.0\n')
    monkeypatch.chdir(tmp_path)
    assert _params(['--scenario', 'mine.yaml'])['sim']['scenario'] == str(tmp_path / 'mine.yaml')


def test_the_mujoco_graph_routes_the_same_values() -> None:
    p = _params(['--plant', 'mujoco', '--rate', '100', '--actuator-torque-limit', '20'])
    assert p['sim']['rate'] == p['observer']['rate'] == '100.0'
    assert p['sim']['actuator.torque_limit'] == p['adapter']['actuator.torque_limit'] == '20.0'
    assert p['adapter']['robot.R'] == '0.106'


@pytest.mark.parametrize(
    ('argv', 'env', 'message'),
    [
        (['--rate', '1e12'], {}, "'rate' must be in [1, 10000] Hz"),
        (['--law', 'lqr'], {}, 'unrecognized arguments: --law lqr (did you mean --control-law?)'),
        (['--rat', '100'], {}, '(did you mean --rate?)'),  # no abbreviations
        (['--plant', 'paper', '--control-model', 'physical'], {},
         '--plant sets plant.model and control.model: not with --control-model'),
        (['--plant', 'mujoco', '--noise-power', '1e-9'], {},
         "'noise.power' is not a parameter of any of"),
        (['--duration', '3600', '--rate', '1000'], {}, 'at most 2000000 samples'),
        ([], {'TWSBR_EXECUTOR': 'multi'}, "TWSBR_EXECUTOR must be one of"),
        ([], {'ROS_DOMAIN_ID': 'x'}, 'ROS_DOMAIN_ID must be an integer in [0, 232]'),
    ],
)
def test_bad_input_is_one_line_and_status_2(
    argv: list[str], env: dict[str, str], message: str, tmp_path: Path,
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    out = tmp_path / 'run'
    assert launch.main([*argv, '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('twsbr-launch: error:') and len(err.strip().splitlines()) == 1, err
    assert message in err
    assert not out.exists()  # nothing started, nothing written


def test_monitor_files_raw_messages_by_stamp_and_decodes_them_into_rows(context: Context) -> None:
    """Through DDS: three samples on every monitored topic, sample 2 without its sliding
    variables; the rows hold exactly what was published, recorder_ready follows sample 0."""
    import time

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Empty
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from twsbr_common import topics
    from twsbr_common.runtime import DATA_QOS, LATCHED_QOS, set_stamp

    monitor = launch.Monitor(context)
    source = Node('source', context=context)
    ready: list[Empty] = []
    source.create_subscription(Empty, topics.RECORDER_READY, ready.append, LATCHED_QOS)
    pubs = {topic: source.create_publisher(cls, topic, DATA_QOS)
            for topic, cls in launch.MONITORED_TYPES.items()}
    executor = SingleThreadedExecutor(context=context)
    for node in (monitor, source):
        executor.add_node(node)
    deadline = time.monotonic() + 10.0
    while (any(p.get_subscription_count() == 0 for p in pubs.values())
           and time.monotonic() < deadline):
        executor.spin_once(timeout_sec=0.05)

    def message(topic: str, k: int) -> JointState | JointTrajectory:
        if topic == topics.REFERENCE:
            msg = JointTrajectory(points=[JointTrajectoryPoint(
                positions=[k, 1.0, 2.0], velocities=[0.1, 0.0, 0.2],
                accelerations=[0.01, 0.0, 0.02])])
        else:
            msg = JointState(position=[k + 0.5, 0.25, -1.0], velocity=[3.0, 4.0, 5.0],
                             effort=[6.0, 7.0, 8.0, 9.0])
        set_stamp(msg.header.stamp, k * 5_000_000)
        return msg

    for k in range(3):
        for topic, pub in pubs.items():
            if not (k == 2 and topic == topics.SLIDING_VARIABLES):
                pub.publish(message(topic, k))
    published = 3 * len(pubs) - 1
    deadline = time.monotonic() + 10.0
    while ((sum(map(len, monitor.messages.values())) < published or not ready)
           and time.monotonic() < deadline):
        executor.spin_once(timeout_sec=0.05)
    try:
        assert ready, 'no recorder_ready after sample 0 had every topic'
        assert not monitor.complete()  # sample 2 lacks its sliding variables
        stamps = monitor.stamps()
        assert stamps['/' + topics.SLIDING_VARIABLES] == {0, 5_000_000}
        assert stamps['/' + topics.GROUND_TRUTH_STATE] == {0, 5_000_000, 10_000_000}
        series = monitor.series()
        assert list(series['t']) == [0.0, 0.005, 0.01]
        assert list(series['x']) == [0.5, 1.5, 2.5] and list(series['x_dot']) == [3.0] * 3
        assert list(series['x_r']) == [0.0, 1.0, 2.0] and list(series['c_psi']) == [6.0] * 3
        assert list(series['s_0'][:2]) == [0.5, 1.5] and np.isnan(series['s_0'][2])
    finally:
        executor.shutdown()
        for node in (monitor, source):
            node.destroy_node()
