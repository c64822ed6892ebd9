"""The README's parameter tables and the shipped params files match the tunables table, and
each params file is one its node accepts, with the values it would take anyway."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context

from twsbr_bringup.parameters import (
    NODE_ENTRIES,
    NodeEntry,
    config_path,
    render_config,
    render_readme,
)
from twsbr_testing.paths import README

SRC = README.parent / 'src'
README_BLOCK = re.compile(r'<!-- parameters:begin -->.*?<!-- parameters:end -->', re.DOTALL)
#: A commented-out entry of a generated params file: indentation, '# ', key, value.
COMMENTED = re.compile(r'^(\s*)# ([A-Za-z_][A-Za-z0-9_]*:(?: \S.*?)?)(\s+#.*)?$')


def test_readme_block_is_generated() -> None:
    block = README_BLOCK.search(README.read_text(encoding='utf-8'))
    assert block is not None
    assert block.group(0) == render_readme(), (
        'README parameter tables out of date: python -m twsbr_bringup.parameters '
        '--readme README.md --configs src')


@pytest.mark.parametrize('entry', NODE_ENTRIES, ids=lambda e: e.executable)
def test_params_file_is_generated(entry: NodeEntry) -> None:
    assert config_path(SRC, entry).read_text(encoding='utf-8') == render_config(entry), (
        f'{entry.config} out of date: python -m twsbr_bringup.parameters --configs src')


def _uncommented(text: str) -> str:
    """The params file with every commented-out entry that shows a value switched on (and
    the section headers above them); an entry without a value stays commented."""
    lines = []
    for line in text.splitlines():
        match = COMMENTED.match(line)
        if match:
            indent, entry, comment = match.groups()
            if not (entry.endswith(':') and comment is not None):  # header, or key: value
                line = f'{indent}{entry}'
        lines.append(line)
    return '\n'.join(lines) + '\n'


def _plain_values(node: object) -> dict[str, object]:
    return {k: v for k, v in vars(node).items()
            if not k.startswith('_') and isinstance(v, bool | int | float | str | list | tuple)}


def _node(entry: NodeEntry, ros_env: dict[str, str], params: Path | None) -> tuple:
    import importlib

    module = importlib.import_module(entry.module)
    cls = next(v for v in vars(module).values()
               if isinstance(v, type) and getattr(v, '__module__', '') == entry.module
               and issubclass(v, rclpy.node.Node))
    ctx = Context()
    args = ['--ros-args', '--params-file', str(params)] if params else []
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']), args=args)
    try:
        node = cls(context=ctx)
        values = (_plain_values(node), getattr(node, 'scenario', None))
        node.destroy_node()
        return values
    finally:
        ctx.try_shutdown()


@pytest.mark.ros
@pytest.mark.parametrize('entry', NODE_ENTRIES, ids=lambda e: e.executable)
def test_params_file_loads_and_shows_what_unset_means(
    entry: NodeEntry, ros_env: dict[str, str], tmp_path: Path
) -> None:
    """The shipped file changes nothing; with its commented-out values switched on, nothing
    changes either: they are exactly what the node takes when they are unset."""
    shipped = config_path(SRC, entry)
    plain = _node(entry, ros_env, None)
    assert _node(entry, ros_env, shipped) == plain
    switched_on = tmp_path / entry.config
    switched_on.write_text(_uncommented(shipped.read_text()))
    assert switched_on.read_text().count('# ') < shipped.read_text().count('# ')
    assert _node(entry, ros_env, switched_on) == plain
