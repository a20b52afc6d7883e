"""How a campaign file's payloads are written: CRC-32 of every record, arrays as .npy bytes, JSON documents."""

from __future__ import annotations

import io
import itertools
import json
import struct
import zlib

import numpy as np

from ..exceptions import FileFormatError, InputError

_NPY_HEADERS: dict = {}  # (dtype, shape) -> the .npy header np.save would write for it
DTYPES = {"c16": np.dtype("<c16"), "f8": np.dtype("<f8")}


def crc(*parts) -> int:
    """CRC-32 over length-prefixed fields (None, str, int and bytes are distinguished)."""
    c = 0
    for p in parts:
        if p is None:
            b = b"N"
        elif isinstance(p, str):
            b = b"S" + p.encode("utf-8")
        elif isinstance(p, int):
            b = b"I" + str(p).encode()
        else:
            b = b"B" + bytes(p)
        c = zlib.crc32(struct.pack("<Q", len(b)), c)
        c = zlib.crc32(b, c)
    return c


def record_crc(fields: str, *blobs) -> int:
    """Fast CRC-32 of a row: its scalar fields already joined unambiguously, then its blobs."""
    c = zlib.crc32(fields.encode("utf-8", "surrogatepass"))
    for b in blobs:
        if b is None:
            c = zlib.crc32(b"|N", c)
        else:
            c = zlib.crc32(b, zlib.crc32(b"|B%d:" % len(b), c))
    return c


def value_crc(seq, pid: str, ptid: str, kind: str, code: str, n: int, axis_id, ib, head) -> int:
    """CRC-32 of what streaming reads of a ``measurements`` row: ids, kind, axis, inputs and the first chunk.

    Kept apart from the rest of the row (:func:`row_crc`) so that ``iter_stack``
    checks every byte it uses without fetching the JSON and the reference.
    """
    text = (
        f"{seq}|{len(pid)}:{pid}|{len(ptid)}:{ptid}|{kind}|{code}|{n}|{axis_id}|"
        f"{-1 if ib is None else len(ib)}|{len(head)}"
    )
    c = zlib.crc32(text.encode("utf-8", "surrogatepass"))
    if ib is not None:
        c = zlib.crc32(ib, c)
    return zlib.crc32(head, c)


def row_crc(seq, vcrc: int, doc: str, rb) -> int:
    """CRC-32 of the rest of a ``measurements`` row (its JSON and reference), chained to its value CRC."""
    c = zlib.crc32(f"{seq}|{vcrc}|{len(doc)}:{doc}|{-1 if rb is None else len(rb)}".encode("utf-8", "surrogatepass"))
    return c if rb is None else zlib.crc32(rb, c)


_crc32 = zlib.crc32  # (one global lookup a call in the per-row methods below, not two)


class RowCrcs:
    """:func:`value_crc` and :func:`row_crc` of many rows, what rows share formatted once.

    A pass over many rows checks every one; the rows of one bulk append share
    their placement, kind, type, length, axis and JSON document, so those parts of
    the CRC texts are formatted and encoded once (kept by value: the same result
    as the functions for any row). Rows' fields come from SQLite, whose typing
    keeps values that compare equal rendered the same (an INTEGER column holds
    no integral REAL), so a cached text is the text the function would format.
    """

    _LIMIT = 4096  # distinct cached texts of each kind (a pass over many bulk appends stays small)

    def __init__(self):
        self._pid: dict = {}
        self._tail: dict = {}
        self._doc: dict = {}

    def value_crc(self, seq, pid, ptid, kind, code, n, axis_id, ib, head) -> int:
        """:func:`value_crc` of one row."""
        mid = self._pid.get(pid)
        if mid is None:
            if len(self._pid) > self._LIMIT:
                self._pid.clear()
            mid = self._pid[pid] = f"|{len(pid)}:{pid}|"
        key = (kind, code, n, axis_id, -1, len(head)) if ib is None else (kind, code, n, axis_id, len(ib), len(head))
        tail = self._tail.get(key)
        if tail is None:
            if len(self._tail) > self._LIMIT:
                self._tail.clear()
            tail = self._tail[key] = "|%s|%s|%s|%s|%s|%s" % key
        c = _crc32(f"{seq}{mid}{len(ptid)}:{ptid}{tail}".encode("utf-8", "surrogatepass"))
        return _crc32(head, c if ib is None else _crc32(ib, c))

    def row_crc(self, seq, vcrc, doc, rb) -> int:
        """:func:`row_crc` of one row."""
        part = self._doc.get(doc)
        if part is None:
            if len(self._doc) > self._LIMIT:
                self._doc.clear()
            part = self._doc[doc] = f"{len(doc)}:{doc}|".encode("utf-8", "surrogatepass")
        c = _crc32(part, _crc32(f"{seq}|{vcrc}|".encode("utf-8", "surrogatepass")))
        if rb is None:
            return _crc32(b"-1", c)
        return _crc32(rb, _crc32(str(len(rb)).encode(), c))


def _encoded(texts: list) -> list:
    try:  # strict UTF-8 (faster) gives the bytes surrogatepass gives, when it can encode them at all
        return list(map(str.encode, texts))
    except UnicodeEncodeError:
        return list(map(str.encode, texts, itertools.repeat("utf-8"), itertools.repeat("surrogatepass")))


def batch_value_crcs(seqs, pid, ptids, kind, code, n, axis_id, ibs, heads) -> list | None:
    """:func:`value_crc` of many rows that share their placement, kind, type, length and axis, at once.

    ``seqs``, ``ptids``, ``ibs`` and ``heads`` hold one item a row; the inputs must
    be all None or all present, the heads all of one length, else None is
    returned (the caller then uses :func:`value_crc` row by row). The text is
    :func:`value_crc`'s, its shared parts formatted once and every step a
    C-level ``map`` over the rows (no Python call a row).
    """
    hlen = len(heads[0])
    ilen = -1 if ibs[0] is None else len(ibs[0])
    if set(map(len, heads)) != {hlen}:
        return None
    if ibs.count(None) != len(ibs) if ilen < 0 else None in ibs or set(map(len, ibs)) != {ilen}:
        return None
    mid = f"|{len(pid)}:{pid}|"
    tail = f"|{kind}|{code}|{n}|{axis_id}|{ilen}|{hlen}"
    texts = [f"{seq}{mid}{len(ptid)}:{ptid}{tail}" for seq, ptid in zip(seqs, ptids)]
    out = map(_crc32, _encoded(texts))
    if ilen >= 0:
        out = map(_crc32, ibs, out)
    return list(map(_crc32, heads, out))


def batch_row_crcs(seqs, vcrcs, doc: str) -> list:
    """:func:`row_crc` of many rows with no reference and the same JSON document, at once."""
    rest = f"{len(doc)}:{doc}|-1".encode("utf-8", "surrogatepass")  # row_crc's text after "{seq}|{vcrc}|"
    texts = [f"{seq}|{vcrc}|" for seq, vcrc in zip(seqs, vcrcs)]
    return list(map(_crc32, itertools.repeat(rest), map(_crc32, _encoded(texts))))


def _npy_header(dtype: np.dtype, shape: tuple) -> bytes:
    key = (dtype.str, shape)
    head = _NPY_HEADERS.get(key)
    if head is None:
        if len(_NPY_HEADERS) > 256:
            _NPY_HEADERS.clear()
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            buf, {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False, "shape": shape}
        )
        head = _NPY_HEADERS[key] = buf.getvalue()
    return head


def encode_array(a) -> bytes | None:
    """The ``.npy`` bytes of an array, exactly what ``np.save`` writes for a C-ordered one (hashable)."""
    if a is None:
        return None
    arr = np.asarray(a)
    if not _plain(arr):
        buf = io.BytesIO()
        np.save(buf, arr, allow_pickle=False)
        return buf.getvalue()
    return _npy_header(arr.dtype, arr.shape) + np.ascontiguousarray(arr).tobytes()


def encode_array_buffer(a) -> bytearray | bytes:
    """:func:`encode_array` for big arrays: the values are copied once, straight into the blob.

    np.save would copy them two or three times (768 MB of fused velocity per
    ``sldv fuse`` of 10 000 x 3 x 1600 lines); the blob is the same ``.npy``.
    """
    arr = np.asarray(a)
    if not _plain(arr):
        return encode_array(arr)
    head = _npy_header(arr.dtype, arr.shape)
    out = bytearray(len(head) + arr.nbytes)
    out[: len(head)] = head
    np.frombuffer(out, arr.dtype, count=arr.size, offset=len(head)).reshape(arr.shape)[...] = arr
    return out


def _plain(arr: np.ndarray) -> bool:
    return _plain_dtype(arr.dtype)


def _plain_dtype(dtype: np.dtype) -> bool:
    return dtype.kind in "biufc" and dtype.fields is None and dtype.subdtype is None


def decode_array(blob, what: str, source: str):
    if blob is None:
        return None
    try:
        return np.load(io.BytesIO(blob), allow_pickle=False)
    except Exception as exc:  # numpy raises ValueError, OSError, EOFError... on bad bytes
        raise FileFormatError(f"{source}: damaged campaign file: {what} is not a readable array ({exc})") from None


def decode_array_view(blob, what: str, source: str) -> np.ndarray:
    """:func:`decode_array` without the copy: a read-only array over ``blob``'s bytes (C-ordered numbers).

    Anything else a ``.npy`` may hold is decoded by :func:`decode_array`.
    """
    try:
        buf = io.BytesIO(memoryview(blob)[:4096])  # a header np.save writes is far shorter
        major, _ = np.lib.format.read_magic(buf)
        read = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
        shape, fortran, dtype = read(buf)
        offset = buf.tell()
    except Exception:  # not a header numpy reads this way: let np.load say what is wrong
        return decode_array(blob, what, source)
    if fortran or not _plain_dtype(dtype):
        return decode_array(blob, what, source)
    count = int(np.prod(shape, dtype=np.int64))
    if len(blob) - offset != count * dtype.itemsize:
        raise FileFormatError(
            f"{source}: damaged campaign file: {what} is not a readable array (it holds "
            f"{len(blob) - offset} bytes of data for shape {shape} of {dtype})"
        )
    view = np.frombuffer(blob, dtype, count=count, offset=offset).reshape(shape)
    view.flags.writeable = False  # (a bytearray's view would be writable, and the stored row is not)
    return view


def encode_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def check_json_doc(obj, what: str) -> str:
    """``obj`` as stored JSON text, or InputError naming ``what`` if JSON cannot hold it."""
    try:
        return encode_json(obj)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be JSON-serialisable (str, numbers, lists, dicts): {exc}") from None


def decode_json(text, what: str, source: str):
    try:
        return json.loads(text)
    except (TypeError, ValueError) as exc:
        raise FileFormatError(f"{source}: damaged campaign file: {what} is not valid JSON ({exc})") from None


def value_dtype(code: str, what: str, source: str) -> np.dtype:
    if code not in DTYPES:
        raise FileFormatError(f"{source}: damaged campaign file: {what} has unknown value type {code!r}")
    return DTYPES[code]


def dtype_code(a: np.ndarray) -> str:
    return "c16" if a.dtype.kind == "c" else "f8"
