"""twsbr-launch without starting a graph: flags from the tunables table, each value to the
node processes that declare it, and one-line errors (exit status 2) on bad input."""

from __future__ import annotations

from pathlib import Path

import pytest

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
