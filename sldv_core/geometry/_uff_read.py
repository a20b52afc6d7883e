"""Structure geometry from a Universal File (UFF/UNV): nodes, elements, trace lines, units.

pyuff reads datasets 15 and 2411 (nodes), 82 (trace lines), 164 (units) and
18/2420 (coordinate systems). Dataset 2412 (elements) is parsed here from the
file's text, because pyuff 2.5 reads only the first line of each element's
node list and so truncates every element of more than 8 nodes (parabolic
solids, cubic shells).

FE descriptor ids (I-DEAS numbering) are grouped by family below; the node
order of higher-order elements is I-DEAS's: around the element, corner then
midside nodes, solids face by face from the bottom.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Collection
from pathlib import Path

import numpy as np

from ..exceptions import FileFormatError
from ..optional import import_optional
from ._elements import chain_segments, surface_triangles, unique_segments
from ._notes import GeometryNote

__all__ = [
    "read_uff_geometry",
    "read_uff_sets",
    "check_complete",
    "coordinate_systems",
    "to_part_frame",
    "UFF_SUFFIXES",
    "NODE_FRAMES",
]

UFF_SUFFIXES = (".uff", ".unv", ".uf")

# rods, beams, pipes, axisymmetric shells, rigid bars: drawn as line chains through their nodes
LINE_DESCRIPTORS = frozenset({11, 21, 22, 23, 24, 31, 32, 121, 171, 172})
# 2412 writes one extra record (orientation node, cross sections) for these
BEAM_DESCRIPTORS = frozenset({11, 21, 22, 23, 24, 31, 32})
# plane stress 4x, plane strain 5x, plate 6x, membrane 7x, axisymmetric solid 8x, thin shell 9x:
# unit digit 1/2/3 = linear/parabolic/cubic triangle, 4/5/6 = linear/parabolic/cubic quadrilateral
SURFACE_DESCRIPTORS = {10 * fam + k: (3 if k <= 3 else 4) for fam in range(4, 10) for k in range(1, 7)}
# solids: (kind, positions of the corner nodes in the element's node list)
SOLID_DESCRIPTORS = {
    111: ("tetra", (0, 1, 2, 3)),
    118: ("tetra", (0, 2, 4, 9)),
    112: ("wedge", (0, 1, 2, 3, 4, 5)),
    113: ("wedge", (0, 2, 4, 9, 11, 13)),
    115: ("hexahedron", tuple(range(8))),
    116: ("hexahedron", (0, 2, 4, 6, 12, 14, 16, 18)),
}
# springs, dampers, gaps, masses, rigid and constraint elements: not structure surface or line
IGNORED_DESCRIPTORS = frozenset({122, 136, 137, 138, 139, 141, 142, 151, 152, 161, 181, 191, 192, 193, 194, 195})


def _pyuff():
    return import_optional("pyuff", purpose="reading UFF geometry", extra="uff")


def _blocks(text: str, source: str = "the UFF file"):
    """(dataset type, body lines) of every dataset in the file, in order.

    A dataset that the file ends inside (no closing ``-1``: a cut copy, a full disk) is a
    FileFormatError naming the dataset and the line where the file ended: a reader takes a file
    whole or not at all.
    """
    lines = text.splitlines()
    i, n = 0, len(lines)
    while i < n:
        if lines[i].strip() == "-1" and i + 1 < n:
            head = lines[i + 1].split()
            try:
                kind = int(head[0]) if head else None
            except ValueError:
                kind = None
            if kind is None:
                i += 1
                continue
            j = i + 2
            while j < n and lines[j].strip() != "-1":
                j += 1
            if j >= n:
                raise FileFormatError(
                    f"{source}: dataset {kind} (from line {i + 1}) is cut off: the file ends at line {n} "
                    "before the dataset's closing -1"
                )
            yield kind, lines[i + 2 : j]
            i = j + 1
        else:
            i += 1


def _parse_2412(body, source: str):
    """[(label, descriptor, node numbers)] of one dataset 2412.

    Read as one stream of integers: per element a header of six (label, FE descriptor, physical and
    material property tables, colour, number of nodes), three more for beams (orientation node, cross
    sections), then the node numbers, 8 to a line.
    """
    try:
        tok = np.array(" ".join(body).split(), dtype=np.int64)
    except ValueError:
        raise FileFormatError(f"{source}: dataset 2412 holds something other than integers") from None
    out, i, n_tok = [], 0, len(tok)
    while i < n_tok:
        if i + 6 > n_tok:
            raise FileFormatError(f"{source}: dataset 2412 is malformed near element record {len(out) + 1}")
        label, desc, nnodes = int(tok[i]), int(tok[i + 1]), int(tok[i + 5])
        i += 9 if desc in BEAM_DESCRIPTORS else 6
        if nnodes <= 0 or i + nnodes > n_tok:
            raise FileFormatError(f"{source}: dataset 2412 is malformed near element record {len(out) + 1}")
        out.append((label, desc, tok[i : i + nnodes]))
        i += nnodes
    return out


def coordinate_systems(sets) -> dict:
    """Coordinate system number -> (type, R, origin) from datasets 18 and 2420.

    Type 0 Cartesian, 1 cylindrical, 2 spherical. ``R`` holds the system's axes as columns, in the
    part frame (2420 records 5-7 are those axes as rows), so that ``origin + R @ local`` is a local
    Cartesian point in the part frame; ``origin`` is 2420 record 8 (18: the origin given).
    """
    out = {}
    for s in sets:
        if s["type"] == 2420:
            for lab, typ, mat in zip(s["CS_sys_labels"], s["CS_types"], s["CS_matrices"]):
                m = np.asarray(mat, float)
                out[int(lab)] = (int(typ), m[:3].T, m[3])  # rows 1-3: local axes in global coordinates
        elif s["type"] == 18:
            for k, num in enumerate(np.atleast_1d(s["cs_num"])):
                o, xp, xz = (np.asarray(s[key], float).reshape(-1, 3)[k] for key in ("ref_o", "x_point", "xz_point"))
                ex = xp - o
                ey = np.cross(xz - o, ex)
                if np.linalg.norm(ex) == 0 or np.linalg.norm(ey) == 0:
                    continue
                ex, ey = ex / np.linalg.norm(ex), ey / np.linalg.norm(ey)
                out[int(num)] = (int(np.atleast_1d(s["cs_type"])[k]), np.column_stack([ex, ey, np.cross(ex, ey)]), o)
    return out


def _is_identity(system) -> bool:
    typ, rot, origin = system
    return typ == 0 and np.allclose(rot, np.eye(3)) and np.allclose(origin, 0)


def to_part_frame(xyz: np.ndarray, def_cs: np.ndarray, systems: dict, source: str) -> np.ndarray:
    xyz = xyz.copy()
    for cs in np.unique(def_cs):
        if int(cs) not in systems:
            continue  # 0, or a system the file does not define: taken as the global one
        typ, rot, origin = systems[int(cs)]
        if typ != 0:  # cylindrical (1) or spherical (2): the numbers are not x, y, z
            raise FileFormatError(
                f"{source}: nodes are defined in non-Cartesian coordinate system {int(cs)}, which is not supported"
            )
        if np.allclose(rot, np.eye(3)) and np.allclose(origin, 0):
            continue
        sel = def_cs == cs
        xyz[sel] = origin + xyz[sel] @ rot.T
    return xyz


def check_complete(path) -> str:
    """The text of a UFF file, checked to hold whole datasets only (see :func:`_blocks`)."""
    with open(path, encoding="latin-1") as fh:
        text = fh.read()
    for _ in _blocks(text, str(path)):
        pass
    return text


def _read_sets(path, wanted, purpose: str) -> tuple[list, list, str]:
    pyuff = import_optional("pyuff", purpose=purpose, extra="uff")
    source = str(path)
    text = check_complete(path)  # before pyuff, which reads what a cut file still holds without a word
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # pyuff prints while it parses some datasets
            uff = pyuff.UFF(source)
            types = [int(t) for t in uff.get_set_types()]
            idx = [k for k, t in enumerate(types) if t in wanted]
            sets = uff.read_sets(idx) if idx else []
    except Exception as exc:  # pyuff raises bare Exceptions (and worse) on damaged files
        raise FileFormatError(
            f"{source}: not a readable UFF file ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        ) from None
    return ([sets] if isinstance(sets, dict) else list(sets)), types, text


def read_uff_sets(
    path: str | os.PathLike, types: Collection[int], *, purpose: str = "reading UFF files"
) -> tuple[list, list]:
    """Read the datasets of some types from a UFF file that holds whole datasets only.

    The one place where sldv hands a UFF file to pyuff: a file cut inside a dataset, or one that
    pyuff cannot parse, is a one-line :class:`~sldv_core.exceptions.FileFormatError` naming the
    file (and where it ended), and pyuff's own printing is kept off the terminal.

    Parameters
    ----------
    path : str or path-like
        The file.
    types : collection of int
        The dataset numbers wanted (e.g. ``{58, 2411, 2420}``).
    purpose : str
        What the reading is for, named when pyuff is not installed.

    Returns
    -------
    sets : list of dict
        The pyuff dictionaries of the wanted datasets, in the file's order.
    all_types : list of int
        The number of every dataset in the file, wanted or not.

    Raises
    ------
    FileFormatError
        Missing, a folder, empty, cut short or not UFF.
    MissingDependencyError
        pyuff is not installed.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "empty.unv"
    >>> _ = p.write_text("")
    >>> read_uff_sets(p, {58})
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.FileFormatError: ...empty.unv: the file is empty
    """
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(f"{p}: {'is a directory, not a UFF file' if p.is_dir() else 'no such file'}")
    if p.stat().st_size == 0:
        raise FileFormatError(f"{p}: the file is empty")
    sets, all_types, _ = _read_sets(p, set(types), purpose)
    return sets, all_types


#: How node coordinates are read: ``"part"`` as the dataset descriptions say (2411: "node coordinates in the
#: part coordinate system", taken as written; 15: in each node's definition system, turned into the part
#: system), ``"export"`` as some tools write 2411 (in each node's export system, turned into the part system).
NODE_FRAMES = ("part", "export")


def read_uff_geometry(path: Path, *, node_frames: str = "part") -> dict:
    """Nodes (in the part frame, see :data:`NODE_FRAMES`), triangles, lines and declared units of a UFF file."""
    source = str(path)
    sets, types, text = _read_sets(path, {15, 2411, 82, 164, 18, 2420}, "reading UFF geometry")
    if not types:
        raise FileFormatError(f"{source}: no UFF datasets found (empty or not a UFF file)")
    ids, xyz, def_cs, turned = [], [], [], []
    for s in sets:
        if s["type"] in (15, 2411):
            ids.append(np.asarray(s["node_nums"], dtype=float))
            xyz.append(np.column_stack([np.asarray(s[c], dtype=float) for c in "xyz"]))
            def_cs.append(np.asarray(s["def_cs"], dtype=float))
            # 15: in the definition system, always turned; 2411: in the part system, unless told otherwise
            turned.append(np.full(len(ids[-1]), s["type"] == 15 or node_frames == "export"))
    if not ids:
        raise FileFormatError(f"{source}: the file has no nodes (no dataset 15 or 2411)")
    node_ids = np.concatenate(ids).astype(np.int64)
    systems = coordinate_systems(sets)
    cs_all, turn = np.concatenate(def_cs).astype(np.int64), np.concatenate(turned)
    nodes = to_part_frame(np.concatenate(xyz), np.where(turn, cs_all, 0), systems, source)
    frame_notes = []
    kept = np.unique(cs_all[~turn])
    named = [int(c) for c in kept if int(c) in systems and not _is_identity(systems[int(c)])]
    if named:
        frame_notes.append(
            GeometryNote(
                "node-frames",
                f"dataset 2411 names export coordinate systems ({', '.join(map(str, named[:5]))}"
                f"{' ...' if len(named) > 5 else ''}) that are not the part system; the coordinates were read as "
                "the dataset says, in the part system (for a tool that writes them in the export system: "
                "node_frames='export', --node-frames export)",
            )
        )
    uniq, counts = np.unique(node_ids, return_counts=True)
    if (counts > 1).any():
        raise FileFormatError(f"{source}: node {int(uniq[counts > 1][0])} is defined more than once")
    if not np.isfinite(nodes).all():
        raise FileFormatError(f"{source}: node coordinates contain NaN or infinity")
    order = np.argsort(node_ids)
    sorted_ids = node_ids[order]

    def lookup(nums, what):
        """Node indices of node numbers (any shape); the error names ``what(k)`` of the first unknown one."""
        nums = np.asarray(nums, dtype=np.int64)
        pos = np.clip(np.searchsorted(sorted_ids, nums), 0, len(sorted_ids) - 1)
        bad = sorted_ids[pos] != nums
        if bad.any():
            k = np.argwhere(bad)[0]
            raise FileFormatError(
                f"{source}: {what(int(k[0]))} refers to node {int(nums[tuple(k)])}, which the file does not define"
            )
        return order[pos]

    records = [r for kind, body in _blocks(text, source) if kind == 2412 for r in _parse_2412(body, source)]
    # group the elements by (descriptor, node count): each group is mapped and reduced in one go
    groups: dict[tuple[int, int], list] = {}
    for label, desc, nums in records:
        groups.setdefault((desc, len(nums)), []).append((label, nums))
    rings, solids, pairs, notes = [], [], [], []
    skipped: dict[int, int] = {}
    for (desc, n), members in groups.items():
        labels = [m[0] for m in members]
        nums = np.stack([m[1] for m in members]).reshape(len(members), n)

        def element(k, labels=labels):
            return f"element {labels[k]}"

        if desc in LINE_DESCRIPTORS:
            idx = lookup(nums, element)
            pairs.extend(zip(idx[:, :-1].ravel().tolist(), idx[:, 1:].ravel().tolist()))
        elif desc in SURFACE_DESCRIPTORS:
            rings.append((lookup(nums, element), SURFACE_DESCRIPTORS[desc]))
        elif desc in SOLID_DESCRIPTORS:
            solid, corners = SOLID_DESCRIPTORS[desc]
            if n <= max(corners):
                raise FileFormatError(f"{source}: element {labels[0]} (FE descriptor {desc}) has {n} nodes")
            solids.append((solid, lookup(nums[:, list(corners)], element)))
        elif desc not in IGNORED_DESCRIPTORS:
            skipped[desc] = skipped.get(desc, 0) + len(members)
    for desc, n in sorted(skipped.items()):
        notes.append(GeometryNote("skipped-elements", f"{n} elements of unsupported FE descriptor {desc} skipped"))
    for s in sets:
        if s["type"] == 82:
            nums = np.asarray(s["nodes"], dtype=float)[: int(s["n_nodes"])].astype(np.int64)
            pen = iter(
                lookup(nums[nums != 0], lambda k, t=s["trace_num"]: f"trace line {t}").tolist()
            )  # 0 lifts the pen
            chain = [-1 if n == 0 else next(pen) for n in nums]
            pairs.extend(chain_segments(chain))
    units = None
    factor_per_m = None
    for s in sets:
        if s["type"] == 164:
            factor_per_m = float(s["length"])
            units = str(s.get("units_description", "")).strip() or None
            break
    return dict(
        node_ids=node_ids,
        nodes=nodes,
        triangles=surface_triangles(rings, solids, nodes),
        lines=unique_segments(pairs),
        units_label=units,
        file_units_per_m=factor_per_m,
        notes=tuple(frame_notes + list(notes)),
    )
