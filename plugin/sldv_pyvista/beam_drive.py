"""Drive the beam from the window: the arrow keys jog the mirrors, a click aims, Enter records a target.

``BeamDrive(plotter, controller, scanner, pose=..., targets=...)`` on a plotter
that shows the structure (``plotter.sldv.add_structure``). The commands go
to the controller through :class:`sldv_core.modbus.ScannerController`
(``mirror_x_command``/``mirror_y_command`` of its register map), so any
controller that follows the map can be driven.

Keys (shown in the window, upper right):

- Left / Right: mirror X command - / + one coarse step; Down / Up: mirror Y - / +;
- Shift + an arrow: the fine step;
- Return (or keypad Enter): record the next known target at the settled mirror
  feedback (``sldv_core.modbus.runner.record_targets``: readings with the settled
  bit, averaged);
- a left click on the structure (press and release within 4 pixels): aim the beam
  at that point (``sldv_core.aiming.aim`` with the head's pose), once there is a pose.

pyvista's own Up / Down keys (camera zoom) are taken over: the mouse wheel still zooms.
With a pose, the red dot where the beam hits the structure (a ray from the mirror
along the beam, cast on a ``vtkStaticCellLocator`` of the structure) follows the
mirror feedback: after each command and on a timer while the mirrors settle. Nothing
that goes wrong (a controller that does not answer, a click off the structure, a
point outside the scanner's limits) escapes the event loop: it is said in the drive's
status line and nothing is commanded or recorded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sldv_core import InputError, SLDVError, TargetSet
from sldv_core.cli import positive

__all__ = ["BeamDrive", "DriveOptions", "KEYS_HELP", "add_drive_arguments", "drive_options", "read_known_targets"]

#: What the keys do, as the window and ``--help`` show it.
KEYS_HELP = "arrows: jog mirrors (shift: fine)  |  click: aim beam there (needs a pose)  |  Enter: record next target"
_ARROWS = {"Left": (-1, 0), "Right": (1, 0), "Down": (0, -1), "Up": (0, 1)}
_CLICK_PIXELS = 4
DOT_NAME, STATUS_NAME = "sldv beam dot", "sldv drive status"


@dataclass(frozen=True)
class DriveOptions:
    """Steps and timing of :class:`BeamDrive`.

    Parameters
    ----------
    coarse_step : float
        Mirror command step of an arrow key, in the scanner's input unit (V).
    fine_step : float
        Step of Shift + an arrow key.
    samples : int
        Settled feedback readings averaged when a target is recorded.
    settle_timeout_s : float
        Longest wait for the settled bit when recording.
    period_ms : int
        Feedback refresh period of the live dot, ms (0: only after a command).

    Examples
    --------
    >>> DriveOptions(coarse_step=0.2).fine_step
    0.01
    """

    coarse_step: float = 0.1
    fine_step: float = 0.01
    samples: int = 5
    settle_timeout_s: float = 5.0
    period_ms: int = 200

    def __post_init__(self):
        for name in ("coarse_step", "fine_step", "settle_timeout_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"DriveOptions.{name} must be a positive number; got {value!r}")
        if int(self.samples) < 1:
            raise InputError(f"DriveOptions.samples must be at least 1; got {self.samples!r}")


def add_drive_arguments(p) -> None:
    """The drive's command-line options (``sldv register``, ``sldv view``): steps and the known targets."""
    g = p.add_argument_group("driving the beam (with --controller)", KEYS_HELP)
    g.add_argument(
        "--jog-step", type=positive("V"), default=0.1, metavar="V", help="arrow key mirror step (%(type)s; default 0.1)"
    )
    g.add_argument(
        "--fine-step", type=positive("V"), default=0.01, metavar="V", help="shift+arrow step (%(type)s; default 0.01)"
    )
    g.add_argument(
        "--targets",
        metavar="FILE.csv",
        help="known targets (name,x,y,z, as for register-targets): Enter records the next one",
    )


def drive_options(args) -> DriveOptions:
    """DriveOptions from the parsed ``--jog-step`` / ``--fine-step`` (one-line errors naming the option)."""
    for opt, value in (("--jog-step", args.jog_step), ("--fine-step", args.fine_step)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(f"{opt} must be a positive number of volts; got {value:g}")
    return DriveOptions(coarse_step=args.jog_step, fine_step=args.fine_step)


def read_known_targets(path) -> TargetSet:
    """The known targets of a ``name,x,y,z`` CSV (as ``sldv register-targets --targets`` reads), inputs NaN."""
    from sldv_core.cli.register_targets import read_target_names

    rows = read_target_names(path)
    if not rows:
        raise InputError(f"{path}: no target in the file")
    try:
        points = np.array([[float(c) for c in r[1:4]] for r in rows], dtype=float)
    except ValueError as exc:
        raise InputError(f"{path}: target coordinates must be numbers (mm): {exc}") from None
    names = [r[0].strip() for r in rows]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"{path}: target {twice[0]!r} is listed twice")
    return TargetSet(names, points, np.full((len(names), 2), np.nan))


class BeamDrive:
    """Jog, aim and record with the controller from a plotter's window.

    Parameters
    ----------
    plotter : pyvista.Plotter
        Shows the structure (``plotter.sldv.add_structure``).
    controller : sldv_core.modbus.ScannerController
        Connected.
    scanner : sldv_core.Scanner or None
        The head's scanner model (limits, aiming, the beam's ray); None: the
        keys jog unclipped, no dot, no click-to-aim.
    pose : Pose, PoseResult or callable, optional
        The head's pose, or a callable returning it or None (the registration's
        live result). Without one, the keys jog but the dot and the click wait for it.
    targets : TargetSet, optional
        Known targets: Return records the next one not yet recorded.
    on_record : callable, optional
        ``on_record(name, point, inputs) -> bool`` takes a recorded target (the
        registration adds it); default: kept in :attr:`recorded`.
    recorded_names : callable, optional
        The names recorded so far (default: those of :attr:`recorded`).
    aim_clicks : bool
        Listen to left clicks (off where clicks already mean something else).
    timer : bool
        Start a repeating timer for the live dot (off when the window has one already: every
        timer of the interactor fires its TimerEvent, which the drive follows at ``period_ms``).
    options : DriveOptions, optional
    """

    def __init__(
        self,
        plotter,
        controller,
        scanner,
        *,
        pose=None,
        targets: TargetSet | None = None,
        on_record=None,
        recorded_names=None,
        aim_clicks: bool = True,
        timer: bool = True,
        options: DriveOptions | None = None,
    ):
        # here, not at the top: `sldv register --help` reads this module's options without loading VTK
        from vtkmodules.vtkCommonDataModel import vtkStaticCellLocator
        from vtkmodules.vtkRenderingCore import vtkCellPicker

        self.plotter, self.controller, self.scanner = plotter, controller, scanner
        self.options = DriveOptions() if options is None else options
        self._pose = pose
        self.known = targets
        self.recorded: list[tuple[str, np.ndarray, np.ndarray]] = []
        self._on_record = on_record
        self._recorded_names = recorded_names
        self.command_v = np.zeros(2)
        self.feedback_v: np.ndarray | None = None
        self.hit: np.ndarray | None = None
        self.message = ""
        self.commands = 0
        self._press = None
        self._last_timer = 0.0
        self._observers: list[tuple[object, int]] = []
        self._dot = None
        self._status = None
        structure = plotter.sldv.structure
        self._locator = None
        if structure is not None and structure.n_cells:
            self._locator = vtkStaticCellLocator()
            self._locator.SetDataSet(structure)
            self._locator.BuildLocator()
        self._picker = vtkCellPicker()
        self._picker.SetTolerance(0.0005)
        actor = plotter.actors.get("sldv structure")
        if actor is not None:
            self._picker.PickFromListOn()
            self._picker.AddPickList(actor)
            if self._locator is not None:
                self._picker.AddLocator(self._locator)
        try:  # where the mirrors are now: jogs start from the controller's command, not from 0
            snap = controller.read(["mirror_x_command", "mirror_y_command"])
            self.command_v = np.array([snap["mirror_x_command"], snap["mirror_y_command"]], dtype=float)
        except SLDVError as exc:
            self.message = f"command registers not read: {type(exc).__name__}: {exc}"
        if not np.isfinite(self.command_v).all():
            self.command_v = np.zeros(2)
        iren = plotter.iren
        if iren is not None:
            for key in ("Up", "Down"):  # pyvista zooms on these; the mouse wheel still does
                iren.clear_events_for_key(key)
            for key, (dx, dy) in _ARROWS.items():
                plotter.add_key_event(key, lambda dx=dx, dy=dy: self._on_arrow(dx, dy))
            for key in ("Return", "KP_Enter"):
                plotter.add_key_event(key, self._on_record_key)
            if aim_clicks:
                style = iren.style
                target = style if style is not None and style.HasObserver("LeftButtonReleaseEvent") else iren.interactor
                self._observe(target, "LeftButtonPressEvent", self._on_press)
                self._observe(target, "LeftButtonReleaseEvent", self._on_release, 1.0)
            if self.options.period_ms > 0:
                self._observe(iren.interactor, "TimerEvent", self._on_timer)
                if timer:
                    iren.interactor.CreateRepeatingTimer(int(self.options.period_ms))
        self.update(render=False)

    # ---------------------------------------------------------------- state
    @property
    def pose(self):
        """The head's pose now (None before there is one)."""
        return self._pose() if callable(self._pose) else self._pose

    def next_target(self) -> tuple[str, np.ndarray] | None:
        """The next known target not yet recorded, as (name, point); None when all are (or none is known)."""
        if self.known is None:
            return None
        done = set(self._recorded_names() if self._recorded_names is not None else (n for n, _, _ in self.recorded))
        for name, point in zip(self.known.names, self.known.points):
            if name not in done:
                return name, np.asarray(point, dtype=float)
        return None

    @property
    def recorded_targets(self) -> TargetSet:
        """What :meth:`record` kept (without ``on_record``): names, points, settled feedback inputs."""
        return TargetSet(
            [n for n, _, _ in self.recorded],
            np.array([p for _, p, _ in self.recorded], dtype=float).reshape(-1, 3),
            np.array([i for _, _, i in self.recorded], dtype=float).reshape(-1, 2),
        )

    # ---------------------------------------------------------------- commands
    def jog(self, dx: int, dy: int, *, fine: bool = False, render: bool = True) -> bool:
        """Move the mirror commands by (dx, dy) steps (coarse, or fine); True when the command was written."""
        step = self.options.fine_step if fine else self.options.coarse_step
        return self.command(self.command_v + step * np.array([dx, dy], dtype=float), render=render)

    def command(self, inputs, *, render: bool = True) -> bool:
        """Write the mirror commands ``inputs`` (clipped to the scanner's limits), then redraw the dot."""
        x = np.asarray(inputs, dtype=float).reshape(2)
        if not np.isfinite(x).all():
            raise InputError(f"mirror command must be finite; got {x.tolist()}")
        if self.scanner is not None:  # the head's limits: a jog stops at the edge instead of being refused
            lim = np.asarray(self.scanner.input_limits, dtype=float)
            x = np.clip(x, lim[:, 0], lim[:, 1])
        try:
            self.controller.command(float(x[0]), float(x[1]))
        except SLDVError as exc:
            self.message = f"not commanded: {type(exc).__name__}: {exc}"
            self._draw(render)
            return False
        self.command_v = x
        self.commands += 1
        self.message = ""
        self.update(render=render)
        return True

    def aim_at(self, point, *, render: bool = True) -> bool:
        """Command the mirrors so the beam hits structure point ``point`` (mm); needs a pose."""
        from sldv_core.aiming import aim

        pose = self.pose
        if pose is None or self.scanner is None:
            self.message = "no pose yet: jog with the arrows (a click aims once the head has a pose)"
            self._draw(render)
            return False
        res = aim(self.scanner, pose, np.asarray(point, dtype=float).reshape(1, 3))
        if not bool(res.within_limits[0]):
            self.message = f"not aimed: {res.reasons[0]}"
            self._draw(render)
            return False
        return self.command(res.inputs[0], render=render)

    def record(self, *, render: bool = True) -> bool:
        """Record the next known target at the settled, averaged mirror feedback; True when it was taken."""
        from sldv_core.modbus.runner import record_targets

        nxt = self.next_target()
        if nxt is None:
            self.message = (
                "every known target is recorded"
                if self.known is not None
                else "no known targets to record (give --targets FILE.csv)"
            )
            self._draw(render)
            return False
        name, point = nxt
        try:
            got = record_targets(
                self.controller,
                [name],
                point[None, :],
                wait=lambda *_: None,
                samples=int(self.options.samples),
                timeout_s=self.options.settle_timeout_s,
            )
        except SLDVError as exc:
            self.message = f"{name} not recorded: {type(exc).__name__}: {exc}"
            self._draw(render)
            return False
        inputs = np.asarray(got.inputs[0], dtype=float)
        if self._on_record is not None:
            if not self._on_record(name, point, inputs):
                self.message = f"{name} not taken"
                self._draw(render)
                return False
        else:
            self.recorded.append((name, point, inputs))
        self.message = f"recorded {name} at ({inputs[0]:.4f}, {inputs[1]:.4f}) V"
        self.update(render=render)
        return True

    # ---------------------------------------------------------------- the live dot
    def update(self, *, render: bool = True) -> None:
        """Read the mirror feedback and move the dot to where the beam hits (one read request)."""
        try:
            snap = self.controller.read(["mirror_x_feedback", "mirror_y_feedback"])
        except SLDVError as exc:
            self.message = f"feedback not read: {type(exc).__name__}: {exc}"
        else:
            self.feedback_v = np.array([snap["mirror_x_feedback"], snap["mirror_y_feedback"]], dtype=float)
        self.hit = self._beam_hit()
        self._draw(render)

    def _beam_hit(self) -> np.ndarray | None:
        pose = self.pose
        if pose is None or self.scanner is None or self.feedback_v is None or self._locator is None:
            return None
        if not np.isfinite(self.feedback_v).all():
            return None
        origin_h, dir_h = self.scanner.rays(self.feedback_v[None, :])
        start = pose.head_to_structure(origin_h)[0]
        direction = (dir_h @ np.asarray(pose.R, dtype=float).T)[0]
        s = self.plotter.sldv.structure
        lo, hi = np.asarray(s.bounds[0::2]), np.asarray(s.bounds[1::2])
        far = 2.0 * (np.linalg.norm(start - (lo + hi) / 2) + np.linalg.norm(hi - lo))
        end = start + far * direction
        from vtkmodules.vtkCommonCore import mutable

        t, x, pc, sub = mutable(0.0), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], mutable(0)
        if self._locator.IntersectWithLine(start, end, 1e-9, t, x, pc, sub):
            return np.array(x, dtype=float)
        return None

    def _draw(self, render: bool) -> None:
        if self.hit is not None:
            if self._dot is None:
                import pyvista as pv

                self._dot = pv.PolyData(self.hit[None, :])
                self.plotter.add_mesh(
                    self._dot,
                    color="red",
                    point_size=14,
                    render_points_as_spheres=True,
                    name=DOT_NAME,
                    pickable=False,
                    reset_camera=False,
                    render=False,
                )
                self._dot_actor = self.plotter.actors[DOT_NAME]
            else:
                self._dot.points[:] = self.hit[None, :]
                self._dot.GetPoints().Modified()
                self._dot.Modified()
            self._dot_actor.SetVisibility(True)
        elif self._dot is not None:
            self._dot_actor.SetVisibility(False)
        self._set_status(self.status_text())
        if render:
            self.plotter.render()

    def status_text(self) -> str:
        """The drive's status line: command, feedback, what Enter records next, the keys."""
        c = self.command_v
        text = f"mirrors: command ({c[0]:.4f}, {c[1]:.4f}) V"
        if self.feedback_v is not None:
            f = self.feedback_v
            text += f"\nfeedback ({f[0]:.4f}, {f[1]:.4f}) V"
        text += f"\nsteps {self.options.coarse_step:g} / {self.options.fine_step:g} V"
        nxt = self.next_target()
        if nxt is not None:
            text += f"\nEnter records {nxt[0]} ({nxt[1][0]:g}, {nxt[1][1]:g}, {nxt[1][2]:g} mm)"
        if self.pose is None:
            text += "\nno pose yet: no beam dot, no click-to-aim"
        if self.message:
            text += "\n" + self.message
        # two lines down: the first lines of the window hold the viewer's title and the registration's status
        return "\n\n" + text + "\n" + KEYS_HELP.replace("  |  ", "\n")

    def _set_status(self, text: str) -> None:
        # A plain text actor at a fixed size: a corner annotation fits its font to the window again on
        # every change of text, which cost a key a third of a frame more than the frame itself.
        if self._status is None:
            from vtkmodules.vtkRenderingCore import vtkTextActor

            self._status = vtkTextActor()
            prop = self._status.GetTextProperty()
            prop.SetFontSize(13)
            prop.SetColor(0.0, 0.0, 0.0)
            prop.SetJustificationToRight()
            prop.SetVerticalJustificationToTop()
            self._status.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
            self._status.SetPosition(0.995, 0.995)
            self.plotter.add_actor(self._status, name=STATUS_NAME, reset_camera=False, pickable=False, render=False)
        if self._status.GetInput() != text:
            self._status.SetInput(text)

    # ---------------------------------------------------------------- events
    def _observe(self, obj, event, call, priority: float = 0.0) -> None:
        self._observers.append((obj, obj.AddObserver(event, call, priority)))

    def _guard(self, call, *args, **kwargs) -> None:
        try:
            call(*args, **kwargs)
        except Exception as exc:  # never out of the event loop: say it
            self.message = f"{type(exc).__name__}: {exc}"
            self._draw(True)

    def _on_arrow(self, dx: int, dy: int) -> None:
        fine = bool(self.plotter.iren.interactor.GetShiftKey())
        self._guard(self.jog, dx, dy, fine=fine)

    def _on_record_key(self) -> None:
        self._guard(self.record)

    def _on_timer(self, *_):
        # every repeating timer of the interactor fires TimerEvent (the viewer's play loop too): keep to the period
        now = time.monotonic()
        if now - self._last_timer >= self.options.period_ms / 1e3 and self.pose is not None:
            self._last_timer = now
            self._guard(self.update)

    def _on_press(self, *_):
        self._press = self.plotter.iren.interactor.GetEventPosition()

    def _on_release(self, *_):
        pos = self.plotter.iren.interactor.GetEventPosition()
        press, self._press = self._press, None
        if press is None or max(abs(pos[0] - press[0]), abs(pos[1] - press[1])) > _CLICK_PIXELS:
            return  # a drag: the camera turned
        self._guard(self.click, pos[0], pos[1])

    def click(self, x: int, y: int) -> bool:
        """A click at display pixel ``(x, y)`` (VTK origin: lower left): aim the beam at the picked point."""
        if not self._picker.Pick(float(x), float(y), 0.0, self.plotter.renderer):
            self.message = "click on the structure's surface to aim there"
            self._draw(True)
            return False
        p = np.array(self._picker.GetPickPosition(), dtype=float)
        if not np.isfinite(p).all():
            self.message = "the pick gave no position: click again"
            self._draw(True)
            return False
        return self.aim_at(p)

    def detach(self) -> None:
        """Stop listening to clicks and the timer."""
        for obj, obs in self._observers:
            obj.RemoveObserver(obs)
        self._observers = []
