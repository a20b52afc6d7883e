"""A simulated SLDV rig: structure, known vibration, scanner heads, registration and LDV.

Everything here is synthetic truth for tests, examples and ``sldv demo``: a
generated mesh vibrating with an analytic 3D operational deflection shape at
one frequency, a chen-zhu-2016 head (volts) set up at known poses, registration
that aims at targets with input noise, and an LDV that reads ``e . v`` (``e``
the unit vector from the hit point toward the head, docs/models.md section 4) plus noise
at the point where the beam first meets the mesh. Beam/mesh intersection is
done in numpy (Moller-Trumbore), so this module needs no VTK. Deterministic
from a seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from . import _validation as v
from .exceptions import InputError
from .mesh import TriangleMesh
from ._raycast import first_hits
from .pose import Pose
from .scanner import Scanner
from .targets import TargetSet

__all__ = [
    "plate_mesh",
    "stepped_block_mesh",
    "stepped_block_corners",
    "box_mesh",
    "CantileverShape",
    "RigidBodyShape",
    "TargetPoints",
    "SimulatedRig",
    "look_at_pose",
]

# Root of cos(b) cosh(b) = -1: first bending mode of a clamped-free beam.
_BETA1 = 1.8751040687119611
_SIGMA1 = (math.cosh(_BETA1) + math.cos(_BETA1)) / (math.sinh(_BETA1) + math.sin(_BETA1))


# ---------------------------------------------------------------------------- meshes
def _rectangle(origin, du, dv, nu: int, nv: int):
    """Grid of 2*nu*nv triangles on the rectangle origin + [0,1] du + [0,1] dv (normal du x dv)."""
    s, t = np.meshgrid(np.linspace(0.0, 1.0, nu + 1), np.linspace(0.0, 1.0, nv + 1), indexing="ij")
    verts = np.asarray(origin, float) + s.reshape(-1, 1) * np.asarray(du, float) + t.reshape(-1, 1) * np.asarray(dv, float)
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


def box_mesh(lo, hi, *, divisions=(1, 1, 1)) -> TriangleMesh:
    """A closed axis-aligned box from corner ``lo`` to ``hi`` (mm), outward normals.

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


def plate_mesh(*, length_mm: float = 300.0, width_mm: float = 200.0, thickness_mm: float = 5.0,
               nx: int = 30, ny: int = 20, clamp_mm: tuple | None = (60.0, 30.0, 40.0, 60.0)) -> TriangleMesh:
    """A cantilever plate (top face at z = 0, clamped edge at x = 0) and its clamp block.

    Parameters
    ----------
    length_mm, width_mm, thickness_mm : float
        Plate size: x in [0, length], y in [0, width], z in [-thickness, 0].
    nx, ny : int
        Subdivisions of the top face (the measured surface).
    clamp_mm : (depth, overhang, height_above, depth_below) or None
        The clamp block: x in [-depth, 0], y in [-overhang, width + overhang],
        z in [-thickness - depth_below, height_above]. None for a bare plate.

    Examples
    --------
    >>> m = plate_mesh(nx=4, ny=2, clamp_mm=None)
    >>> m.bounds().tolist()
    [[0.0, 0.0, -5.0], [300.0, 200.0, 0.0]]
    """
    L, W, t = (v.positive(x, n) for x, n in ((length_mm, "length_mm"), (width_mm, "width_mm"),
                                             (thickness_mm, "thickness_mm")))
    parts = _box_parts((0.0, 0.0, -t), (L, W, 0.0), (int(nx), int(ny), 1))
    if clamp_mm is not None:
        depth, over, up, down = (float(c) for c in clamp_mm)
        parts += _box_parts((-depth, -over, -t - down), (0.0, W + over, up), (2, 4, 2))
    return _merge(parts)


def stepped_block_mesh(*, base_mm: float = 200.0, step_mm: float = 30.0, height_mm: float = 25.0,
                       steps: int = 4, divisions: int = 2) -> TriangleMesh:
    """A stepped pyramid like the Polytec PSV-A-450 3D alignment object.

    ``steps`` stacked square boxes centred on the z axis, base on z = 0, each
    ``height_mm`` tall and ``step_mm`` narrower per side than the one below: the
    step corners give well-spread, non-coplanar registration targets.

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


def stepped_block_corners(*, base_mm: float = 200.0, step_mm: float = 30.0, height_mm: float = 25.0,
                          steps: int = 4, inset_mm: float = 5.0) -> np.ndarray:
    """Points near the top corners of every step (mm): registration targets on the block."""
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
    Points with x < 0 (the clamp) do not move.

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
        bx = _BETA1 * xi
        phi = (np.cosh(bx) - np.cos(bx) - _SIGMA1 * (np.sinh(bx) - np.sin(bx))) / 2.0  # 1 at the tip
        out = np.empty((len(p), 3), dtype=complex)
        out[:, 0] = self.axial_mm_s * xi**2
        out[:, 1] = self.lateral_mm_s * (3.0 * xi**2 - xi**3) / 2.0
        out[:, 2] = self.bending_mm_s * phi + self.torsion_mm_s * phi * eta
        return out


@dataclass(frozen=True)
class RigidBodyShape:
    """Rigid-body vibration ``v(p) = v0 + w x (p - centre)`` with complex amplitudes (mm/s, rad/s)."""

    v0_mm_s: tuple = (30.0, -20.0 + 10.0j, 50.0)
    omega_rad_s: tuple = (0.2j, 0.3, -0.1)
    centre_mm: tuple = (0.0, 0.0, 0.0)

    def __call__(self, points) -> np.ndarray:
        p = v.as_points(points) - np.asarray(self.centre_mm, float)
        w = np.asarray(self.omega_rad_s, complex)
        return np.asarray(self.v0_mm_s, complex) + np.cross(np.broadcast_to(w, p.shape), p)


# ---------------------------------------------------------------------------- geometry helpers
def look_at_pose(position_mm, target_mm, *, roll_deg: float = 0.0) -> Pose:
    """Pose of a chen-zhu-2016 head at ``position_mm`` whose home beam (-x') points at ``target_mm``.

    Examples
    --------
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
    """Registration targets of the simulated structure: names and structure-frame points (mm)."""

    names: list
    points: np.ndarray

    def __len__(self) -> int:
        return len(self.names)


# ---------------------------------------------------------------------------- the rig
class SimulatedRig:
    """A structure with a known ODS, scanner heads at known poses, and a noisy LDV.

    Parameters
    ----------
    scanner : Scanner
        The head model (the same instrument at every placement).
    heads : list of Pose
        True head poses (head to structure).
    mesh : TriangleMesh
        Structure geometry, mm.
    measurement_points, normals : array_like, shape (n, 3)
        Points to measure on the surface and their unit normals.
    point_ids : list of str
    targets : TargetPoints
        Registration targets on the structure.
    shape : callable
        ``shape(points (n, 3)) -> complex (n, 3)``: velocity amplitude (mm/s) at
        ``frequency_hz``.
    frequency_hz : float
    input_sigma : float
        Registration input noise, standard deviation in the scanner's input unit.
    ldv_sigma : float
        LDV noise, mm/s: the standard deviation of the real and of the imaginary part.
    seed : int
        Seeds :attr:`rng`, used when a method gets no ``rng``.

    Examples
    --------
    >>> rig = SimulatedRig.default(seed=0, n_points=12)
    >>> len(rig.heads), len(rig.point_ids), len(rig.targets) >= 6
    (3, 12, True)
    >>> inputs, _ = rig.scanner.inverse(rig.heads[0].structure_to_head(rig.measurement_points[:2]))
    >>> hit_points, hit = rig.beam_hit(0, inputs)
    >>> bool(hit.all()), bool(np.allclose(hit_points, rig.measurement_points[:2], atol=1e-6))
    (True, True)
    """

    def __init__(self, *, scanner: Scanner, heads, mesh: TriangleMesh, measurement_points, normals, point_ids,
                 targets: TargetPoints, shape, frequency_hz: float, input_sigma: float, ldv_sigma: float,
                 seed: int = 0):
        if not isinstance(scanner, Scanner):
            raise InputError(f"scanner must be a Scanner; got {type(scanner).__name__}")
        self.scanner = scanner
        self.heads = list(heads)
        if not all(isinstance(h, Pose) for h in self.heads):
            raise InputError("heads must be Pose objects")
        self.mesh = mesh
        self.measurement_points = v.as_points(measurement_points, "measurement_points")
        self.normals = v.as_points(normals, "normals")
        self.point_ids = [str(p) for p in point_ids]
        v.same_length(measurement_points=self.measurement_points, normals=self.normals,
                      point_ids=np.empty(len(self.point_ids)))
        self.targets = targets
        self.shape = shape
        self.frequency_hz = v.positive(frequency_hz, "frequency_hz")
        self.input_sigma = v.non_negative(input_sigma, "input_sigma")
        self.ldv_sigma = v.non_negative(ldv_sigma, "ldv_sigma")
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(cls, seed: int = 0, *, n_points: int = 150, input_sigma: float = 2e-3,
                ldv_sigma: float = 0.2) -> "SimulatedRig":
        """Aluminium cantilever plate 300 x 200 x 5 mm in its clamp, three heads about 1.6 m away.

        The measurement grid has about ``n_points`` points on the top face
        (z = 0); seven targets (four on the plate, three on the clamp's top,
        40 mm higher) are used for registration. The heads stand 120 degrees
        apart in azimuth, 50 degrees above the plate, so the three lines of
        sight are well spread. The frequency is the plate's first bending
        frequency (about 45 Hz).
        """
        L, W, t = 300.0, 200.0, 5.0
        mesh = plate_mesh(length_mm=L, width_mm=W, thickness_mm=t, nx=30, ny=20)
        n = max(int(n_points), 1)
        nx = max(1, int(round(math.sqrt(n * L / W))))
        ny = max(1, int(math.ceil(n / nx)))
        # Cell centres, inset from the edges; off the mesh vertices so beams do not graze edges.
        gx = (np.arange(nx) + 0.5) / nx * (L - 20.0) + 15.0
        gy = (np.arange(ny) + 0.5) / ny * (W - 20.0) + 10.0
        grid = np.array([(x, y, 0.0) for x in gx for y in gy])[:n]
        normals = np.tile([0.0, 0.0, 1.0], (len(grid), 1))
        targets = TargetPoints(
            names=[f"T{k}" for k in range(1, 8)],
            points=np.array([[20.0, 15.0, 0.0], [285.0, 12.0, 0.0], [290.0, 185.0, 0.0], [25.0, 188.0, 0.0],
                             [-30.0, -15.0, 40.0], [-25.0, 100.0, 40.0], [-35.0, 215.0, 40.0]]),
        )
        centre = np.array([L / 2, W / 2, 0.0])
        heads = []
        for k, az in enumerate((90.0, 210.0, 330.0)):
            a = math.radians(az)
            pos = centre + np.array([1000.0 * math.cos(a), 1000.0 * math.sin(a), 1200.0])
            heads.append(look_at_pose(pos, centre + [8.0 * k, -5.0 * k, 0.0], roll_deg=7.0 * (k - 1)))
        # First bending frequency of a clamped-free aluminium plate (E 70 GPa, rho 2700 kg/m^3).
        f1 = _BETA1**2 / (2 * math.pi * (L * 1e-3) ** 2) * math.sqrt(70e9 * (t * 1e-3) ** 2 / (12 * 2700.0))
        return cls(scanner=Scanner.from_preset("chen-zhu-2016", name="simulated chen-zhu-2016 head"),
                   heads=heads, mesh=mesh, measurement_points=grid, normals=normals,
                   point_ids=[str(k + 1) for k in range(len(grid))], targets=targets,
                   shape=CantileverShape(length_mm=L, width_mm=W), frequency_hz=round(f1, 3),
                   input_sigma=input_sigma, ldv_sigma=ldv_sigma, seed=seed)

    @classmethod
    def stepped_reference(cls, seed: int = 0, *, input_sigma: float = 2e-3, ldv_sigma: float = 0.2,
                          frequency_hz: float = 80.0) -> "SimulatedRig":
        """The PSV-A-450-like stepped block (4 steps, 200 mm base) in rigid-body vibration, three heads.

        Registration uses the 16 step corners (four levels: non-coplanar); the
        measurement points are the middles of the step edges on every top
        face; the motion is :class:`RigidBodyShape` (translation + rotation,
        complex amplitudes).

        Examples
        --------
        >>> rig = SimulatedRig.stepped_reference(seed=0)
        >>> len(rig.targets), len(rig.point_ids), rig.frequency_hz
        (16, 16, 80.0)
        """
        mesh = stepped_block_mesh()
        corners = stepped_block_corners()
        edge = []
        for k in range(4):
            half, z = 100.0 - 30.0 * k - 6.0, 25.0 * (k + 1)  # near the outer edge: the riser behind is lower than the view
            edge += [(half, 0.0, z), (0.0, half, z), (-half, 0.0, z), (0.0, -half, z)]
        pts = np.array(edge)
        heads = []
        for k, az in enumerate((30.0, 150.0, 270.0)):
            a = math.radians(az)
            # 60 degrees above the table so the risers hide none of the measurement points.
            heads.append(look_at_pose([700.0 * math.cos(a), 700.0 * math.sin(a), 1250.0], [0.0, 0.0, 50.0],
                                      roll_deg=5.0 * (k - 1)))
        return cls(scanner=Scanner.from_preset("chen-zhu-2016", name="simulated chen-zhu-2016 head"), heads=heads,
                   mesh=mesh, measurement_points=pts, normals=np.tile([0.0, 0.0, 1.0], (len(pts), 1)),
                   point_ids=[f"S{k + 1}" for k in range(len(pts))],
                   targets=TargetPoints([f"C{k + 1}" for k in range(len(corners))], corners),
                   shape=RigidBodyShape(centre_mm=(0.0, 0.0, 50.0)), frequency_hz=frequency_hz,
                   input_sigma=input_sigma, ldv_sigma=ldv_sigma, seed=seed)

    @classmethod
    def from_geometry(cls, geometry, *, modes=None, mode=None, ods=None, seed: int = 0, **options) -> "SimulatedRig":
        """The rig on the user's structure (a :class:`~sldv_core.geometry.Geometry`) vibrating in FE mode
        ``mode`` of ``modes`` or in ``ods``: heads placed around it, targets on its nodes.
        See :func:`sldv_core.sim_geometry.rig_from_geometry` for the options."""
        from .sim_geometry import rig_from_geometry

        return rig_from_geometry(geometry, modes=modes, mode=mode, ods=ods, seed=seed, **options)

    def with_heads(self, heads) -> "SimulatedRig":
        """The same rig with other true head poses: a list of Pose, or a plan (anything with ``.poses``).

        This is how a :class:`~sldv_core.planning.PlacementPlan` is rehearsed end to end.

        Examples
        --------
        >>> rig = SimulatedRig.default(seed=0, n_points=4)
        >>> moved = rig.with_heads([look_at_pose([0, 0, 2000.0], [150, 100, 0])] + rig.heads[1:])
        >>> len(moved.heads), moved.heads[0].translation.tolist(), moved.seed
        (3, [0.0, 0.0, 2000.0], 0)
        """
        poses = list(getattr(heads, "poses", heads))
        return SimulatedRig(scanner=self.scanner, heads=[Pose(p.rotation, p.translation) if isinstance(p, Pose)
                                                         else p for p in poses],
                            mesh=self.mesh, measurement_points=self.measurement_points, normals=self.normals,
                            point_ids=self.point_ids, targets=self.targets, shape=self.shape,
                            frequency_hz=self.frequency_hz, input_sigma=self.input_sigma, ldv_sigma=self.ldv_sigma,
                            seed=self.seed)

    # ------------------------------------------------------------------ helpers
    def _head(self, head) -> Pose:
        if isinstance(head, Pose):
            return head
        if isinstance(head, (int, np.integer)) and 0 <= int(head) < len(self.heads):
            return self.heads[int(head)]
        raise InputError(f"head must be a Pose or an index 0..{len(self.heads) - 1}; got {head!r}")

    def _rng(self, rng):
        return self.rng if rng is None else np.random.default_rng(rng)

    def beams(self, head, inputs) -> tuple[np.ndarray, np.ndarray]:
        """Beam origins (mm) and unit directions (head toward structure), structure frame."""
        pose = self._head(head)
        s, u = self.scanner.rays(inputs)
        return pose.head_to_structure(s), pose.rotation.apply(u)

    # ------------------------------------------------------------------ the instrument
    def beam_hit(self, head, inputs) -> tuple[np.ndarray, np.ndarray]:
        """Where each beam first meets the mesh.

        Parameters
        ----------
        head : int or Pose
            Index into :attr:`heads` (true pose) or any pose.
        inputs : array_like, shape (n, 2)
            Scanner inputs, volts.

        Returns
        -------
        points : ndarray, shape (n, 3)
            Hit points, structure frame mm (NaN where the beam misses).
        hit : ndarray of bool, shape (n,)
        """
        o, d = self.beams(head, inputs)
        t, _ = first_hits(o, d, self.mesh)
        hit = np.isfinite(t)
        pts = np.where(hit[:, None], o + np.where(hit, t, 0.0)[:, None] * d, np.nan)
        return pts, hit

    def velocity(self, points) -> np.ndarray:
        """True complex velocity amplitude (mm/s, structure frame) at ``frequency_hz``, shape (n, 3)."""
        return self.shape(points)

    def measure_los(self, head, inputs, *, rng=None) -> np.ndarray:
        """LDV readings ``e . v`` at the beam's hit points plus complex noise (mm/s).

        ``e`` is the unit vector from the hit point toward the head (motion
        toward the head reads positive). The noise has independent normal real
        and imaginary parts of standard deviation :attr:`ldv_sigma`. NaN where
        the beam misses the structure.

        Examples
        --------
        >>> rig = SimulatedRig.default(seed=1, n_points=4, ldv_sigma=0.0)
        >>> inputs, _ = rig.scanner.inverse(rig.heads[1].structure_to_head(rig.measurement_points))
        >>> los = rig.measure_los(1, inputs)
        >>> o, d = rig.beams(1, inputs)
        >>> bool(np.allclose(los, np.einsum("ij,ij->i", -d, rig.velocity(rig.measurement_points))))
        True
        """
        x = v.as_inputs(inputs)
        pts, hit = self.beam_hit(head, x)
        _, d = self.beams(head, x)
        out = np.full(len(x), np.nan + 0j)
        if hit.any():
            out[hit] = np.einsum("ij,ij->i", -d[hit], self.velocity(pts[hit]))
        noise_rng = self._rng(rng)
        noise = noise_rng.standard_normal(len(x)) + 1j * noise_rng.standard_normal(len(x))
        return out + self.ldv_sigma * noise

    def register(self, head, *, rng=None, range_sigma_mm: float = 10.0) -> TargetSet:
        """Aim the head at the registration targets it can see; inputs with noise.

        Returns a :class:`~sldv_core.targets.TargetSet` of the visible targets
        with inputs perturbed by :attr:`input_sigma` (each axis) and
        ``initial_ranges`` as a tape measure would give them (``range_sigma_mm``).

        Examples
        --------
        >>> rig = SimulatedRig.default(seed=0, n_points=4)
        >>> ts = rig.register(0)
        >>> len(ts), float(np.abs(ts.inputs).max()) < 10.0
        (7, True)
        """
        pose = self._head(head)
        gen = self._rng(rng)
        inputs, ranges = self.scanner.inverse(pose.structure_to_head(self.targets.points))
        pts, hit = self.beam_hit(pose, inputs)
        scale = float(np.ptp(self.mesh.vertices, axis=0).max())
        seen = hit & (np.linalg.norm(np.nan_to_num(pts - self.targets.points, nan=np.inf), axis=1) < 1e-6 * scale)
        seen &= self.scanner.within_limits(inputs)
        idx = np.flatnonzero(seen)
        noisy = inputs[idx] + self.input_sigma * gen.standard_normal((len(idx), 2))
        rng_guess = ranges[idx] + range_sigma_mm * gen.standard_normal(len(idx))
        return TargetSet(names=[self.targets.names[i] for i in idx], points=self.targets.points[idx].copy(),
                         inputs=noisy, initial_ranges=rng_guess)
