"""The campaign's store is the one owner of its SQLite connection, and no part reads another's private state.

``Campaign`` is composed of parts (its ``CampaignStore``, measurements, head, fusion storage), each given
what it works on. These tests hold the code to that: at run time the only object holding a connection is
the store; in the source, a private attribute (``x._name``) is used only by the module that defines it,
and only the store and the layer under it open connections.
"""

from __future__ import annotations

import ast
import sqlite3
from pathlib import Path

import numpy as np

import sldv_core
from sldv_core import Campaign, Scanner
from sldv_core.campaign._filestore import CampaignStore

PKG = Path(sldv_core.__file__).parent
PACKAGES = ("campaign", "fusion")
#: The store and the layer under it: the header checks (_open), the schema and whole-file writes on a
#: temporary file (_store), and the background writer's own connection, made by the store (_fusion_worker).
OPENS_CONNECTIONS = {"_filestore.py", "_open.py", "_store.py", "_fusion_worker.py"}


def _holders(root) -> list[tuple[str, object]]:
    """(path, holder) of every sqlite3.Connection reachable from ``root`` through sldv_core objects."""
    found, seen = [], set()
    todo = [("campaign", root, None)]
    while todo:
        path, obj, holder = todo.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, sqlite3.Connection):
            found.append((path, holder))
        elif isinstance(obj, dict):
            todo += [(f"{path}[{k!r}]", v, holder) for k, v in obj.items()]
        elif isinstance(obj, (list, tuple, set)):
            todo += [(f"{path}[{i}]", v, holder) for i, v in enumerate(obj)]
        elif type(obj).__module__.startswith("sldv_core") and hasattr(obj, "__dict__"):
            todo += [(f"{path}.{k}", v, obj) for k, v in vars(obj).items()]
    return found


def test_only_the_store_holds_the_connection(tmp_path):
    c = Campaign.create(tmp_path / "run.sldv", point_ids=["a", "b"], points=np.zeros((2, 3)))
    pid = c.add_placement(Scanner.from_preset("chen-zhu-2016"))
    c.append_measurements(pid, ["a", "b"], [[1j, 2j], [3j, 4j]], frequency_hz=[10.0, 20.0], inputs=np.zeros((2, 2)))
    assert [b.values.shape for b in c.iter_stack(lines_per_block=1)] == [(2, 1, 1), (2, 1, 1)]
    w = c.fusion_writer(placement_ids=[pid], point_ids=["a"], frequency_hz=[10.0, 20.0], point_arrays={}, info={})
    w.write_block(slice(0, 2), {"v": np.ones((1, 2))})
    w.commit()
    held = _holders(c)
    assert len(held) == 1, held
    path, holder = held[0]
    assert isinstance(holder, CampaignStore) and path.endswith("._conn")
    assert len({id(h) for h in (holder, c._measurements.store)}) == 1  # the parts share the one store
    c.close()
    assert _holders(c) == [] and holder.closed
    assert c.measurement(pid, "b").value.tolist() == [3j, 4j]  # a closed campaign still reads, briefly


def _own_private_names(tree: ast.Module) -> set[str]:
    """Private names a module defines: functions, classes, fields and attributes it assigns."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for sub in ast.walk(t):
                    if isinstance(sub, ast.Name):
                        names.add(sub.id)
                    elif isinstance(sub, ast.Attribute):
                        names.add(sub.attr)
    return {n for n in names if n.startswith("_")}


def _modules():
    for package in PACKAGES:
        for path in sorted((PKG / package).glob("*.py")):
            yield path, ast.parse(path.read_text(encoding="utf-8"))


def _foreign_privates(tree: ast.Module) -> list[ast.Attribute]:
    """``x._name`` (``self._name`` too) where this module defines no ``_name``: another module's private."""
    own = _own_private_names(tree)
    return [
        node
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and node.attr.startswith("_")
        and not node.attr.startswith("__")
        and node.attr not in own
    ]


def test_a_private_attribute_is_used_only_by_the_module_that_defines_it():
    wrong = [
        f"{path.relative_to(PKG)}:{node.lineno}: {ast.unparse(node)}"
        for path, tree in _modules()
        for node in _foreign_privates(tree)
    ]
    assert wrong == []


def test_the_check_catches_the_mixins_way():
    # A check that flagged nothing would pass everything. The old mixins read, as self._path, state that
    # only campaign.py set; a part that reads the campaign's privates is caught the same way.
    mixin = "class MeasurementAccess:\n    def n(self):\n        return self._require_conn(), self._path\n"
    part = (
        "class Part:\n    def f(self, campaign):\n        self._mine = 1\n        return campaign._store, self._mine\n"
    )
    assert sorted(ast.unparse(n) for n in _foreign_privates(ast.parse(mixin))) == ["self._path", "self._require_conn"]
    assert [ast.unparse(n) for n in _foreign_privates(ast.parse(part))] == ["campaign._store"]


def test_only_the_store_and_the_layer_under_it_open_connections():
    opening = []
    for path, tree in _modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                name = ast.unparse(node.func)
                if name in ("sqlite3.connect", "store.connect", "opening.open_checked") or name.endswith(".backup"):
                    opening.append((path.name, name))
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "open_checked":
                opening.append((path.name, "open_checked"))
    assert opening and {p for p, _ in opening} <= OPENS_CONNECTIONS, opening
