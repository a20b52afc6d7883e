"""Interactive registration: click targets on the structure, get the head pose live.

``reg = plotter.sldv.register(scanner, inputs=SOURCE)``: every left click on
the structure's surface (a press and release within a few pixels; a drag
still turns the camera) adds the picked surface point as the next target,
snapped to the nearest named node when the geometry has node ids. SOURCE
gives the scanner inputs that hit each target:

- an (n, 2) array, taken in pick order;
- a ``TargetSet`` (or a CSV path for ``read_targets``), its inputs in order
  (and its names, unless ``names`` is given);
- a callable returning the current mirror inputs, e.g. the Modbus
  controller's mirror feedback: aim the laser at the physical target with the
  controller's own means, click the same spot on the mesh.

From the 4th target on the pose (``estimate_pose``, method ``ml``) is computed
and drawn after every change: the head, its lines of sight to the targets and
each target's residual, outliers in the warning colour. The ``u`` key undoes
the last target. A status line always says what comes next. Nothing that goes
wrong (a click on the background, no inputs, a feedback source that raises)
records a target or raises out of the event loop: it is said in the status line.

Picking uses a cell picker (the hardware picker returns NaN under Mesa).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from vtkmodules.vtkRenderingCore import vtkCellPicker

from sldv_core import Campaign, InputError, PoseResult, Scanner, SLDVError, TargetSet, estimate_pose, read_targets
from sldv_core.pose import PoseOptions

__all__ = ["Registration", "CLICK_PIXELS", "MIN_TARGETS"]

#: A press and release closer than this (pixels) is a click, not a camera drag.
CLICK_PIXELS = 4
#: Targets needed for a pose.
MIN_TARGETS = 4
STATUS_NAME = "sldv status"


class Registration:
    """The state of one interactive registration (made by ``plotter.sldv.register``).

    Parameters
    ----------
    component : SLDVPlotter
        ``plotter.sldv``, with the structure drawn (:meth:`add_structure`).
    scanner : sldv_core.Scanner
    inputs : (n, 2) array_like, TargetSet, str or Path (a targets CSV), or callable
        Where each target's scanner inputs come from (see the module text).
    names : list of str, optional
        Target names in pick order (default: the TargetSet's names, the
        snapped node id, or ``T1``, ``T2``...).
    on_change : callable, optional
        Called with this registration after every change (add, undo).
    input_sigma : float, optional
        Passed to ``estimate_pose`` (scanner input noise); estimated otherwise.
    snap_tolerance_mm : float, optional
        Largest distance from the click to a named node for the snap;
        default 3 % of the structure's diagonal.
    """

    def __init__(
        self,
        component,
        scanner: Scanner,
        *,
        inputs=None,
        names=None,
        on_change=None,
        input_sigma: float | None = None,
        snap_tolerance_mm: float | None = None,
        method: str = "ml",
    ):
        if not isinstance(scanner, Scanner):
            raise InputError(f"scanner must be a sldv_core.Scanner; got {type(scanner).__name__}")
        if component.structure is None or component.structure.n_cells == 0:
            raise InputError("registration needs the structure drawn first: plotter.sldv.add_structure(mesh)")
        if component.structure.n_faces == 0:  # points or a wireframe: nothing to click on
            raise InputError(
                f"the structure has no faces to click on ({component.structure.n_points} points, "
                f"{component.structure.n_lines} lines): registration needs a surface mesh"
            )
        self.component = component
        self.plotter = component.plotter
        self.scanner = scanner
        self.method = method
        self.input_sigma = input_sigma
        self.on_change = on_change
        self._names = None if names is None else [str(n) for n in names]
        self._source, self._fixed_inputs = None, None
        if isinstance(inputs, (str, os.PathLike)):
            inputs = read_targets(Path(inputs))
        if isinstance(inputs, TargetSet):
            self._fixed_inputs = np.asarray(inputs.inputs, dtype=float)
            if self._names is None:
                self._names = list(inputs.names)
        elif callable(inputs):
            self._source = inputs
        elif inputs is not None:
            try:
                arr = np.asarray(inputs, dtype=float)
            except (TypeError, ValueError):
                raise InputError("inputs must be an (n, 2) array, a TargetSet, a CSV path or a callable") from None
            if arr.ndim != 2 or arr.shape[1] != 2 or not np.isfinite(arr).all():
                raise InputError(f"inputs must be a finite (n, 2) array of scanner inputs; got shape {arr.shape}")
            self._fixed_inputs = arr
        structure = component.structure
        self._tree = None
        if component.node_ids is not None and len(component.node_ids) == structure.n_points:
            self._tree = cKDTree(np.asarray(structure.points, dtype=float))
        self.snap_tolerance_mm = float(snap_tolerance_mm) if snap_tolerance_mm is not None else 0.03 * component.size_mm
        self._actor = self.plotter.actors.get("sldv structure")
        self._picker = vtkCellPicker()
        self._picker.SetTolerance(0.0005)
        if self._actor is not None:
            self._picker.PickFromListOn()
            self._picker.AddPickList(self._actor)
        self._points: list[np.ndarray] = []
        self._inputs: list[np.ndarray] = []
        self._labels: list[str] = []
        self.result: PoseResult | None = None
        self.status = ""
        self.message = ""
        self._press = None
        self._observers = []
        iren = self.plotter.iren
        if iren is not None:
            for event, call in (("LeftButtonPressEvent", self._on_press), ("LeftButtonReleaseEvent", self._on_release)):
                obs = iren.add_observer(event, call)
                # pyvista puts some release observers on the interactor style: remember where each one went.
                self._observers.append((obs, obs in getattr(iren, "_observers", {})))
            self.plotter.add_key_event("u", self.undo)
        self._refresh()

    # ---------------------------------------------------------------- public state
    @property
    def targets(self) -> TargetSet:
        """The targets so far (names, structure points in mm, scanner inputs)."""
        return TargetSet(
            list(self._labels),
            np.array(self._points, dtype=float).reshape(-1, 3),
            np.array(self._inputs, dtype=float).reshape(-1, 2),
        )

    def __len__(self) -> int:
        return len(self._points)

    # ---------------------------------------------------------------- events
    def _on_press(self, *_):
        self._press = self.plotter.iren.interactor.GetEventPosition()

    def _on_release(self, *_):
        pos = self.plotter.iren.interactor.GetEventPosition()
        press, self._press = self._press, None
        if press is None or max(abs(pos[0] - press[0]), abs(pos[1] - press[1])) > CLICK_PIXELS:
            return  # a drag: the camera turned
        try:
            self.click(pos[0], pos[1])
        except Exception as exc:  # never out of the event loop: say it
            self._say(f"click not recorded: {exc}")

    def click(self, x: int, y: int) -> bool:
        """A click at display pixel ``(x, y)`` (VTK's origin: lower left); True when a target was added."""
        if not self._picker.Pick(float(x), float(y), 0.0, self.plotter.renderer):
            self._say("click on the structure's surface (the background adds nothing)")
            return False
        if self._actor is not None and self._picker.GetActor() is not self._actor:
            self._say("click on the structure's surface (the background adds nothing)")
            return False
        p = np.array(self._picker.GetPickPosition(), dtype=float)
        if not np.isfinite(p).all():
            self._say("the pick gave no position: click again")
            return False
        return self.add_point(p)

    def add_point(self, point) -> bool:
        """Add the target at structure point ``point`` (mm), with the next inputs from the source."""
        p = np.asarray(point, dtype=float).reshape(3)
        label = None
        if self._tree is not None:
            d, i = self._tree.query(p)
            if d <= self.snap_tolerance_mm:
                p = np.asarray(self.component.structure.points[i], dtype=float)
                label = str(self.component.node_ids[i])
        k = len(self._points)
        inputs = self._next_inputs(k)
        if inputs is None:
            return False
        if self._names is not None:
            if k >= len(self._names):
                self._say(f"no name for target {k + 1}: the names list has {len(self._names)}")
                return False
            label = self._names[k]
        elif label is None:
            label = f"T{k + 1}"
        if label in self._labels:
            self._say(f"{label} is already a target (undo with u)")
            return False
        self._points.append(p)
        self._inputs.append(inputs)
        self._labels.append(label)
        self._refresh()
        return True

    def _next_inputs(self, k: int):
        if self._source is not None:
            try:
                value = self._source()
            except SLDVError as exc:
                self._say(f"no inputs for target {k + 1}: the feedback source failed ({type(exc).__name__}: {exc})")
                return None
            arr = np.asarray(value, dtype=float).reshape(-1)
            if arr.shape != (2,) or not np.isfinite(arr).all():
                self._say(f"no inputs for target {k + 1}: the feedback source gave {value!r}, not 2 numbers")
                return None
            return arr
        if self._fixed_inputs is None:
            self._say("no inputs known: give register(..., inputs=array, TargetSet or feedback callable)")
            return None
        if k >= len(self._fixed_inputs):
            self._say(f"no inputs for target {k + 1}: the input list has {len(self._fixed_inputs)} rows")
            return None
        return self._fixed_inputs[k].copy()

    def undo(self) -> bool:
        """Remove the last target (also the ``u`` key); False when there is none."""
        if not self._points:
            self._say("nothing to undo")
            return False
        for seq in (self._points, self._inputs, self._labels):
            seq.pop()
        self._refresh()
        return True

    # ---------------------------------------------------------------- pose and drawing
    def _estimate(self) -> None:
        self.result = None
        self.message = ""
        if len(self._points) < MIN_TARGETS:
            return
        t = self.targets
        try:
            options = PoseOptions(input_sigma=self.input_sigma)
            self.result = estimate_pose(
                self.scanner, t.points, t.inputs, names=t.names, method=self.method, options=options
            )
        except SLDVError as exc:
            self.message = f"pose failed: {exc}"

    def _status_text(self) -> str:
        n = len(self._points)
        if self.message:
            return f"{n} targets: {self.message}"
        if n < MIN_TARGETS:
            return f"{n} target{'s' if n != 1 else ''}: need {MIN_TARGETS}; click target {n + 1}"
        res = self.result
        keep = ~np.asarray(res.outlier, dtype=bool)
        rms = float(np.sqrt(np.mean(np.asarray(res.residual_mm)[keep] ** 2))) if keep.any() else float("nan")
        text = f"{n} targets: rms {rms:.2f} mm"
        aside = [f"{nm} set aside at {s:.0f} sigma" for nm, s, o in zip(res.names, res.outlier_sigma, res.outlier) if o]
        if aside:
            text += "; " + ", ".join(aside)
        return text

    def _refresh(self) -> None:
        self._estimate()
        plotter, comp = self.plotter, self.component
        if self._points:
            pts = np.array(self._points)
            plotter.add_point_labels(
                pts,
                list(self._labels),
                font_size=12,
                point_size=10,
                point_color="blue",
                text_color="blue",
                render_points_as_spheres=True,
                shape=None,
                always_visible=True,
                name="sldv picks",
                pickable=False,
            )
        else:
            plotter.remove_actor("sldv picks-labels", render=False)
        if self.result is None:  # (with a pose, the calls below replace their actors by name)
            for name in [
                n for n in plotter.actors if n.startswith(("sldv head reg", "sldv lines reg", "sldv targets"))
            ]:
                plotter.remove_actor(name, render=False)
        else:
            plotter.remove_actor("sldv picks-labels", render=False)  # the targets with residuals replace the picks
            comp.add_heads({"reg": self.result}, prefix="sldv head", legend=False, labels=False)  # speed: no label
            comp.add_lines_of_sight(self.result, self.targets.points, name="sldv lines reg")
            comp.add_targets(self.result, targets=self.targets)
        self.status = self._status_text()
        plotter.add_text(self.status, position="upper_left", font_size=11, color="black", name=STATUS_NAME)
        if self.on_change is not None:
            self.on_change(self)
        plotter.render()

    def _say(self, text: str) -> None:
        """A note in the status line after what is next (no target recorded)."""
        self.status = f"{self._status_text()} | {text}"
        self.plotter.add_text(self.status, position="upper_left", font_size=11, color="black", name=STATUS_NAME)
        self.plotter.render()

    # ---------------------------------------------------------------- the campaign
    def save(self, campaign: Campaign, placement_id: str | None = None) -> str:
        """Store the targets and the pose as a placement (new, or the pose of an existing one); returns its id."""
        if not isinstance(campaign, Campaign):
            raise InputError(f"save needs a sldv_core.Campaign; got {type(campaign).__name__}")
        if self.result is None:
            raise InputError(f"no pose yet ({len(self)} targets; need {MIN_TARGETS}): nothing to save")
        if placement_id is not None and str(placement_id) in campaign.placements:
            campaign.set_pose(str(placement_id), self.result)
            return str(placement_id)
        return campaign.add_placement(self.scanner, targets=self.targets, pose=self.result, placement_id=placement_id)

    def detach(self) -> None:
        """Stop listening to clicks (the plotter closes or a new registration starts)."""
        iren = self.plotter.iren
        for obs, on_interactor in self._observers:
            if iren is None:
                break
            if on_interactor:
                iren.remove_observer(obs)
            elif getattr(iren, "style", None) is not None:
                iren.style.RemoveObserver(obs)
        self._observers = []
