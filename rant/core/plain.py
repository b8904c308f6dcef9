"""Plain data trees, their file format and their validation: what a checkpoint may hold.

A plain tree is ``None``, ``bool``, ``int``, ``float``, ``str``, ``bytes``, a numpy array of
booleans or numbers, or a list or str-keyed dict of plain trees. :func:`dumps` stores one as
a single ``.npz`` archive: every array as its own ``.npy`` member, the rest as one msgpack
document that refers to the arrays by index. :func:`loads` reads it with numpy's
``allow_pickle=False`` and msgpack with no hooks but this format's two extension types, so
a file can only ever carry data, never code. What it holds is then checked by its reader
with :class:`Reader` (exact keys, types, ranges, dtypes, shapes), like any other input;
anything wrong raises :class:`StateError` naming the path of the bad item.
"""

from __future__ import annotations

import io
import math
import zipfile
from collections.abc import Iterable, Sequence
from typing import TypeAlias

import msgpack
import numpy as np

Plain: TypeAlias = (
    "bool | int | float | str | bytes | np.ndarray | list[Plain] | dict[str, Plain] | None")
State: TypeAlias = "dict[str, Plain]"

# msgpack extension types of the format: an array by its member index, an int too wide
# for msgpack's 64 bits (a PCG64 state is 128-bit), as signed little-endian bytes.
_EXT_ARRAY = 1
_EXT_BIGINT = 2
_FORMAT = 1  # version of this layout, stored as the document's "plain" key
_ZIP_MAGIC = b"PK\x03\x04"  # an .npz is a zip archive
_ARRAY_KINDS = "biuf"  # bool, signed, unsigned, float: no objects, strings or records


class StateError(ValueError):
    """A state tree (or the file holding one) is not what its reader expects."""


def _check_array(a: np.ndarray, path: str) -> None:
    if a.dtype.kind not in _ARRAY_KINDS or a.dtype.fields is not None:
        raise StateError(f"{path}: arrays hold booleans or numbers only, got dtype {a.dtype}")


def _pack(tree: Plain, arrays: list[np.ndarray], path: str) -> object:
    """``tree`` with arrays and wide ints replaced by extension types; refuse non-plain data."""
    t = type(tree)
    if tree is None or t in (bool, float, str, bytes):
        return tree
    if t is int:
        assert isinstance(tree, int)
        if -(2**63) <= tree < 2**64:
            return tree
        return msgpack.ExtType(_EXT_BIGINT, tree.to_bytes(
            (tree.bit_length() + 8) // 8, "little", signed=True))
    if isinstance(tree, np.ndarray):
        _check_array(tree, path)
        arrays.append(np.ascontiguousarray(tree))
        return msgpack.ExtType(_EXT_ARRAY, (len(arrays) - 1).to_bytes(4, "little"))
    if t is list:
        assert isinstance(tree, list)
        return [_pack(v, arrays, f"{path}[{k}]") for k, v in enumerate(tree)]
    if t is dict:
        assert isinstance(tree, dict)
        out = {}
        for k, v in tree.items():
            if type(k) is not str:
                where = path or "state"
                raise StateError(f"{where}: dict keys must be str, got {type(k).__name__}")
            out[k] = _pack(v, arrays, f"{path}.{k}" if path else k)
        return out
    raise StateError(f"{path or 'state'}: not plain data: {t.__module__}.{t.__qualname__}")


def dumps(tree: State) -> bytes:
    """``tree`` as the bytes of one ``.npz`` archive; StateError if it is not plain data."""
    arrays: list[np.ndarray] = []
    doc = msgpack.packb({"plain": _FORMAT, "tree": _pack(tree, arrays, "")}, use_bin_type=True)
    buf = io.BytesIO()
    members = {"tree": np.frombuffer(doc, dtype=np.uint8),
               **{f"a{k}": a for k, a in enumerate(arrays)}}
    np.savez(buf, allow_pickle=False, **members)
    return buf.getvalue()


def loads(data: bytes, name: str = "state") -> State:
    """The tree stored by :func:`dumps`; StateError (naming ``name``) for anything else.

    Only the layout is checked here (a tree whose arrays are all present and numeric); the
    caller validates the contents with :class:`Reader`.
    """
    if data[:1] == b"\x80":
        raise StateError(f"{name}: a pickle, which is never loaded (unpickling can run code)")
    if not data.startswith(_ZIP_MAGIC):
        raise StateError(f"{name}: not a plain-data archive (.npz)")
    try:
        archive = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise StateError(f"{name}: not a readable plain-data archive (.npz): {exc}") from None
    with archive:
        members = set(archive.files)
        if "tree" not in members:
            raise StateError(f"{name}: no 'tree' member: not a plain-data archive")
        try:
            doc_bytes = archive["tree"]
            if doc_bytes.dtype != np.uint8 or doc_bytes.ndim != 1:
                raise StateError(f"{name}: member 'tree' is not a byte string")
            used: set[int] = set()

            def hook(code: int, payload: bytes) -> object:
                if code == _EXT_BIGINT:
                    return int.from_bytes(payload, "little", signed=True)
                if code == _EXT_ARRAY and len(payload) == 4:
                    k = int.from_bytes(payload, "little")
                    if f"a{k}" not in members or k in used:
                        raise StateError(f"{name}: array a{k} missing or used twice")
                    used.add(k)
                    a = archive[f"a{k}"]
                    _check_array(a, f"{name}: array a{k}")
                    return a
                raise StateError(f"{name}: unknown msgpack extension type {code}")

            doc = msgpack.unpackb(doc_bytes.tobytes(), raw=False, strict_map_key=True,
                                  ext_hook=hook, use_list=True)
        except StateError:
            raise
        except (ValueError, TypeError, OSError, EOFError, zipfile.BadZipFile,
                msgpack.UnpackException) as exc:
            raise StateError(f"{name}: unreadable: {exc}") from None
    if members - {"tree"} != {f"a{k}" for k in used}:
        raise StateError(f"{name}: members not referenced by the tree")
    if not isinstance(doc, dict) or doc.get("plain") != _FORMAT or set(doc) != {"plain",
                                                                                "tree"}:
        raise StateError(f"{name}: not format {_FORMAT} of a plain-data archive")
    tree = doc["tree"]
    if not isinstance(tree, dict):
        raise StateError(f"{name}: the top of the tree is not a dict")
    return tree


def equal(a: Plain, b: Plain) -> bool:
    """Whether two trees are the same data: same types, arrays equal in dtype, shape, bits."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and a.tobytes() == b.tobytes())
    if type(a) is not type(b):
        return False
    if isinstance(a, list):
        assert isinstance(b, list)
        return len(a) == len(b) and all(equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        assert isinstance(b, dict)
        return a.keys() == b.keys() and all(equal(a[k], b[k]) for k in a)
    if isinstance(a, float):
        assert isinstance(b, float)
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


_KINDS = {"b": "booleans", "i": "signed integers", "u": "unsigned integers", "f": "floats"}


class Reader:
    """Checked access to one dict of a state tree; every error names the item's path."""

    def __init__(self, tree: Plain, path: str = "state") -> None:
        """Wrap ``tree``, which must be a dict."""
        if not isinstance(tree, dict):
            raise StateError(f"{path}: expected a dict, got {type(tree).__name__}")
        self.tree: dict[str, Plain] = tree
        self.path = path

    def _at(self, key: str) -> str:
        return f"{self.path}.{key}"

    def error(self, key: str, what: str) -> StateError:
        """A StateError about item ``key``."""
        return StateError(f"{self._at(key)}: {what}")

    def keys(self, expected: Iterable[str]) -> None:
        """Require exactly these keys: name the missing and the unknown ones."""
        want = set(expected)
        have = set(self.tree)
        if want != have:
            parts = []
            if want - have:
                parts.append("missing " + ", ".join(sorted(want - have)))
            if have - want:
                parts.append("unknown " + ", ".join(sorted(have - want)))
            raise StateError(f"{self.path}: " + "; ".join(parts))

    def _get(self, key: str) -> Plain:
        if key not in self.tree:
            raise self.error(key, "missing")
        return self.tree[key]

    def integer(self, key: str, lo: int | None = None, hi: int | None = None) -> int:
        """An int (not a bool) in ``[lo, hi]``."""
        v = self._get(key)
        if type(v) is not int:
            raise self.error(key, f"expected an int, got {type(v).__name__}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.error(key, f"{v} outside [{lo}, {hi}]")
        return v

    def optional_integer(self, key: str, lo: int | None = None) -> int | None:
        """None or an int >= ``lo``."""
        return None if self._get(key) is None else self.integer(key, lo)

    def real(self, key: str, finite: bool = True) -> float:
        """A float, finite unless ``finite`` is False."""
        v = self._get(key)
        if type(v) is not float:
            raise self.error(key, f"expected a float, got {type(v).__name__}")
        if finite and not math.isfinite(v):
            raise self.error(key, f"not finite: {v}")
        return v

    def boolean(self, key: str) -> bool:
        """A bool."""
        v = self._get(key)
        if type(v) is not bool:
            raise self.error(key, f"expected a bool, got {type(v).__name__}")
        return v

    def string(self, key: str, choices: Sequence[str] | None = None) -> str:
        """A str, one of ``choices`` if given."""
        v = self._get(key)
        if type(v) is not str:
            raise self.error(key, f"expected a str, got {type(v).__name__}")
        if choices is not None and v not in choices:
            raise self.error(key, f"{v!r} not one of {list(choices)}")
        return v

    def raw(self, key: str, length: int | None = None) -> bytes:
        """A byte string, of ``length`` bytes if given."""
        v = self._get(key)
        if type(v) is not bytes:
            raise self.error(key, f"expected bytes, got {type(v).__name__}")
        if length is not None and len(v) != length:
            raise self.error(key, f"expected {length} bytes, got {len(v)}")
        return v

    def sequence(self, key: str) -> list[Plain]:
        """A list (its items checked by the caller)."""
        v = self._get(key)
        if type(v) is not list:
            raise self.error(key, f"expected a list, got {type(v).__name__}")
        assert isinstance(v, list)
        return v

    def child(self, key: str) -> Reader:
        """A nested dict, as a Reader."""
        return Reader(self._get(key), self._at(key))

    def children(self, key: str) -> list[Reader]:
        """A list of dicts, as Readers."""
        return [Reader(v, f"{self._at(key)}[{k}]") for k, v in enumerate(self.sequence(key))]

    def array(self, key: str, kind: str, shape: Sequence[int | None],
              itemsize: int = 8) -> np.ndarray:
        """An array of dtype kind ``kind`` ('b', 'i', 'u', 'f') and ``itemsize`` bytes (1 for
        bool), native byte order, of ``shape`` (None: any length on that axis)."""
        v = self._get(key)
        if not isinstance(v, np.ndarray):
            raise self.error(key, f"expected an array, got {type(v).__name__}")
        size = 1 if kind == "b" else itemsize
        if v.dtype.kind != kind or v.dtype.itemsize != size or not v.dtype.isnative:
            raise self.error(key, f"expected {_KINDS[kind]} of {size} bytes, got {v.dtype}")
        if len(v.shape) != len(shape) or any(
                s is not None and s != n for s, n in zip(shape, v.shape, strict=True)):
            want = tuple("*" if s is None else s for s in shape)
            raise self.error(key, f"expected shape {want}, got {v.shape}")
        return v

    def generator(self, key: str) -> dict[str, Plain]:
        """A numpy PCG64 bit-generator state (``Generator.bit_generator.state``), checked."""
        r = self.child(key)
        r.keys(("bit_generator", "state", "has_uint32", "uinteger"))
        r.string("bit_generator", ("PCG64",))
        inner = r.child("state")
        inner.keys(("state", "inc"))
        state = inner.integer("state", 0, 2**128 - 1)
        inc = inner.integer("inc", 0, 2**128 - 1)
        if inc % 2 == 0:
            raise inner.error("inc", "a PCG64 increment is odd")
        return {"bit_generator": "PCG64", "state": {"state": state, "inc": inc},
                "has_uint32": r.integer("has_uint32", 0, 1), "uinteger": r.integer("uinteger", 0,
                                                                           2**32 - 1)}
