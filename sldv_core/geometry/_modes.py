"""FE mode shapes from UFF (datasets 55 and 2414), the modal assurance criterion, and test-FE correlation.

:func:`read_modes` returns a :class:`ModeSet`: the frequencies, node ids and
shapes (n_modes, n_nodes, 3) of the normal modes in a UFF file, with the
file's own nodes (as a :class:`~sldv_core.geometry.Geometry`, in mm) when it
has datasets 15 or 2411. :func:`mac` is the modal assurance criterion,
:func:`correlate` the MAC of a fused ODS against every mode, the measurement
points matched to FE nodes by node id or by nearest node. Reading needs pyuff
(``sldv[uff]``), imported only then.

The MAC compares directions only: the ODS (velocity, mm/s) and the FE shapes
(any normalisation) need no common scale, and a complex ODS is compared with
real modes up to its phase. Both must be in the same frame: the structure
frame of the campaign is the FE model's frame when the geometry came from it,
and the readers turn each node's vector into that part frame (``_frames``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from .. import validation as v
from ..exceptions import FileFormatError, InputError, ShapeMismatchError
from ._frames import NODE_SETS, node_frames, vectors_to_part
from ._geometry import Geometry, read_geometry
from ._uff_read import read_uff_sets

#: Matching by position accepts a point this many FE mesh spacings from its nearest node (by default).
POSITION_MATCH_SPACINGS = 1.5

__all__ = ["ModeSet", "read_modes", "read_ods", "mac", "correlate", "CorrelationResult"]

_NORMAL_MODE = 2  # UFF analysis type of a normal-mode (real eigenvector) result
_COMPLEX_MODE = (3, 7)  # complex eigenvalue, first and second order


@dataclass(frozen=True)
class ModeSet:
    """Mode shapes at FE nodes.

    Usually made by :func:`read_modes`; the arrays are converted and checked on construction.

    Parameters
    ----------
    frequencies_hz : array_like, shape (m,)
        Natural frequency of each mode, Hz (for complex modes the damped one).
    node_ids : array_like of int, shape (n,)
        The FE node numbers, distinct; kept as int64.
    shapes : array_like, shape (m, n, 3)
        Translations (x, y, z) of each mode at each node, real or complex, in the file's scale.
    mode_numbers : array_like of int, shape (m,), optional
        The mode numbers the file gives; 1..m when None.
    source : str, optional
        Where the modes came from (the file read), named in messages.
    geometry : Geometry or None, optional
        The file's own nodes (mm), for matching by position; None when it has none.

    Examples
    --------
    >>> import numpy as np
    >>> m = ModeSet(frequencies_hz=[10.0, 25.0], node_ids=[1, 2], shapes=np.ones((2, 2, 3)))
    >>> m.n_modes, m.n_nodes, m.mode_numbers.tolist()
    (2, 2, [1, 2])
    """

    frequencies_hz: np.ndarray
    node_ids: np.ndarray
    shapes: np.ndarray
    mode_numbers: np.ndarray | None = None
    source: str = ""
    geometry: Geometry | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        freq = v.as_array(self.frequencies_hz, "frequencies_hz").reshape(-1)
        ids = np.asarray(self.node_ids, dtype=np.int64).reshape(-1)
        shapes = np.asarray(self.shapes)
        if shapes.dtype.kind not in "fc":
            shapes = shapes.astype(float)
        if shapes.shape != (len(freq), len(ids), 3):
            raise ShapeMismatchError(
                f"shapes must have shape ({len(freq)}, {len(ids)}, 3) for {len(freq)} modes "
                f"at {len(ids)} nodes; got {shapes.shape}"
            )
        if not np.isfinite(shapes).all():
            raise InputError("mode shapes contain NaN or infinity")
        if len(np.unique(ids)) != len(ids):
            raise InputError("node_ids of a mode set must be distinct")
        nums = np.arange(1, len(freq) + 1) if self.mode_numbers is None else self.mode_numbers
        nums = np.asarray(nums, dtype=np.int64).reshape(-1)
        if nums.shape != freq.shape:
            raise ShapeMismatchError(f"mode_numbers has {nums.size} entries for {len(freq)} modes")
        for name, val in (("frequencies_hz", freq), ("node_ids", ids), ("shapes", shapes), ("mode_numbers", nums)):
            object.__setattr__(self, name, val)

    @property
    def n_modes(self) -> int:
        """Number of modes."""
        return len(self.frequencies_hz)

    @property
    def n_nodes(self) -> int:
        """Number of FE nodes each mode is given at."""
        return len(self.node_ids)

    def node_index(self, ids: ArrayLike) -> np.ndarray:
        """Find the indices into ``node_ids`` of node ids.

        Parameters
        ----------
        ids : array_like of int or str, shape (k,)
            Node numbers, as ints or their decimal strings (campaign point ids are strings).

        Returns
        -------
        ndarray of int64, shape (k,)
            Index of each id into ``node_ids`` (and the second axis of ``shapes``).

        Raises
        ------
        InputError
            Naming the ids that are not in the mode set.
        """
        return Geometry(
            node_ids=self.node_ids,
            nodes=np.zeros((self.n_nodes, 3)),
            mesh=None,
            lines=[],
            units=None,
            length_factor_to_mm=1.0,
            source=self.source or "the mode set",
        ).node_index(ids)

    def summary(self) -> str:
        """Say what the set holds, as readable text (``sldv correlate`` prints its first line).

        Returns
        -------
        str
            A line for the source and counts, then one line per mode (number, frequency in Hz).
        """
        rows = [f"modes: {self.source or '(in memory)'}: {self.n_modes} modes at {self.n_nodes} nodes"]
        rows += [f"  mode {int(k):3d}  {f:12.6g} Hz" for k, f in zip(self.mode_numbers, self.frequencies_hz)]
        return "\n".join(rows)


def _mode_of(s: dict):
    """(frequency, mode number, node ids, (n, 3) shape) of a normal-mode dataset, or None for other results."""
    if s["type"] == 55:
        kind = int(s.get("analysis_type", 0))
        if kind == _NORMAL_MODE:
            freq = float(s["freq"])
        elif kind in _COMPLEX_MODE:
            eig = complex(s["eig"])  # s = -zeta w + i w_d: the damped natural frequency
            freq = abs(eig.imag) / (2 * np.pi)
        else:
            return None
        if not all(k in s for k in ("r1", "r2", "r3")):
            return None
        shape = np.column_stack([np.asarray(s[k]) for k in ("r1", "r2", "r3")])
        return freq, int(s.get("mode_n", 0)), np.asarray(s["node_nums"], dtype=np.int64), shape
    if s["type"] == 2414:
        if int(s.get("analysis_type", 0)) != _NORMAL_MODE or int(s.get("dataset_location", 0)) != 1:
            return None
        rows = s["data_at_node"]
        complex_data = int(s.get("data_type", 2)) in (5, 6)
        width = 6 if complex_data else 3
        if any(len(r) < width for r in rows):
            return None
        vals = np.array([r[:width] for r in rows], dtype=float)
        shape = vals[:, 0::2] + 1j * vals[:, 1::2] if complex_data else vals
        return (
            float(s.get("record12_field2", 0.0)),
            int(s.get("record10_field6", 0)),
            np.asarray(s["node_nums"], dtype=np.int64),
            shape,
        )
    return None


def read_modes(path: str | os.PathLike, *, units: str | None = None) -> ModeSet:
    """Read the normal modes of a UFF file: datasets 55 (analysis type 2, or 3/7 complex) and 2414.

    Datasets 2414 are taken when of analysis type 2 with data at nodes. Each node's vector is turned
    from its displacement coordinate system (2411/15 field 3; 2420 or 18) into the part frame; nodes
    the file does not define are taken as global. Needs pyuff (``sldv[uff]``).

    Parameters
    ----------
    path : str or PathLike
        The UFF/UNV file of an FE modal analysis (or a test's mode shapes).
    units : {"mm", "m", "in"}, optional
        Units of the file's node coordinates (datasets 15/2411), overriding its dataset 164.

    Returns
    -------
    ModeSet
        Modes in file order; every mode must give the same nodes (in any order). The file's
        nodes, if any, are in :attr:`ModeSet.geometry`.

    Raises
    ------
    FileFormatError
        Not a readable file, no normal-mode dataset, modes at different node sets, a node whose
        displacement coordinate system the file does not define.
    """

    p = Path(path)
    sets, types = read_uff_sets(p, {55, 2414, *NODE_SETS}, purpose="reading UFF mode shapes")
    frames = node_frames([s for s in sets if s["type"] in NODE_SETS], str(p))
    modes = [m for m in (_mode_of(s) for s in sets) if m is not None]
    if not modes:
        raise FileFormatError(f"{p}: no normal-mode results (UFF dataset 55 or 2414 with analysis type 2)")
    ids0 = modes[0][2]
    order0 = np.argsort(ids0)
    shapes = []
    for k, (_, _, ids, shape) in enumerate(modes):
        if len(ids) != len(ids0) or not np.array_equal(np.sort(ids), ids0[order0]):
            raise FileFormatError(
                f"{p}: mode {k + 1} is given at other nodes than mode 1 ({len(ids)} nodes against {len(ids0)})"
            )
        reorder = np.argsort(ids)[np.argsort(order0)]  # this mode's rows in mode 1's node order
        shapes.append(shape[reorder])
    dtype = complex if any(np.iscomplexobj(s) for s in shapes) else float
    nums = [m[1] for m in modes]
    if len(set(nums)) != len(nums) or min(nums) <= 0:
        nums = list(range(1, len(modes) + 1))
    geometry = read_geometry(p, units=units) if any(t in (15, 2411) for t in types) else None
    shapes, note = vectors_to_part(frames, ids0, np.array(shapes, dtype=dtype))  # each node's system -> part
    if note is not None and geometry is not None:
        geometry = replace(geometry, notes=(*geometry.notes, note))
    return ModeSet(
        frequencies_hz=[m[0] for m in modes],
        node_ids=ids0,
        shapes=shapes,
        mode_numbers=nums,
        source=str(p),
        geometry=geometry,
    )


def _nodal_ods(s: dict):
    """(frequency, node ids, (n, 3) complex) of a dataset 55 or a frequency-response 2414, or None."""
    if s["type"] == 55 and all(k in s for k in ("r1", "r2", "r3")):
        kind = int(s.get("analysis_type", 0))
        freq = abs(complex(s["eig"]).imag) / (2 * np.pi) if kind in _COMPLEX_MODE else float(s.get("freq", 0.0))
        shape = np.column_stack([np.asarray(s[k], dtype=complex) for k in ("r1", "r2", "r3")])
        return freq, np.asarray(s["node_nums"], dtype=np.int64), shape
    if s["type"] == 2414 and int(s.get("analysis_type", 0)) == 5 and all(k in s for k in "xyz"):
        shape = np.column_stack([np.asarray(s[k], dtype=complex) for k in "xyz"])
        return float(s.get("frequency", 0.0)), np.asarray(s["node_nums"], dtype=np.int64), shape
    mode = _mode_of(s)
    return None if mode is None else (mode[0], mode[2], np.asarray(mode[3], dtype=complex))


def read_ods(path: str | os.PathLike, *, frequency_hz: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Read one nodal vibration shape from a UFF file: an ODS or a mode.

    An ODS is a dataset 55 (as :func:`export_uff` writes the fused ODS) or a frequency-response
    2414; a mode shape (55 or 2414) is read as well. Needs pyuff (``sldv[uff]``).

    Parameters
    ----------
    path : str or PathLike
        The UFF/UNV file.
    frequency_hz : float, optional
        Take the dataset nearest this frequency, Hz (default: the first).

    Returns
    -------
    node_ids : ndarray of int64, shape (n,)
        The node numbers the shape is given at.
    values : ndarray of complex, shape (n, 3)
        The shape's (x, y, z) value at each node in the part frame (turned from each node's
        displacement system, as :func:`read_modes`), in the file's scale (velocities in mm/s for
        what :func:`export_uff` wrote).
    frequency_hz : float
        The frequency of the dataset taken, Hz.

    Raises
    ------
    FileFormatError
        Not a readable file, no nodal shape in it, or a node whose displacement system the file
        does not define.
    """
    p = Path(path)
    sets, _ = read_uff_sets(p, {55, 2414, *NODE_SETS}, purpose="reading UFF mode shapes")
    shapes = [x for x in (_nodal_ods(s) for s in sets if s["type"] not in NODE_SETS) if x is not None]
    if not shapes:
        raise FileFormatError(f"{p}: no nodal velocity or mode shape (UFF dataset 55 or 2414)")
    k = 0 if frequency_hz is None else int(np.argmin([abs(f - float(frequency_hz)) for f, _, _ in shapes]))
    freq, ids, vals = shapes[k]
    vals = vectors_to_part(node_frames([s for s in sets if s["type"] in NODE_SETS], str(p)), ids, vals)[0]
    if not np.isfinite(vals).all():
        raise FileFormatError(f"{p}: the shape at {freq:g} Hz contains NaN or infinity")
    return ids, vals, float(freq)


def mac(a: ArrayLike, b: ArrayLike) -> float | np.ndarray:
    """Compute the modal assurance criterion ``|a^H b|^2 / ((a^H a)(b^H b))``, between 0 and 1.

    Parameters
    ----------
    a, b : array_like, shape (n, 3) or (n * 3,) for one shape, or (m, n, 3) for a set
        Real or complex shapes at the same n points.

    Returns
    -------
    float, ndarray of shape (m,), or ndarray of shape (m_a, m_b)
        A float for two shapes, a vector for a shape against a set, a matrix for two sets.

    Examples
    --------
    >>> import numpy as np
    >>> round(mac([[1, 0, 0], [0, 1, 0]], [[2j, 0, 0], [0, 2j, 0]]), 12)   # same shape, other scale and phase
    1.0
    >>> mac([[1, 0, 0], [0, 1, 0]], [[0, 0, 1], [1, 0, 0]])
    0.0
    """

    def rows(x, name):
        arr = np.asarray(x)
        if arr.dtype.kind not in "fciu":
            raise InputError(f"{name} must be numeric")
        if not np.isfinite(arr).all():
            raise InputError(f"{name} contains NaN or infinity")
        single = arr.ndim <= 2
        return (arr.reshape(1, -1) if single else arr.reshape(arr.shape[0], -1)).astype(complex), single

    ra, sa = rows(a, "a")
    rb, sb = rows(b, "b")
    if ra.shape[1] != rb.shape[1]:
        raise ShapeMismatchError(f"shapes have {ra.shape[1]} and {rb.shape[1]} values: not the same points")
    na, nb = np.einsum("ij,ij->i", ra.conj(), ra).real, np.einsum("ij,ij->i", rb.conj(), rb).real
    if (na == 0).any() or (nb == 0).any():
        raise InputError("a shape of all zeros has no MAC")
    out = np.abs(ra.conj() @ rb.T) ** 2 / np.outer(na, nb)
    out = np.clip(out, 0.0, 1.0)
    if sa and sb:
        return float(out[0, 0])
    if sa:
        return out[0]
    if sb:
        return out[:, 0]
    return out


@dataclass(frozen=True)
class CorrelationResult:
    """MAC of one ODS against every FE mode, as :func:`correlate` gives it.

    Parameters
    ----------
    mac : ndarray, shape (m,)
        MAC of the ODS against each mode, between 0 and 1.
    frequencies_hz : ndarray, shape (m,)
        Each mode's frequency, Hz.
    mode_numbers : ndarray of int, shape (m,)
        Each mode's number, as the mode file gives it.
    best : int
        Index of the best-matching mode (largest MAC).
    point_index : ndarray, shape (k,)
        The ODS rows used (fused and matched).
    node_ids : ndarray, shape (k,)
        The FE node matched to each of those rows.
    distance_mm : ndarray, shape (k,), or None
        Point to matched node distance, when matched by position.
    n_points : int
        ODS rows given (some may be NaN: not fused).
    frequency_hz : float or None
        The ODS's frequency, when known.
    matched_by : str
        "id" or "position".
    """

    mac: np.ndarray
    frequencies_hz: np.ndarray
    mode_numbers: np.ndarray
    best: int
    point_index: np.ndarray
    node_ids: np.ndarray
    distance_mm: np.ndarray | None
    n_points: int
    frequency_hz: float | None
    matched_by: str

    @property
    def best_mode_number(self) -> int:
        """Mode number of the best-matching mode."""
        return int(self.mode_numbers[self.best])

    @property
    def best_mac(self) -> float:
        """MAC of the best-matching mode."""
        return float(self.mac[self.best])

    @property
    def best_frequency_hz(self) -> float:
        """Frequency of the best-matching mode, Hz."""
        return float(self.frequencies_hz[self.best])

    def to_dict(self) -> dict:
        """Give the result as ``sldv correlate --format json`` prints it.

        Returns
        -------
        dict
            ``frequency_hz``, ``n_points``, ``n_used``, ``matched_by``, ``max_distance_mm`` (None when
            matched by id), ``best`` (``{"mode", "frequency_hz", "mac"}``) and ``modes`` (one such
            dict per mode).
        """
        return {
            "frequency_hz": self.frequency_hz,
            "n_points": self.n_points,
            "n_used": int(len(self.point_index)),
            "matched_by": self.matched_by,
            "max_distance_mm": None
            if self.distance_mm is None or not len(self.distance_mm)
            else float(self.distance_mm.max()),
            "best": {"mode": self.best_mode_number, "frequency_hz": self.best_frequency_hz, "mac": self.best_mac},
            "modes": [
                {"mode": int(k), "frequency_hz": float(f), "mac": float(m)}
                for k, f, m in zip(self.mode_numbers, self.frequencies_hz, self.mac)
            ],
        }

    def summary(self) -> str:
        """Say the result as a readable table (``sldv correlate`` without ``--format json``).

        Returns
        -------
        str
            A line for the points used and how they were matched, then one line per mode (number,
            frequency in Hz, MAC) with the best one marked.
        """
        head = f"ODS at {self.frequency_hz:.6g} Hz" if self.frequency_hz is not None else "ODS"
        how = f"matched by {self.matched_by}"
        if self.distance_mm is not None and len(self.distance_mm):
            how += f", farthest {self.distance_mm.max():.3g} mm"
        lines = [
            f"{head}: {len(self.point_index)} of {self.n_points} points used ({how})",
            "  mode   frequency Hz     MAC",
        ]
        for k, (num, f, m) in enumerate(zip(self.mode_numbers, self.frequencies_hz, self.mac)):
            mark = "  <- best" if k == self.best else ""
            lines.append(f"  {int(num):4d}  {f:13.6g}  {m:6.4f}{mark}")
        return "\n".join(lines)


def correlate(
    ods: ArrayLike,
    points: ArrayLike,
    modes: ModeSet,
    *,
    by: str = "auto",
    tolerance_mm: float | None = None,
    frequency_hz: float | None = None,
) -> CorrelationResult:
    """Correlate a fused ODS with every mode of ``modes`` by MAC, and find the best match.

    Parameters
    ----------
    ods : array_like, shape (k, 3)
        Velocity (real or complex) at k measurement points, structure frame; NaN rows (not fused) are skipped.
    points : array_like
        Either the points' ids (k,), matched to the FE node ids (ints or decimal strings), or their
        coordinates (k, 3) in mm, matched to the nearest FE node of ``modes.geometry``.
    modes : ModeSet
        The FE modes (:func:`read_modes`); matching by position needs their ``geometry``.
    by : {"auto", "id", "position"}
        "auto": coordinates when ``points`` is a (k, 3) float array, ids otherwise.
    tolerance_mm : float, optional
        With positions: a point farther than this from every node is an error. Default: 1.5 times
        the FE mesh's spacing (the median distance from a node to its nearest other node), so that a
        measured point inside an element matches, and points in the wrong units (all matched to a
        few far nodes) are refused instead of correlated.
    frequency_hz : float, optional
        The ODS's frequency, Hz, for the record.

    Returns
    -------
    CorrelationResult
        The MAC against each mode, the best one, and which points matched which nodes.

    Raises
    ------
    InputError
        Ids not in the mode set; positions farther than ``tolerance_mm`` from every node, or no
        node coordinates to match positions against; no fused point, or an ODS of zeros.
    ShapeMismatchError
        ``ods`` not of shape (k, 3), or ``points`` not k long.

    Examples
    --------
    >>> import numpy as np
    >>> shapes = np.zeros((2, 3, 3)); shapes[0, :, 2] = [1, 2, 1]; shapes[1, :, 2] = [1, 0, -1]
    >>> modes = ModeSet(frequencies_hz=[50.0, 120.0], node_ids=[1, 2, 3], shapes=shapes)
    >>> res = correlate([[0, 0, 2j], [0, 0, 4j], [np.nan] * 3], ["1", "2", "3"], modes)
    >>> res.best_mode_number, round(res.best_mac, 6), len(res.point_index)
    (1, 1.0, 2)
    """
    if not isinstance(modes, ModeSet):
        raise InputError(f"modes must be a ModeSet (see read_modes); got {type(modes).__name__}")
    v.choice(by, "matching", ("auto", "id", "position"))
    z = np.asarray(ods)
    if z.dtype.kind not in "fciu":
        raise InputError("ods must be numeric, shape (k, 3)")
    if z.ndim != 2 or z.shape[1] != 3:
        raise ShapeMismatchError(f"ods must have shape (k, 3); got {z.shape}")
    pts = np.asarray(points)
    if by == "auto":
        by = "position" if pts.ndim == 2 and pts.shape[1] == 3 and pts.dtype.kind == "f" else "id"
    k = len(z)
    if len(pts) != k:
        raise ShapeMismatchError(f"ods has {k} points but {len(pts)} point ids or coordinates were given")
    distance = None
    if by == "id":
        node_rows = modes.node_index(pts.reshape(-1))
    else:
        if modes.geometry is None:
            raise InputError(
                f"matching by position needs the FE nodes' coordinates; {modes.source or 'the mode set'} "
                "has none (no dataset 15 or 2411)"
            )
        xyz = v.as_points(pts, "points")
        g = modes.geometry
        if tolerance_mm is None and g.n_nodes > 1:
            spacing = float(np.median(cKDTree(g.nodes).query(g.nodes, k=2)[0][:, 1]))
            tolerance_mm = POSITION_MATCH_SPACINGS * spacing
            try:
                gi = g.nearest_nodes(xyz, tolerance_mm=tolerance_mm)
            except InputError as exc:
                raise InputError(
                    f"matching by position: {exc}; that is more than {POSITION_MATCH_SPACINGS:g} times the FE "
                    f"mesh spacing ({spacing:.3g} mm): are the units of both right? give tolerance_mm "
                    "(--tolerance) to accept such matches"
                ) from None
        else:
            gi = g.nearest_nodes(xyz, tolerance_mm=tolerance_mm)
        distance = np.linalg.norm(g.nodes[gi] - xyz, axis=1)
        node_rows = modes.node_index(g.node_ids[gi])
    good = np.isfinite(z).all(axis=1)
    if not good.any():
        raise InputError("the ODS has no fused point (every row is NaN)")
    used = np.flatnonzero(good)
    if np.allclose(z[used], 0):
        raise InputError("the ODS is zero at every fused point: nothing to correlate")
    m = mac(z[used], modes.shapes[:, node_rows[used]])
    return CorrelationResult(
        mac=np.asarray(m),
        frequencies_hz=modes.frequencies_hz,
        mode_numbers=modes.mode_numbers,
        best=int(np.argmax(m)),
        point_index=used,
        node_ids=modes.node_ids[node_rows[used]],
        distance_mm=None if distance is None else distance[used],
        n_points=k,
        frequency_hz=None if frequency_hz is None else float(frequency_hz),
        matched_by=by,
    )
