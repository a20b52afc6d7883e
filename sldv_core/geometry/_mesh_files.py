"""Surface meshes from STL, OBJ, PLY and VTK files (legacy .vtk, .vtp, .vtu), read with VTK.

VTK is imported inside :func:`read_mesh_file` only (the ``vtk`` extra). Its
readers report trouble on VTK's own error channel rather than by raising, so
that channel is muted here and an unreadable file shows as one with no points.
Cells are reduced to rings, solids and chains for :mod:`sldv_core.geometry._elements`.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import numpy as np

from ..exceptions import FileFormatError
from ..optional import import_optional
from ._elements import chain_segments, surface_triangles, unique_segments

__all__ = ["read_mesh_file", "MESH_SUFFIXES"]

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".vtk", ".vtp", ".vtu")

# VTK cell type -> how it becomes geometry
_RING = {
    5: (None, 3),
    7: (None, None),
    9: (None, 4),
    8: ((0, 1, 3, 2), 4),
    22: ((0, 3, 1, 4, 2, 5), 3),
    23: ((0, 4, 1, 5, 2, 6, 3, 7), 4),
    28: ((0, 4, 1, 5, 2, 6, 3, 7), 4),
}
_SOLID = {
    10: ("tetra", (0, 1, 2, 3)),
    24: ("tetra", (0, 1, 2, 3)),
    12: ("hexahedron", tuple(range(8))),
    25: ("hexahedron", tuple(range(8))),
    29: ("hexahedron", tuple(range(8))),
    11: ("hexahedron", (0, 1, 3, 2, 4, 5, 7, 6)),
    13: ("wedge", tuple(range(6))),
    26: ("wedge", tuple(range(6))),
    14: ("pyramid", tuple(range(5))),
    27: ("pyramid", tuple(range(5))),
}
_CHAIN = {3: None, 4: None, 21: (0, 2, 1)}
_IGNORED = {0, 1, 2}  # empty cell, vertex, poly-vertex


def _vtk():
    why = dict(purpose="reading STL, OBJ, PLY and VTK files", extra="vtk", package="VTK")
    mod = {
        m: import_optional(f"vtkmodules.{m}", **why)
        for m in (
            "util.numpy_support",
            "vtkCommonCore",
            "vtkCommonDataModel",
            "vtkIOGeometry",
            "vtkIOLegacy",
            "vtkIOPLY",
            "vtkIOXML",
        )
    }
    vtk_to_numpy = mod["util.numpy_support"].vtk_to_numpy
    vtkObject, vtkVersion = mod["vtkCommonCore"].vtkObject, mod["vtkCommonCore"].vtkVersion
    vtkPolyData, vtkUnstructuredGrid = (
        mod["vtkCommonDataModel"].vtkPolyData,
        mod["vtkCommonDataModel"].vtkUnstructuredGrid,
    )
    vtkOBJReader, vtkSTLReader = mod["vtkIOGeometry"].vtkOBJReader, mod["vtkIOGeometry"].vtkSTLReader
    vtkDataSetReader, vtkPLYReader = mod["vtkIOLegacy"].vtkDataSetReader, mod["vtkIOPLY"].vtkPLYReader
    vtkXMLPolyDataReader = mod["vtkIOXML"].vtkXMLPolyDataReader
    vtkXMLUnstructuredGridReader = mod["vtkIOXML"].vtkXMLUnstructuredGridReader
    version = (vtkVersion.GetVTKMajorVersion(), vtkVersion.GetVTKMinorVersion())
    return dict(
        version=version,
        vtk_to_numpy=vtk_to_numpy,
        vtkObject=vtkObject,
        vtkPolyData=vtkPolyData,
        vtkUnstructuredGrid=vtkUnstructuredGrid,
        readers={
            ".stl": vtkSTLReader,
            ".obj": vtkOBJReader,
            ".ply": vtkPLYReader,
            ".vtk": vtkDataSetReader,
            ".vtp": vtkXMLPolyDataReader,
            ".vtu": vtkXMLUnstructuredGridReader,
        },
    )


@contextlib.contextmanager
def _native_stderr_silenced():
    """File descriptor 2 to /dev/null for a while: VTK's logger writes a bad file's errors there itself.

    GlobalWarningDisplayOff does not stop vtkLogger (a legacy .vtk of garbage logs three
    ERR/WARN lines), and the one-line FileFormatError below says what is wrong anyway.
    """
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2 (embedded interpreters): nothing to silence
        yield
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 2)
        finally:
            os.close(null)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _cells(vtk, cell_array):
    """Offsets and connectivity of a vtkCellArray as numpy arrays."""
    return (
        vtk["vtk_to_numpy"](cell_array.GetOffsetsArray()).astype(np.int64),
        vtk["vtk_to_numpy"](cell_array.GetConnectivityArray()).astype(np.int64),
    )


def _by_size(off: np.ndarray, conn: np.ndarray, cells=None):
    """(size, rows (k, size)) for the cells (all, or the given indices), grouped by their number of points."""
    cells = np.arange(len(off) - 1) if cells is None else np.asarray(cells)
    sizes = off[cells + 1] - off[cells]
    for size in np.unique(sizes).tolist():
        pick = cells[sizes == size]
        yield int(size), conn[off[pick][:, None] + np.arange(size)]


def read_mesh_file(path: Path) -> dict:
    """Nodes, triangles and lines of a mesh file (coordinates as written, no units)."""
    vtk = _vtk()
    source = str(path)
    reader = vtk["readers"][path.suffix.lower()]()
    reader.SetFileName(source)
    warn = vtk["vtkObject"].GetGlobalWarningDisplay()
    vtk["vtkObject"].GlobalWarningDisplayOff()  # a bad file is reported below, in one line
    try:
        with _native_stderr_silenced():
            reader.Update()
            data = reader.GetOutput()  # a legacy reader's output type is decided (and logged) here
    finally:
        vtk["vtkObject"].SetGlobalWarningDisplay(warn)
    if data is None or not data.GetNumberOfPoints():
        raise FileFormatError(f"{source}: no points could be read (damaged, empty, or not a {path.suffix} file)")
    if not isinstance(data, (vtk["vtkPolyData"], vtk["vtkUnstructuredGrid"])):
        raise FileFormatError(
            f"{source}: holds a {data.GetClassName()}; only polygonal data and unstructured grids are read"
        )
    nodes = vtk["vtk_to_numpy"](data.GetPoints().GetData()).astype(np.float64).reshape(-1, 3)
    if not np.isfinite(nodes).all():
        raise FileFormatError(f"{source}: point coordinates contain NaN or infinity")
    rings, solids, pairs = [], [], []
    if isinstance(data, vtk["vtkPolyData"]):
        off, conn = _cells(vtk, data.GetPolys())
        for size, rows in _by_size(off, conn):
            rings.append((rows, size))
        off, conn = _cells(vtk, data.GetStrips())
        for a, b in zip(off[:-1], off[1:]):
            st = conn[a:b]
            rings.extend(
                (((st[k], st[k + 1], st[k + 2]) if k % 2 == 0 else (st[k + 1], st[k], st[k + 2]),), 3)
                for k in range(len(st) - 2)
            )
        off, conn = _cells(vtk, data.GetLines())
        for a, b in zip(off[:-1], off[1:]):
            pairs.extend(chain_segments(conn[a:b]))
    else:
        # VTK >= 9.6 returns the per-cell type array from GetCellTypes() and deprecates GetCellTypesArray()
        arr = data.GetCellTypesArray() if vtk["version"] < (9, 6) else data.GetCellTypes()
        types = vtk["vtk_to_numpy"](arr).astype(np.int64)
        off, conn = _cells(vtk, data.GetCells())
        unknown = sorted(set(np.unique(types).tolist()) - set(_RING) - set(_SOLID) - set(_CHAIN) - _IGNORED)
        if unknown:
            raise FileFormatError(f"{source}: VTK cell types {unknown} are not supported")
        for t in np.unique(types).tolist():
            sel = np.flatnonzero(types == t)
            for size, rows in _by_size(off, conn, sel):
                if t in _RING:
                    order, nc = _RING[t]
                    rings.append((rows if order is None else rows[:, list(order)], nc or size))
                elif t in _SOLID:
                    kind, corners = _SOLID[t]
                    solids.append((kind, rows[:, list(corners)]))
                elif t in _CHAIN:
                    r = rows if _CHAIN[t] is None else rows[:, list(_CHAIN[t])]
                    pairs.extend(zip(r[:, :-1].ravel().tolist(), r[:, 1:].ravel().tolist()))
    node_ids = np.arange(1, len(nodes) + 1, dtype=np.int64)
    return dict(
        node_ids=node_ids,
        nodes=nodes,
        triangles=surface_triangles(rings, solids, nodes),
        lines=unique_segments(pairs),
        units_label=None,
        file_units_per_m=None,
        notes=(),
    )
