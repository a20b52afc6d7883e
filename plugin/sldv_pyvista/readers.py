"""``pv.read`` and ``pv.get_reader`` of sldv files: pyvista reader classes, found through ``pyvista.readers``.

- ``.sldv`` (a campaign): :class:`CampaignReader`, a ``pyvista.MultiBlock`` with the
  blocks ``structure``, ``points`` (with the fused ODS arrays when the campaign can be
  fused), ``heads`` and ``lines_of_sight`` (:func:`sldv_vtk.campaign_multiblock`).
- ``.unv`` / ``.uff`` (universal files): :class:`UniversalFileReader`, the structure
  geometry from :func:`sldv_core.read_geometry`: triangles, trace lines and the point
  array ``node_id``.

They are :class:`pyvista.BaseReader` subclasses, the form pyvista 0.49 prefers for a
plugin: ``pv.read(path, line=2)`` sets the reader's ``line`` before reading, exactly as
for pyvista's own readers, and ``pv.get_reader(path)`` hands the reader back. A keyword
that is not one of a reader's options is a ``TypeError`` that names it; pyvista's
built-in readers would say ``AttributeError``, but a misspelt argument is a wrong call,
and the functions :func:`read_campaign` and :func:`read_universal` say ``TypeError`` too.
"""

from __future__ import annotations

import inspect
import sys
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pyvista as pv

from sldv_core import InputError, SLDVError, SLDVWarning, read_geometry
from sldv_vtk import campaign_fusion, campaign_multiblock, opened_campaign

from .geometry import add_geometry_notes, geometry_polydata

if TYPE_CHECKING:
    from os import PathLike

__all__ = ["CampaignReader", "UniversalFileReader", "UnknownOptionError", "read_campaign", "read_universal"]


class UnknownOptionError(TypeError, AttributeError):
    """A keyword of ``pv.read`` (or an attribute) that is not one of the reader's options.

    A ``TypeError``, as for any call with an unexpected keyword. It is an
    ``AttributeError`` as well because pyvista looks the keyword up as an attribute of
    the reader (``getattr``), and ``hasattr`` must keep answering ``False``.
    """


def _warn_outside(message: str) -> None:
    """Warn at the first frame outside pyvista and this plugin: the user's ``pv.read``."""
    frame, level = sys._getframe(1), 1
    while frame is not None and frame.f_globals.get("__name__", "").split(".")[0] in (
        "pyvista",
        "sldv_pyvista",
        "sldv_vtk",
    ):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, SLDVWarning, stacklevel=level + 1)


def read_campaign(
    path: str | PathLike[str], *, fuse: bool = True, line: int = 0, phase_deg: float = 0.0
) -> pv.MultiBlock:
    """Read a campaign file (``.sldv``) as a ``pyvista.MultiBlock``.

    What :class:`CampaignReader` (``pv.read(path)``) gives.

    Parameters
    ----------
    path : str or PathLike
        The campaign file.
    fuse : bool, default True
        Give the ``points`` block the arrays :data:`sldv_vtk.ARRAY_NAMES` of the fusion the
        file holds (``sldv fuse``); a campaign without one is fused in memory.
    line : int, default 0
        The frequency line the arrays show.
    phase_deg : float, default 0.0
        The phase of the ODS displacement ``Re(v exp(i phase))``.

    Returns
    -------
    pyvista.MultiBlock
        The blocks ``structure``, ``points``, ``heads`` and ``lines_of_sight``. What the
        fusion rests on (fused in memory, out of date, no LDV noise) is in the field data
        ``sldv_notes`` and is warned about. A campaign that cannot be fused yet (fewer than
        3 registered placements, no measurements) is read without the arrays, and the
        field data ``fusion_note`` says why (``"fused"`` otherwise, ``"not fused: fuse=False"``
        without ``fuse``).

    Raises
    ------
    FileFormatError
        Not a campaign file, a damaged one, or a directory.
    InputError
        ``fuse`` not a bool, a ``line`` the fusion does not have, a ``phase_deg`` that
        is not a number.

    Warns
    -----
    SLDVWarning
        Each note of the fusion.
    """
    if not isinstance(fuse, (bool, np.bool_)):
        raise InputError(f"fuse must be True or False; got {fuse!r}")
    with opened_campaign(path) as campaign:  # streamed from the file, not loaded
        fusion, note = None, "not fused: fuse=False"
        if fuse:
            try:
                fusion, note = campaign_fusion(campaign), "fused"
            except SLDVError as exc:
                note = str(exc)
        mb = pv.wrap(campaign_multiblock(campaign, fusion=fusion, line=line, phase_deg=phase_deg))
    mb.field_data["fusion_note"] = np.array([note])
    for text in fusion.notes if fusion is not None else ():
        _warn_outside(f"{path}: {text}")
    return mb


def read_universal(path: str | PathLike[str], *, units: str | None = None, node_frames: str = "part") -> pv.PolyData:
    """Read the structure of a universal file (``.unv``, ``.uff``) with :func:`sldv_core.read_geometry`.

    What :class:`UniversalFileReader` (``pv.read(path)``) gives.

    Parameters
    ----------
    path : str or PathLike
        The universal file.
    units : {"mm", "m", "in"}, optional
        Units of the file's numbers, overriding what it declares.
    node_frames : {"part", "export"}, default "part"
        How node coordinates are read (see :func:`sldv_core.read_geometry`).

    Returns
    -------
    pyvista.PolyData
        The nodes in mm (file order), triangles, trace lines and the point array
        ``node_id``. What the reading rests on (no units declared, an implausible size,
        node frames) is in the field data ``sldv_notes``.

    Raises
    ------
    FileFormatError
        An empty, damaged or non-UFF file, or a directory.
    InputError
        Unknown ``units`` or ``node_frames``.
    """
    geometry = read_geometry(path, units=units, node_frames=node_frames)
    poly = geometry_polydata(geometry)
    add_geometry_notes(poly, geometry)
    return poly


def _keyword_defaults(read_file: Callable[..., pv.DataObject]) -> dict[str, Any]:
    """The keyword-only parameters of a reading function and their defaults: a reader's options."""
    params = inspect.signature(read_file).parameters.values()
    return {p.name: p.default for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY}


class _Source(pv.BaseVTKReader):
    """The half of a reader that VTK would give: a file name, options, ``Update``.

    The options live here, as a VTK reader's do; the reader's properties read and write them.
    """

    #: the options with their defaults: the keywords of ``read_file``
    defaults: ClassVar[dict[str, Any]] = {}

    def __init__(self) -> None:
        super().__init__()
        self._filename: str | None = None
        self.options = dict(self.defaults)

    @staticmethod
    def read_file(path: str, **options: Any) -> pv.DataObject:
        raise NotImplementedError

    def SetDirectoryName(self, directory: str) -> None:  # noqa: N802 (VTK's name)
        # BaseReader calls this for a directory; the core's reader says what is wrong with it
        self.SetFileName(directory)

    def UpdateInformation(self) -> None:  # noqa: N802 (VTK's name)
        # nothing to learn before reading: opening a campaign is the read's own work
        return None

    def Update(self) -> None:  # noqa: N802 (VTK's name)
        self._data_object = self.read_file(self._filename, **self.options)


class _CampaignSource(_Source):
    read_file = staticmethod(read_campaign)
    defaults: ClassVar[dict[str, Any]] = _keyword_defaults(read_campaign)


class _UniversalSource(_Source):
    read_file = staticmethod(read_universal)
    defaults: ClassVar[dict[str, Any]] = _keyword_defaults(read_universal)


class _SLDVReader(pv.BaseReader):
    """What both readers share: options as properties, an unknown keyword refused by name."""

    _class_reader: ClassVar[type[_Source]] = _Source
    # pyvista's metaclass shows every reader as (*args, **kwargs): say what the constructor takes
    __signature__ = inspect.Signature(
        [inspect.Parameter("path", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation="str | PathLike[str]")]
    )

    def _option(self, name: str) -> Any:
        return self.reader.options[name]

    def _set_option(self, name: str, value: Any) -> None:
        self.reader.options[name] = value

    def __getattr__(self, name: str) -> Any:
        # reached only when normal lookup fails: pv.read(path, lin=2) asks getattr(reader, "lin")
        if name.startswith("_"):
            raise AttributeError(name)
        raise UnknownOptionError(
            f"{type(self).__name__} has no option {name!r}; its options are " + ", ".join(self._class_reader.defaults)
        )


class CampaignReader(_SLDVReader):
    """Reader of sldv campaign files (``.sldv``): ``pv.read("run.sldv", line=2)``.

    The campaign is opened read-only and streamed (:func:`sldv_vtk.opened_campaign`), not
    loaded. The options are properties, set by ``pv.read``'s keywords or on the reader of
    ``pv.get_reader(path)`` before :meth:`read`; see :func:`read_campaign` for what the
    result holds.

    Parameters
    ----------
    path : str or PathLike
        The campaign file.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import pyvista as pv
    >>> from sldv_core.demo import run_demo
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = run_demo(tmp, n_points=12, picture=False)
    ...     reader = pv.get_reader(Path(tmp) / "campaign.sldv")
    ...     reader.phase_deg = 90.0
    ...     reader.read().keys()
    ['structure', 'points', 'heads', 'lines_of_sight']
    """

    _class_reader = _CampaignSource

    @property
    def fuse(self) -> bool:
        """Whether the ``points`` block carries the fused ODS arrays (default ``True``)."""
        return self._option("fuse")

    @fuse.setter
    def fuse(self, value: bool) -> None:
        self._set_option("fuse", value)  # checked when read, as the core checks line and units

    @property
    def line(self) -> int:
        """The frequency line whose ODS the arrays show (default 0)."""
        return self._option("line")

    @line.setter
    def line(self, value: int) -> None:
        self._set_option("line", value)  # checked by the core, which knows the lines

    @property
    def phase_deg(self) -> float:
        """The phase, in degrees, of the ODS displacement ``Re(v exp(i phase))`` (default 0)."""
        return self._option("phase_deg")

    @phase_deg.setter
    def phase_deg(self, value: float) -> None:
        self._set_option("phase_deg", value)


class UniversalFileReader(_SLDVReader):
    """Reader of universal files (``.unv``, ``.uff``): the structure, ``pv.read("plate.unv", units="m")``.

    The options are properties, set by ``pv.read``'s keywords or on the reader of
    ``pv.get_reader(path)`` before :meth:`read`; see :func:`read_universal`.

    Parameters
    ----------
    path : str or PathLike
        The universal file.
    """

    _class_reader = _UniversalSource

    @property
    def units(self) -> str | None:
        """Units of the file's numbers (``"mm"``, ``"m"``, ``"in"``), or None for what the file declares."""
        return self._option("units")

    @units.setter
    def units(self, value: str | None) -> None:
        self._set_option("units", value)  # checked by the core's reader, with its message

    @property
    def node_frames(self) -> str:
        """How node coordinates are read: ``"part"`` (default) or ``"export"``, see :func:`sldv_core.read_geometry`."""
        return self._option("node_frames")

    @node_frames.setter
    def node_frames(self, value: str) -> None:
        self._set_option("node_frames", value)
