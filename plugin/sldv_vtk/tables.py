"""Registration targets as ``vtkTable`` and head poses as field data (ParaView's side of the data).

ParaView's CSV reader turns a targets file (``name,x,y,z,vx,vy[,range0]``) into a
``vtkTable`` with one column per header field; a numeric ``name`` column comes
back as numbers. These functions convert such tables to and from
:class:`sldv_core.TargetSet`, and a pose result to and from the field arrays
the ParaView filters put on their output (``R`` row-major head to structure,
``T`` mm, ``Covariance`` 6 x 6 flattened, the scanner as JSON), so a later
filter can use the pose without re-estimating it.
"""

from __future__ import annotations

import json

import numpy as np
from vtkmodules.util import numpy_support as nps
from vtkmodules.vtkCommonCore import vtkAbstractArray, vtkDataArray
from vtkmodules.vtkCommonDataModel import vtkFieldData, vtkTable

from sldv_core import InputError, Pose, PoseResult, Scanner, TargetSet

from .geometry import string_array

__all__ = [
    "table_columns",
    "table_to_targets",
    "table_inputs",
    "targets_table",
    "pose_field_arrays",
    "add_field_arrays",
    "pose_from_field_data",
    "scanner_from_field_data",
    "TARGET_COLUMNS",
]

#: Columns a targets table must have (``range0`` is optional).
TARGET_COLUMNS = ("name", "x", "y", "z", "vx", "vy")


def _column_values(arr: vtkAbstractArray) -> np.ndarray:
    if isinstance(arr, vtkDataArray):
        return nps.vtk_to_numpy(arr)
    return np.array([arr.GetValue(i) for i in range(arr.GetNumberOfValues())], dtype=object)


def table_columns(table: vtkTable) -> dict:
    """The columns of a ``vtkTable`` by lower-case, stripped name (numbers as arrays, strings as objects).

    Examples
    --------
    >>> t = targets_table(TargetSet(["a"], np.zeros((1, 3)), np.ones((1, 2))))
    >>> sorted(table_columns(t))
    ['name', 'vx', 'vy', 'x', 'y', 'z']
    """
    if not isinstance(table, vtkTable):
        raise InputError(f"expected a table (vtkTable); got {type(table).__name__}")
    out = {}
    for i in range(table.GetNumberOfColumns()):
        arr = table.GetColumn(i)
        name = (table.GetColumnName(i) or "").strip().lower()
        if name and name not in out:
            out[name] = _column_values(arr)
    return out


def _numbers(columns: dict, name: str, what: str) -> np.ndarray:
    raw = columns[name]
    try:
        vals = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what}: column {name!r} is not numeric") from None
    bad = ~np.isfinite(vals)
    if bad.any():
        raise InputError(f"{what}: column {name!r} has a non-finite value in row {int(np.argmax(bad)) + 1}")
    return vals


def _names(raw) -> list:
    """Names as strings; the CSV reader makes ``1, 2, ...`` integers or floats: give them back as ``"1"``."""
    out = []
    for value in raw:
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        out.append(str(value).strip())
    return out


def _require(columns: dict, wanted, what: str) -> None:
    missing = [c for c in wanted if c not in columns]
    if missing:
        have = ", ".join(sorted(columns)) or "none"
        raise InputError(f"{what} lacks the column(s) {', '.join(missing)} (it has: {have})")


def table_to_targets(table: vtkTable) -> TargetSet:
    """A targets table (columns name, x, y, z, vx, vy[, range0]; any case) as a :class:`sldv_core.TargetSet`.

    Raises
    ------
    InputError
        A column is missing, not numeric or not finite, or names repeat.

    Examples
    --------
    >>> t = targets_table(TargetSet(["7", "8"], np.eye(2, 3), [[0.5, 1.0], [2.0, 3.0]]))
    >>> ts = table_to_targets(t)
    >>> ts.names, ts.inputs.tolist()
    (['7', '8'], [[0.5, 1.0], [2.0, 3.0]])
    """
    what = "the targets table"
    cols = table_columns(table)
    _require(cols, TARGET_COLUMNS, what)
    names = _names(cols["name"])
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"{what}: target names repeat: {', '.join(dup)}")
    points = np.column_stack([_numbers(cols, c, what) for c in ("x", "y", "z")]).reshape(-1, 3)
    inputs = np.column_stack([_numbers(cols, c, what) for c in ("vx", "vy")]).reshape(-1, 2)
    ranges = None
    if "range0" in cols:
        r = np.asarray(cols["range0"], dtype=float)
        ranges = None if np.isnan(r).all() else r
    return TargetSet(names=names, points=points, inputs=inputs, initial_ranges=ranges)


def table_inputs(table: vtkTable) -> tuple[list | None, np.ndarray]:
    """The scanner inputs of a table of inputs (columns vx, vy, optional name): (names or None, (n, 2)).

    Examples
    --------
    >>> names, x = table_inputs(targets_table(TargetSet(["a"], np.zeros((1, 3)), [[1.0, 2.0]])))
    >>> names, x.tolist()
    (['a'], [[1.0, 2.0]])
    """
    what = "the table of inputs"
    cols = table_columns(table)
    _require(cols, ("vx", "vy"), what)
    inputs = np.column_stack([_numbers(cols, c, what) for c in ("vx", "vy")]).reshape(-1, 2)
    names = _names(cols["name"]) if "name" in cols else None
    return names, inputs


def targets_table(targets: TargetSet) -> vtkTable:
    """A :class:`sldv_core.TargetSet` as the ``vtkTable`` ParaView's CSV reader would give for its file."""
    if not isinstance(targets, TargetSet):
        raise InputError(f"expected a sldv_core.TargetSet; got {type(targets).__name__}")
    table = vtkTable()
    table.AddColumn(string_array("name", targets.names))
    pts = np.asarray(targets.points, dtype=float).reshape(-1, 3)
    inputs = np.asarray(targets.inputs, dtype=float).reshape(-1, 2)
    data = {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2], "vx": inputs[:, 0], "vy": inputs[:, 1]}
    if targets.initial_ranges is not None:
        data["range0"] = targets.initial_ranges
    for name, values in data.items():
        arr = nps.numpy_to_vtk(np.ascontiguousarray(values, dtype=float), deep=True)
        arr.SetName(name)
        table.AddColumn(arr)
    return table


def pose_field_arrays(result: PoseResult) -> dict:
    """The field arrays of a pose result: what ``SLDVPose`` puts on its output.

    Returns
    -------
    dict of str to ndarray or list of str
        ``R`` (1, 9) row-major head to structure, ``T`` (1, 3) mm, ``Covariance``
        (1, 36) (NaN when the fit has none), per target ``target_name``,
        ``residual_input`` (n, 2) scanner units, ``residual_mm`` (n,),
        ``point_error_mm`` (n,), ``outlier`` (n,) 0/1, ``outlier_sigma`` (n,),
        and ``rms_residual_input``, ``condition_number`` (1,), ``method`` and
        ``scanner`` (its description as JSON) as strings.
    """
    if not isinstance(result, PoseResult):
        raise InputError(f"expected a sldv_core.PoseResult; got {type(result).__name__}")
    cov = np.full(36, np.nan) if result.covariance is None else np.asarray(result.covariance, float).ravel()
    return {
        "R": result.R.reshape(1, 9),
        "T": result.T.reshape(1, 3),
        "Covariance": cov.reshape(1, 36),
        "target_name": [str(n) for n in result.names],
        "residual_input": np.asarray(result.residual_input, dtype=float).reshape(-1, 2),
        "residual_mm": np.asarray(result.residual_mm, dtype=float).ravel(),
        "point_error_mm": np.asarray(result.point_error_mm, dtype=float).ravel(),
        "outlier": np.asarray(result.outlier, dtype=np.uint8).ravel(),
        "outlier_sigma": np.asarray(result.outlier_sigma, dtype=float).ravel(),
        "rms_residual_input": np.array([result.rms_residual_input]),
        "condition_number": np.array([result.condition_number]),
        "method": [result.method],
        "scanner": [json.dumps(result.scanner.to_dict())],
    }


def add_field_arrays(field_data: vtkFieldData, arrays: dict) -> None:
    """Add numeric arrays ((n,) or (n, k)) and lists of strings to a ``vtkFieldData``."""
    for name, values in arrays.items():
        if isinstance(values, list):
            field_data.AddArray(string_array(name, values))
            continue
        arr = np.ascontiguousarray(values)
        vtk_arr = nps.numpy_to_vtk(arr, deep=True)
        vtk_arr.SetName(name)
        field_data.AddArray(vtk_arr)


def _field(field_data, name: str):
    arr = field_data.GetAbstractArray(name) if field_data is not None else None
    if arr is None:
        return None
    return _column_values(arr)


def pose_from_field_data(field_data: vtkFieldData) -> Pose:
    """The head pose (head to structure) stored by :func:`pose_field_arrays` (or ``head_polydata``).

    Raises
    ------
    InputError
        The field data has no ``R`` (9 values) and ``T`` (3 values).
    """
    from scipy.spatial.transform import Rotation

    R, T = _field(field_data, "R"), _field(field_data, "T")
    if R is None or T is None or np.size(R) != 9 or np.size(T) != 3:
        raise InputError(
            "the heads input carries no pose: it needs field arrays R (9 values) and T (3 values), as SLDVPose gives"
        )
    cov = _field(field_data, "Covariance")
    if cov is None:
        cov = _field(field_data, "covariance")
    cov = None if cov is None or np.size(cov) != 36 or not np.isfinite(cov).all() else np.reshape(cov, (6, 6))
    rot = Rotation.from_matrix(np.reshape(np.asarray(R, dtype=float), (3, 3)))
    return Pose(rot, np.asarray(T, dtype=float).ravel(), covariance=cov)


def scanner_from_field_data(field_data: vtkFieldData) -> Scanner | None:
    """The scanner stored (as JSON) by :func:`pose_field_arrays`, or None when there is none."""
    text = _field(field_data, "scanner")
    if text is None or len(text) == 0:
        return None
    try:
        data = json.loads(str(text[0]))
    except ValueError as exc:
        raise InputError(f"the heads input's scanner field is not valid JSON: {exc}") from None
    return Scanner.from_dict(data, source="the heads input's scanner field")
