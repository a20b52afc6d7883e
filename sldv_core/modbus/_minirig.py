"""A minimal stand-in for :class:`sldv_core.sim.SimulatedRig`: a flat plate and one head.

It offers the small rig protocol the controller simulator uses
(``scanner``, ``heads``, ``frequency_hz``, ``ldv_sigma_mm_s``, ``beam_hit``,
``velocity``, ``measure_los``) with an analytic velocity field, so the Modbus
link can be tested without the full simulated rig.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..pose import Pose, Scanner

__all__ = ["MiniRig"]


class MiniRig:
    """Flat plate z = 0 (|x|, |y| <= ``half_size_mm``), one head ``standoff_mm`` above it.

    Examples
    --------
    >>> rig = MiniRig()
    >>> pts, hit = rig.beam_hit(0, [[0.0, 0.0]])
    >>> print(np.round(pts, 6).tolist(), hit.tolist())
    [[0.0, 0.0, 0.0]] [True]
    >>> v = rig.measure_los(0, [[0.0, 0.0]], rng=None)
    >>> bool(abs(v[0] - rig.velocity(pts)[0] @ [0.0, 0.0, 1.0]) < 0.02)
    True
    """

    def __init__(
        self,
        *,
        standoff_mm: float = 1000.0,
        half_size_mm: float = 400.0,
        frequency_hz: float = 120.0,
        ldv_sigma_mm_s: float = 0.002,
        seed: int = 0,
    ):
        self.scanner = Scanner.from_preset("chen-zhu-2016")
        # head x' (home beam is -x') points up (+z): the beam goes down onto the plate
        rot = Rotation.from_matrix(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]))
        self.heads = [Pose(rot, np.array([0.0, 0.0, standoff_mm]))]
        self.frequency_hz = float(frequency_hz)
        self.ldv_sigma_mm_s = float(ldv_sigma_mm_s)
        self.input_sigma = 0.0005
        self.half_size_mm = float(half_size_mm)
        self._rng = np.random.default_rng(seed)
        g = np.linspace(-5.0, 5.0, 5)
        vx, vy = np.meshgrid(g, g)
        inputs = np.column_stack([vx.ravel(), vy.ravel()])
        pts, hit = self.beam_hit(0, inputs)
        self.measurement_points = pts[hit]
        self.point_ids = [f"P{k:03d}" for k in range(int(hit.sum()))]

    def beam_hit(self, head: int, inputs) -> tuple[np.ndarray, np.ndarray]:
        """First intersection of the beam with the plate, structure frame mm, and a hit mask."""
        pose = self.heads[head]
        o_h, u_h = self.scanner.rays(np.atleast_2d(np.asarray(inputs, dtype=float)))
        o = pose.head_to_structure(o_h)
        u = u_h @ pose.R.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[:, 2] / u[:, 2]
        pts = o + t[:, None] * u
        hit = (t > 0) & (np.abs(pts[:, 0]) <= self.half_size_mm) & (np.abs(pts[:, 1]) <= self.half_size_mm)
        pts[~hit] = np.nan
        return pts, hit

    def velocity(self, points) -> np.ndarray:
        """True velocity amplitude (complex, mm/s) at structure points (n, 3)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        x, y = p[:, 0] / self.half_size_mm, p[:, 1] / self.half_size_mm
        vz = (2.0 + np.cos(np.pi * x / 2) * np.cos(np.pi * y / 2)) * np.exp(0.4j)
        vx = 0.3 * (1 + 0.5 * y) * np.exp(-0.2j)
        vy = -0.2 * (1 - 0.3 * x) * np.exp(1.1j)
        return np.column_stack([vx, vy, vz])

    def line_of_sight(self, head: int, inputs) -> np.ndarray:
        """Unit vectors from the measured point toward the head (= -R u), structure frame."""
        _, u_h = self.scanner.rays(np.atleast_2d(np.asarray(inputs, dtype=float)))
        return -(u_h @ self.heads[head].R.T)

    def measure_los(self, head: int, inputs, *, rng=None) -> np.ndarray:
        """``e . v`` at the beam's hit point plus complex noise (NaN where the beam misses)."""
        rng = self._rng if rng is None else rng
        pts, hit = self.beam_hit(head, inputs)
        e = self.line_of_sight(head, inputs)
        v = np.full(len(pts), np.nan + 0j)
        if hit.any():
            v[hit] = np.einsum("ij,ij->i", e[hit], self.velocity(pts[hit]))
        # like SimulatedRig: ldv_sigma_mm_s is the std of the real and of the imaginary part
        noise = self.ldv_sigma_mm_s * (rng.standard_normal(len(v)) + 1j * rng.standard_normal(len(v)))
        return v + noise
