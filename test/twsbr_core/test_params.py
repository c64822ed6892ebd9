"""Plant models of eq. (1): derivatives, energy, the paper's discrepancies, torque split."""

from __future__ import annotations

import pytest

from twsbr_core.params import TABLE_1, ConfigError, RobotParameters


def test_parameters_validate_and_name_the_field():
    with pytest.raises(ConfigError, match="M_p"):
        RobotParameters(M_p=-1.0)
    data = TABLE_1.as_dict()
    del data["J_r"]
    with pytest.raises(ConfigError, match="J_r"):
        RobotParameters.from_mapping(data)
    with pytest.raises(ConfigError, match="bogus"):
        RobotParameters.from_mapping({**TABLE_1.as_dict(), "bogus": 1.0})


def test_parameters_load_from_yaml(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text("\n".join(f"{k}: {v}" for k, v in TABLE_1.as_dict().items()))
    assert RobotParameters.from_yaml(path) == TABLE_1
