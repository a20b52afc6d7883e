"""Structures as ``PolyData``: a core ``Geometry``, or the structure a file holds (``sldv register``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyvista as pv

from sldv_core import Campaign, FileFormatError, InputError, read_geometry

if TYPE_CHECKING:
    from os import PathLike

    from sldv_core import Geometry

__all__ = ["geometry_polydata", "load_structure"]


def geometry_polydata(geometry: Geometry) -> pv.PolyData:
    """A core geometry as ``PolyData``.

    Parameters
    ----------
    geometry : sldv_core.Geometry
        What :func:`sldv_core.read_geometry` returns (or anything with ``nodes``,
        ``node_ids`` and, optionally, ``mesh`` and ``lines``).

    Returns
    -------
    pyvista.PolyData
        Its nodes as points (file order), its triangles as faces, its trace lines as
        lines and the point array ``node_id``. Nodes with neither are vertex cells.
    """
    nodes = np.asarray(geometry.nodes, dtype=float)
    poly = pv.PolyData(nodes)
    mesh = getattr(geometry, "mesh", None)
    if mesh is not None and mesh.n_faces:
        poly.faces = np.hstack([np.full((mesh.n_faces, 1), 3), mesh.faces]).ravel()
    lines = np.asarray(getattr(geometry, "lines", np.zeros((0, 2))), dtype=np.int64).reshape(-1, 2)
    if len(lines):
        poly.lines = np.hstack([np.full((len(lines), 1), 2), lines]).ravel()
    if poly.n_cells == 0:  # nodes only: show them as vertices
        poly.verts = np.c_[np.ones(len(nodes), dtype=np.int64), np.arange(len(nodes))].ravel()
    poly.point_data["node_id"] = np.asarray(geometry.node_ids)
    return poly


def load_structure(path: str | PathLike[str], *, units: str | None = None) -> tuple[pv.PolyData, np.ndarray | None]:
    """The structure a file holds, in mm.

    Parameters
    ----------
    path : str or PathLike
        A campaign (``.sldv``: its embedded mesh) or a geometry file that
        :func:`sldv_core.read_geometry` reads (UFF/UNV, STL, OBJ, PLY, VTK, VTP, VTU).
    units : {"mm", "m", "in"}, optional
        Units of a geometry file's numbers, overriding what the file declares.

    Returns
    -------
    poly : pyvista.PolyData
        The structure. What the reading rests on (no units declared, an implausible
        size) is in its field data ``sldv_notes``.
    node_ids : numpy.ndarray or None
        The node ids, for UFF files only.

    Raises
    ------
    FileFormatError
        No such file, a directory, a damaged file, or a file that holds no mesh.
    InputError
        A campaign without an embedded mesh, or unknown ``units``.
    """
    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: no such file")
    if path.is_dir():
        raise FileFormatError(f"{path}: is a directory, not a geometry file")
    suffix = path.suffix.lower()
    if suffix == ".sldv":
        campaign = Campaign.load(path)
        if campaign.mesh is None:
            raise InputError(f"{path}: the campaign has no embedded mesh")
        from .scene import to_pyvista

        return to_pyvista(campaign.mesh), None
    # the core's reader for every geometry format: the same units, notes and one-line errors everywhere
    geometry = read_geometry(path, units=units)
    if geometry.mesh is None and not len(geometry.lines):
        raise FileFormatError(f"{path}: holds no mesh")
    poly = geometry_polydata(geometry)
    add_geometry_notes(poly, geometry)
    return poly, (np.asarray(geometry.node_ids) if suffix in (".unv", ".uff", ".uf") else None)


def add_geometry_notes(poly: pv.DataSet, geometry: Geometry) -> None:
    """Put what a geometry's reading rests on into ``poly``'s field data.

    Parameters
    ----------
    poly : pyvista.DataSet
        The structure made from ``geometry``.
    geometry : sldv_core.geometry.Geometry
        Its notes go in as ``sldv_notes`` (the texts users see) and ``sldv_note_kinds``
        (their :class:`~sldv_core.geometry.GeometryNote` kinds, for callers to test).
    """
    if geometry.notes:
        poly.field_data["sldv_notes"] = np.array([n.text for n in geometry.notes])
        poly.field_data["sldv_note_kinds"] = np.array([n.kind for n in geometry.notes])
