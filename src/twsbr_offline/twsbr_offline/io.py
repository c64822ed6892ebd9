"""Run outputs on disk: the time-series CSV, JSON files, and all-or-nothing output folders.

- :func:`write_timeseries_csv` / :func:`read_timeseries_csv`: one row per control sample, a
  header row of column names, floats as ``%.17g`` so a read-back equals the written array
  bit for bit (NaN and +-inf included).
- :func:`write_json_atomic`: write to a temp file in the same folder, then ``os.replace``.
- :func:`atomic_output_dir`: build a whole output folder in a temp folder next to the target
  and rename it into place at the end, so a failed run leaves nothing half-written.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twsbr_core.loop import COLUMNS

#: Float format of the CSV: 17 significant digits round-trip every IEEE double exactly.
FLOAT_FORMAT = "%.17g"


def write_timeseries_csv(
    path: str | Path,
    series: Mapping[str, np.ndarray],
    columns: Sequence[str] = COLUMNS,
) -> Path:
    """Write ``series[name]`` for each name of ``columns`` as a CSV file (atomically).

    Args:
        path: file to write (replaced if it exists).
        series: column name -> 1-D array (SI units, see :data:`~twsbr_core.loop.COLUMNS`);
            all the listed columns must be present and of equal length.
        columns: the columns to write, in order (the header row).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        KeyError: a listed column is missing from ``series``.
        ValueError: the columns differ in length or are not 1-D.
    """
    path = Path(path)
    missing = [name for name in columns if name not in series]
    if missing:
        raise KeyError(f"time series lacks column(s) {missing}")
    arrays = [np.asarray(series[name], dtype=float) for name in columns]
    lengths = {a.shape for a in arrays}
    if len(lengths) > 1 or any(a.ndim != 1 for a in arrays):
        raise ValueError(f"time-series columns must be 1-D and of equal length, got {lengths}")
    table = np.column_stack(arrays) if arrays else np.zeros((0, 0))
    with _atomic_file(path) as handle:
        np.savetxt(
            handle, table, fmt=FLOAT_FORMAT, delimiter=",", header=",".join(columns), comments=""
        )
    return path


def read_timeseries_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_timeseries_csv`: column name -> float array.

    Empty fields read as NaN. A file with a header and no rows gives empty arrays.
    """
    path = Path(path)
    with path.open(encoding="utf-8") as handle:
        header = handle.readline().strip()
        names = [name.strip() for name in header.split(",")] if header else []
        if not names:
            raise ValueError(f"{path}: no header row")
        data = np.genfromtxt(handle, delimiter=",", dtype=float, ndmin=2, filling_values=np.nan)
    if data.size == 0:
        return {name: np.zeros(0) for name in names}
    if data.shape[1] != len(names):
        raise ValueError(f"{path}: {data.shape[1]} fields per row but {len(names)} column names")
    return {name: data[:, i].copy() for i, name in enumerate(names)}


def _json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats as None (strict JSON) and numpy scalars as Python ones."""
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_json_safe(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented, strict JSON (NaN/inf become null) via temp file + rename."""
    path = Path(path)
    text = json.dumps(_json_safe(obj), indent=2, sort_keys=False, allow_nan=False) + "\n"
    with _atomic_file(path) as handle:
        handle.write(text)
    return path


@contextlib.contextmanager
def _atomic_file(path: Path) -> Iterator[Any]:
    """Text handle on a temp file next to ``path``; renamed onto ``path`` if no exception."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual file mode
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output_dir(out_dir: str | Path) -> Iterator[Path]:
    """Yield a fresh temp folder next to ``out_dir``; on success it becomes ``out_dir``.

    On normal exit an existing ``out_dir`` is replaced as a whole (its old contents are
    removed) and the temp folder renamed into place; on any exception the temp folder is
    deleted and ``out_dir`` is left exactly as it was (absent, or with its old contents).
    The parent folder of ``out_dir`` is created if needed.
    """
    target = Path(out_dir).absolute()
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700; give the usual folder mode
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        if target.is_dir() and not target.is_symlink():
            # Move the old folder aside first so the swap itself is one rename.
            old = Path(
                tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent)
            )
            os.rmdir(old)
            os.replace(target, old)
            try:
                os.replace(tmp, target)
            except BaseException:
                os.replace(old, target)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            if target.exists() or target.is_symlink():
                raise FileExistsError(f"output path exists and is not a folder: {target}")
            os.replace(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
