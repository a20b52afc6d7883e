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

Picking uses a cell picker (the hardware picker returns NaN under Mesa) with a
``vtkStaticCellLocator`` of the structure, built once per mesh. A change draws
one frame: the actors are made once and then only their datasets change, and
a click's frame is the one the camera style draws anyway when the button is
released (``benchmarks/plugin_registration.py`` times it against one bare
render + one pick + one pose).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pyvista as pv
from scipy.spatial import cKDTree
from vtkmodules.vtkCommonCore import vtkStringArray
from vtkmodules.vtkCommonDataModel import vtkStaticCellLocator
from vtkmodules.vtkRenderingCore import vtkCellPicker

from sldv_core import Campaign, InputError, PoseResult, Scanner, SLDVError, TargetSet, estimate_pose, read_targets
from sldv_core.pose import PoseOptions
from sldv_vtk import (
    LOS_GRAZING,
    LOS_HIDDEN,
    LOS_VISIBLE,
    head_polydata,
    lines_of_sight_polydata,
    position_ellipsoid_polydata,
)

from .rig_view import nice_factor
from .scene import (
    AXIS_COLORS,
    ELLIPSOID_COLOR,
    GRAZING_COLOR,
    HIDDEN_COLOR,
    LINE_COLOR,
    TARGET_COLOR,
    WARNING_COLOR,
)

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
        self._locator: _StructureLocator | None = None
        self._picker_locator: _StructureLocator | None = None  # the one the picker has
        if self._actor is not None:
            self._picker.PickFromListOn()
            self._picker.AddPickList(self._actor)
            previous = getattr(component, "registration", None)  # a registration before this one: its locator
            self._locator = getattr(previous, "_locator", None)
            self._locate()
        self._view = _RegistrationView(self.plotter, component)
        self._points: list[np.ndarray] = []
        self._inputs: list[np.ndarray] = []
        self._labels: list[str] = []
        self.result: PoseResult | None = None
        self.status = ""
        self.message = ""
        #: What the status line asks for next, before the target's number (the beam drive changes it).
        self.next_step = "click target"
        self._press = None
        self._observers: list[tuple[object, int]] = []  # (VTK object, observer id), removed by detach
        # A click's release: the camera style's own release handler renders (it ends a rotation).
        # The registration updates the scene before it and renders only if it did not: one frame.
        self._in_release = False
        self._frames = 0  # frames the render window has drawn (its EndEvent)
        self._frame_wanted: int | None = None  # the frame count when a render was put off
        iren = self.plotter.iren
        if iren is not None:
            self._observe(self.plotter.render_window, "EndEvent", self._on_frame)
            # pyvista's style catches the button events and invokes its own observers (pyvista issue 4976)
            style = iren.style
            target = style if style is not None and style.HasObserver("LeftButtonReleaseEvent") else iren.interactor
            self._observe(target, "LeftButtonPressEvent", self._on_press)
            self._observe(target, "LeftButtonReleaseEvent", self._on_release, 1.0)  # before the style's
            self._observe(target, "LeftButtonReleaseEvent", self._after_release, -1.0)  # after it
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
    def _observe(self, obj, event: str, call, priority: float = 0.0) -> None:
        if obj is not None:
            self._observers.append((obj, obj.AddObserver(event, call, priority)))

    def _on_frame(self, *_):
        self._frames += 1

    def _on_press(self, *_):
        self._press = self.plotter.iren.interactor.GetEventPosition()

    def _on_release(self, *_):
        pos = self.plotter.iren.interactor.GetEventPosition()
        press, self._press = self._press, None
        if press is None or max(abs(pos[0] - press[0]), abs(pos[1] - press[1])) > CLICK_PIXELS:
            return  # a drag: the camera turned
        self._in_release = True
        try:
            self.click(pos[0], pos[1])
        except Exception as exc:  # never out of the event loop: say it
            self._say(f"click not recorded: {exc}")
        finally:
            self._in_release = False

    def _after_release(self, *_):
        wanted, self._frame_wanted = self._frame_wanted, None
        if wanted is not None and self._frames == wanted:  # the style drew no frame after the change
            self.plotter.render()

    def _render(self) -> None:
        """Render, or within a click's release leave it to the frame the camera style draws next."""
        if self._in_release:
            self._frame_wanted = self._frames
        else:
            self.plotter.render()

    def _locate(self) -> None:
        """Give the picker a cell locator of the picked mesh, built once per mesh (again only if it changed)."""
        data = self._actor.GetMapper().GetInput()
        if data is None:
            return
        if self._locator is None or not self._locator.serves(data):
            self._locator = _StructureLocator(data)
        if self._picker_locator is not self._locator:
            self._picker.RemoveAllLocators()
            self._picker.AddLocator(self._locator.locator)
            self._picker_locator = self._locator

    def click(self, x: int, y: int) -> bool:
        """A click at display pixel ``(x, y)`` (VTK's origin: lower left); True when a target was added."""
        if self._actor is not None:
            self._locate()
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

    def set_next_step(self, text: str) -> None:
        """What the status line asks for before a pose (default ``"click target"``, then the target's number)."""
        self.next_step = str(text)
        self.status = self._status_text()
        self._view.set_status(self.status)

    def add_recorded(self, name: str, point, inputs) -> bool:
        """Add a known target as it was recorded: its name, structure point (mm) and inputs, no snap, no source."""
        p = np.asarray(point, dtype=float).reshape(3)
        x = np.asarray(inputs, dtype=float).reshape(2)
        if not (np.isfinite(p).all() and np.isfinite(x).all()):
            self._say(f"{name} not recorded: point {p.tolist()} and inputs {x.tolist()} must be finite")
            return False
        if str(name) in self._labels:
            self._say(f"{name} is already a target (undo with u)")
            return False
        self._points.append(p)
        self._inputs.append(x)
        self._labels.append(str(name))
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
            return f"{n} target{'s' if n != 1 else ''}: need {MIN_TARGETS}; {self.next_step} {n + 1}"
        res = self.result
        keep = ~np.asarray(res.outlier, dtype=bool)
        rms = float(np.sqrt(np.mean(np.asarray(res.residual_mm)[keep] ** 2))) if keep.any() else float("nan")
        text = f"{n} targets: rms {rms:.2f} mm"
        aside = [f"{nm} set aside at {s:.0f} sigma" for nm, s, o in zip(res.names, res.outlier_sigma, res.outlier) if o]
        if aside:
            text += "; " + ", ".join(aside)
        return text

    def _refresh(self) -> None:
        """Pose, drawing and status after a change: the actors' data change in place, then one render."""
        self._estimate()
        self.status = self._status_text()
        self._view.draw(self._points, self._labels, self.result, self.targets if self.result is not None else None)
        self._view.set_status(self.status)
        if self.on_change is not None:
            self.on_change(self)
        self._render()

    def _say(self, text: str) -> None:
        """A note in the status line after what is next (no target recorded)."""
        self.status = f"{self._status_text()} | {text}"
        self._view.set_status(self.status)
        self._render()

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
        for obj, obs in self._observers:
            obj.RemoveObserver(obs)
        self._observers = []


# -------------------------------------------------------------------- picking and drawing, this module only
class _StructureLocator:
    """A ``vtkStaticCellLocator`` of the picked mesh: the cell picker then searches a few cells, not all.

    Without one, vtkCellPicker tests every cell of the mesh on each click (5 ms at 50 000
    triangles, 115 ms at 1e6); with it, a fraction of a millisecond. Built once per mesh:
    :meth:`serves` says whether it still describes ``data`` (same object, not modified since).
    """

    def __init__(self, data) -> None:
        self.locator = vtkStaticCellLocator()
        self.locator.SetDataSet(data)
        self.locator.BuildLocator()
        self._address = data.GetAddressAsString("")
        self._mtime = data.GetMTime()

    def serves(self, data) -> bool:
        return data.GetAddressAsString("") == self._address and data.GetMTime() <= self._mtime


def _marker_data(points, labels) -> pv.PolyData:
    """Points (as vertices) with their texts as the string array ``labels``, as ``add_point_labels`` makes them."""
    data = pv.PolyData(np.asarray(points, dtype=float).reshape(-1, 3))
    texts = vtkStringArray()
    texts.SetName("labels")
    for text in labels:
        texts.InsertNextValue(str(text))
    data.GetPointData().AddArray(texts)
    return data


class _RegistrationView:
    """The registration's actors: made on first use, then only their datasets change (no rebuild, no render).

    They look as ``plotter.sldv.add_heads({"reg": result}, legend=False, labels=False)``,
    ``add_lines_of_sight(result, points, name="sldv lines reg")`` and ``add_targets(result,
    targets=...)`` draw them, under the same names, plus the picks (blue, before a pose)
    and the status line. Rebuilding them on every click took most of a click: every
    ``add_*`` of pyvista renders, and each rebuilt actor is set up anew.
    """

    def __init__(self, plotter, component) -> None:
        self.plotter = plotter
        self.component = component
        self._data: dict[str, pv.DataSet] = {}  # name -> the dataset its actor draws, updated in place
        self._actors: dict[str, list[tuple[str, object]]] = {}  # name -> [(actor name, actor)]
        self._status = None

    # ---------------------------------------------------------------- showing and hiding by name
    def _show(self, name: str) -> None:
        for actor_name, actor in self._actors[name]:
            if self.plotter.actors.get(actor_name) is not actor:
                self.plotter.add_actor(actor, name=actor_name, reset_camera=False, pickable=False, render=False)

    def _hide(self, name: str) -> None:
        for actor_name, actor in self._actors.get(name, ()):
            if self.plotter.actors.get(actor_name) is actor:
                self.plotter.remove_actor(actor_name, reset_camera=False, render=False)

    def _refill(self, name: str, new: pv.DataSet, *, same_cells: bool = False) -> None:
        """The dataset of ``name`` takes ``new``'s content: only its points when the cells are the same."""
        data = self._data[name]
        if same_cells:
            data.points[:] = new.points  # written into the existing point array
            data.GetPoints().Modified()
        else:
            data.copy_from(new, deep=True)
        data.Modified()

    # ---------------------------------------------------------------- the drawings
    def _markers(self, name: str, points, labels, **style) -> None:
        new = _marker_data(points, labels)
        if name in self._data:
            self._refill(name, new)
            self._show(name)
            return
        self.plotter.add_point_labels(
            new,
            "labels",
            font_size=12,
            render_points_as_spheres=True,
            shape=None,
            always_visible=True,
            name=name,
            pickable=False,
            reset_camera=False,
            render=False,
            **style,
        )
        self._data[name] = new
        self._actors[name] = [
            (f"{name}-{part}", self.plotter.actors[f"{name}-{part}"]) for part in ("points", "labels")
        ]

    def _mesh(self, name: str, new: pv.DataSet, *, same_cells: bool = False, **style) -> None:
        if name in self._data:
            self._refill(name, new, same_cells=same_cells)
            self._show(name)
            return
        actor = self.plotter.add_mesh(new, name=name, pickable=False, reset_camera=False, render=False, **style)
        self._data[name] = actor.mapper.dataset  # what the mapper's pipeline starts from
        self._actors[name] = [(name, actor)]

    def draw(self, points: list, labels: list, result: PoseResult | None, targets: TargetSet | None) -> None:
        """The picks; with a pose, the head, its ellipsoid, its lines of sight and the targets' residuals."""
        if points:
            # Under the residuals' markers once there is a pose (as before), only their labels make way.
            self._markers("sldv picks", points, labels, point_size=10, point_color="blue", text_color="blue")
            if result is not None:
                self._hide_part("sldv picks", "labels")
        else:
            self._hide("sldv picks")
        if result is None:
            for name in ("sldv head reg", "sldv head reg ellipsoid", *_LINE_NAMES, *_TARGET_NAMES):
                self._hide(name)
            return
        self._head(result)
        self._lines(result, targets.points)
        self._targets(result, targets.points)

    def _hide_part(self, name: str, part: str) -> None:
        actor_name = f"{name}-{part}"
        if self.plotter.actors.get(actor_name) is not None:
            self.plotter.remove_actor(actor_name, reset_camera=False, render=False)

    def _head(self, result: PoseResult) -> None:
        size = max(10.0, 0.08 * self.component.size_mm)  # as add_heads sizes it
        glyph = pv.wrap(head_polydata(result, size_mm=size))
        self._mesh(
            "sldv head reg",
            glyph,
            same_cells=True,
            scalars="part",
            cmap=["#404040", *AXIS_COLORS],
            clim=(0, 3),
            show_scalar_bar=False,
            line_width=4,
        )
        cov = getattr(result, "covariance", None)
        ell = None
        if cov is not None:
            w = np.linalg.eigvalsh(np.asarray(cov, float)[3:, 3:])
            largest = 2.8 * math.sqrt(max(float(w[-1]), 0.0))
            exaggeration = nice_factor(0.33 * size / largest) if largest > 0 else 1.0
            ell = position_ellipsoid_polydata(result, confidence=0.95, exaggeration=exaggeration)
        if ell is None:
            self._hide("sldv head reg ellipsoid")
        else:
            self._mesh("sldv head reg ellipsoid", pv.wrap(ell), same_cells=True, color=ELLIPSOID_COLOR, opacity=0.45)

    def _lines(self, result: PoseResult, points: np.ndarray) -> None:
        los = pv.wrap(lines_of_sight_polydata(result.translation, points))
        for (state, color), name in zip(_LINE_STATES, _LINE_NAMES):
            sel = np.flatnonzero(los.cell_data["state"] == state)
            if sel.size:
                self._mesh(name, los.extract_cells(sel), color=color, line_width=1.5, scalars=None)
            else:
                self._hide(name)

    def _targets(self, result: PoseResult, points: np.ndarray) -> None:
        out = np.asarray(result.outlier, dtype=bool)
        texts = [
            f"{n}: {r:.2f} mm" + (" OUTLIER" if o else "") for n, r, o in zip(result.names, result.residual_mm, out)
        ]
        for flag, color, name in ((False, TARGET_COLOR, _TARGET_NAMES[0]), (True, WARNING_COLOR, _TARGET_NAMES[1])):
            sel = np.flatnonzero(out == flag)
            if sel.size:
                self._markers(
                    name, points[sel], [texts[i] for i in sel], point_size=12, point_color=color, text_color=color
                )
            else:
                self._hide(name)

    def set_status(self, text: str) -> None:
        """The status line (upper left), its text replaced in place."""
        if self._status is None:
            self._status = self.plotter.add_text(
                text, position="upper_left", font_size=11, color="black", name=STATUS_NAME, render=False
            )
        else:
            self._status.set_text("upper_left", text)
            if self.plotter.actors.get(STATUS_NAME) is not self._status:
                self.plotter.add_actor(self._status, name=STATUS_NAME, reset_camera=False, pickable=False, render=False)


_LINE_STATES = ((LOS_VISIBLE, LINE_COLOR), (LOS_HIDDEN, HIDDEN_COLOR), (LOS_GRAZING, GRAZING_COLOR))
_LINE_NAMES = ("sldv lines reg visible", "sldv lines reg hidden", "sldv lines reg grazing")
_TARGET_NAMES = ("sldv targets ok", "sldv targets outlier")
