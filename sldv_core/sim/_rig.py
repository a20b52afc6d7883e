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
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..exceptions import InputError
from ..geometry import Geometry, ModeSet, TriangleMesh, first_hits
from ..pose import Pose, Scanner, TargetSet
from ._from_geometry import NodalShape, head_poses, inset_free_edges, rig_sees, shape_values, spread_picks, view_axis
from ._options import RigOptions
from ._scene import (
    CANTILEVER_BETA1,
    CantileverShape,
    RigidBodyShape,
    TargetPoints,
    look_at_pose,
    plate_mesh,
    stepped_block_corners,
    stepped_block_mesh,
)

__all__ = ["SimulatedRig", "rig_from_geometry"]


class _HasPoses(Protocol):
    """What :meth:`SimulatedRig.with_heads` takes besides a list: a PlacementPlan (planning sits above sim)."""

    @property
    def poses(self) -> list[Pose]: ...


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
        The points' ids, one per measurement point.
    targets : TargetPoints
        Registration targets on the structure.
    shape : callable
        ``shape(points (n, 3)) -> complex (n, 3)``: velocity amplitude (mm/s) at
        ``frequency_hz``.
    frequency_hz : float
        The vibration frequency, Hz.
    input_sigma : float
        Registration input noise, standard deviation in the scanner's input unit.
    ldv_sigma_mm_s : float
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

    def __init__(
        self,
        *,
        scanner: Scanner,
        heads: Sequence[Pose],
        mesh: TriangleMesh,
        measurement_points: ArrayLike,
        normals: ArrayLike,
        point_ids: Sequence[str],
        targets: TargetPoints,
        shape: Callable[[np.ndarray], np.ndarray],
        frequency_hz: float,
        input_sigma: float,
        ldv_sigma_mm_s: float,
        seed: int = 0,
    ):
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
        v.same_length(
            measurement_points=self.measurement_points, normals=self.normals, point_ids=np.empty(len(self.point_ids))
        )
        self.targets = targets
        self.shape = shape
        self.frequency_hz = v.positive(frequency_hz, "frequency_hz")
        self.input_sigma = v.non_negative(input_sigma, "input_sigma")
        self.ldv_sigma_mm_s = v.non_negative(ldv_sigma_mm_s, "ldv_sigma_mm_s")
        self.seed = v.seed(seed)
        self.rng = np.random.default_rng(self.seed)

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(
        cls, seed: int = 0, *, n_points: int = 150, input_sigma: float = 2e-3, ldv_sigma_mm_s: float = 0.2
    ) -> SimulatedRig:
        """Aluminium cantilever plate 300 x 200 x 5 mm in its clamp, three heads about 1.6 m away.

        The measurement grid has about ``n_points`` points on the top face
        (z = 0); seven targets (four on the plate, three on the clamp's top,
        40 mm higher) are used for registration. The heads stand 120 degrees
        apart in azimuth, 50 degrees above the plate, so the three lines of
        sight are well spread. The frequency is the plate's first bending
        frequency (about 45 Hz).

        Parameters
        ----------
        seed : int
            Seeds the rig's noise (:attr:`rng`).
        n_points : int
            About how many measurement points on the top face.
        input_sigma : float
            Registration input noise, in the scanner's input unit (V).
        ldv_sigma_mm_s : float
            LDV noise, mm/s (each of the real and imaginary parts).

        Returns
        -------
        SimulatedRig
            The demo's rig.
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
            points=np.array(
                [
                    [20.0, 15.0, 0.0],
                    [285.0, 12.0, 0.0],
                    [290.0, 185.0, 0.0],
                    [25.0, 188.0, 0.0],
                    [-30.0, -15.0, 40.0],
                    [-25.0, 100.0, 40.0],
                    [-35.0, 215.0, 40.0],
                ]
            ),
        )
        centre = np.array([L / 2, W / 2, 0.0])
        heads = []
        for k, az in enumerate((90.0, 210.0, 330.0)):
            a = math.radians(az)
            pos = centre + np.array([1000.0 * math.cos(a), 1000.0 * math.sin(a), 1200.0])
            heads.append(look_at_pose(pos, centre + [8.0 * k, -5.0 * k, 0.0], roll_deg=7.0 * (k - 1)))
        # First bending frequency of a clamped-free aluminium plate (E 70 GPa, rho 2700 kg/m^3).
        f1 = CANTILEVER_BETA1**2 / (2 * math.pi * (L * 1e-3) ** 2) * math.sqrt(70e9 * (t * 1e-3) ** 2 / (12 * 2700.0))
        return cls(
            scanner=Scanner.from_preset("chen-zhu-2016", name="simulated chen-zhu-2016 head"),
            heads=heads,
            mesh=mesh,
            measurement_points=grid,
            normals=normals,
            point_ids=[str(k + 1) for k in range(len(grid))],
            targets=targets,
            shape=CantileverShape(length_mm=L, width_mm=W),
            frequency_hz=round(f1, 3),
            input_sigma=input_sigma,
            ldv_sigma_mm_s=ldv_sigma_mm_s,
            seed=seed,
        )

    @classmethod
    def stepped_reference(
        cls, seed: int = 0, *, input_sigma: float = 2e-3, ldv_sigma_mm_s: float = 0.2, frequency_hz: float = 80.0
    ) -> SimulatedRig:
        """The PSV-A-450-like stepped block (4 steps, 200 mm base) in rigid-body vibration, three heads.

        Registration uses the 16 step corners (four levels: non-coplanar); the
        measurement points are the middles of the step edges on every top
        face; the motion is :class:`RigidBodyShape` (translation + rotation,
        complex amplitudes).

        Parameters
        ----------
        seed : int
            Seeds the rig's noise (:attr:`rng`).
        input_sigma : float
            Registration input noise, in the scanner's input unit (V).
        ldv_sigma_mm_s : float
            LDV noise, mm/s (each of the real and imaginary parts).
        frequency_hz : float
            The vibration frequency, Hz.

        Returns
        -------
        SimulatedRig
            The stepped block's rig.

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
            half, z = (
                100.0 - 30.0 * k - 6.0,
                25.0 * (k + 1),
            )  # near the outer edge: the riser behind is lower than the view
            edge += [(half, 0.0, z), (0.0, half, z), (-half, 0.0, z), (0.0, -half, z)]
        pts = np.array(edge)
        heads = []
        for k, az in enumerate((30.0, 150.0, 270.0)):
            a = math.radians(az)
            # 60 degrees above the table so the risers hide none of the measurement points.
            heads.append(
                look_at_pose(
                    [700.0 * math.cos(a), 700.0 * math.sin(a), 1250.0], [0.0, 0.0, 50.0], roll_deg=5.0 * (k - 1)
                )
            )
        return cls(
            scanner=Scanner.from_preset("chen-zhu-2016", name="simulated chen-zhu-2016 head"),
            heads=heads,
            mesh=mesh,
            measurement_points=pts,
            normals=np.tile([0.0, 0.0, 1.0], (len(pts), 1)),
            point_ids=[f"S{k + 1}" for k in range(len(pts))],
            targets=TargetPoints([f"C{k + 1}" for k in range(len(corners))], corners),
            shape=RigidBodyShape(centre_mm=(0.0, 0.0, 50.0)),
            frequency_hz=frequency_hz,
            input_sigma=input_sigma,
            ldv_sigma_mm_s=ldv_sigma_mm_s,
            seed=seed,
        )

    @classmethod
    def from_geometry(
        cls,
        geometry: Geometry,
        *,
        modes: ModeSet | None = None,
        mode: int | None = None,
        ods: ArrayLike | Callable[[np.ndarray], np.ndarray] | None = None,
        frequency_hz: float | None = None,
        seed: int = 0,
        options: RigOptions | None = None,
        heads: Sequence[Pose] | _HasPoses | None = None,
    ) -> SimulatedRig:
        """Put the rig on the user's structure, vibrating in an FE mode or in a given ODS.

        Heads are placed around the structure and targets on its nodes; this is
        :func:`sldv_core.sim.rig_from_geometry`, which describes every option.

        Parameters
        ----------
        geometry : Geometry
            The structure, with surfaces.
        modes : ModeSet, optional
            FE modes; with ``mode``, the ODS is that mode.
        mode : int, optional
            The mode number in ``modes``.
        ods : callable or array_like, shape (n_nodes, 3), optional
            Complex velocity per node instead of a mode, mm/s.
        frequency_hz : float, optional
            Defaults to the mode's frequency (100 Hz with ``ods``).
        seed : int
            Seeds the rig's noise.
        options : RigOptions, optional
            Heads, targets, amplitude and noise figures (default ``RigOptions()``).
        heads : sequence of Pose, or PlacementPlan, optional
            True head poses instead of the cone of ``options`` (a plan's heads).

        Returns
        -------
        SimulatedRig
            The rig on ``geometry``.
        """

        return rig_from_geometry(
            geometry,
            modes=modes,
            mode=mode,
            ods=ods,
            frequency_hz=frequency_hz,
            seed=seed,
            options=options,
            heads=heads,
        )

    def with_heads(self, heads: Sequence[Pose] | _HasPoses) -> SimulatedRig:
        """Return the same rig with other true head poses.

        This is how a :class:`~sldv_core.planning.PlacementPlan` is rehearsed end to end.

        Parameters
        ----------
        heads : sequence of Pose, or PlacementPlan
            The poses (head to structure), or anything with ``.poses``.

        Returns
        -------
        SimulatedRig
            A new rig; structure, points, targets, shape and noise are shared.

        Examples
        --------
        >>> rig = SimulatedRig.default(seed=0, n_points=4)
        >>> moved = rig.with_heads([look_at_pose([0, 0, 2000.0], [150, 100, 0])] + rig.heads[1:])
        >>> len(moved.heads), moved.heads[0].translation.tolist(), moved.seed
        (3, [0.0, 0.0, 2000.0], 0)
        """
        poses = list(getattr(heads, "poses", heads))
        return SimulatedRig(
            scanner=self.scanner,
            heads=[Pose(p.rotation, p.translation) if isinstance(p, Pose) else p for p in poses],
            mesh=self.mesh,
            measurement_points=self.measurement_points,
            normals=self.normals,
            point_ids=self.point_ids,
            targets=self.targets,
            shape=self.shape,
            frequency_hz=self.frequency_hz,
            input_sigma=self.input_sigma,
            ldv_sigma_mm_s=self.ldv_sigma_mm_s,
            seed=self.seed,
        )

    # ------------------------------------------------------------------ helpers
    def _head(self, head) -> Pose:
        if isinstance(head, Pose):
            return head
        if isinstance(head, (int, np.integer)) and 0 <= int(head) < len(self.heads):
            return self.heads[int(head)]
        raise InputError(f"head must be a Pose or an index 0..{len(self.heads) - 1}; got {head!r}")

    def _rng(self, rng):
        return self.rng if rng is None else np.random.default_rng(rng)

    def beams(self, head: int | Pose, inputs: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Trace the beams of a head for some inputs, in the structure frame.

        Parameters
        ----------
        head : int or Pose
            Index into :attr:`heads` (true pose) or any pose.
        inputs : array_like, shape (n, 2)
            Scanner inputs, volts.

        Returns
        -------
        origins : ndarray, shape (n, 3)
            Where each beam leaves the head, mm.
        directions : ndarray, shape (n, 3)
            Unit directions, head toward structure.
        """
        pose = self._head(head)
        s, u = self.scanner.rays(inputs)
        return pose.head_to_structure(s), pose.rotation.apply(u)

    # ------------------------------------------------------------------ the instrument
    def beam_hit(self, head: int | Pose, inputs: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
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
            Whether each beam meets the mesh.
        """
        o, d = self.beams(head, inputs)
        t, _ = first_hits(o, d, self.mesh)
        hit = np.isfinite(t)
        pts = np.where(hit[:, None], o + np.where(hit, t, 0.0)[:, None] * d, np.nan)
        return pts, hit

    def velocity(self, points: ArrayLike) -> np.ndarray:
        """Return the true complex velocity amplitude at some points, at ``frequency_hz``.

        Parameters
        ----------
        points : array_like, shape (n, 3)
            Points of the structure, mm.

        Returns
        -------
        ndarray of complex, shape (n, 3)
            Velocity amplitude, mm/s, structure frame.
        """
        return self.shape(points)

    def measure_los(
        self, head: int | Pose, inputs: ArrayLike, *, rng: int | np.random.Generator | None = None
    ) -> np.ndarray:
        """Read the LDV: ``e . v`` at the beam's hit points plus complex noise (mm/s).

        ``e`` is the unit vector from the hit point toward the head (motion
        toward the head reads positive). The noise has independent normal real
        and imaginary parts of standard deviation :attr:`ldv_sigma_mm_s`.

        Parameters
        ----------
        head : int or Pose
            Index into :attr:`heads` (true pose) or any pose.
        inputs : array_like, shape (n, 2)
            Scanner inputs, volts.
        rng : int or numpy.random.Generator, optional
            Noise source (default the rig's :attr:`rng`).

        Returns
        -------
        ndarray of complex, shape (n,)
            The readings, mm/s; NaN where the beam misses the structure.

        Examples
        --------
        >>> rig = SimulatedRig.default(seed=1, n_points=4, ldv_sigma_mm_s=0.0)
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
        return out + self.ldv_sigma_mm_s * noise

    def register(
        self, head: int | Pose, *, rng: int | np.random.Generator | None = None, range_sigma_mm: float = 10.0
    ) -> TargetSet:
        """Aim the head at the registration targets it can see; inputs with noise.

        Parameters
        ----------
        head : int or Pose
            Index into :attr:`heads` (true pose) or any pose.
        rng : int or numpy.random.Generator, optional
            Noise source (default the rig's :attr:`rng`).
        range_sigma_mm : float
            Noise of the initial ranges, mm (as a tape measure would give them).

        Returns
        -------
        TargetSet
            The visible targets, with inputs perturbed by :attr:`input_sigma`
            (each axis) and noisy ``initial_ranges``.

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
        return TargetSet(
            names=[self.targets.names[i] for i in idx],
            points=self.targets.points[idx].copy(),
            inputs=noisy,
            initial_ranges=rng_guess,
        )


def rig_from_geometry(
    geometry: Geometry,
    *,
    modes: ModeSet | None = None,
    mode: int | None = None,
    ods: ArrayLike | Callable[[np.ndarray], np.ndarray] | None = None,
    frequency_hz: float | None = None,
    seed: int = 0,
    options: RigOptions | None = None,
    heads: Sequence[Pose] | _HasPoses | None = None,
) -> SimulatedRig:
    """Build a :class:`~sldv_core.sim.SimulatedRig` on ``geometry``, vibrating in an FE mode or in ``ods``.

    Parameters
    ----------
    geometry : Geometry
        With surfaces (a wireframe cannot stop a beam).
    modes, mode : ModeSet and its mode number
        The ODS is that mode, scaled to ``options.amplitude_mm_s`` peak, at the mode's frequency.
        Nodes without mode data do not move.
    ods : callable or array_like, shape (n_nodes, 3)
        Or a velocity (mm/s, complex) at every node of the geometry, or ``ods(points) -> (n, 3)``.
    frequency_hz : float, optional
        Defaults to the mode's frequency (100 Hz with ``ods``).
    seed : int
        Seeds the rig's noise (:attr:`SimulatedRig.rng`).
    options : RigOptions, optional
        Where the heads stand, how many targets, the amplitude and the noise
        figures (default ``RigOptions()``).
    heads : sequence of Pose, or PlacementPlan, optional
        The true head poses instead of the cone of ``options`` (e.g. the heads ``plan_placements``
        chose): the targets are then picked among the nodes all of these heads see.

    Returns
    -------
    SimulatedRig
        The rig on ``geometry``: its surface nodes are the measurement points.

    Raises
    ------
    InputError
        No surfaces, no or both of a mode and an ODS, or fewer than 4 nodes that every head sees.

    Examples
    --------
    >>> import numpy as np
    >>> from sldv_core.geometry import Geometry
    >>> from sldv_core.geometry import TriangleMesh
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

    if not isinstance(geometry, Geometry):
        raise InputError(f"geometry must be a Geometry (see read_geometry); got {type(geometry).__name__}")
    if geometry.mesh is None:
        raise InputError(f"{geometry.source} is a wireframe: the simulated rig needs surfaces for its beams to hit")
    opt = RigOptions() if options is None else options
    if not isinstance(opt, RigOptions):
        raise InputError(f"options must be a RigOptions; got {type(opt).__name__}")
    values, mode_freq, what = shape_values(geometry, modes, mode, ods, opt.amplitude_mm_s)
    freq = v.positive(frequency_hz if frequency_hz is not None else (mode_freq or 100.0), "frequency_hz")
    mesh = geometry.mesh
    on_surface = np.unique(mesh.faces)
    lo, hi = geometry.bounds_mm()
    centre = (lo + hi) / 2
    diag = float(np.linalg.norm(hi - lo))
    ax = view_axis(geometry) if opt.axis is None else np.array(opt.axis)
    ax = ax / np.linalg.norm(ax)
    dist = max(3.0 * diag, 300.0) if opt.distance_mm is None else opt.distance_mm
    given = heads is not None
    if heads is None:
        heads = head_poses(centre, ax, dist, opt.n_heads, opt.cone_deg)
    else:
        heads = list(getattr(heads, "poses", heads))
        if not heads or not all(isinstance(h, Pose) for h in heads):
            raise InputError("heads must be a non-empty list of Pose objects (or a PlacementPlan)")
        heads = [Pose(h.rotation, h.translation) for h in heads]  # the truth: no covariance
    normals = mesh.vertex_normals()[on_surface]
    rig = SimulatedRig(
        scanner=Scanner.from_preset("chen-zhu-2016", name="simulated chen-zhu-2016 head"),
        heads=heads,
        mesh=mesh,
        measurement_points=inset_free_edges(mesh, geometry.nodes, on_surface),
        normals=normals,
        point_ids=[str(int(i)) for i in geometry.node_ids[on_surface]],
        targets=TargetPoints([], np.empty((0, 3))),
        shape=NodalShape(geometry.nodes, values),
        frequency_hz=freq,
        input_sigma=opt.input_sigma,
        ldv_sigma_mm_s=opt.ldv_sigma_mm_s,
        seed=seed,
    )
    cand = geometry.nodes[on_surface]
    seen = np.ones(len(cand), dtype=bool)
    for pose in heads:
        seen &= rig_sees(rig, pose, cand)
    if seen.sum() < 4:
        fix = "place the heads closer together" if given else "give another RigOptions.axis (the heads look along it)"
        raise InputError(
            f"only {int(seen.sum())} surface nodes of {geometry.source} are seen by all {len(heads)} "
            f"heads (4 are needed as registration targets); {fix}"
        )
    pick = np.flatnonzero(seen)[spread_picks(cand[seen], opt.n_targets)]
    rig.targets = TargetPoints([f"N{int(geometry.node_ids[on_surface][i])}" for i in pick], cand[pick].copy())
    rig.description = f"{geometry.source}: {what} at {freq:g} Hz"
    return rig
