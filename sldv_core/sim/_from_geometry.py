"""The simulated rig on the user's own structure: a :class:`Geometry` vibrating in an FE mode or a given ODS.

:func:`~sldv_core.sim` (also :meth:`SimulatedRig.from_geometry`) builds a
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
from scipy.spatial import cKDTree

from .. import validation as v
from ..exceptions import InputError
from ..geometry import Geometry, ModeSet
from ._scene import look_at_pose

__all__ = ["NodalShape", "view_axis", "head_poses", "rig_sees", "inset_free_edges", "spread_picks", "shape_values"]


@dataclass(frozen=True)
class NodalShape:
    """Velocity given at nodes (mm/s, complex), read at any point as the nearest node's value.

    Parameters
    ----------
    nodes : array_like, shape (n, 3)
        The nodes, mm.
    values : array_like of complex, shape (n, 3)
        The velocity at each node, mm/s.

    Examples
    --------
    >>> s = NodalShape([[0, 0, 0], [10, 0, 0]], [[0, 0, 1j], [0, 0, 2]])
    >>> s([[9.0, 0.5, 0.0], [0.1, 0.0, 0.0]]).tolist()
    [[0j, 0j, (2+0j)], [0j, 0j, 1j]]
    """

    nodes: np.ndarray
    values: np.ndarray
    _tree: object = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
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
    """Return the unit axis the heads look along (from the heads toward the structure, reversed).

    The area-weighted mean surface normal when the surface clearly faces one way (a shell or
    plate model); for a closed or balanced body, the direction of its smallest extent.

    Parameters
    ----------
    geometry : Geometry
        The structure, with a mesh.

    Returns
    -------
    ndarray, shape (3,)
        A unit vector.
    """
    mesh = geometry.mesh
    n = mesh.face_normals() * mesh.face_areas()[:, None]
    total = n.sum(axis=0)
    if np.linalg.norm(total) > 0.3 * mesh.face_areas().sum():
        return total / np.linalg.norm(total)
    axis = np.zeros(3)
    axis[int(np.argmin(np.ptp(geometry.nodes, axis=0)))] = 1.0
    return axis


def head_poses(centre, axis, distance, n_heads, cone_deg):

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


def rig_sees(rig, pose, points) -> np.ndarray:
    """The rig's own registration test: the beam aimed at the point hits it first, within the input limits."""
    inputs, _ = rig.scanner.inverse(pose.structure_to_head(points))
    hit_pts, hit = rig.beam_hit(pose, inputs)
    scale = float(np.ptp(rig.mesh.vertices, axis=0).max())
    close = np.linalg.norm(np.nan_to_num(hit_pts - points, nan=np.inf), axis=1) < 1e-6 * scale
    return hit & close & rig.scanner.within_limits(inputs)


def inset_free_edges(mesh, nodes: np.ndarray, on_surface: np.ndarray, fraction: float = 0.25) -> np.ndarray:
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


def spread_picks(points: np.ndarray, k: int) -> list[int]:
    """k indices by farthest-point sampling (deterministic: starts at the point farthest from the centroid)."""
    first = int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))
    chosen = [first]
    dist = np.linalg.norm(points - points[first], axis=1)
    while len(chosen) < min(k, len(points)):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(points - points[nxt], axis=1))
    return chosen


def shape_values(geometry: Geometry, modes, mode, ods, amplitude_mm_s):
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
            raise InputError(
                f"no mode {mode} in {modes.source or 'the mode set'}; its modes are {modes.mode_numbers.tolist()}"
            )
        k = int(hit[0])
        present = np.isin(geometry.node_ids, modes.node_ids)
        if not present.any():
            raise InputError(
                f"the modes ({modes.source or 'mode set'}) share no node id with the geometry ({geometry.source})"
            )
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
        raise InputError(
            f"ods must be a callable or an array of shape ({geometry.n_nodes}, 3) at the geometry's "
            f"nodes; got {vals.shape}"
        )
    return vals, None, "given ODS"
