"""A campaign in progress in the viewer: each point's scan status and reading, refreshed as a scan appends.

``sldv view run.sldv --follow`` opens the file read-only and, about once a
second, reads what another process (``sldv scan``) appended since the last
look: the new measurement rows and scan status records
(:meth:`sldv_core.Campaign.measurements_since`, :meth:`~sldv_core.Campaign.scan_status`),
each read a short transaction of its own, so the scan is never kept waiting.
A campaign that cannot be fused yet (any number of placements, no fusion)
opens the same way without ``--follow``: one look.

What is drawn: the structure, the registered heads, per placement the lines of
sight to the points it measured, and the points coloured by their status for
the placement shown (to measure, measured, failed, hidden, out of range; keys:
``p`` the next placement, ``r`` its readings as a colour instead, |v| from
dark to bright, before any fusion; ``l`` its lines of sight off and on). The text gives the counts, the progress
and the time left, the last reading and its signal level, the last failure
and its reason, and what is missing before the campaign can be fused.
"""

from __future__ import annotations

import datetime as _dt
import json
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import pyvista as pv

from sldv_core import Campaign, InputError, SLDVError

from . import plotter as _component  # noqa: F401  (registers plotter.sldv)

__all__ = ["CampaignFollower", "STATUS_COLOURS", "FOLLOW_PERIOD_MS"]

#: How often ``--follow`` looks at the file, milliseconds.
FOLLOW_PERIOD_MS = 1000
#: The colour (RGB 0-255) of each point status, as drawn and as the legend shows it.
STATUS_COLOURS = {
    "measured": (30, 160, 60),
    "to measure": (150, 150, 150),
    "failed": (220, 30, 30),
    "hidden": (40, 60, 200),
    "out of range": (240, 150, 20),
    "not in the scan": (225, 225, 225),
}
_STATUSES = tuple(STATUS_COLOURS)
_LOW, _HIGH = np.array([40, 20, 90], float), np.array([250, 230, 40], float)  # readings: |v| low to high
_RATE_WINDOW = 20  # the time left comes from the rate of the last this-many readings


_MEASURED, _NONE = _STATUSES.index("measured"), _STATUSES.index("not in the scan")
_PALETTE = np.array([STATUS_COLOURS[s] for s in _STATUSES], np.uint8)


@dataclass
class _Placement:
    """What the follower knows of one placement's scan."""

    n_points: int
    rows: dict = field(default_factory=dict)  # point index -> (value at line 0, signal level %, time s)
    times: list = field(default_factory=list)  # append times of its readings, s since the epoch
    last_failed: tuple | None = None  # (point id, reason)
    code: np.ndarray = None  # each point's status code (index into STATUS_COLOURS): measured wins

    def __post_init__(self):
        self.code = np.full(self.n_points, _NONE, np.int8)


def _seconds(stamp: str) -> float:
    try:
        return _dt.datetime.fromisoformat(stamp).timestamp()
    except (TypeError, ValueError):
        return float("nan")


class CampaignFollower:
    """A campaign's scan progress on a plotter, re-read from its file on a timer.

    Parameters
    ----------
    plotter : pyvista.Plotter
        Where to draw.
    campaign : sldv_core.Campaign
        Bound to its file (opened read-only for following) or in memory (one look).
    follow : bool
        Re-read the file every ``period_ms`` while the window is open.
    period_ms : int
        The refresh period.
    report : file-like, optional
        Where each refresh that changed something writes one line ``follow {json}`` of its
        counts (``sldv view --follow`` gives stdout); None: nowhere.

    Examples
    --------
    >>> import pyvista as pv
    >>> from sldv_core import Campaign, Scanner
    >>> c = Campaign(point_ids=["a", "b"], points=[[0, 0, 0], [10, 0, 0]])
    >>> pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
    >>> c.record_scan_status(pid, {"a": ("to measure", ""), "b": ("hidden", "hidden behind the structure")})
    >>> p = pv.Plotter(off_screen=True, window_size=(200, 150))
    >>> CampaignFollower(p, c, follow=False).counts()["placements"]["P1"]["hidden"]
    1
    >>> p.close()
    """

    def __init__(
        self,
        plotter,
        campaign: Campaign,
        *,
        follow: bool = True,
        period_ms: int = FOLLOW_PERIOD_MS,
        report=None,
    ):
        if not isinstance(campaign, Campaign):
            raise InputError(f"the follower shows a Campaign; got {type(campaign).__name__}")
        self.plotter, self.campaign, self.scene = plotter, campaign, plotter.sldv
        self.period_ms, self.report = int(period_ms), report
        self.placement: str | None = None  # the one shown; None: the last one that scanned
        self.mode = "status"
        self.lines_on = True  # the shown placement's lines of sight (key l)
        self.n_refresh, self.error = 0, ""
        self._active: str | None = None  # the placement of the last reading read
        self.last: tuple | None = None  # (placement id, point id, value, signal level)
        self._marks = [0, 0]  # measurement rows and status records read so far
        self._scans: dict[str, _Placement] = {}
        self._heads: tuple = ()
        self._lines: dict[str, pv.PolyData] = {}
        self._last_look, self._printed = -np.inf, None
        self._n_points = -1
        self._timer_id = None
        if campaign.mesh is not None:
            self.scene.add_structure(campaign.mesh)
        self._draw_points()
        self.refresh(render=False)
        self.scene.view_isometric(None, points=campaign.points if len(campaign.points) else None)
        if plotter.iren is not None:
            plotter.add_key_event("p", self.next_placement)
            plotter.add_key_event("r", self.toggle_readings)
            plotter.add_key_event("l", self.toggle_lines)
            if follow:
                plotter.iren.interactor.AddObserver("TimerEvent", self._on_timer)
                self._timer_id = plotter.iren.interactor.CreateRepeatingTimer(self.period_ms)

    # ------------------------------------------------------------------ reading the file
    def refresh(self, *, render: bool = True) -> dict:
        """Read what was appended since the last look, redraw what changed; returns :meth:`counts`."""
        c = self.campaign
        self._last_look = time.monotonic()
        self.n_refresh += 1
        c.refresh()  # placements and points another process added (nothing to do in memory)
        if len(c.points) != self._n_points:
            self._draw_points()
        index = self._index
        new, self._marks[0] = c.measurements_since(self._marks[0])
        statuses, self._marks[1] = c.scan_status(after=self._marks[1])
        changed = set()
        for (pid, pt), (status, reason) in statuses.items():
            i = index.get(pt)
            if i is None:
                continue
            scan = self._scan(pid)
            code = _STATUSES.index(status)
            if i not in scan.rows:
                scan.code[i] = code
            if status == "failed":
                scan.last_failed = (pt, reason)
            changed.add(pid)
        for m in new:
            i = index.get(m.point_id)
            if i is None:
                continue
            scan = self._scan(m.placement_id)
            scan.code[i] = _MEASURED
            value = complex(np.ravel(m.value)[0]) if np.size(m.value) else complex("nan")
            signal = (m.meta or {}).get("signal_level_pct")
            t = _seconds(m.time_utc)
            scan.rows[i] = (value, signal, t)
            scan.times.append(t)
            del scan.times[:-_RATE_WINDOW]
            self.last = (m.placement_id, m.point_id, value, signal)
            changed.add(m.placement_id)
        if self.last is not None and self.placement is None:
            self._active = self.last[0]
        elif self.placement is None and changed:
            self._active = sorted(changed)[0]
        self._draw_heads()
        for pid in changed:
            self._draw_lines(pid)
        self._line_visibility()
        self._colour_points()
        counts = self.counts()
        self._draw_text(counts)
        shown = {k: v for k, v in counts.items() if k != "refresh"}
        if self.report is not None and shown != self._printed:
            print("follow", json.dumps(counts, sort_keys=True), file=self.report, flush=True)
            self._printed = shown
        if render:
            self.plotter.render()
        return counts

    def _on_timer(self, *_):
        # every timer of the window ends here (the controller's beam, the ODS play loop): look at the
        # file only when a period has passed
        if (time.monotonic() - self._last_look) * 1000.0 >= 0.9 * self.period_ms:
            try:
                self.refresh()
            except SLDVError as exc:  # the file went away or is damaged: said once, in the window too
                text = f"{type(exc).__name__}: {exc}"
                if text != self.error:
                    print(f"sldv view: error: {text}", file=sys.stderr, flush=True)
                    self.plotter.add_text(text, position="lower_edge", font_size=9, color="red", name="sldv error")
                    self.plotter.render()
                self.error = text

    # ------------------------------------------------------------------ what is shown
    @property
    def shown(self) -> str | None:
        """The placement whose statuses (or readings) colour the points."""
        if self.placement is not None:
            return self.placement
        return self._active or next(iter(self.campaign.placements), None)

    def next_placement(self) -> str | None:
        """Show the next placement (key ``p``); returns its id."""
        pids = list(self.campaign.placements)
        if pids:
            cur = self.shown
            self.placement = pids[(pids.index(cur) + 1) % len(pids)] if cur in pids else pids[0]
            self._colour_points()
            self._line_visibility()
            self._draw_text(self.counts())
            self.plotter.render()
        return self.placement

    def toggle_lines(self) -> bool:
        """The shown placement's lines of sight on or off (key ``l``); returns whether they are on."""
        self.lines_on = not self.lines_on
        self._line_visibility()
        self.plotter.render()
        return self.lines_on

    def _line_visibility(self) -> None:
        # one placement's lines at a time: thousands of lines metres long are most of a frame's time
        # (2.2 of 2.8 s for 25 000 of them at 1280 x 800 in llvmpipe) and hide the points
        shown = self.shown
        for pid in self._lines:
            self.plotter.actors[f"sldv lines {pid}"].SetVisibility(self.lines_on and pid == shown)

    def toggle_readings(self) -> str:
        """Colour the points by status or by the shown placement's readings (key ``r``); returns the mode."""
        self.mode = "readings" if self.mode == "status" else "status"
        self._colour_points()
        self._draw_text(self.counts())
        self.plotter.render()
        return self.mode

    def _scan(self, pid: str) -> _Placement:
        if pid not in self._scans:
            self._scans[pid] = _Placement(self._n_points)
        return self._scans[pid]

    def statuses(self, placement_id: str) -> list[str]:
        """Each point's status for one placement (measured wins over any record)."""
        return [_STATUSES[k] for k in self._scan(placement_id).code]

    def counts(self) -> dict:
        """``{"measurements": n, "refresh": looks, "placements": {id: {status: count, ...}}}`` as last read."""
        out = {}
        for pid in self.campaign.placements:
            n = np.bincount(self._scan(pid).code, minlength=len(_STATUSES))
            out[pid] = {s: int(n[k]) for k, s in enumerate(_STATUSES)}
        n_rows = sum(len(scan.rows) for scan in self._scans.values())
        return {"measurements": n_rows, "refresh": self.n_refresh, "placements": out}

    def heads_per_point(self) -> np.ndarray:
        """How many registered placements have measured each point, from what the follower read."""
        count = np.zeros(self._n_points, np.int32)
        for pid, pl in self.campaign.placements.items():
            if pl.pose is not None:
                count += self._scan(pid).code == _MEASURED
        return count

    # ------------------------------------------------------------------ drawing
    def _draw_points(self) -> None:
        c = self.campaign
        self._n_points = len(c.points)
        self._index = {p: i for i, p in enumerate(c.point_ids)}
        for scan in self._scans.values():  # points another process added: at the end (batches only append)
            grow = self._n_points - len(scan.code)
            scan.n_points, scan.code = self._n_points, np.r_[scan.code, np.full(grow, _NONE, np.int8)]
        if not self._n_points:
            return
        self._points = pv.PolyData(np.asarray(c.points, float))
        self._points.point_data["sldv_colour"] = np.zeros((self._n_points, 3), np.uint8)
        self.plotter.add_mesh(
            self._points,
            scalars="sldv_colour",
            rgb=True,
            render_points_as_spheres=True,
            point_size=10,
            name="sldv follow points",
            pickable=False,
        )

    def _colour_points(self) -> None:
        if not self._n_points:
            return
        pid = self.shown
        codes = self._scan(pid).code if pid is not None else np.full(self._n_points, _NONE, np.int8)
        rgb = _PALETTE[codes]
        if self.mode == "readings" and pid in self._scans and self._scans[pid].rows:
            rows = self._scans[pid].rows
            idx = np.fromiter(rows, int, len(rows))
            amp = np.abs(np.array([rows[i][0] for i in idx]))
            top = np.nanmax(amp) if np.isfinite(amp).any() else 1.0
            f = np.clip(np.nan_to_num(amp / (top or 1.0)), 0.0, 1.0)[:, None]
            rgb[idx] = (_LOW + f * (_HIGH - _LOW)).astype(np.uint8)
        self._points.point_data["sldv_colour"][:] = rgb
        self._points.Modified()

    def _draw_heads(self) -> None:
        registered = {pid: p for pid, p in self.campaign.placements.items() if p.pose is not None}
        key = tuple(registered)
        if registered and key != self._heads:
            self.scene.add_heads(registered, legend=False)
        self._heads = key

    def _draw_lines(self, pid: str) -> None:
        pl = self.campaign.placements.get(pid)
        scan = self._scans.get(pid)
        if pl is None or pl.pose is None or scan is None or not scan.rows:
            return
        idx = np.fromiter(scan.rows, int, len(scan.rows))
        head = np.asarray(pl.pose.translation, float)
        pts = np.vstack([head, np.asarray(self.campaign.points, float)[idx]])
        n = len(idx)
        cells = np.column_stack([np.full(n, 2), np.zeros(n, int), np.arange(1, n + 1)]).ravel()
        lines = pv.PolyData(pts, lines=cells)
        known = self._lines.get(pid)
        if known is None:  # one actor per placement, its data replaced in place at each look
            self._lines[pid] = lines
            self.plotter.add_mesh(lines, color="grey", line_width=1, opacity=0.5, name=f"sldv lines {pid}")
        else:
            known.copy_from(lines)

    def _draw_text(self, counts: dict) -> None:
        from sldv_vtk import fusion_missing

        pid = self.shown
        lines = []
        where = self.campaign.path.name if self.campaign.path is not None else self.campaign.name
        lines.append(f"{where}: {counts['measurements']} measurements read (look {self.n_refresh})")
        if pid is not None:
            n = counts["placements"].get(pid, {})
            planned = n.get("measured", 0) + n.get("to measure", 0) + n.get("failed", 0)
            pct = 100.0 * n.get("measured", 0) / planned if planned else 0.0
            lines.append(
                f"{pid} ({'readings |v|' if self.mode == 'readings' else 'status'}; keys p, r, l): "
                + ", ".join(f"{n.get(s, 0)} {s}" for s in _STATUSES[:-1])
            )
            left = self._time_left(pid, n.get("to measure", 0))
            lines.append(f"progress {pct:.0f} % of {planned} points to scan{left}")
            scan = self._scans.get(pid)
            if scan is not None and scan.last_failed is not None:
                lines.append(f"last failed: point {scan.last_failed[0]}: {scan.last_failed[1]}")
        if self.last is not None:
            lpid, pt, v, signal = self.last
            sig = f", signal {signal:.0f} %" if isinstance(signal, (int, float)) else ""
            lines.append(
                f"last reading: point {pt} from {lpid}: {abs(v):.4g} mm/s at {np.degrees(np.angle(v)):.1f} deg{sig}"
            )
        missing = fusion_missing(self.campaign, counts=self.heads_per_point())
        if missing:
            lines.append(missing)
        text = "\n".join(lines)
        actor = self.plotter.actors.get("sldv follow")
        if isinstance(actor, pv.CornerAnnotation):
            actor.set_text("upper_left", text)
        else:
            self.plotter.add_text(text, position="upper_left", font_size=9, color="black", name="sldv follow")
        if "sldv follow legend 0" not in self.plotter.actors:  # each status in its colour, lower left
            for k, s in enumerate(reversed(_STATUSES)):
                colour = [c / 255.0 for c in STATUS_COLOURS[s]]
                self.plotter.add_text(
                    s, position=(10, 10 + 14 * k), font_size=6, color=colour, name=f"sldv follow legend {k}"
                )

    def _time_left(self, pid: str, to_measure: int) -> str:
        scan = self._scans.get(pid)
        if not to_measure:
            return ""
        t = np.asarray(scan.times if scan is not None else [], float)
        t = t[np.isfinite(t)]
        if len(t) < 2 or t[-1] <= t[0]:
            return f", {to_measure} left"
        rate = (len(t) - 1) / (t[-1] - t[0])
        return f", {to_measure} left: about {to_measure / rate:.0f} s at {rate:.2g} points/s"

    def close(self) -> None:
        """Stop the timer and release the file."""
        iren = self.plotter.iren
        if self._timer_id is not None and iren is not None:
            iren.interactor.DestroyTimer(self._timer_id)
            self._timer_id = None
        self.campaign.close()


def open_follow(plotter, path, *, follow: bool = True, report=sys.stdout) -> CampaignFollower:
    """A :class:`CampaignFollower` on the campaign file ``path``, opened read-only (a version-1 file is loaded)."""
    from sldv_core import FileFormatError

    try:
        campaign = Campaign.open(path, readonly=True)
    except FileFormatError:
        campaign = Campaign.load(path)  # raises what loading a damaged file raises; a v1 file loads
    try:
        return CampaignFollower(plotter, campaign, follow=follow, report=report)
    except BaseException:
        campaign.close()
        raise
