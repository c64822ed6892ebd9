"""twsbr_mujoco.offline: the scenario's motor clamp applies, settings the MuJoCo plant does not
model are refused (one line, exit status 2 from the command line)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from twsbr_core.devices import ActuatorConfig
from twsbr_core.params import ConfigError
from twsbr_core.scenario import load_scenario
from twsbr_mujoco.offline import main, simulate_mujoco
from twsbr_testing.paths import ROOT

#: A gentle start, so that the only difference between two runs is the motors' clamp.
LEANING = dict(initial_state=(0.0, 0.1, 0.0, 0.0, 0.0, 0.0), duration=0.5)


def test_the_scenario_torque_limit_clamps_the_mujoco_motors() -> None:
    base = dataclasses.replace(load_scenario('paper_scenario_1'), **LEANING)
    weak = dataclasses.replace(base, actuator=ActuatorConfig(torque_limit=2.0))
    commanded = simulate_mujoco(base).column('c_left')
    assert np.max(np.abs(commanded)) > 2.0  # the law asks for more than the weak motors give
    psi, psi_weak = simulate_mujoco(base).column('psi'), simulate_mujoco(weak).column('psi')
    assert not np.allclose(psi, psi_weak, rtol=0.0, atol=1e-6)


def test_an_unmodelled_actuator_delay_is_refused() -> None:
    scenario = dataclasses.replace(load_scenario('paper_scenario_1'),
                                   actuator=ActuatorConfig(delay=0.01))  # fmt: skip
    with pytest.raises(ConfigError, match=r'does not model actuator\.delay = 0\.01'):
        simulate_mujoco(scenario)


def test_the_command_line_says_so_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shipped = ROOT / 'src/twsbr_core/twsbr_core/scenarios/paper_scenario_1.yaml'
    path = tmp_path / 'with_encoders.yaml'
    path.write_text(shipped.read_text() + 'sensors: {encoder_resolution: 4096}\n')
    with pytest.raises(SystemExit) as exit_:
        main(['--scenario', str(path)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'sensors.encoder_resolution = 4096' in err, err
