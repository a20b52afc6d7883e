"""The simulated rig on the user's own structure: a :class:`Geometry` vibrating in an FE mode or a given ODS.

:func:`rig_from_geometry` (also :meth:`SimulatedRig.from_geometry`) builds a
:class:`~sldv_core.sim.SimulatedRig` whose mesh is the geometry's surface,
whose measurement points are its surface nodes (ids = node ids; those on
a free edge moved a quarter of the way into one of their triangles, so that
a beam aimed with an estimated pose does not miss the edge), whose
registration targets are well-spread nodes every head can see, and whose
heads stand on a cone around a viewing axis, far enough for the structure to
fit the scanner's field of view. The vibration is a :class:`NodalShape`: the
value at the nearest node, so the truth at a measurement point is exactly the
FE value at that node. Then the whole chain (register, aim, scan, fuse,
correlate) can be rehearsed on the real structure before the test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import _validation as v
from .exceptions import InputError
from .geometry import Geometry
from .modes import ModeSet
from .scanner import Scanner

__all__ = ["NodalShape", "rig_from_geometry", "view_axis"]


@dataclass(frozen=True)
class NodalShape:
    """Velocity given at nodes (mm/s, complex), read at any point as the nearest node's value.

    Examples
    --------
    >>> s = NodalShape([[0, 0, 0], [10, 0, 0]], [[0, 0, 1j], [0, 0, 2]])
    >>> s([[9.0, 0.5, 0.0], [0.1, 0.0, 0.0]]).tolist()
    [[0j, 0j, (2+0j)], [0j, 0j, 1j]]
    """

    nodes: np.ndarray
    values: np.ndarray
    _tree: object = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        from scipy.spatial import cKDTree

        nodes = v.as_points(self.nodes, "nodes")
        vals = np.asarray(self.values, dtype=complex)
        if vals.shape != nodes.shape:
            raise InputError(f"values must have shape {nodes.shape} (one velocity per node); got {vals.shape}")
        if not np.isfinite(vals).all():
            raise InputError("shape values contain NaN or infinity")
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "_tree", cKDTree(nodes))

    def __call__(self, points) -> np.ndarray:
        _, idx = self._tree.query(v.as_points(points))
        return self.values[idx].copy()


def view_axis(geometry: Geometry) -> np.ndarray:
    """Unit axis the heads look along (from the heads toward the structure, reversed).

    The area-weighted mean surface normal when the surface clearly faces one way (a shell or
    plate model); for a closed or balanced body, the direction of its smallest extent.
    """
    mesh = geometry.mesh
    n = mesh.face_normals() * mesh.face_areas()[:, None]
    total = n.sum(axis=0)
    if np.linalg.norm(total) > 0.3 * mesh.face_areas().sum():
        return total / np.linalg.norm(total)
    axis = np.zeros(3)
    axis[int(np.argmin(np.ptp(geometry.nodes, axis=0)))] = 1.0
    return axis


def _head_poses(centre, axis, distance, n_heads, cone_deg):
    from .sim import look_at_pose

    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    a = math.radians(cone_deg)
    poses = []
    for k in range(n_heads):
        phi = math.radians(90.0 + 360.0 * k / n_heads)
        pos = centre + distance * (math.cos(a) * axis + math.sin(a) * (math.cos(phi) * u + math.sin(phi) * w))
        poses.append(look_at_pose(pos, centre, roll_deg=7.0 * (k - 1)))
    return poses


def _visible(rig, pose, points) -> np.ndarray:
    """The rig's own registration test: the beam aimed at the point hits it first, within the input limits."""
    inputs, _ = rig.scanner.inverse(pose.structure_to_head(points))
    hit_pts, hit = rig.beam_hit(pose, inputs)
    scale = float(np.ptp(rig.mesh.vertices, axis=0).max())
    close = np.linalg.norm(np.nan_to_num(hit_pts - points, nan=np.inf), axis=1) < 1e-6 * scale
    return hit & close & rig.scanner.within_limits(inputs)


def _inset_free_edges(mesh, nodes: np.ndarray, on_surface: np.ndarray, fraction: float = 0.25) -> np.ndarray:
    """Measurement points: the surface nodes, those on a free edge moved ``fraction`` of the way to the
    centroid of one of their triangles (so the point stays on the surface), so that a beam aimed with an
    estimated pose does not fall off the edge."""
    faces = mesh.faces
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(edges, axis=0, return_counts=True)
    free = np.zeros(len(nodes), dtype=bool)
    free[uniq[counts == 1].ravel()] = True
    owner = np.full(len(nodes), -1)
    owner[faces.ravel()] = np.repeat(np.arange(len(faces)), 3)  # one of each node's triangles (any will do)
    pts = nodes[on_surface].copy()
    move = free[on_surface]
    cent = mesh.face_centers()[owner[on_surface][move]]
    pts[move] += fraction * (cent - pts[move])
    return pts


def _spread(points: np.ndarray, k: int) -> list[int]:
    """k indices by farthest-point sampling (deterministic: starts at the point farthest from the centroid)."""
    first = int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))
    chosen = [first]
    dist = np.linalg.norm(points - points[first], axis=1)
    while len(chosen) < min(k, len(points)):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(points - points[nxt], axis=1))
    return chosen


def _shape_values(geometry: Geometry, modes, mode, ods, amplitude_mm_s):
    """(values (n_nodes, 3) complex at the geometry's nodes, frequency or None, description)."""
    if (modes is None) == (ods is None):
        raise InputError("give either modes= with mode= (an FE mode) or ods= (a velocity at every node)")
    if modes is not None:
        if not isinstance(modes, ModeSet):
            raise InputError(f"modes must be a ModeSet (see read_modes); got {type(modes).__name__}")
        if mode is None:
            raise InputError(f"mode= is needed with modes=: one of the mode numbers {modes.mode_numbers.tolist()}")
        hit = np.flatnonzero(modes.mode_numbers == int(mode))
        if not len(hit):
            raise InputError(f"no mode {mode} in {modes.source or 'the mode set'}; its modes are "
                             f"{modes.mode_numbers.tolist()}")
        k = int(hit[0])
        present = np.isin(geometry.node_ids, modes.node_ids)
        if not present.any():
            raise InputError(f"the modes ({modes.source or 'mode set'}) share no node id with the geometry "
                             f"({geometry.source})")
        vals = np.zeros((geometry.n_nodes, 3), dtype=complex)
        vals[present] = modes.shapes[k, modes.node_index(geometry.node_ids[present])]
        peak = np.linalg.norm(vals, axis=1).max()
        if peak == 0:
            raise InputError(f"mode {mode} is zero at every node of the geometry")
        # a mode shape is a displacement pattern; the rig vibrates in it with this peak velocity
        return vals * (amplitude_mm_s / peak), float(modes.frequencies_hz[k]), f"FE mode {mode}"
    if callable(ods):
        return np.asarray(ods(geometry.nodes), dtype=complex), None, "given ODS"
    vals = np.asarray(ods, dtype=complex)
    if vals.shape != (geometry.n_nodes, 3):
        raise InputError(f"ods must be a callable or an array of shape ({geometry.n_nodes}, 3) at the geometry's "
                         f"nodes; got {vals.shape}")
    return vals, None, "given ODS"


def rig_from_geometry(geometry: Geometry, *, modes: ModeSet | None = None, mode: int | None = None, ods=None,
                      seed: int = 0, frequency_hz: float | None = None, amplitude_mm_s: float = 100.0,
                      n_heads: int = 3, n_targets: int = 8, cone_deg: float = 40.0, axis=None,
                      distance_mm: float | None = None, input_sigma: float = 2e-3, ldv_sigma: float = 0.2):
    """A :class:`~sldv_core.sim.SimulatedRig` on ``geometry`` vibrating in FE mode ``mode`` of ``modes``, or ``ods``.

    Parameters
    ----------
    geometry : Geometry
        With surfaces (a wireframe cannot stop a beam).
    modes, mode : ModeSet and its mode number
        The ODS is that mode, scaled to ``amplitude_mm_s`` peak, at the mode's frequency.
        Nodes without mode data do not move.
    ods : callable or array_like, shape (n_nodes, 3)
        Or a velocity (mm/s, complex) at every node of the geometry, or ``ods(points) -> (n, 3)``.
    frequency_hz : float, optional
        Defaults to the mode's frequency (100 Hz with ``ods``).
    n_heads, cone_deg, axis, distance_mm :
        The heads stand ``distance_mm`` (default 3 x the bounding-box diagonal, at least 300 mm)
        from the centre, on a cone of half-angle ``cone_deg`` around ``axis`` (default
        :func:`view_axis`), evenly spread in azimuth, aiming at the centre.
    n_targets : int
        Registration targets: well-spread surface nodes that every head sees.

    Examples
    --------
    >>> import numpy as np
    >>> from sldv_core.geometry import Geometry
    >>> from sldv_core.mesh import TriangleMesh
    >>> x, y = np.meshgrid(np.linspace(0, 300, 7), np.linspace(0, 200, 5), indexing="ij")
    >>> nodes = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    >>> idx = np.arange(35).reshape(7, 5)
    >>> quads = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    >>> faces = np.r_[quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]
    >>> g = Geometry(node_ids=np.arange(1, 36), nodes=nodes, mesh=TriangleMesh(nodes, faces), lines=[],
    ...              units="mm", length_factor_to_mm=1.0, source="plate")
    >>> rig = rig_from_geometry(g, ods=lambda p: np.c_[0 * p[:, :2], 1j * np.sin(np.pi * p[:, 0] / 300)])
    >>> len(rig.heads), len(rig.point_ids), len(rig.targets)
    (3, 35, 8)
    """
    from .sim import SimulatedRig, TargetPoints

    if not isinstance(geometry, Geometry):
        raise InputError(f"geometry must be a Geometry (see read_geometry); got {type(geometry).__name__}")
    if geometry.mesh is None:
        raise InputError(f"{geometry.source} is a wireframe: the simulated rig needs surfaces for its beams to hit")
    values, mode_freq, what = _shape_values(geometry, modes, mode, ods, v.positive(amplitude_mm_s, "amplitude_mm_s"))
    freq = v.positive(frequency_hz if frequency_hz is not None else (mode_freq or 100.0), "frequency_hz")
    if int(n_heads) < 3:
        raise InputError(f"n_heads must be at least 3 for 3D fusion; got {n_heads}")
    if int(n_targets) < 4:
        raise InputError(f"n_targets must be at least 4 for pose estimation; got {n_targets}")
    mesh = geometry.mesh
    on_surface = np.unique(mesh.faces)
    lo, hi = geometry.bounds_mm()
    centre = (lo + hi) / 2
    diag = float(np.linalg.norm(hi - lo))
    ax = view_axis(geometry) if axis is None else v.as_array(axis, "axis").reshape(3)
    if np.linalg.norm(ax) == 0:
        raise InputError("axis must not be the zero vector")
    ax = ax / np.linalg.norm(ax)
    dist = max(3.0 * diag, 300.0) if distance_mm is None else v.positive(distance_mm, "distance_mm")
    heads = _head_poses(centre, ax, dist, int(n_heads), float(cone_deg))
    normals = mesh.vertex_normals()[on_surface]
    rig = SimulatedRig(scanner=Scanner.from_preset("chen-zhu-2016", name="simulated chen-zhu-2016 head"),
                       heads=heads, mesh=mesh, measurement_points=_inset_free_edges(mesh, geometry.nodes, on_surface),
                       normals=normals,
                       point_ids=[str(int(i)) for i in geometry.node_ids[on_surface]],
                       targets=TargetPoints([], np.empty((0, 3))), shape=NodalShape(geometry.nodes, values),
                       frequency_hz=freq, input_sigma=input_sigma, ldv_sigma=ldv_sigma, seed=seed)
    cand = geometry.nodes[on_surface]
    seen = np.ones(len(cand), dtype=bool)
    for pose in heads:
        seen &= _visible(rig, pose, cand)
    if seen.sum() < 4:
        raise InputError(f"only {int(seen.sum())} surface nodes of {geometry.source} are seen by all {len(heads)} "
                         "heads; give another axis= (the heads look along it)")
    pick = np.flatnonzero(seen)[_spread(cand[seen], int(n_targets))]
    rig.targets = TargetPoints([f"N{int(geometry.node_ids[on_surface][i])}" for i in pick], cand[pick].copy())
    rig.description = f"{geometry.source}: {what} at {freq:g} Hz"
    return rig
