"""The structure's geometry as the user has it: UFF/UNV, STL, OBJ, PLY or VTK files, in mm.

:func:`read_geometry` returns a :class:`Geometry`: node ids and coordinates
(mm), a :class:`~sldv_core.geometry.TriangleMesh` of the surfaces whose vertices
are the nodes, line segments (wireframe traces, rods and beams) and the units
the file declared. UFF needs pyuff (``sldv[uff]``), the mesh formats need VTK
(``sldv[vtk]``); both are imported only when such a file is read.

Units (see ``docs/geometry.md``): a UFF dataset 164 gives the length factor
in file units per metre (1 for m, 1000 for mm, 39.37 for in) and is followed
as written; without it, and in the other formats, the numbers are kept as mm
and :attr:`Geometry.units` is None. ``units=`` overrides either.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from .. import validation as v
from ..exceptions import FileFormatError, InputError
from ._mesh import TriangleMesh
from ._mesh_files import read_mesh_file
from ._notes import GeometryNote
from ._uff_read import NODE_FRAMES, read_uff_geometry

__all__ = [
    "Geometry",
    "read_geometry",
    "UNIT_TO_MM",
    "GEOMETRY_SUFFIXES",
    "size_notes",
    "PLAUSIBLE_SIZE_MM",
]

UNIT_TO_MM = {"mm": 1.0, "m": 1000.0, "in": 25.4}
_PER_METRE = {"m": 1.0, "mm": 1000.0, "in": 1000.0 / 25.4}  # UFF 164 length factors of the named units


@dataclass(frozen=True)
class Geometry:
    """Nodes (mm), surface triangles and line segments of a structure.

    Usually made by :func:`read_geometry`; the arrays are converted and checked on construction.

    Parameters
    ----------
    node_ids : array_like of int, shape (n,)
        Node numbers in file order (1..n for formats without numbers); kept as int64.
    nodes : array_like, shape (n, 3)
        Coordinates in the structure frame, mm, after unit conversion; kept as float64.
    mesh : TriangleMesh or None
        The surfaces; its vertices are ``nodes`` (same order). None for a wireframe.
    lines : array_like of int, shape (k, 2)
        Line segments as indices into ``nodes``, each unordered pair once (smaller index first);
        kept as int64.
    units : str or None
        What the file declared: "mm", "m", "in", or its own label for other
        length factors; None when it declared nothing.
    length_factor_to_mm : float
        The factor applied to the file's numbers to give mm.
    source : str
        Where the geometry came from (the file read), named in messages.
    notes : sequence of GeometryNote, optional
        What the reader noticed (no units declared, an implausible size, the node frames,
        elements of unsupported types), each with its :attr:`~GeometryNote.kind`; kept as a tuple.
        A plain string becomes a note of kind ``"other"``.

    Examples
    --------
    >>> g = Geometry(node_ids=[5, 7, 9], nodes=[[0, 0, 0], [10, 0, 0], [0, 10, 0]], mesh=None, lines=[[0, 1]],
    ...              units=None, length_factor_to_mm=1.0, source="example")
    >>> g.n_nodes, g.n_lines, g.node_index([9, 5]).tolist()
    (3, 1, [2, 0])
    >>> g.summary()["units"] is None, g.summary()["node_id_range"]
    (True, [5, 9])

    What the reader noticed is in ``notes``, each with a kind to test and a text to show:

    >>> g = Geometry(node_ids=[1], nodes=[[0, 0, 0]], mesh=None, lines=[], units=None, length_factor_to_mm=1.0,
    ...              source="example", notes=[GeometryNote("no-units", "the file declares no units"), "by hand"])
    >>> [(n.kind, n.text) for n in g.notes]
    [('no-units', 'the file declares no units'), ('other', 'by hand')]
    """

    node_ids: np.ndarray
    nodes: np.ndarray
    mesh: TriangleMesh | None
    lines: np.ndarray
    units: str | None
    length_factor_to_mm: float
    source: str
    notes: tuple[GeometryNote, ...] = field(default=())

    def __post_init__(self) -> None:
        nodes = v.as_points(self.nodes, "nodes")
        ids = np.asarray(self.node_ids, dtype=np.int64).reshape(-1)
        if ids.shape != (len(nodes),):
            raise InputError(f"node_ids has {ids.size} entries for {len(nodes)} nodes")
        lines = np.asarray(self.lines, dtype=np.int64).reshape(-1, 2)
        if lines.size and (lines.min() < 0 or lines.max() >= len(nodes)):
            raise InputError(f"lines refer to nodes outside 0..{len(nodes) - 1}")
        if self.mesh is not None and (
            not isinstance(self.mesh, TriangleMesh) or self.mesh.vertices.shape != nodes.shape
        ):
            raise InputError("mesh must be a TriangleMesh whose vertices are the nodes")
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "node_ids", ids)
        object.__setattr__(self, "lines", lines)
        notes = tuple(n if isinstance(n, GeometryNote) else GeometryNote("other", n) for n in self.notes)
        object.__setattr__(self, "notes", notes)

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return len(self.nodes)

    @property
    def n_triangles(self) -> int:
        """Number of surface triangles (0 for a wireframe)."""
        return 0 if self.mesh is None else self.mesh.n_faces

    @property
    def n_lines(self) -> int:
        """Number of line segments."""
        return len(self.lines)

    def bounds_mm(self) -> np.ndarray:
        """Give the bounding box of the nodes.

        Returns
        -------
        ndarray, shape (2, 3)
            Minimum (row 0) and maximum (row 1) corner of the nodes, mm.
        """
        return np.stack([self.nodes.min(axis=0), self.nodes.max(axis=0)])

    def summary(self) -> dict:
        """Say what was read, as ``sldv geometry --format json`` prints it.

        Returns
        -------
        dict
            Keys ``n_nodes``, ``n_triangles``, ``n_lines``, ``bounds_mm`` ([[x, y, z], [x, y, z]],
            mm, after conversion), ``units`` (declared, or None) and ``node_id_range``
            ([smallest, largest] node id).
        """
        return {
            "n_nodes": self.n_nodes,
            "n_triangles": self.n_triangles,
            "n_lines": self.n_lines,
            "bounds_mm": self.bounds_mm().tolist(),
            "units": self.units,
            "node_id_range": [int(self.node_ids.min()), int(self.node_ids.max())],
        }

    def describe(self) -> str:
        """Say what was read as readable text (``sldv geometry`` without ``--format json``).

        Returns
        -------
        str
            Lines for the source, counts, units and bounds, then one ``note: ...`` line per note.
        """
        lo, hi = self.bounds_mm()
        if self.units is None:
            units = f"units not given (numbers kept, factor {self.length_factor_to_mm:g} to mm)"
        else:
            units = f"units {self.units} (x {self.length_factor_to_mm:g} to mm)"
        out = [
            f"geometry: {self.source}",
            f"nodes: {self.n_nodes} (ids {int(self.node_ids.min())}..{int(self.node_ids.max())})",
            f"triangles: {self.n_triangles}" + ("" if self.mesh is not None else " (wireframe)"),
            f"lines: {self.n_lines}",
            units,
            f"bounds, mm: x {lo[0]:.6g}..{hi[0]:.6g}  y {lo[1]:.6g}..{hi[1]:.6g}  z {lo[2]:.6g}..{hi[2]:.6g}",
        ]
        out.extend(f"note: {n.text}" for n in self.notes)
        return "\n".join(out)

    def node_index(self, ids: ArrayLike) -> np.ndarray:
        """Find the indices into ``nodes`` of node ids.

        Parameters
        ----------
        ids : array_like of int or str, shape (m,)
            Node numbers, as ints or their decimal strings (campaign point ids are strings).

        Returns
        -------
        ndarray of int64, shape (m,)
            Index of each id into ``nodes``, in the order given.

        Raises
        ------
        InputError
            Naming the ids that are not integers, or not in the geometry.
        """
        raw = np.atleast_1d(np.asarray(ids, dtype=object)).reshape(-1)
        try:
            want = np.array([int(str(i).strip()) for i in raw], dtype=np.int64)
        except ValueError:
            bad = [str(i) for i in raw if not str(i).strip().lstrip("+-").isdigit()]
            raise InputError(f"node ids must be integers; got {', '.join(bad[:5])}") from None
        order = np.argsort(self.node_ids, kind="stable")
        pos = np.searchsorted(self.node_ids, want, sorter=order)
        pos = np.clip(pos, 0, len(order) - 1)
        found = self.node_ids[order[pos]] == want
        if not found.all():
            missing = want[~found]
            more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
            raise InputError(
                f"node ids not in the geometry ({self.source}): {', '.join(str(int(m)) for m in missing[:5])}{more}"
            )
        return order[pos]

    def nearest_nodes(self, points: ArrayLike, *, tolerance_mm: float | None = None) -> np.ndarray:
        """Find the node nearest each point.

        Parameters
        ----------
        points : array_like, shape (m, 3)
            Points in the structure frame, mm.
        tolerance_mm : float, optional
            Largest accepted distance from a point to its node, mm; None accepts any.

        Returns
        -------
        ndarray of int64, shape (m,)
            Index into ``nodes`` of the node nearest each point.

        Raises
        ------
        InputError
            When a point is farther than ``tolerance_mm`` from every node (naming the first).

        Examples
        --------
        >>> g = Geometry(node_ids=[1, 2], nodes=[[0, 0, 0], [10, 0, 0]], mesh=None, lines=[], units="mm",
        ...              length_factor_to_mm=1.0, source="example")
        >>> g.nearest_nodes([[9, 1, 0], [1, 0, 0]], tolerance_mm=2).tolist()
        [1, 0]
        """
        pts = v.as_points(points, "points")
        dist, idx = cKDTree(self.nodes).query(pts)
        if tolerance_mm is not None:
            tol = v.non_negative(tolerance_mm, "tolerance_mm")
            far = dist > tol
            if far.any():
                k = int(np.argmax(far))
                raise InputError(
                    f"{int(far.sum())} points are farther than {tol:g} mm from every node "
                    f"(point {k} at {pts[k].tolist()}: nearest node {int(self.node_ids[idx[k]])} "
                    f"is {dist[k]:.4g} mm away)"
                )
        return idx.astype(np.int64)


def _declared_units(label: str | None, per_m: float) -> str | None:
    for name, f in _PER_METRE.items():
        if abs(per_m - f) <= 1e-3 * f:
            return name
    return label or f"{per_m:g} per m"


GEOMETRY_SUFFIXES = (".uff", ".unv", ".uf", ".stl", ".obj", ".ply", ".vtk", ".vtp", ".vtu")


#: Across (the bounding box's diagonal, mm), a structure outside this range is named as implausible for a
#: vibrometer test: most likely its units were read wrong.
PLAUSIBLE_SIZE_MM = (10.0, 1e5)


def size_notes(nodes_mm: ArrayLike) -> list[str]:
    """Say when the structure's size is implausible for a vibrometer test (most likely wrong units).

    :func:`read_geometry` keeps this text as a :class:`GeometryNote` of kind ``"implausible-size"``.

    Parameters
    ----------
    nodes_mm : array_like, shape (n, 3)
        Node coordinates, mm.

    Returns
    -------
    list of str
        One note when the bounding box's diagonal is outside :data:`PLAUSIBLE_SIZE_MM`, else empty.

    Examples
    --------
    >>> print(size_notes([[0, 0, 0], [0.3, 0.2, 0]])[0])  # doctest: +NORMALIZE_WHITESPACE
    the structure is 0.361 mm across, implausibly small for a vibrometer test:
    if the file is in metres, pass --units m (units='m')
    >>> size_notes([[0, 0, 0], [300, 200, 0]])
    []
    """
    pts = np.asarray(nodes_mm, dtype=float).reshape(-1, 3)
    if len(pts) < 2:
        return []
    size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    lo, hi = PLAUSIBLE_SIZE_MM
    if 0 < size < lo:
        return [
            f"the structure is {size:.3g} mm across, implausibly small for a vibrometer test: if the file is "
            "in metres, pass --units m (units='m')"
        ]
    if size > hi:
        return [
            f"the structure is {size:.3g} mm across ({size / 1e3:.3g} m), implausibly large for a vibrometer test: "
            "check the file's units (--units)"
        ]
    return []


def read_geometry(path: str | os.PathLike, *, units: str | None = None, node_frames: str = "part") -> Geometry:
    """Read a structure's geometry: UFF/UNV (pyuff), or STL, OBJ, PLY, VTK, VTP, VTU (VTK).

    Parameters
    ----------
    path : str or PathLike
        The geometry file; its suffix names the format.
    units : {"mm", "m", "in"}, optional
        Units of the file's numbers, overriding what it declares.
    node_frames : {"part", "export"}
        UFF only. ``"part"`` (the default) reads node coordinates as the dataset descriptions say:
        2411's as written, in the part system; 15's in each node's definition system (dataset 18 or
        2420), turned into the part system. ``"export"`` turns 2411's through each node's export
        system too, as some tools write them. A file whose 2411 names export systems says so in
        :attr:`Geometry.notes` (kind ``"node-frames"``).

    Returns
    -------
    Geometry
        Nodes in mm in file order, the surface mesh (quadrilaterals as two
        triangles, higher-order elements split through their midside nodes,
        solids by their outer faces, each surface once), line segments.

    Raises
    ------
    FileFormatError
        Missing file, directory, empty or damaged file, unknown extension, no
        nodes, elements or traces that refer to undefined nodes.
    MissingDependencyError
        pyuff (UFF) or VTK (the mesh formats) is not installed.

    Examples
    --------
    >>> read_geometry("no-such-plate.stl")
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.FileFormatError: no-such-plate.stl: no such file
    """
    if units is not None:
        v.choice(units, "units", tuple(UNIT_TO_MM))
    v.choice(node_frames, "node_frames", NODE_FRAMES)
    p = Path(path)
    suffix = p.suffix.lower()
    if not p.exists():
        raise FileFormatError(f"{p}: no such file")
    if p.is_dir():
        raise FileFormatError(f"{p}: is a directory, not a geometry file")
    if suffix not in GEOMETRY_SUFFIXES:
        raise FileFormatError(
            f"{p}: unknown geometry file type {p.suffix or '(none)'!r}; use one of {', '.join(GEOMETRY_SUFFIXES)}"
        )
    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot be read ({exc.strerror})") from None
    if size == 0:
        raise FileFormatError(f"{p}: the file is empty")
    if suffix in (".uff", ".unv", ".uf"):
        raw = read_uff_geometry(p, node_frames=node_frames)
    else:
        raw = read_mesh_file(p)
    declared = None if raw["file_units_per_m"] is None else _declared_units(raw["units_label"], raw["file_units_per_m"])
    if units is not None:
        factor = UNIT_TO_MM[units]
    elif raw["file_units_per_m"] is not None:
        if not raw["file_units_per_m"] > 0 or not np.isfinite(raw["file_units_per_m"]):
            raise FileFormatError(
                f"{p}: dataset 164 gives length factor {raw['file_units_per_m']!r}, "
                "not a positive number (give units= to override)"
            )
        factor = 1000.0 / raw["file_units_per_m"]
    else:
        factor = 1.0
    nodes = raw["nodes"] * factor
    tris = raw["triangles"]
    mesh = TriangleMesh(nodes, tris) if len(tris) else None
    notes = list(raw["notes"])
    if units is None and raw["file_units_per_m"] is None:
        what = "no dataset 164" if suffix in (".uff", ".unv", ".uf") else f"a {suffix} file has none"
        notes.append(
            GeometryNote(
                "no-units",
                f"the file declares no units ({what}): its numbers were read as mm; pass --units (units=) if not",
            )
        )
    notes.extend(GeometryNote("implausible-size", text) for text in size_notes(nodes))
    return Geometry(
        node_ids=raw["node_ids"],
        nodes=nodes,
        mesh=mesh,
        lines=raw["lines"],
        units=declared,
        length_factor_to_mm=float(factor),
        source=str(p),
        notes=tuple(notes),
    )
