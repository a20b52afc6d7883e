"""The VTK-level plumbing of sldv's pipeline algorithms, shared by the ParaView plugin's readers and filters.

Plain VTK (``VTKPythonAlgorithmBase``), no ParaView: the ParaView plugin decorates
subclasses of these for its GUI, and the same classes run in a plain VTK pipeline.
An algorithm built on :class:`SLDVAlgorithm` never raises into its pipeline: the
error goes to VTK's output window (stderr in pvbatch), the outputs are emptied and
carry the message as the field array ``sldv_error``.
"""

from __future__ import annotations

import numpy as np
from vtkmodules.util import numpy_support as nps
from vtkmodules.util.vtkAlgorithm import VTKPythonAlgorithmBase
from vtkmodules.vtkCommonCore import vtkOutputWindow
from vtkmodules.vtkCommonDataModel import vtkDataObject, vtkDataSet
from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as SDDP

from sldv_core import SLDVError

from .geometry import string_array

__all__ = [
    "SLDVAlgorithm",
    "FrequencySteps",
    "report_error",
    "update_piece",
    "add_point_arrays",
    "point_array",
    "line_for_time",
    "set_time_steps",
]


def report_error(algorithm: str, exc: BaseException) -> str:
    """Put a one-line error in ParaView's output messages (stderr in pvbatch); returns the line."""
    what = type(exc).__name__ if isinstance(exc, SLDVError) else f"unexpected {type(exc).__name__}"
    line = f"{algorithm}: {what}: {' '.join(str(exc).split())}"
    vtkOutputWindow.GetInstance().DisplayErrorText(line + "\n")
    return line


def update_piece(out_info) -> int:
    """The piece that the pipeline asks this output for (0 when it asks for none)."""
    info = out_info.GetInformationObject(0)
    return int(info.Get(SDDP.UPDATE_PIECE_NUMBER())) if info.Has(SDDP.UPDATE_PIECE_NUMBER()) else 0


def add_point_arrays(ds: vtkDataSet, arrays: dict) -> None:
    """Add each ``name: values`` as a deep-copied point array of ``ds`` (booleans as uint8)."""
    for name, values in arrays.items():
        arr = np.ascontiguousarray(values, dtype=np.uint8 if np.asarray(values).dtype == bool else None)
        vtk_arr = nps.numpy_to_vtk(arr, deep=True)
        vtk_arr.SetName(name)
        ds.GetPointData().AddArray(vtk_arr)


def point_array(ds: vtkDataSet, name: str) -> np.ndarray | None:
    """The point array ``name`` of ``ds`` as numpy (a view), or None when ``ds`` has none."""
    arr = ds.GetPointData().GetArray(name)
    return None if arr is None else nps.vtk_to_numpy(arr)


class SLDVAlgorithm(VTKPythonAlgorithmBase):
    """RequestData that reports errors instead of raising them; ``last_error`` keeps the last message."""

    name = "SLDV"

    def __init__(self, **kwargs):
        VTKPythonAlgorithmBase.__init__(self, **kwargs)
        self.last_error = ""

    def RequestData(self, request, in_info, out_info):
        self.last_error = ""
        try:
            self.execute(in_info, out_info)
        except Exception as exc:  # nothing may escape into ParaView: report it and give empty output
            self.last_error = report_error(self.name, exc)
            for port in range(self.GetNumberOfOutputPorts()):
                out = vtkDataObject.GetData(out_info, port)
                if out is not None:
                    out.Initialize()
                    out.GetFieldData().AddArray(string_array("sldv_error", [self.last_error]))
        return 1

    def execute(self, in_info, out_info) -> None:
        raise NotImplementedError


def line_for_time(out_info, frequencies: np.ndarray, default: int = 0) -> int:
    """The frequency line whose frequency is the requested time (ParaView's time = the line's frequency)."""
    info = out_info.GetInformationObject(0)
    if len(frequencies) == 0 or not info.Has(SDDP.UPDATE_TIME_STEP()):
        return default
    return int(np.argmin(np.abs(frequencies - info.Get(SDDP.UPDATE_TIME_STEP()))))


def set_time_steps(out_info, times) -> None:
    """Announce ``times`` as the time steps and range of every output port (none: no time)."""
    for port in range(out_info.GetNumberOfInformationObjects()):
        info = out_info.GetInformationObject(port)
        info.Remove(SDDP.TIME_STEPS())
        info.Remove(SDDP.TIME_RANGE())
        if len(times):
            info.Set(SDDP.TIME_STEPS(), [float(t) for t in times], len(times))
            info.Set(SDDP.TIME_RANGE(), [float(min(times)), float(max(times))], 2)


class FrequencySteps(SLDVAlgorithm):
    """A reader whose frequencies (``_frequencies()``, Hz) are ParaView's time steps.

    The time steps are announced in RequestInformation, and every output is stamped with the
    one it holds (``DATA_TIME_STEP``: the frequency of the line picked for the requested time),
    so that ParaView's time and the data agree. Each ParaView reader still declares its own
    ``TimestepValues`` property: ParaView builds a proxy from the decorated methods of the class
    itself (its ``__dict__``), not from its bases.
    """

    def _frequencies(self) -> np.ndarray:
        raise NotImplementedError

    def RequestInformation(self, request, in_info, out_info):
        set_time_steps(out_info, self._frequencies())
        return 1

    def RequestData(self, request, in_info, out_info):
        status = SLDVAlgorithm.RequestData(self, request, in_info, out_info)
        try:
            freq = self._frequencies()
        except Exception:  # reported by the RequestData above
            freq = np.zeros(0)
        if len(freq):
            stamp = float(freq[line_for_time(out_info, freq)])
            for port in range(self.GetNumberOfOutputPorts()):
                out = vtkDataObject.GetData(out_info, port)
                if out is not None:
                    out.GetInformation().Set(vtkDataObject.DATA_TIME_STEP(), stamp)
        return status
