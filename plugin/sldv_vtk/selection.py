"""Points picked by a VTK/ParaView selection, in the order they were picked.

ParaView hands a filter the user's selection (Select Points On, Interactive
Select, or ``SelectIDs``/``SelectPoints`` in a script) as a ``vtkSelection``.
An index selection keeps the order of its id list, which is the order the ids
were given or picked; any other kind (frustum, location, value) is resolved by
VTK's own extraction and comes back in point-id order.
"""

from __future__ import annotations

import re

import numpy as np
from vtkmodules.util import numpy_support as nps
from vtkmodules.vtkCommonCore import vtkIdTypeArray
from vtkmodules.vtkCommonDataModel import vtkDataSet, vtkSelection, vtkSelectionNode

from sldv_core import InputError

__all__ = ["selected_point_ids", "index_selection"]


def index_selection(point_ids) -> vtkSelection:
    """A point index selection of ``point_ids`` (in that order), as ``SelectIDs`` makes.

    Examples
    --------
    >>> index_selection([4, 1]).GetNode(0).GetSelectionList().GetValue(0)
    4
    """
    node = vtkSelectionNode()
    node.SetFieldType(vtkSelectionNode.POINT)
    node.SetContentType(vtkSelectionNode.INDICES)
    arr = vtkIdTypeArray()
    for i in np.asarray(point_ids, dtype=np.int64).ravel():
        arr.InsertNextValue(int(i))
    node.SetSelectionList(arr)
    sel = vtkSelection()
    sel.AddNode(node)
    return sel


def _extracted_ids(node: vtkSelectionNode, dataset: vtkDataSet) -> list:
    from vtkmodules.vtkFiltersExtraction import vtkExtractSelection

    sel = vtkSelection()
    sel.AddNode(node)
    ex = vtkExtractSelection()
    ex.SetInputData(0, dataset)
    ex.SetInputData(1, sel)
    ex.Update()
    out = ex.GetOutput()
    arr = out.GetPointData().GetArray("vtkOriginalPointIds") if out is not None else None
    return [] if arr is None else nps.vtk_to_numpy(arr).astype(np.int64).tolist()


def _picking_order(selection: vtkSelection) -> list:
    """Node indices in the order the nodes were added.

    ParaView's AppendSelections names the nodes of the selections it combines
    ``s0node..., s1node...`` in the order they were added, but hands them over
    sorted by name as text (``s0, s10, s11, s1, s2``): sort the numbers back as
    numbers.
    """

    def key(i):
        name = selection.GetNodeNameAtIndex(i) if hasattr(selection, "GetNodeNameAtIndex") else ""
        m = re.match(r"s(\d+)", name or "")
        return (int(m.group(1)), i) if m else (-1, i)

    return sorted(range(selection.GetNumberOfNodes()), key=key)


def selected_point_ids(selection: vtkSelection, dataset: vtkDataSet) -> np.ndarray:
    """Ids of the points of ``dataset`` that ``selection`` picks, in picking order, without repeats.

    Raises
    ------
    InputError
        The selection is of cells, or picks an id the data set does not have.

    Examples
    --------
    >>> from vtkmodules.vtkFiltersSources import vtkPlaneSource
    >>> plane = vtkPlaneSource()
    >>> _ = plane.Update()
    >>> selected_point_ids(index_selection([3, 0, 3]), plane.GetOutput()).tolist()
    [3, 0]
    """
    if not isinstance(selection, vtkSelection):
        raise InputError(f"expected a point selection (vtkSelection); got {type(selection).__name__}")
    n_points = dataset.GetNumberOfPoints()
    ids: list = []
    for i in _picking_order(selection):
        node = selection.GetNode(i)
        if node.GetFieldType() != vtkSelectionNode.POINT:
            raise InputError("the selection holds cells, not points: select points (Select Points On)")
        if node.GetContentType() == vtkSelectionNode.INDICES:
            lst = node.GetSelectionList()
            ids += [] if lst is None else [int(v) for v in nps.vtk_to_numpy(lst)]
        else:
            ids += _extracted_ids(node, dataset)
    bad = [j for j in ids if not 0 <= j < n_points]
    if bad:
        raise InputError(f"the selection picks point {bad[0]}, but the data set has {n_points} points")
    seen: set = set()
    ordered = [j for j in ids if not (j in seen or seen.add(j))]
    return np.array(ordered, dtype=np.int64)
