"""twsbr_tools.fields: field paths of twsbr-echo --csv."""

from __future__ import annotations

import pytest
import yaml

from twsbr_common import topics
from twsbr_testing.tools import message_for
from twsbr_tools import fields


def test_field_paths() -> None:
    msg = message_for(topics.ESTIMATED_STATE, 3)
    sel = fields.parse_fields('header.stamp.nanosec, position[-1],effort[0],name')
    assert fields.csv_line(msg, sel) == '3000000,-1.0,,x,psi,delta'
    assert fields.csv_header(msg, sel) == 'header.stamp.nanosec,position[-1],effort[0],' \
        'name[0],name[1],name[2]'
    with pytest.raises(fields.FieldError, match="no field 'bogus'"):
        fields.csv_line(msg, fields.parse_fields('header.bogus'))
    with pytest.raises(fields.FieldError, match='bad field path'):
        fields.parse_fields('position[x]')
    assert yaml.safe_load(fields.to_yaml(msg))['header']['stamp'] == {'sec': 0,
                                                                     'nanosec': 3000000}
