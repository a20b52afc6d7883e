"""Whole-file work of a campaign: opening it bound, loading it into memory, saving a new file.

Each function is given what it works on and returns what it read; the campaign
assembles itself from that (:class:`~sldv_core.campaign.Campaign` ``open``,
``load`` and ``save``). The file is opened through
:class:`~sldv_core.campaign._filestore.CampaignStore`; a new file is written by
:func:`~sldv_core.campaign._store.write_new_file` (a temporary file, then rename).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np

from ..exceptions import FileFormatError, InputError
from ..version import __version__
from . import _bulk as bulk
from . import _fusion_store as fstore
from . import _head
from . import _rowread as rowread
from . import _store as store
from ._filestore import CampaignStore
from ._fusion_store import StoredFusion
from ._head import Head
from ._records import Measurement

__all__ = ["open_bound", "load_whole", "save_new"]


def open_bound(path: Path, *, readonly: bool) -> tuple[CampaignStore, dict, Head]:
    """Open a version-2 file for appending (or reading): its store, description and head.

    The head and the references between rows are checked on one snapshot of the
    file; the store's ``on_change`` then keeps the head in step with other writers.
    """
    st, version = CampaignStore.open(path, readonly=readonly)
    source = st.source
    try:
        if version == 1:
            raise FileFormatError(
                f"{source}: campaign file format version 1 can only be loaded; upgrade it to version "
                f"{store.FORMAT_VERSION} with Campaign.load(path).save(path) to open it for appending or streaming"
            )
        # One read transaction: the head and the references are checked on the same snapshot, not
        # across a commit another process makes in between (a placement read as absent, then its rows).
        with st.snapshot() as conn:
            fields, head = _head.read_head(conn, source)
            store.check_references(conn, source, head.point_index, head.placements)
            head.check_fusion(fstore.read_file_fusion(conn, source), source)
    except sqlite3.DatabaseError as exc:
        st.close()
        raise store.sqlite_error(source, exc) from None
    except BaseException:
        st.close()
        raise

    def caught_up(conn):
        head.catch_up(conn, source)

    st.on_change = caught_up
    return st, fields, head


def load_whole(path) -> tuple[dict, Head, bulk.Measurements, StoredFusion | None]:
    """Everything of a file (any version), checked, in memory: description, head, measurements, fusion."""
    st, version = CampaignStore.open(path, readonly=True)
    source = st.source
    try:
        st.integrity_check()
        if version == 1:
            return _from_v1(store.read_v1_rows(st.connection(), source), source)
        measurements = bulk.Measurements()
        with st.snapshot() as conn:
            fields, head = _head.read_head(conn, source)
            store.check_references(conn, source, head.point_index, head.placements)
            with rowread.paused_gc():
                for m in measurements.read_rows(conn, source, "", ()):
                    measurements.memory[(m.placement_id, m.point_id)] = m
            fusion = fstore.read_file_fusion(conn, source, in_memory=True)
            head.check_fusion(fusion, source)
        return fields, head, measurements, fusion
    except sqlite3.DatabaseError as exc:
        raise store.sqlite_error(source, exc) from None
    except FileFormatError:
        raise
    except (InputError, KeyError, TypeError, ValueError, IndexError) as exc:
        raise FileFormatError(f"{source}: damaged campaign file: inconsistent contents ({exc})") from None
    finally:
        st.close()


def _from_v1(raw: dict, source: str) -> tuple[dict, Head, bulk.Measurements, None]:
    fields = _head.description(raw)
    head = Head()
    for ids, xyz, normals in raw["points"]:
        checked = head.new_points(ids, xyz, normals)
        head.check_new_points(checked[0], checked[2])
        head.add_points(*checked)
    head.take_placements(raw["placements"], source)
    measurements = bulk.Measurements()
    measurements.take_axes(raw["axes"])
    by_id = {axis_id: arr for axis_id, (_, arr) in raw["axes"].items()}
    for seq, pid, ptid, value, axis_id, ref, doc in raw["measurements"]:
        if pid not in head.placements or ptid not in head.point_index:
            raise store.missing(
                source,
                f"a measurement refers to {'placement' if pid not in head.placements else 'measurement point'} "
                f"{pid if pid not in head.placements else ptid!r}, which is not in the file",
            )
        inputs = doc.get("inputs")
        measurements.memory[(pid, ptid)] = Measurement(
            placement_id=pid,
            point_id=ptid,
            value=value,
            frequency_hz=None if axis_id is None else by_id[axis_id],
            sample_rate_hz=doc.get("sample_rate_hz"),
            reference=ref,
            inputs=None if inputs is None else np.array(inputs, dtype=float),
            meta=doc.get("meta", {}),
            time_utc=doc.get("time_utc", ""),
        )
    return fields, head, measurements, None


def save_new(path: Path, fields: dict, head: Head, measurements, fusion: StoredFusion | None) -> None:
    """Write a whole campaign held in memory to a new file at ``path`` atomically.

    ``fields``: name, description, created_utc, meta, geometry_path, mesh, geometry; ``measurements`` in append order.
    """

    def fill(conn):
        for key, value in (
            ("format", store.FORMAT_NAME),
            ("name", fields["name"]),
            ("description", fields["description"]),
            ("created_utc", fields["created_utc"]),
            ("sldv_version", __version__),
            ("meta", fields["meta"]),
        ):
            store.put_meta(conn, key, value)
        mesh = fields["mesh"]
        if mesh is not None or fields["geometry_path"] is not None:
            store.put_geometry(
                conn,
                fields["geometry_path"],
                None if mesh is None else mesh.vertices,
                None if mesh is None else mesh.faces,
            )
        geo = fields.get("geometry")
        if geo is not None:  # the nodes are stored once: as the mesh's vertices when they are those
            shared = mesh is not None and geo.mesh is not None and np.array_equal(mesh.vertices, geo.nodes)
            store.put_structure(
                conn,
                geo.node_ids,
                None if shared else geo.nodes,
                geo.lines,
                {"units": geo.units, "length_factor_to_mm": geo.length_factor_to_mm, "source": geo.source},
            )
        if head.point_ids:
            store.put_points(conn, 1, head.point_ids, head.points, head.normals)
        for seq, pl in enumerate(head.placements.values(), start=1):
            store.put_placement(conn, seq, pl.placement_id, pl.to_doc())
        bulk.put_memory_measurements(conn, measurements)
        if fusion is not None:
            fstore.put_memory_fusion(conn, fusion)

    store.write_new_file(path, fill)
