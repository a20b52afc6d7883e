"""The simulated rig's scene: generated meshes, analytic vibration shapes, targets and head poses.

Everything here is synthetic truth for tests, examples and ``sldv demo``: a cantilever plate in its
clamp or a stepped block, vibrating with an analytic 3D operational deflection shape, and heads
looking at it from known poses. Deterministic; no VTK.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from .. import validation as v
from ..exceptions import InputError
from ..geometry import TriangleMesh
from ..pose import Pose

__all__ = [
    "plate_mesh",
    "stepped_block_mesh",
    "stepped_block_corners",
    "box_mesh",
    "CantileverShape",
    "RigidBodyShape",
    "TargetPoints",
    "look_at_pose",
]

# Root of cos(b) cosh(b) = -1: first bending mode of a clamped-free beam.
CANTILEVER_BETA1 = 1.8751040687119611
_SIGMA1 = (math.cosh(CANTILEVER_BETA1) + math.cos(CANTILEVER_BETA1)) / (
    math.sinh(CANTILEVER_BETA1) + math.sin(CANTILEVER_BETA1)
)


# ---------------------------------------------------------------------------- meshes
def _rectangle(origin, du, dv, nu: int, nv: int):
    """Grid of 2*nu*nv triangles on the rectangle origin + [0,1] du + [0,1] dv (normal du x dv)."""
    s, t = np.meshgrid(np.linspace(0.0, 1.0, nu + 1), np.linspace(0.0, 1.0, nv + 1), indexing="ij")
    verts = (
        np.asarray(origin, float) + s.reshape(-1, 1) * np.asarray(du, float) + t.reshape(-1, 1) * np.asarray(dv, float)
    )
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return verts, faces


def _merge(parts) -> TriangleMesh:
    """Concatenate (vertices, faces) parts, welding coincident vertices."""
    verts, faces, base = [], [], 0
    for pv, pf in parts:
        verts.append(pv)
        faces.append(pf + base)
        base += len(pv)
    allv = np.concatenate(verts)
    # Weld on a 1e-9 mm grid so that shared edges of adjacent faces share vertices.
    _, first, inverse = np.unique(np.round(allv, 9), axis=0, return_index=True, return_inverse=True)
    return TriangleMesh(allv[first], inverse.reshape(-1)[np.concatenate(faces)])


def _box_parts(lo, hi, n=(1, 1, 1)):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    lx, ly, lz = x1 - x0, y1 - y0, z1 - z0
    nx, ny, nz = n
    X, Y, Z = np.array([lx, 0, 0.0]), np.array([0, ly, 0.0]), np.array([0, 0, lz])
    # Each face's (du, dv) is ordered so that du x dv points outward.
    return [
        _rectangle((x0, y0, z1), X, Y, nx, ny),  # +z
        _rectangle((x0, y0, z0), Y, X, ny, nx),  # -z
        _rectangle((x1, y0, z0), Y, Z, ny, nz),  # +x
        _rectangle((x0, y0, z0), Z, Y, nz, ny),  # -x
        _rectangle((x0, y1, z0), Z, X, nz, nx),  # +y
        _rectangle((x0, y0, z0), X, Z, nx, nz),  # -y
    ]


def box_mesh(lo: ArrayLike, hi: ArrayLike, *, divisions: tuple[int, int, int] = (1, 1, 1)) -> TriangleMesh:
    """Build a closed axis-aligned box from corner ``lo`` to ``hi`` (mm), outward normals.

    Parameters
    ----------
    lo, hi : array_like, shape (3,)
        The lowest and the highest corner, mm (``hi > lo`` on every axis).
    divisions : (int, int, int)
        Subdivisions along x, y and z.

    Returns
    -------
    TriangleMesh
        The box's surface.

    Examples
    --------
    >>> m = box_mesh([0, 0, 0], [1, 2, 3])
    >>> m.n_faces, float(m.face_areas().sum())
    (12, 22.0)
    """
    lo, hi = v.as_array(lo, "lo"), v.as_array(hi, "hi")
    if lo.shape != (3,) or hi.shape != (3,) or np.any(hi <= lo):
        raise InputError(f"box corners must be 3-vectors with hi > lo; got {lo.tolist()}, {hi.tolist()}")
    return _merge(_box_parts(lo, hi, tuple(int(d) for d in divisions)))


def plate_mesh(
    *,
    length_mm: float = 300.0,
    width_mm: float = 200.0,
    thickness_mm: float = 5.0,
    nx: int = 30,
    ny: int = 20,
    clamp_mm: tuple | None = (60.0, 30.0, 40.0, 60.0),
) -> TriangleMesh:
    """Build a cantilever plate (top face at z = 0, clamped edge at x = 0) and its clamp block.

    Parameters
    ----------
    length_mm, width_mm, thickness_mm : float
        Plate size: x in [0, length], y in [0, width], z in [-thickness, 0].
    nx, ny : int
        Subdivisions of the top face (the measured surface).
    clamp_mm : (depth, overhang, height_above, depth_below) or None
        The clamp block: x in [-depth, 0], y in [-overhang, width + overhang],
        z in [-thickness - depth_below, height_above]. None for a bare plate.

    Returns
    -------
    TriangleMesh
        The plate and the clamp, one mesh.

    Examples
    --------
    >>> m = plate_mesh(nx=4, ny=2, clamp_mm=None)
    >>> m.bounds().tolist()
    [[0.0, 0.0, -5.0], [300.0, 200.0, 0.0]]
    """
    L, W, t = (
        v.positive(x, n) for x, n in ((length_mm, "length_mm"), (width_mm, "width_mm"), (thickness_mm, "thickness_mm"))
    )
    parts = _box_parts((0.0, 0.0, -t), (L, W, 0.0), (int(nx), int(ny), 1))
    if clamp_mm is not None:
        depth, over, up, down = (float(c) for c in clamp_mm)
        parts += _box_parts((-depth, -over, -t - down), (0.0, W + over, up), (2, 4, 2))
    return _merge(parts)


def stepped_block_mesh(
    *, base_mm: float = 200.0, step_mm: float = 30.0, height_mm: float = 25.0, steps: int = 4, divisions: int = 2
) -> TriangleMesh:
    """Build a stepped pyramid like the Polytec PSV-A-450 3D alignment object.

    ``steps`` stacked square boxes centred on the z axis, base on z = 0, each
    ``height_mm`` tall and ``step_mm`` narrower per side than the one below: the
    step corners give well-spread, non-coplanar registration targets.

    Parameters
    ----------
    base_mm : float
        Side of the lowest step, mm.
    step_mm : float
        How much narrower each step is per side, mm.
    height_mm : float
        Height of each step, mm.
    steps : int
        Number of steps.
    divisions : int
        Subdivisions of each box along each axis.

    Returns
    -------
    TriangleMesh
        The block's surface.

    Examples
    --------
    >>> m = stepped_block_mesh(steps=3)
    >>> m.bounds().tolist()
    [[-100.0, -100.0, 0.0], [100.0, 100.0, 75.0]]
    """
    base, step, h = v.positive(base_mm, "base_mm"), v.positive(step_mm, "step_mm"), v.positive(height_mm, "height_mm")
    if base / 2 - (steps - 1) * step <= 0:
        raise InputError(f"{steps} steps of {step} mm do not fit on a {base} mm base")
    parts = []
    for k in range(int(steps)):
        half = base / 2 - k * step
        parts += _box_parts((-half, -half, k * h), (half, half, (k + 1) * h), (divisions,) * 3)
    return _merge(parts)


def stepped_block_corners(
    *, base_mm: float = 200.0, step_mm: float = 30.0, height_mm: float = 25.0, steps: int = 4, inset_mm: float = 5.0
) -> np.ndarray:
    """Return points near the top corners of every step (mm): registration targets on the block.

    Parameters
    ----------
    base_mm, step_mm, height_mm : float
        The block, as in :func:`stepped_block_mesh`, mm.
    steps : int
        Number of steps.
    inset_mm : float
        How far inside each corner the point is, along both sides, mm.

    Returns
    -------
    ndarray, shape (4 * steps, 3)
        Four points per step, lowest step first.
    """
    out = []
    for k in range(int(steps)):
        half = base_mm / 2 - k * step_mm - inset_mm
        for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            out.append((sx * half, sy * half, (k + 1) * height_mm))
    return np.array(out)


# ---------------------------------------------------------------------------- vibration shapes
@dataclass(frozen=True)
class CantileverShape:
    """Analytic 3D ODS (complex velocity amplitudes, mm/s) of a plate clamped at x = 0.

    ``v_z`` is the first bending mode of a clamped-free beam plus a torsion term
    linear across the width (with its own phase); ``v_x`` and ``v_y`` are
    in-plane components, so all three are non-zero away from the clamp.
    Points with x < 0 (the clamp) do not move. Call it with points (n, 3) for
    their velocities (n, 3).

    Parameters
    ----------
    length_mm, width_mm : float
        The plate's size, mm.
    bending_mm_s : complex
        Tip amplitude of the bending mode, mm/s.
    torsion_mm_s : complex
        Tip amplitude of the torsion term at the plate's sides, mm/s.
    axial_mm_s : complex
        In-plane x amplitude at the tip, mm/s.
    lateral_mm_s : complex
        In-plane y amplitude at the tip, mm/s.

    Examples
    --------
    >>> shape = CantileverShape(length_mm=300.0, width_mm=200.0)
    >>> vel = shape([[300.0, 100.0, 0.0], [-10.0, 0.0, 0.0]])
    >>> round(float(abs(vel[0, 2])), 6), bool(np.all(vel[1] == 0))
    (200.0, True)
    """

    length_mm: float
    width_mm: float
    bending_mm_s: complex = 200.0
    torsion_mm_s: complex = 60.0 * complex(math.cos(0.6), math.sin(0.6))
    axial_mm_s: complex = 25.0 * complex(math.cos(-0.4), math.sin(-0.4))
    lateral_mm_s: complex = 40.0 * complex(math.cos(1.1), math.sin(1.1))

    def __call__(self, points) -> np.ndarray:
        p = v.as_points(points)
        xi = np.clip(p[:, 0] / self.length_mm, 0.0, None)
        eta = 2.0 * p[:, 1] / self.width_mm - 1.0
        bx = CANTILEVER_BETA1 * xi
        phi = (np.cosh(bx) - np.cos(bx) - _SIGMA1 * (np.sinh(bx) - np.sin(bx))) / 2.0  # 1 at the tip
        out = np.empty((len(p), 3), dtype=complex)
        out[:, 0] = self.axial_mm_s * xi**2
        out[:, 1] = self.lateral_mm_s * (3.0 * xi**2 - xi**3) / 2.0
        out[:, 2] = self.bending_mm_s * phi + self.torsion_mm_s * phi * eta
        return out


@dataclass(frozen=True)
class RigidBodyShape:
    """Rigid-body vibration ``v(p) = v0 + w x (p - centre)`` with complex amplitudes (mm/s, rad/s).

    Parameters
    ----------
    v0_mm_s : tuple of 3 complex
        Translation velocity amplitude, mm/s.
    omega_rad_s : tuple of 3 complex
        Angular velocity amplitude, rad/s.
    centre_mm : tuple of 3 float
        The centre of rotation, mm.
    """

    v0_mm_s: tuple = (30.0, -20.0 + 10.0j, 50.0)
    omega_rad_s: tuple = (0.2j, 0.3, -0.1)
    centre_mm: tuple = (0.0, 0.0, 0.0)

    def __call__(self, points) -> np.ndarray:
        p = v.as_points(points) - np.asarray(self.centre_mm, float)
        w = np.asarray(self.omega_rad_s, complex)
        return np.asarray(self.v0_mm_s, complex) + np.cross(np.broadcast_to(w, p.shape), p)


# ---------------------------------------------------------------------------- geometry helpers
def look_at_pose(position_mm: ArrayLike, target_mm: ArrayLike, *, roll_deg: float = 0.0) -> Pose:
    """Return the pose of a chen-zhu-2016 head at ``position_mm`` whose home beam (-x') points at ``target_mm``.

    Parameters
    ----------
    position_mm : array_like, shape (3,)
        Where the head stands (its frame's origin), mm.
    target_mm : array_like, shape (3,)
        Where the zero-input beam points, mm.
    roll_deg : float
        Roll of the head about its home beam, degrees.

    Returns
    -------
    Pose
        Head to structure.

    Examples
    --------
    >>> from sldv_core.pose import Scanner
    >>> sc = Scanner.from_preset("chen-zhu-2016")
    >>> pose = look_at_pose([0, 0, 1000.0], [0, 0, 0.0], roll_deg=10)
    >>> o, d = sc.rays([[0.0, 0.0]])
    >>> pose.rotation.apply(d).round(12).tolist()
    [[0.0, 0.0, -1.0]]
    """
    pos, tgt = v.as_array(position_mm, "position_mm"), v.as_array(target_mm, "target_mm")
    b = tgt - pos
    if np.linalg.norm(b) == 0:
        raise InputError("look_at_pose: position and target coincide")
    b = b / np.linalg.norm(b)
    x = -b
    up = np.array([0.0, 0.0, 1.0]) if abs(b[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    y = np.cross(up, b)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    base = Rotation.from_matrix(np.stack([x, y, z], axis=1))
    # Roll about the home beam so the frames are not special.
    rot = Rotation.from_rotvec(np.radians(roll_deg) * b) * base
    return Pose(rot, pos)


@dataclass(frozen=True)
class TargetPoints:
    """Registration targets of the simulated structure: names and structure-frame points (mm).

    Parameters
    ----------
    names : list of str
        One name per target.
    points : ndarray, shape (m, 3)
        The targets, structure frame, mm.
    """

    names: list
    points: np.ndarray

    def __len__(self) -> int:
        return len(self.names)
