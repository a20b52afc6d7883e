"""``pv.read`` of sldv files, through pyvista's ``pyvista.readers`` entry points.

- ``.sldv`` (a campaign): a ``pyvista.MultiBlock`` with the blocks
  ``structure``, ``points`` (with the fused ODS arrays when the campaign can
  be fused), ``heads`` and ``lines_of_sight`` (:func:`sldv_vtk.campaign_multiblock`).
- ``.unv`` / ``.uff`` (universal files): the structure geometry from
  ``sldv_core.read_geometry``: triangles, trace lines and the point array
  ``node_id``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pyvista as pv

from sldv_core import Campaign, InputError, SLDVError, SLDVWarning, read_geometry
from sldv_vtk import campaign_fusion, campaign_multiblock, opened_campaign

__all__ = ["read_campaign", "read_universal", "geometry_polydata", "load_structure"]


def read_campaign(path, *, fuse: bool = True, line: int = 0, phase_deg: float = 0.0) -> pv.MultiBlock:
    """Read a campaign file (``.sldv``) as a ``pyvista.MultiBlock``: ``pv.read(path, line=2)``.

    ``pv.read`` hands its keyword arguments to this reader (pyvista 0.49 and later), so these
    are the only ones it takes: a misspelt one is a ``TypeError`` that names it, never ignored.

    With ``fuse`` (the default) the ``points`` block carries :data:`sldv_vtk.ARRAY_NAMES` of the
    fusion the file holds (``sldv fuse``); a campaign without one is fused in memory. Either way
    what the result rests on (fused in memory, out of date, no LDV noise) is in the field data
    ``sldv_notes`` and is warned about (:class:`~sldv_core.SLDVWarning`). A campaign that cannot be
    fused yet (fewer than 3 registered placements, no measurements) is read without the arrays,
    and its field data ``fusion_note`` says why.
    """
    with opened_campaign(path) as campaign:  # streamed from the file, not loaded
        fusion, note = None, ""
        if fuse:
            try:
                fusion = campaign_fusion(campaign)
            except SLDVError as exc:
                note = str(exc)
        mb = pv.wrap(campaign_multiblock(campaign, fusion=fusion, line=line, phase_deg=phase_deg))
    mb.field_data["fusion_note"] = np.array([note or "fused"])
    for text in fusion.notes if fusion is not None else ():
        warnings.warn(f"{path}: {text}", SLDVWarning, stacklevel=2)
    return mb


def geometry_polydata(geometry) -> pv.PolyData:
    """A ``sldv_core.Geometry`` as ``PolyData``: its nodes, triangles and trace lines, point array ``node_id``."""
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


def read_universal(path, *, units=None) -> pv.PolyData:
    """Read the structure of a universal file (``.unv``/``.uff``) with ``sldv_core.read_geometry``.

    ``units`` (``"mm"``, ``"m"``, ``"in"``...) overrides what the file declares: ``pv.read(path, units="m")``.
    """
    import sldv_core

    reader = getattr(sldv_core, "read_geometry", None)
    if reader is None:
        raise InputError("this sldv_core has no read_geometry (UFF geometry): update sldv")
    return geometry_polydata(reader(path, units=units))


def load_structure(path, *, units: str | None = None) -> tuple[pv.PolyData, np.ndarray | None]:
    """The structure of a file as ``(PolyData, node ids or None)``.

    A campaign's mesh (in mm), or a geometry file that ``sldv_core.read_geometry`` reads (UFF/UNV,
    STL, OBJ, PLY, VTK, VTP, VTU) in mm, ``units`` overriding what the file declares. What the
    reading rests on (no units declared, an implausible size) is in the field data ``sldv_notes``.
    Node ids come with UFF files only.
    """
    from pathlib import Path

    from sldv_core import FileFormatError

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
    if geometry.notes:  # the texts, and their kinds (GeometryNote.kind) beside them for callers to test
        poly.field_data["sldv_notes"] = np.array([n.text for n in geometry.notes])
        poly.field_data["sldv_note_kinds"] = np.array([n.kind for n in geometry.notes])
    return poly, (np.asarray(geometry.node_ids) if suffix in (".unv", ".uff", ".uf") else None)
