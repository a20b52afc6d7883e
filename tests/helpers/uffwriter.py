"""UFF (universal file) datasets for the tests, written the way the dataset descriptions lay them out.

The node and element datasets are written here as text, whatever pyuff can do: pyuff 2.5's
``prepare_2411`` trips over its own array checks, and the readers under test must see exactly the
records a test means (2411 with an export system, 15 in a definition system, 2412 elements of more
than 8 nodes and the extra record of beams). The result datasets (55, 2414) and the units (164) are
pyuff dictionaries with their fixed fields filled in once, written by pyuff's own writer.

Tests are not a package and pytest imports them with ``--import-mode=importlib``;
``tests/conftest.py`` puts ``tests/helpers`` on ``sys.path``, so a test just writes
``from uffwriter import write_uff``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

__all__ = [
    "dataset",
    "nodes_2411",
    "nodes_15",
    "elements_2412",
    "systems_2420",
    "systems_18",
    "units_164",
    "normal_mode_55",
    "complex_mode_55",
    "ods_55",
    "normal_mode_2414",
    "write_uff",
]

# 2412 gives these FE descriptors (rods, beams, pipes) one more record: orientation node, cross sections
BEAM_DESCRIPTORS = frozenset({11, 21, 22, 23, 24, 31, 32})

_NO_IDS = dict(id2="NONE", id3="NONE", id4="NONE", id5="NONE")


def dataset(number: int, lines: Iterable[str]) -> str:
    """One dataset as text: ``-1``, the dataset number, its lines, ``-1`` (each field 6 wide)."""
    body = "".join(line + "\n" for line in lines)
    return f"{-1:6d}\n{number:6d}\n{body}{-1:6d}\n"


def _rows(ids, xyz, *names):
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    assert len(ids) == len(xyz), "one id per node"
    fields = [np.broadcast_to(np.asarray(f, dtype=np.int64), ids.shape) for f in names]
    return [(int(i), *(int(f[k]) for f in fields), xyz[k]) for k, i in enumerate(ids)]


def nodes_2411(ids: Sequence[int], xyz, *, export_cs=0, disp_cs=0, color=1, exponent: str = "E") -> str:
    """Dataset 2411: per node a record of label, export system, displacement system, colour (4I10), then
    the coordinates in the part system (3D25.16). ``exponent="D"`` writes Fortran's D exponents."""
    lines = []
    for label, exp_cs, dsp_cs, col, p in _rows(ids, xyz, export_cs, disp_cs, color):
        lines.append(f"{label:10d}{exp_cs:10d}{dsp_cs:10d}{col:10d}")
        lines.append("".join(f"{c:25.16E}" for c in p).replace("E", exponent))
    return dataset(2411, lines)


def nodes_15(ids: Sequence[int], xyz, *, def_cs=0, disp_cs=0, color=1) -> str:
    """Dataset 15: per node label, definition system, displacement system, colour (4I10) and the
    coordinates in the definition system (3E13.5: six significant digits), on one line."""
    return dataset(
        15,
        (
            f"{label:10d}{d:10d}{s:10d}{col:10d}" + "".join(f"{c:13.5E}" for c in p)
            for label, d, s, col, p in _rows(ids, xyz, def_cs, disp_cs, color)
        ),
    )


def systems_2420(systems: Iterable[tuple[int, int, np.ndarray, Sequence[float]]], *, part: str = "part") -> str:
    """Dataset 2420 of ``(label, type, axes, origin)`` systems: part UID and name, then per system a record
    of label, type (0 Cartesian, 1 cylindrical, 2 spherical) and colour (3I10), its name, and the
    transformation matrix, four rows of 3D25.16: rows 1-3 the system's x, y, z axes in the part system
    (``axes`` holds them as columns, so that a point is ``origin + axes @ local``), row 4 its origin."""
    lines = [f"{1:10d}", part]
    for label, kind, axes, origin in systems:
        m = np.vstack([np.asarray(axes, dtype=float).T, np.asarray(origin, dtype=float)])
        lines += [f"{label:10d}{kind:10d}{8:10d}", f"CS{label}"]
        lines += ["".join(f"{c:25.16E}" for c in row) for row in m]
    return dataset(2420, lines)


def systems_18(systems: Iterable[tuple[int, int, Sequence[float], Sequence[float], Sequence[float]]]) -> str:
    """Dataset 18 of ``(number, type, origin, point on +x, point in +xz plane)`` systems, in the global
    system (reference 0, method 1): a record of 5I10, the name, and the nine numbers as 6E13.5 + 3E13.5."""
    lines = []
    for num, kind, o, xp, xz in systems:
        vals = [*map(float, o), *map(float, xp), *map(float, xz)]
        lines += [f"{num:10d}{kind:10d}{0:10d}{8:10d}{1:10d}", f"CS{num}"]
        lines += ["".join(f"{c:13.5E}" for c in vals[:6]), "".join(f"{c:13.5E}" for c in vals[6:])]
    return dataset(18, lines)


def elements_2412(elements: Iterable[tuple[int, int, Sequence[int]]]) -> str:
    """Dataset 2412 of ``(label, FE descriptor, node numbers)`` elements: a record of label, descriptor,
    physical and material property tables (1, 1), colour (7) and node count (6I10), for beams one of
    orientation node and cross sections (0, 1, 1), then the node numbers 8 to a line (8I10)."""
    lines = []
    for label, desc, nums in elements:
        nums = [int(n) for n in nums]
        lines.append(f"{label:10d}{desc:10d}{1:10d}{1:10d}{7:10d}{len(nums):10d}")
        if desc in BEAM_DESCRIPTORS:
            lines.append(f"{0:10d}{1:10d}{1:10d}")
        lines += ["".join(f"{n:10d}" for n in nums[k : k + 8]) for k in range(0, len(nums), 8)]
    return dataset(2412, lines)


def units_164(length: float, description: str, *, code: int = 1, temp_mode: int = 1) -> dict:
    """Dataset 164 for pyuff: ``length`` is the length factor in file units per metre (1 for m, 1000 for
    mm); force and temperature factors 1."""
    return dict(
        type=164,
        units_code=code,
        units_description=description,
        temp_mode=temp_mode,
        length=float(length),
        force=1.0,
        temp=1.0,
        temp_offset=273.15,
    )


def _55(node_nums, values, *, id1: str, analysis_type: int, spec_data_type: int = 8, **fields) -> dict:
    v = np.asarray(values).reshape(-1, 3)
    return dict(
        type=55,
        id1=id1,
        **_NO_IDS,
        model_type=1,
        analysis_type=analysis_type,
        data_ch=2,
        spec_data_type=spec_data_type,
        data_type=5 if np.iscomplexobj(v) else 2,
        n_data_per_node=3,
        load_case=1,
        node_nums=np.asarray(node_nums),
        r1=v[:, 0],
        r2=v[:, 1],
        r3=v[:, 2],
        **fields,
    )


def normal_mode_55(mode_n: int, freq_hz: float, node_nums, shape, *, id1: str = "model") -> dict:
    """Dataset 55 of a normal mode (analysis type 2): ``shape`` (n, 3) at ``node_nums``, unit modal mass."""
    return _55(
        node_nums,
        shape,
        id1=id1,
        analysis_type=2,
        mode_n=int(mode_n),
        freq=float(freq_hz),
        modal_m=1.0,
        modal_damp_vis=0.0,
        modal_damp_his=0.0,
    )


def complex_mode_55(mode_n: int, eigenvalue: complex, node_nums, shape, *, id1: str = "model") -> dict:
    """Dataset 55 of a complex eigenvalue mode (analysis type 3): ``eigenvalue`` s = -zeta w + i w_d."""
    return _55(
        node_nums,
        np.asarray(shape, dtype=complex),
        id1=id1,
        analysis_type=3,
        mode_n=int(mode_n),
        eig=complex(eigenvalue),
        modal_a=0j,
        modal_b=0j,
    )


def ods_55(freq_hz: float, node_nums, values, *, id1: str = "ods") -> dict:
    """Dataset 55 of a frequency response (analysis type 5, velocity): ``values`` (n, 3) complex."""
    return _55(
        node_nums,
        np.asarray(values, dtype=complex),
        id1=id1,
        analysis_type=5,
        spec_data_type=11,
        freq_step_n=1,
        freq=float(freq_hz),
    )


def normal_mode_2414(mode_n: int, freq_hz: float, node_nums, shape, *, id1: str = "model") -> dict:
    """Dataset 2414 of a normal mode at nodes (analysis type 2): real or complex ``shape`` (n, 3)."""
    s = np.asarray(shape).reshape(-1, 3)
    complex_ = np.iscomplexobj(s)
    data = [np.ravel(np.column_stack([row.real, row.imag])) for row in s] if complex_ else list(s)
    return dict(
        type=2414,
        analysis_dataset_label=int(mode_n),
        analysis_dataset_name=f"mode {int(mode_n)}",
        dataset_location=1,
        id1=id1,
        **_NO_IDS,
        model_type=1,
        analysis_type=2,
        data_characteristic=2,
        result_type=8,
        data_type=5 if complex_ else 2,
        number_of_data_values_for_the_data_component=3,
        record10_field6=int(mode_n),
        record12_field2=float(freq_hz),
        node_nums=np.asarray(node_nums),
        data_at_node=data,
    )


def write_uff(path, datasets: Iterable[str | dict], *, append: bool = False) -> Path:
    """Write datasets in order: text as it is (:func:`dataset` and the writers above), dictionaries
    through pyuff. The file is replaced unless ``append``. Returns the path."""
    path = Path(path)
    if not append:
        path.write_text("", encoding="utf-8")
    for d in datasets:
        if isinstance(d, str):
            with open(path, "a", encoding="utf-8") as fh:
                fh.write(d)
        else:
            import pyuff

            pyuff.UFF(str(path)).write_sets([d], mode="add")
    return path
