"""Export to Universal File Format: the structure with its units, the fused ODS (55), the measured spectra (58).

The file holds, in this order: units (164: mm), the beam coordinate systems (2420), the nodes
(2411: the structure's nodes, the measurement points, the beam nodes), the campaign's surface
triangles (2412), its line segments as trace lines (82), one dataset 55 per fused frequency line
and one dataset 58 per measurement. Lengths are mm, velocities mm/s, frequencies Hz, all in the
part (structure) frame; the node numbering is :func:`~sldv_core.geometry._uff_structure.numbering`
(``docs/geometry.md``, "The UFF export"). Dataset 55 is written by pyuff with 6 significant digits
(E13.5, as its description says), dataset 58 (ASCII, double precision) with 12, the node
coordinates and systems (D25.16) with 17.

Uses ``pyuff`` (``pip install pyuff``) for 55 and 58, imported only when exporting, so
``sldv_core`` itself does not need it.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..atomic import atomic_file, remove_quietly
from ..exceptions import InputError, ShapeMismatchError
from ..optional import import_optional
from . import _uff_structure as us

__all__ = ["export_uff", "node_numbers", "import_pyuff"]

#: The dataset types of an export, in file order (the keys of what :func:`export_uff` returns).
DATASETS = (164, 2420, 2411, 2412, 82, 55, 58)


def import_pyuff():
    """The pyuff module, or a MissingDependencyError saying how to install it."""
    return import_optional("pyuff", purpose="UFF export", extra="uff")


def node_numbers(point_ids: ArrayLike) -> np.ndarray:
    """Give the UFF node labels of point ids.

    The ids themselves when all are distinct positive integers (written without sign or leading
    zeros), else 1..n in the given order. An export of a campaign with a structure numbers the
    points that are not structure nodes after the structure (see :func:`export_uff`).

    Parameters
    ----------
    point_ids : array_like of str or int, shape (n,)
        The campaign's point ids.

    Returns
    -------
    ndarray of int64, shape (n,)
        The node label of each point.

    Examples
    --------
    >>> node_numbers(["3", "1", "7"]).tolist(), node_numbers(["a", "b"]).tolist()
    ([3, 1, 7], [1, 2])
    """
    ids = [str(p) for p in point_ids]
    try:
        nums = np.array([int(p) for p in ids], dtype=np.int64)
        if len(set(nums.tolist())) == len(ids) and (nums > 0).all() and all(str(n) == p for n, p in zip(nums, ids)):
            return nums
    except ValueError:
        pass
    return np.arange(1, len(ids) + 1, dtype=np.int64)


def _abscissa(freq: np.ndarray, what: str):
    """(x padded to >= 2 values, even) for pyuff, which takes the spacing from x[1] - x[0]."""
    if len(freq) == 1:
        return np.array([freq[0], freq[0] + 1.0]), 1
    step = np.diff(freq)
    if np.allclose(step, step[0], rtol=1e-9, atol=0):
        return freq, 1
    return freq, 0


def _structure(campaign):
    """(node ids, nodes mm, faces, lines, note) of the campaign's structure, or None without one."""
    geo = getattr(campaign, "geometry", None)
    if geo is not None:
        faces = np.zeros((0, 3), np.int64) if geo.mesh is None else geo.mesh.faces
        return geo.node_ids, geo.nodes, faces, geo.lines, None
    mesh = getattr(campaign, "mesh", None)
    if mesh is not None:
        note = "the campaign keeps no node ids: mesh nodes at no point numbered after the points"
        return None, mesh.vertices, mesh.faces, np.zeros((0, 2), np.int64), note
    return None


def export_uff(
    path: str | os.PathLike,
    campaign: Any,
    *,
    ods: ArrayLike | None = None,
    ods_frequency_hz: float | ArrayLike | None = None,
    spectra: bool = True,
    progress: Callable[[int, int], object] | None = None,
    ods_note: str = "",
) -> dict:
    """Write the campaign's structure, a fused ODS and the measurements to one UFF file (atomically).

    Parameters
    ----------
    path : str or PathLike
        The UFF file to write (replaced whole, or not at all).
    campaign : Campaign
        Gives the structure (:attr:`~sldv_core.campaign.Campaign.geometry`: nodes, surface
        triangles, line segments; or only its ``mesh``; or nothing), the measurement points
        and, with ``spectra``, one dataset 58 per measurement.
    ods : array_like, shape (n_points, 3) or (n_points, 3, n_lines), optional
        Fused complex velocity (mm/s, structure frame) at every campaign point,
        in the campaign's point order; NaN rows (not fused) are left out.
        One dataset 55 per frequency line.
    ods_frequency_hz : float or array_like, shape (n_lines,), optional
        Frequency of each ODS line, Hz (needed with ``ods``).
    spectra : bool
        Also write the measured line-of-sight records (dataset 58) and their beam nodes and
        coordinate systems.
    progress : callable, optional
        ``progress(done, total)`` after each dataset, counting the datasets to write.
    ods_note : str
        What the ODS rests on, in short (the noise of its uncertainty, beams that miss their points):
        ID line 5 of each dataset 55, at most 80 characters ("NONE" when empty).

    Returns
    -------
    dict
        Counts of the datasets written, by type in file order:
        ``{164: 1, 2420: 0 or 1, 2411: 1, 2412: 0 or 1, 82: ..., 55: ..., 58: ...}``.

    Raises
    ------
    InputError
        No measurement points, ``ods`` without its frequencies, or a node number above UFF's
        largest label.

    Notes
    -----
    Nodes (2411): the structure's nodes keep their ids. A measurement point that is a structure
    node (the same number at the same place, as ``sldv campaign new --points-from-nodes`` makes
    them) is that node; the other points are numbered after the structure, from the power of ten
    above its largest node id (point ``7`` of a 96-node mesh is node 107); without a structure
    the points keep the labels of :func:`node_numbers`. Without stored node ids (a campaign that
    keeps only a mesh) the points keep those labels too, a mesh node at a point takes its label,
    and the other mesh nodes are numbered after the points. The fused ODS (55) gives the 3 velocity
    components in the part frame at the point nodes.

    A measurement (58) is a line-of-sight reading ``ldv_sign * e . v`` (``e`` toward the head).
    When its placement has a pose and the measurement its scanner inputs, it is given at a node
    of its own at the point: ``j * B + n`` for placement ``j`` (1, 2, ... in the campaign's order)
    and point node ``n``, ``B`` the power of ten above every other node number. That node's
    displacement coordinate system (2420, same label) is Cartesian, at the point, with its +Z
    along the beam direction ``ldv_sign * e`` (from the estimated pose and the inputs, as fusion
    takes it), and the record's response direction is +Z (3). Without a pose or inputs the
    record is at the point node with direction 0 (scalar: unknown direction).

    Each dataset is made when it is written: memory stays at the ODS, one dataset and a few
    numbers per measurement (its beam), whatever the number of lines and measurements (the
    measurements are read from a campaign file a batch at a time). The 58 records are written
    first to a scratch file beside the target, then appended after the structure and the ODS.
    """
    path = v.output_file(path, "UFF file")
    pyuff = import_pyuff()
    point_ids = list(campaign.point_ids)
    if not point_ids:
        raise InputError("the campaign has no measurement points to export")
    points = np.asarray(campaign.points, dtype=float)
    z = freq = None
    n = len(point_ids)
    if ods is not None:
        z = np.asarray(ods)
        if z.ndim == 2:
            z = z[:, :, None]
        if z.ndim != 3 or z.shape[:2] != (n, 3):
            raise ShapeMismatchError(f"ods must have shape ({n}, 3) or ({n}, 3, n_lines); got {np.asarray(ods).shape}")
        if ods_frequency_hz is None:
            raise InputError("ods needs ods_frequency_hz (the frequency of each line)")
        freq = np.atleast_1d(v.as_array(ods_frequency_hz, "ods_frequency_hz"))
        if freq.shape != (z.shape[2],):
            raise ShapeMismatchError(f"ods_frequency_hz has {freq.size} values for {z.shape[2]} ODS lines")
        z = np.asarray(z, dtype=complex)  # no copy of a complex ODS (768 MB at 10 000 points x 1600 lines)
    structure = _structure(campaign)
    none = (None, None, None, None, "the campaign keeps no structure: measurement points only")
    node_ids, nodes, faces, lines, note = structure if structure is not None else none
    num = us.numbering(node_ids, nodes, point_ids, points, node_numbers(point_ids))
    trace_list = [] if lines is None else us.traces(lines, len(nodes))
    good = None if z is None else np.isfinite(z).all(axis=1)  # (points, lines): fused there
    n_55 = 0 if good is None else int(good.any(axis=0).sum())  # lines with a fused point: one dataset each
    beams = spectra and any(pl.pose is not None for pl in campaign.placements.values())
    total = (
        2
        + int(beams)
        + int(faces is not None and len(faces) > 0)
        + len(trace_list)
        + n_55
        + (campaign.n_measurements if spectra else 0)
    )
    job = _Job(pyuff, campaign, num, points, progress, total)
    with atomic_file(path) as tmp:
        later, job.scratch = Path(str(tmp) + ".58"), str(tmp) + ".one"
        try:
            with open(tmp, "wb") as out:
                if spectra:
                    # One pass over the measurements: their 58 records go to a scratch file and their
                    # beams are kept, so that the beam nodes and systems come before them in the file.
                    with open(later, "wb") as rest:
                        for dset in _measurements(campaign, num, points, job.beams):
                            job.put(rest, 58, dset)
                job.put(out, 164, us.write_164)
                if job.beams["label"]:
                    b = job.beams
                    at = points[np.asarray(b["point"], dtype=np.int64)]
                    job.put(out, 2420, lambda t: us.write_2420(t, b["label"], at, np.asarray(b["dir"]), b["name"]))
                groups = [(num.points[~num.is_node], points[~num.is_node], None)]
                if nodes is not None:
                    groups.insert(0, (num.structure, nodes, None))
                if job.beams["label"]:
                    groups.append((np.asarray(b["label"]), at, np.asarray(b["label"])))
                job.put(out, 2411, lambda t: us.write_2411(t, groups))
                if faces is not None and len(faces):
                    job.put(out, 2412, lambda t: us.write_2412(t, faces, num.structure))
                for k, trace in enumerate(trace_list, 1):
                    job.put(out, 82, lambda t, k=k, trace=trace: us.write_82(t, k, trace, num.structure))
                ods_id5 = "; ".join(" ".join(x.split()) for x in (str(ods_note), note or "") if x.strip())
                for dset in _ods_datasets(campaign, num, z, good, freq, ods_id5):
                    job.put(out, 55, dset)
                if spectra:
                    with open(later, "rb") as rest:
                        shutil.copyfileobj(rest, out, 1 << 20)
        finally:
            remove_quietly(job.scratch)
            remove_quietly(later)
    return {k: job.counts[k] for k in DATASETS}


class _Text:
    """A text sink over a binary file: the writers of :mod:`._uff_structure` write str."""

    def __init__(self, fh):
        self.fh = fh

    def write(self, text: str) -> None:
        self.fh.write(text.encode("latin-1", errors="replace"))


class _Job:
    """The datasets written so far, the progress, and the beams of the measurements."""

    def __init__(self, pyuff, campaign, num, points, progress, total: int):
        self.pyuff, self.progress, self.total = pyuff, progress, total
        self.counts = dict.fromkeys(DATASETS, 0)
        self.done = 0
        self.scratch = ""
        self.beams: dict = {"label": [], "point": [], "dir": [], "name": []}

    def put(self, out, kind: int, dset) -> None:
        """Write one dataset: a pyuff dict (through a scratch file) or a writer of text."""
        if callable(dset):
            dset(_Text(out))
        else:
            # pyuff re-scans the whole file after every dataset it appends (quadratic in the number of
            # datasets), so each dataset is written alone to a scratch file and the pieces concatenated.
            self.pyuff.UFF(self.scratch).write_sets([dset], mode="overwrite")
            with open(self.scratch, "rb") as piece:
                out.write(piece.read())
        self.counts[kind] += 1
        self.done += 1
        if self.progress is not None:  # (a scan may append measurements meanwhile: they are exported too)
            self.progress(self.done, max(self.total, self.done))


def _ods_datasets(campaign, num, z, good, freq, note):
    """The 55 datasets of :func:`export_uff`, each made when asked for (``good``: fused points)."""
    if z is None:
        return
    for k, f in enumerate(freq):
        ok = good[:, k]
        if not ok.any():
            continue
        zk = z[ok, :, k]
        yield dict(
            type=55,
            id1="sldv fused 3D ODS (velocity, mm/s, part frame)",
            id2=f"{campaign.name}"[:80] or "NONE",
            id3=f"frequency {f:.9g} Hz",
            id4=f"line {k + 1} of {len(freq)}",
            id5=(note or "NONE")[:80],
            model_type=1,
            analysis_type=5,
            data_ch=2,
            spec_data_type=11,
            data_type=5,
            n_data_per_node=3,
            load_case=1,
            freq_step_n=k + 1,
            freq=float(f),
            node_nums=num.points[ok],
            r1=zk[:, 0],
            r2=zk[:, 1],
            r3=zk[:, 2],
        )


def _measurements(campaign, num, points, beams: dict, batch: int = 256):
    """The 58 datasets, one per measurement, each made when asked for; ``beams`` collects their beams.

    The directions are found ``batch`` measurements at a time, one call per placement (a call per
    measurement cost a millisecond each).
    """
    index = {p: i for i, p in enumerate(campaign.point_ids)}
    order: dict = {}
    todo: list = []

    def flush():
        directions: dict = {}
        for pid in dict.fromkeys(m.placement_id for m, _, ok in todo if ok):
            rows = [k for k, (m, _, ok) in enumerate(todo) if ok and m.placement_id == pid]
            x = np.array([todo[k][0].inputs for k in rows], dtype=float).reshape(-1, 2)
            directions.update(zip(rows, campaign.placements[pid].reading_direction(x)))
        for k, (m, i, ok) in enumerate(todo):
            node, direction = int(num.points[i]), directions.get(k)
            if direction is not None:
                node = num.beam(order[m.placement_id], i)
                beams["label"].append(node)
                beams["point"].append(i)
                beams["dir"].append(direction)
                beams["name"].append(f"beam of placement {m.placement_id} at point {m.point_id}")
            yield _dataset58(m, node, direction, campaign)
        todo.clear()

    for m in campaign.iter_measurements():
        i = index.get(m.point_id)
        if i is None:
            continue  # a point added while exporting: not among the nodes
        if m.placement_id not in order:  # placements only grow, so a placement keeps its number
            order = {pid: j for j, pid in enumerate(campaign.placements, 1)}
        pl = campaign.placements[m.placement_id]
        todo.append((m, i, pl.pose is not None and m.inputs is not None and bool(np.isfinite(m.inputs).all())))
        if len(todo) >= batch:
            yield from flush()
    yield from flush()


def _dataset58(m, node: int, direction, campaign) -> dict:
    if m.kind == "spectrum":
        x, even = _abscissa(np.asarray(m.frequency_hz, float), "frequency_hz")
        data = m.value.astype(complex)
        absc = dict(abscissa_spec_data_type=18, abscissa_axis_lab="frequency", abscissa_axis_units_lab="Hz")
        func_type = 0  # general: a complex amplitude per line, phase relative to the reference channel
    else:
        x, even = np.arange(max(len(m.value), 2)) / m.sample_rate_hz, 1
        data = m.value.astype(float)
        absc = dict(abscissa_spec_data_type=17, abscissa_axis_lab="time", abscissa_axis_units_lab="s")
        func_type = 1
    pl = campaign.placements[m.placement_id]
    inputs = "" if m.inputs is None else f" inputs ({m.inputs[0]:.6g}, {m.inputs[1]:.6g}) {pl.scanner.input_unit}"
    if direction is None:
        how = "direction unknown (no pose or no inputs): scalar"
    else:
        how = f"+Z of system {node}: ({direction[0]:.5f}, {direction[1]:.5f}, {direction[2]:.5f}) part frame"
    return dict(
        type=58,
        binary=0,
        func_type=func_type,
        rsp_node=int(node),
        rsp_dir=0 if direction is None else 3,
        ref_node=0,
        ref_dir=0,
        id1=f"sldv line-of-sight velocity, placement {m.placement_id}"[:80],
        id2=f"point {m.point_id}{inputs}"[:80],
        id3=f"ldv_sign {pl.ldv_sign:+d}; {how}"[:80],
        id4=(campaign.name or "NONE")[:80],
        id5=(m.time_utc or "NONE")[:80],
        rsp_ent_name=m.placement_id[:10],
        ref_ent_name="REF",
        ordinate_spec_data_type=11,
        ordinate_len_unit_exp=1,
        orddenom_spec_data_type=0,
        ordinate_axis_lab="LOS velocity",
        ordinate_axis_units_lab="mm/s",
        abscissa_spacing=even,
        data=data,
        x=x,
        **absc,
    )
