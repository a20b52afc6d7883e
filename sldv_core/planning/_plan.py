"""Placement planning: where to set the tripod down so that fusion is well conditioned and sees every point.

:func:`plan_placements` searches the allowed space (``room``) for head positions
at which every measurement point is seen by at least three heads within the
incidence limit, and among those for the placements with the smallest
predicted uncertainty of the fused velocity (docs/planning.md gives the
objective and the search). The plan carries, per head, the position, the aim
point, the predicted pose covariance from the registration targets that head
can see (the Cramer-Rao bound of the ml estimate) and the scanner inputs it
needs; per point, the heads that see it, the incidence angles, the condition
number of ``E`` and the predicted 1-sigma of the fused velocity (the fusion
uncertainty model of :func:`sldv_core.fuse`: LDV noise plus the pose term).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .. import validation as v
from ..exceptions import InputError, InputOutOfRangeError
from ..geometry import TriangleMesh, check_mesh, closest_face, ray_engine
from ..pose import Pose, Scanner
from . import _search as ps
from ._result import HeadPlan, PlacementPlan

if TYPE_CHECKING:  # for the annotations only
    from numpy.typing import ArrayLike

    from ..geometry import Geometry
    from ..pose import TargetSet

__all__ = ["plan_placements", "PlanOptions"]


@dataclass(frozen=True)
class PlanOptions:
    """Settings of :func:`plan_placements`: the plan's constraints, noise figures and search effort.

    Every number that tunes a plan lives here (the defaults suit structures up
    to a few metres); :func:`plan_placements` takes the structure, the points
    and the fixed parts of the set-up as arguments. Values are checked when the
    object is made, and it is frozen: change one with :func:`dataclasses.replace`.

    Parameters
    ----------
    n_heads : int
        Placements in the plan (>= 3), fixed ones included.
    standoff_mm : (float, float)
        Allowed distance from a head to the points' centre, mm: ``(min, max)``
        with ``0 < min <= max``.
    max_incidence_deg : float
        Incidence limit (angle between beam and surface normal), a constraint,
        in ``[0, 90)``.
    ldv_sigma_mm_s : float
        LDV noise, mm/s (each of the real and imaginary parts).
    input_sigma : float
        Registration input noise, in the scanner's input unit.
    seed : int
        Seeds the random starts and candidate subsets: the plan is deterministic.
    n_directions : int
        Directions sampled around the points' centre (Fibonacci sphere).
    n_radii : int
        Standoffs sampled between the standoff limits along each direction.
    n_grid : int
        About how many grid positions are sampled inside each room box.
    max_candidates : int
        Candidate positions kept (a seeded random subset when there are more).
    n_starts : int
        Starts of the exchange search (one spread start, the others random).
    refine_halvings : int
        Halvings of the step of the local refinement of each new position.
    max_search_points : int
        With more points, the search runs on this many of them (farthest-point
        sampling over positions and normals), then the positions are refined
        once more on all points; the plan's figures are always for all points.
    max_condition : float
        A point with a larger condition number of ``E`` is not covered (as in :func:`~sldv_core.fuse`).
    velocity_rms_mm_s : float
        Expected rms velocity amplitude, for the pose term of the predicted uncertainty.
    on_mesh_tolerance_mm : float or None
        How far a point may be from the mesh; default 0.5 % of the mesh diagonal.
    tolerance_mm : float or None
        Visibility margin (see :func:`~sldv_core.visible_from`).
    engine : {"auto", "vtk", "numpy"}
        Ray casting engine.

    Raises
    ------
    InputError
        A value of the wrong type or out of its range, named as ``PlanOptions.<field>``.

    Examples
    --------
    >>> import dataclasses
    >>> opt = PlanOptions(n_heads=4, standoff_mm=(800, 2500))
    >>> dataclasses.replace(opt, seed=3).seed, opt.standoff_mm
    (3, (800.0, 2500.0))
    >>> PlanOptions(max_incidence_deg=90)
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: PlanOptions.max_incidence_deg must be below 90; got 90
    """

    n_heads: int = 3
    standoff_mm: tuple[float, float] = (1000.0, 3000.0)
    max_incidence_deg: float = 70.0
    ldv_sigma_mm_s: float = 0.2
    input_sigma: float = 2e-3
    seed: int = 0
    n_directions: int = 400
    n_radii: int = 3
    n_grid: int = 300
    max_candidates: int = 400
    n_starts: int = 6
    refine_halvings: int = 4
    max_search_points: int = 400
    max_condition: float = 100.0
    velocity_rms_mm_s: float = 100.0
    on_mesh_tolerance_mm: float | None = None
    tolerance_mm: float | None = None
    engine: str = "auto"

    def __post_init__(self) -> None:
        for name, least in (
            ("n_heads", 3),
            ("n_directions", 1),
            ("n_radii", 1),
            ("n_grid", 0),
            ("max_candidates", 1),
            ("n_starts", 1),
            ("refine_halvings", 0),
            ("max_search_points", 3),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
                why = " (fusion needs three lines of sight per point)" if name == "n_heads" else ""
                raise InputError(f"PlanOptions.{name} must be an integer >= {least}{why}; got {value!r}")
            object.__setattr__(self, name, int(value))
        try:
            s = np.asarray(self.standoff_mm, dtype=float)
        except (TypeError, ValueError):
            s = np.full(1, np.nan)
        if s.shape != (2,) or not np.all(np.isfinite(s)) or not 0 < s[0] <= s[1]:
            raise InputError(
                f"PlanOptions.standoff_mm must be (min, max) with 0 < min <= max, mm; got {self.standoff_mm!r}"
            )
        object.__setattr__(self, "standoff_mm", (float(s[0]), float(s[1])))
        inc = v.non_negative(self.max_incidence_deg, "PlanOptions.max_incidence_deg")
        if inc >= 90:
            raise InputError(f"PlanOptions.max_incidence_deg must be below 90; got {inc:g}")
        checked = {
            "max_incidence_deg": inc,
            "ldv_sigma_mm_s": v.positive(self.ldv_sigma_mm_s, "PlanOptions.ldv_sigma_mm_s"),
            "input_sigma": v.positive(self.input_sigma, "PlanOptions.input_sigma"),
            "seed": v.seed(self.seed, "PlanOptions.seed"),
            "max_condition": v.positive(self.max_condition, "PlanOptions.max_condition"),
            "velocity_rms_mm_s": v.non_negative(self.velocity_rms_mm_s, "PlanOptions.velocity_rms_mm_s"),
        }
        for name in ("on_mesh_tolerance_mm", "tolerance_mm"):
            if getattr(self, name) is not None:
                checked[name] = v.non_negative(getattr(self, name), f"PlanOptions.{name}")
        for name, value in checked.items():  # plain Python numbers, whatever was given
            object.__setattr__(self, name, value)
        v.choice(self.engine, "ray-casting engine", ("auto", "vtk", "numpy"))


# ---------------------------------------------------------------------------- plain words


# ---------------------------------------------------------------------------- inputs
def _mesh_of(geometry_or_mesh):
    if geometry_or_mesh is None:
        return None
    if isinstance(geometry_or_mesh, TriangleMesh):
        return check_mesh(geometry_or_mesh)
    if hasattr(geometry_or_mesh, "mesh") and hasattr(geometry_or_mesh, "nodes"):
        m = geometry_or_mesh.mesh
        return None if m is None else check_mesh(m)
    raise InputError(
        f"geometry_or_mesh must be a TriangleMesh, a Geometry or None; got {type(geometry_or_mesh).__name__}"
    )


def _rooms(room, default) -> np.ndarray:
    if room is None:
        return default[None]
    r = v.as_array(room, "room")
    if r.shape == (6,):
        r = r.reshape(2, 3)
    if r.ndim == 2 and r.shape == (2, 3):
        r = r[None]
    elif r.ndim == 2 and r.shape[1] == 6:
        r = r.reshape(-1, 2, 3)
    if r.ndim != 3 or r.shape[1:] != (2, 3) or len(r) == 0:
        raise InputError(f"room must be a box [[x0, y0, z0], [x1, y1, z1]] or a list of boxes; got shape {r.shape}")
    bad = np.flatnonzero(np.any(r[:, 1] < r[:, 0], axis=1))
    if len(bad):
        raise InputError(f"room box {int(bad[0])} has a max corner below its min corner: {r[bad[0]].tolist()}")
    return r


def _targets(targets):
    if targets is None:
        return None, None
    pts = getattr(targets, "points", targets)
    p = v.as_points(pts, "targets")
    names = [str(n) for n in getattr(targets, "names", [f"T{k + 1}" for k in range(len(p))])]
    if len(names) != len(p):
        raise InputError(f"targets have {len(names)} names for {len(p)} points")
    return p, names


def _existing(existing) -> tuple[list, list]:
    poses, labels = [], []
    for k, item in enumerate(existing or ()):
        pose = getattr(item, "pose", item) if not isinstance(item, Pose) else item
        if pose is None:
            pose = getattr(item, "true_pose", None)
        if pose is None or not hasattr(pose, "rotation") or not hasattr(pose, "translation"):
            raise InputError(
                f"existing[{k}] must be a Pose, a PoseResult or a Placement with a pose; got {type(item).__name__}"
            )
        cov = getattr(pose, "covariance", None)
        poses.append(Pose(pose.rotation, np.asarray(pose.translation, float), cov))
        labels.append(str(getattr(item, "placement_id", f"E{k + 1}")))
    return poses, labels


# ---------------------------------------------------------------------------- the planner
def plan_placements(
    geometry_or_mesh: TriangleMesh | Geometry | None,
    points: ArrayLike,
    normals: ArrayLike | None = None,
    *,
    room: ArrayLike | None = None,
    scanner: Scanner | None = None,
    existing: Sequence = (),
    targets: ArrayLike | TargetSet | None = None,
    point_ids: Sequence[str] | None = None,
    options: PlanOptions | None = None,
    progress: Callable[[str], object] | None = None,
) -> PlacementPlan:
    """Plan head placements: coverage first, then the predicted uncertainty of the fused velocity.

    The arguments are the structure, the points and the fixed parts of the
    set-up; every number that tunes the plan (how many heads, the standoff,
    the incidence limit, the noise figures, the seed, the search effort) is
    in ``options``.

    Parameters
    ----------
    geometry_or_mesh : TriangleMesh, Geometry or None
        The structure; its mesh hides points (ray casting, VTK when installed).
        A Geometry without a mesh, or None, hides nothing.
    points : array_like, shape (n, 3)
        Measurement points, structure frame, mm (on the mesh).
    normals : array_like, shape (n, 3), optional
        Surface normals; default the normal of the nearest triangle. Without
        normals and mesh there is no incidence limit.
    room : array_like, shape (2, 3) or (r, 2, 3), optional
        Axis-aligned box(es) ``[[x0, y0, z0], [x1, y1, z1]]`` (mm) where a
        head may stand. Default: within the largest standoff of the points'
        centre, no lower than the structure's bottom.
    scanner : Scanner, optional
        Default the chen-zhu-2016 preset.
    existing : sequence of Pose, PoseResult or Placement
        Placements already fixed; the planner adds ``options.n_heads - len(existing)``.
    targets : array_like (m, 3), TargetSet or TargetPoints, optional
        Registration targets (any object with ``points`` and ``names`` will
        do): a planned head must see >= 4 of them; its predicted pose
        covariance is the Cramer-Rao bound of the ml estimate from those it
        sees, with ``options.input_sigma``.
    point_ids : sequence of str, optional
        The points' ids (nodes' labels), by which messages name them; else they are named by row.
    options : PlanOptions, optional
        Number of heads, constraints, noise figures, seed and search settings
        (default ``PlanOptions()``).
    progress : callable, optional
        Called with one line of text per stage.

    Returns
    -------
    PlacementPlan
        The heads, what each point sees and the predicted figures.

    Raises
    ------
    InputError
        Bad input, or a room from which the points cannot be seen.
    InputOutOfRangeError
        A standoff too short for the scanner's field of view to reach every point.

    Examples
    --------
    >>> import numpy as np
    >>> from sldv_core.sim import plate_mesh
    >>> mesh = plate_mesh(nx=4, ny=2, clamp_mm=None)
    >>> pts = [[x, y, 0.0] for x in (60.0, 150.0, 240.0) for y in (50.0, 150.0)]
    >>> plan = plan_placements(mesh, pts, room=[[-2000, -2000, 500], [2300, 2200, 2500]],
    ...                        options=PlanOptions(n_directions=120, max_candidates=120, n_starts=2))
    >>> len(plan.heads), plan.coverage, bool(plan.condition_median < 1.25)
    (3, 1.0, True)
    """
    t0 = time.perf_counter()
    opt = PlanOptions() if options is None else options
    if not isinstance(opt, PlanOptions):
        raise InputError(f"options must be a PlanOptions; got {type(opt).__name__}")
    say = progress or (lambda text: None)
    sc = scanner if scanner is not None else Scanner.from_preset("chen-zhu-2016")
    if not isinstance(sc, Scanner):
        raise InputError(f"scanner must be a Scanner; got {type(sc).__name__}")
    n_heads = opt.n_heads
    mesh = _mesh_of(geometry_or_mesh)
    pts = v.as_points(points, "points")
    if len(pts) == 0:
        raise InputError("points is empty: nothing to plan for")
    ids = None if point_ids is None else [str(p) for p in point_ids]
    if ids is not None and len(ids) != len(pts):
        raise InputError(f"point_ids has {len(ids)} ids for {len(pts)} points")

    def named(i: int) -> str:  # by the user's id, or by its row (1-based) when there are none
        return f"point {ids[i]!r}" if ids is not None else f"point in row {i + 1}"

    max_inc, ldv, isig = float(opt.max_incidence_deg), float(opt.ldv_sigma_mm_s), float(opt.input_sigma)
    engine = ray_engine(opt.engine) if mesh is not None else "none"
    s = np.asarray(opt.standoff_mm)
    centre = pts.mean(axis=0)
    radius = float(np.linalg.norm(pts - centre, axis=1).max())
    hfov = ps.half_field_of_view_deg(sc)
    need = radius / math.tan(math.radians(hfov)) if hfov > 0 else math.inf
    if s[1] < need:
        raise InputOutOfRangeError(
            f"standoff_mm ({s[0]:g}, {s[1]:g}) is outside the scanner's range: the points reach {radius:.0f} mm "
            f"from their centre, beyond the scanner's +-{hfov:.1f} deg field of view from {s[1]:g} mm; the "
            f"standoff must reach at least {need:.0f} mm"
        )
    if mesh is not None:
        tol = opt.on_mesh_tolerance_mm
        box = mesh.bounds()  # computed once per mesh
        tol = 5e-3 * float(np.linalg.norm(box[1] - box[0])) if tol is None else float(tol)
        faces, dist = closest_face(mesh, pts, engine=engine)
        far = np.flatnonzero(dist > tol)
        if len(far):
            i = int(far[np.argmax(dist[far])])
            raise InputError(
                f"points not on the mesh: {len(far)} of {len(pts)} are farther than {tol:.3g} mm from "
                f"it (worst: {named(i)} at {pts[i].round(3).tolist()}, {dist[i]:.3g} mm away)"
            )
        nrm = mesh.face_normals(faces) if normals is None else None
    else:
        nrm = None
    if normals is not None:
        nrm = v.as_points(normals, "normals")
        if len(nrm) != len(pts):
            raise InputError(f"normals has {len(nrm)} rows for {len(pts)} points")
        length = np.linalg.norm(nrm, axis=1)
        if np.any(length == 0):
            raise InputError(f"the normal of {named(int(np.argmin(length)))} is the zero vector")
        nrm = nrm / length[:, None]
    t_pts, t_names = _targets(targets)
    fixed_poses, fixed_labels = _existing(existing)
    n_new = n_heads - len(fixed_poses)
    if n_new < 0:
        raise InputError(f"PlanOptions.n_heads is {n_heads} but {len(fixed_poses)} placements are already fixed")
    bounds = mesh.bounds() if mesh is not None else np.stack([pts.min(axis=0), pts.max(axis=0)])
    default_room = np.array(
        [[centre[0] - s[1], centre[1] - s[1], bounds[0, 2]], [centre[0] + s[1], centre[1] + s[1], centre[2] + s[1]]]
    )
    rooms = _rooms(room, default_room)
    ctx = ps.Context(
        scanner=sc,
        mesh=mesh,
        points=pts,
        normals=nrm,
        max_incidence_deg=max_inc,
        max_condition=float(opt.max_condition),
        targets=t_pts,
        input_sigma=isig,
        ldv_sigma_mm_s=ldv,
        velocity_rms_mm_s=float(opt.velocity_rms_mm_s),
        tolerance_mm=opt.tolerance_mm,
        engine=engine if mesh is not None else "auto",
    )
    rng = np.random.default_rng(opt.seed)
    _, u0 = sc.rays(np.zeros((1, 2)))
    fixed_aims = np.array(
        [p.translation + p.rotation.apply(u0[0]) * np.linalg.norm(centre - p.translation) for p in fixed_poses]
    ).reshape(-1, 3)
    fixed_covs = [p.covariance for p in fixed_poses]
    fixed = ps.views_for_poses(ctx, fixed_poses, fixed_aims, fixed_covs)
    diag = {"candidates": 0, "feasible": 0, "starts": 0, "engine": engine, "search_points": len(pts)}
    chosen_views = []
    if n_new:
        # The search runs on a spread subset of many points (the visibility tests dominate its time).
        sub = ps.spread_subset(pts, nrm, int(opt.max_search_points), bounds)
        sctx = (
            ctx if sub is None else dataclasses.replace(ctx, points=pts[sub], normals=None if nrm is None else nrm[sub])
        )
        diag["search_points"] = len(sctx.points)
        sfixed = fixed if sub is None else ps.views_for_poses(sctx, fixed_poses, fixed_aims, fixed_covs)
        fixed_mom = ps.Moments.of(sctx, sfixed, range(len(fixed_poses)))
        say(f"candidates: sampling positions in {len(rooms)} room box(es), standoff {s[0]:g}-{s[1]:g} mm")
        cand = ps.candidates(
            centre,
            (float(s[0]), float(s[1])),
            rooms,
            bounds,
            n_directions=opt.n_directions,
            n_radii=opt.n_radii,
            n_grid=opt.n_grid,
            max_candidates=opt.max_candidates,
            rng=rng,
        )
        diag["candidates"] = len(cand)
        if len(cand) == 0:
            raise InputError(
                f"the room cannot see the points: no position in it lies {s[0]:g}-{s[1]:g} mm from the "
                f"points' centre {centre.round(1).tolist()} (outside the structure)"
            )
        say(f"visibility: {len(cand)} candidate positions x {len(sctx.points)} points ({engine})")
        views = ps.views_at(sctx, cand, np.broadcast_to(centre, cand.shape))
        pool = np.flatnonzero(ps.feasible(sctx, views))
        diag["feasible"] = len(pool)
        if len(pool) == 0:
            extra = " and at least 4 registration targets" if t_pts is not None else ""
            raise InputError(
                f"the room cannot see the points: none of {len(cand)} allowed positions sees any of the "
                f"{len(sctx.points)} points{extra} (inside the scanner's limits, unhidden, within "
                f"{max_inc:g} deg incidence)"
            )
        if len(pool) < n_new:
            raise InputError(f"only {len(pool)} usable positions in the room for {n_new} new heads")
        fixed_dirs = [(p.translation - centre) / np.linalg.norm(p.translation - centre) for p in fixed_poses]
        starts = [ps.spread_start(views, pool, centre, n_new, fixed_dirs)]
        for _ in range(max(opt.n_starts - 1, 0)):
            starts.append([int(j) for j in rng.choice(pool, n_new, replace=False)])
        diag["starts"] = len(starts)
        say(f"search: exchange over {len(pool)} usable positions from {len(starts)} starts")
        best, best_score = None, None
        for st in starts:
            sel, _ = ps.exchange(sctx, views, fixed_mom, st, pool, key="seen")
            sel, sc_ = ps.exchange(sctx, views, fixed_mom, sel, pool, key="sigma")
            if best is None or ps.better(sc_, best_score):
                best, best_score = sel, sc_
        chosen_views = [views.take([j]) for j in best]
        say("refinement: local pattern search on each new position")
        standoff = (float(s[0]), float(s[1]))
        step = 0.25 * (s[0] + s[1]) * math.sqrt(4 * math.pi / max(opt.n_directions, 1))
        chosen_views = ps.refine(
            sctx, fixed_mom, chosen_views, centre, standoff, rooms, bounds, step, opt.refine_halvings
        )
        if sub is not None:
            say(f"refinement on all {len(pts)} points")
            chosen_views = [ps.views_for_poses(ctx, vw.poses, vw.aims) for vw in chosen_views]
            chosen_views = ps.refine(
                ctx,
                ps.Moments.of(ctx, fixed, range(len(fixed_poses))),
                chosen_views,
                centre,
                standoff,
                rooms,
                bounds,
                step / 2**opt.refine_halvings,
                0,
            )
    all_views = ps.Views.concat([fixed] + chosen_views)
    mom = ps.Moments.of(ctx, all_views, range(len(all_views.poses)))
    covered, cond, cov, sigma = ps.evaluate(ctx, mom)
    cov = np.where(covered[:, None, None], cov, np.nan)
    heads = []
    labels = fixed_labels + [f"H{len(fixed_labels) + k + 1}" for k in range(n_new)]
    for k, label in enumerate(labels):
        seen_t = all_views.targets_seen[k]
        x = np.concatenate([all_views.inputs[k][all_views.ok[k]], all_views.target_inputs[k]])
        rng_in = np.stack([x.min(axis=0), x.max(axis=0)], axis=1) if len(x) else np.full((2, 2), np.nan)
        pose = all_views.poses[k]
        heads.append(
            HeadPlan(
                label=label,
                position_mm=pose.translation.copy(),
                aim_mm=all_views.aims[k].copy(),
                pose=Pose(pose.rotation, pose.translation, all_views.pose_cov[k]),
                existing=k < len(fixed_poses),
                targets=[t_names[i] for i in seen_t] if t_names else [],
                input_range=rng_in,
                n_points_seen=int(all_views.ok[k].sum()),
            )
        )
    cc = cond[covered]
    diag.update(evaluated=ctx.n_evaluated, seconds=time.perf_counter() - t0)
    plan = PlacementPlan(
        heads=heads,
        points=pts,
        seen=all_views.ok.T.copy(),
        incidence_deg=all_views.incidence.T.copy(),
        condition=cond,
        covered=covered,
        covariance=cov,
        sigma_mm_s=sigma,
        coverage=float(covered.mean()),
        condition_median=float(np.median(cc)) if len(cc) else math.nan,
        condition_max=float(cc.max()) if len(cc) else math.nan,
        structure_bounds=bounds,
        max_incidence_deg=max_inc,
        diagnostics=diag,
    )
    say(f"done: coverage {100 * plan.coverage:.1f} %, condition median {plan.condition_median:.3f}")
    return plan
