"""ROS parameters from the tunables table: what each node declares, how overrides reach the
core, and that a node refuses what it does not understand (in-process and as a process)."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from twsbr_common.params import process_commands, ros_arguments, route
from twsbr_core.params import ConfigError
from twsbr_core.tunables import TUNABLES
from twsbr_observer.observer_node import ObserverNode
from twsbr_reference.reference_node import ReferenceNode
from twsbr_sim.sim_node import SimNode

pytestmark = pytest.mark.ros

#: (module, node class name) of every node with ROS parameters.
NODE_CLASSES = [
    ('twsbr_sim.sim_node', 'SimNode'),
    ('twsbr_observer.observer_node', 'ObserverNode'),
    ('twsbr_reference.reference_node', 'ReferenceNode'),
    ('twsbr_controller.controller_node', 'ControllerNode'),
    ('twsbr_ros2_control.adapter_node', 'AdapterNode'),
    ('twsbr_mujoco.plant_node', 'MujocoPlantNode'),
]
#: Parameters rclpy declares on every node.
RCLPY_OWN = {'use_sim_time', 'start_type_description_service'}


def _node_class(module: str, name: str) -> type:
    return getattr(importlib.import_module(module), name)


def test_bad_scenario_file(context: Context, tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nduration: -1\n')
    with pytest.raises(ConfigError, match="'duration' must be in"):
        ReferenceNode(context=context, parameter_overrides=[Parameter('scenario', value=str(bad))])


def test_overrides_reach_the_core(context: Context) -> None:
    node = ObserverNode(context=context, parameter_overrides=[
        Parameter('observer.theta', value=12.5), Parameter('control.model', value='paper'),
        Parameter('rate', value=100)])  # an integer where a double is expected: fine
    try:
        assert node.observer.config.theta == 12.5
        assert node.scenario.control_model == 'paper'
        assert node.scenario.control_rate == 100.0 and node.dropouts.period == 0.01
        assert node.get_parameter('rate').value == 100.0  # declared as the double it is
    finally:
        node.destroy_node()


@pytest.mark.parametrize(('module', 'cls'), NODE_CLASSES)
def test_each_node_declares_exactly_its_list(context: Context, module: str, cls: str) -> None:
    node = _node_class(module, cls)(context=context)
    try:
        names = importlib.import_module(module).PARAMETERS
        assert set(node._parameters) - RCLPY_OWN == set(names)
        for name in names:
            described = node.describe_parameters([name])[0]
            assert described.read_only and described.description, name
            if TUNABLES[name].in_scenario:  # typed, no value: the scenario's
                assert node._parameters[name].type_ == Parameter.Type.NOT_SET, name
    finally:
        node.destroy_node()


@pytest.mark.parametrize(('module', 'cls'), NODE_CLASSES)
def test_a_misspelt_parameter_is_refused_naming_the_right_one(
    context: Context, module: str, cls: str
) -> None:
    wanted = importlib.import_module(module).PARAMETERS[-1]
    typo = wanted[:-2] + wanted[-1]  # one letter dropped
    node_type = _node_class(module, cls)
    with pytest.raises(ConfigError) as info:
        node_type(context=context, parameter_overrides=[Parameter(typo, value=1.0)])
    assert "unknown parameter for " in str(info.value)
    assert f"'{typo}' (did you mean '{wanted}'?)" in str(info.value)


def test_a_parameter_of_another_node_is_refused(context: Context) -> None:
    with pytest.raises(ConfigError, match=r"unknown parameter for twsbr_sim: 'observer.theta'"):
        SimNode(context=context, parameter_overrides=[Parameter('observer.theta', value=12.0)])


def test_wrong_type_or_range_names_the_parameter(context: Context) -> None:
    theta = Parameter('observer.theta', value='abc')
    with pytest.raises(ConfigError, match=r"'observer.theta' must be a number, got 'abc'"):
        ObserverNode(context=context, parameter_overrides=[theta])
    rate = "'rate' must be in [1, 10000] Hz, got 1000000000000.0"
    with pytest.raises(ConfigError, match=re.escape(rate)):
        SimNode(context=context, parameter_overrides=[Parameter('rate', value=1e12)])
    with pytest.raises(ConfigError, match=r"'duration' must be in \(0, 3600\] s, got 1e\+308"):
        SimNode(context=context, parameter_overrides=[Parameter('duration', value=1e308)])


def test_params_files_are_checked_too(ros_env: dict[str, str], tmp_path: Path) -> None:
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    observer:\n      theta: 12.0\n'
                      '      thetta: 1.0\n')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']),
               args=['--ros-args', '--params-file', str(params)])
    try:
        with pytest.raises(ConfigError, match=r"'observer.thetta' \(did you mean "
                                              r"'observer.theta'\?\)"):
            ObserverNode(context=ctx)
        params.write_text('/**:\n  ros__parameters:\n    observer: {theta: 12.0}\n')
    finally:
        ctx.try_shutdown()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']),
               args=['--ros-args', '--params-file', str(params)])
    try:
        node = ObserverNode(context=ctx)
        assert node.observer.config.theta == 12.0
        node.destroy_node()
    finally:
        ctx.try_shutdown()


def test_values_go_to_the_processes_that_declare_them() -> None:
    processes = {'a': ('rate', 'mode'), 'b': ('rate', 'observer.theta')}
    assert route({'rate': 100.0, 'observer.theta': 12.0}, processes) == {
        'a': {'rate': 100.0}, 'b': {'rate': 100.0, 'observer.theta': 12.0}}
    with pytest.raises(ConfigError, match="'noise.power' is not a parameter of any of"):
        route({'noise.power': 1e-9}, processes)
    commands = process_commands([('obs', 'twsbr_observer.observer_node')], {'rate': 100.0},
                                python='py')
    assert commands['obs'] == ['py', '-m', 'twsbr_observer.observer_node', '--ros-args',
                               '-p', 'use_sim_time:=true', '-p', 'rate:=100.0']  # lockstep
    assert ros_arguments({'scenario': '123', 'wheel_joints': ('l', 'r'), 'x': True}) == [
        '-p', "scenario:='123'", '-p', 'wheel_joints:=[l, r]', '-p', 'x:=true']


#: One bad configuration per node executable: the ROS arguments, extra environment, and the
#: line it must end with.
PROCESS_CASES = [
    ('twsbr_sim.sim_node', ['-p', 'torque_limt:=5.0'], {},
     "unknown parameter for twsbr_sim: 'torque_limt' (did you mean 'actuator.torque_limit'?)"),
    ('twsbr_observer.observer_node', ['--params-file', '{params}'], {},
     "'observer.thetta' (did you mean 'observer.theta'?)"),
    ('twsbr_reference.reference_node', ['--params-file', '{missing}'], {},
     'twsbr_reference: error: cannot read params file'),
    ('twsbr_controller.controller_node', [], {'TWSBR_EXECUTOR': 'multi'},
     "twsbr_controller: error: TWSBR_EXECUTOR must be one of ('events', 'single'), got 'multi'"),
    ('twsbr_ros2_control.adapter_node', [], {'ROS_DOMAIN_ID': '500'},
     "error: ROS_DOMAIN_ID must be an integer in [0, 232], got '500'"),
    ('twsbr_mujoco.plant_node', ['-p', 'duration:=1e308'], {},
     "'duration' must be in (0, 3600] s, got 1e+308"),
    ('twsbr_sim.sim_node', ['-p', 'scenario:={scenario}'], {},
     "'rate' must be in [1, 10000] Hz, got 1000000000000.0"),
]


def test_node_processes_end_with_one_line_and_status_2(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    observer: {thetta: 12.0}\n')
    scenario = tmp_path / 'fast.yaml'
    scenario.write_text('name: fast\nduration: 1.0\nrate: 1e12\n')  # YAML 1.2: a number
    fill = {'params': str(params), 'missing': str(tmp_path / 'missing.yaml'),
            'scenario': str(scenario)}
    procs = []
    for module, ros_args, env, _ in PROCESS_CASES:  # all at once: each needs ~2 s to import
        argv = [a.format(**fill) for a in ros_args]
        procs.append(subprocess.Popen(
            [sys.executable, '-m', module, '--ros-args', *argv], env={**ros_env, **env},
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        ))
    for proc, (module, _, _, expected) in zip(procs, PROCESS_CASES):
        out, _ = proc.communicate(timeout=60)
        lines = [line for line in out.splitlines() if line.strip()]
        assert proc.returncode == 2, (module, out)
        assert len(lines) == 1 and expected in lines[0], (module, out)
