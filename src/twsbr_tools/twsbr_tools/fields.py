"""Message fields as plain Python data, YAML like ``ros2 topic echo``, and field selections.

Field selection syntax (``twsbr-echo --csv``): a comma-separated list of paths; a path is
field names joined by ``.``, each optionally followed by ``[i]`` indices into an array or
sequence (``[-1]`` is the last element)::

    header.stamp.sec,header.stamp.nanosec,position[1],points[0].positions[2]

A path that ends on a sub-message or an array expands to all its leaf values, in field
order (``position`` gives every element of ``position``); an index past the end of a
sequence gives an empty value.
"""

from __future__ import annotations

import array
import csv
import io
import re
from collections.abc import Sequence
from typing import Any

import numpy as np
import yaml

_NAME = r'[A-Za-z_][A-Za-z0-9_]*'
_STEP = re.compile(rf'({_NAME})((?:\[-?\d+\])*)')
_INDEX = re.compile(r'\[(-?\d+)\]')

#: One step of a path: a field name and the indices applied after it.
Step = tuple[str, tuple[int, ...]]


class FieldError(ValueError):
    """A malformed field path, or one that does not exist in the message."""


class _Missing:
    """Index past the end of a sequence: printed as an empty value."""


MISSING = _Missing()


def to_plain(value: Any) -> Any:
    """An rclpy message (or field value) as dicts, lists and Python scalars."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: to_plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, (array.array, np.ndarray)):
        return value.tolist()
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def to_yaml(msg: Any) -> str:
    """The message as block YAML, fields in definition order (``ros2 topic echo`` style)."""
    return yaml.safe_dump(
        to_plain(msg), sort_keys=False, default_flow_style=False, allow_unicode=True,
        width=2**31 - 1,
    )


def parse_path(text: str) -> tuple[Step, ...]:
    """``'points[0].positions[2]'`` -> ``(('points', (0,)), ('positions', (2,)))``."""
    text = text.strip()
    if not text:
        raise FieldError('empty field path')
    steps = []
    for part in text.split('.'):
        m = _STEP.fullmatch(part)
        if m is None:
            raise FieldError(
                f"bad field path {text!r}: expected names joined by '.', each optionally "
                "followed by [index], e.g. header.stamp.sec or position[1]"
            )
        steps.append((m.group(1), tuple(int(i) for i in _INDEX.findall(m.group(2)))))
    return tuple(steps)


def parse_fields(text: str) -> list[tuple[str, tuple[Step, ...]]]:
    """A comma-separated field selection -> ``[(path text, parsed path), ...]``."""
    items = [p.strip() for p in text.split(',')]
    if not any(items):
        raise FieldError('empty field selection')
    return [(p, parse_path(p)) for p in items]


def get_path(msg: Any, path: Sequence[Step], text: str = '') -> Any:
    """The value at ``path`` in ``msg`` (:data:`MISSING` for an index past the end).

    Raises:
        FieldError: a name that is not a field, or an index into a non-sequence.
    """
    value = msg
    for name, indices in path:
        fields = getattr(value, 'get_fields_and_field_types', None)
        if fields is None or name not in fields():
            known = ', '.join(fields()) if fields is not None else 'none: not a message'
            raise FieldError(f'no field {name!r} in {text or name!r} (fields: {known})')
        value = getattr(value, name)
        for i in indices:
            if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
                raise FieldError(f'{text or name!r}: {name!r} is not an array, cannot index [{i}]')
            if not -len(value) <= i < len(value):
                return MISSING
            value = value[i]
    return value


def leaves(value: Any, prefix: str = '') -> list[tuple[str, Any]]:
    """``(path, value)`` of each leaf of a field value, in order (a scalar gives itself)."""
    if value is MISSING:
        return [(prefix, MISSING)]
    out: list[tuple[str, Any]] = []

    def walk(v: Any, name: str) -> None:
        if isinstance(v, dict):
            for key, item in v.items():
                walk(item, f'{name}.{key}' if name else key)
        elif isinstance(v, list):
            for i, item in enumerate(v):
                walk(item, f'{name}[{i}]')
        else:
            out.append((name, v))

    walk(to_plain(value), prefix)
    return out


def _cell(value: Any) -> str:
    if value is MISSING:
        return ''
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _row(cells: Sequence[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator='').writerow(cells)
    return buf.getvalue()


def selected(msg: Any, selection: Sequence[tuple[str, tuple[Step, ...]]]) -> list[tuple[str, Any]]:
    """``(path, value)`` of every value the selection picks from ``msg``, in order."""
    out: list[tuple[str, Any]] = []
    for text, path in selection:
        out.extend(leaves(get_path(msg, path, text), text))
    return out


def csv_line(msg: Any, selection: Sequence[tuple[str, tuple[Step, ...]]]) -> str:
    """The selected fields of ``msg`` as one CSV line (no newline)."""
    return _row([_cell(v) for _, v in selected(msg, selection)])


def csv_header(msg: Any, selection: Sequence[tuple[str, tuple[Step, ...]]]) -> str:
    """Column names of :func:`csv_line` for ``msg`` (arrays expanded: ``velocity[0]``, ...)."""
    return _row([name for name, _ in selected(msg, selection)])
