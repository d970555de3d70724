"""Reading a ``torch.save`` checkpoint of plain values and tensors without importing torch.

An episode needs only the detector's weights as numpy arrays, but ``torch.load`` makes every
process that builds a detector import torch first (about 3 s: a Ray actor's start, a spawned
worker, the CLI). ``read_checkpoint`` reads the same file as numpy arrays, with the safety of
``torch.load(weights_only=True)``: the pickle may name only the globals listed in ``_GLOBALS``
(an ``OrderedDict``, a tensor's rebuild and the typed storages), and any other is refused with
its name before anything is built from it.

The format read (torch's zip serialization, the one ``torch.save`` writes since torch 1.6):
``<root>/data.pkl`` is a pickle whose persistent ids ``("storage", StorageType, key, location,
numel)`` name the raw little- or big-endian element buffers ``<root>/data/<key>`` (the byte
order in ``<root>/byteorder``; absent means little), and each tensor is
``torch._utils._rebuild_tensor_v2(storage, offset, size, stride, requires_grad, hooks[, meta])``
with offset and strides counted in elements. A tensor comes back as a new C-ordered numpy array
with its dtype, shape and elements; the legacy (non-zip) format is refused.
"""

from __future__ import annotations

import pickle
import zipfile
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np

_STORAGE_DTYPES = {
    "DoubleStorage": np.float64,
    "FloatStorage": np.float32,
    "HalfStorage": np.float16,
    "LongStorage": np.int64,
    "IntStorage": np.int32,
    "ShortStorage": np.int16,
    "CharStorage": np.int8,
    "ByteStorage": np.uint8,
    "BoolStorage": np.bool_,
}


class _Storage:
    """A storage type named by the pickle (its numpy dtype)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.dtype = np.dtype(_STORAGE_DTYPES[name])


def _rebuild_tensor(storage: np.ndarray, offset: int, size: tuple, stride: tuple, *_: Any):
    if len(size) != len(stride):
        raise ValueError(f"tensor of size {size} has strides {stride}")
    if 0 in size:
        return np.empty(size, storage.dtype)
    last = offset + sum((n - 1) * s for n, s in zip(size, stride, strict=True))
    if offset < 0 or min(stride, default=0) < 0 or last >= storage.size:
        raise ValueError(
            f"tensor at offset {offset}, size {size}, strides {stride} reaches past its storage "
            f"of {storage.size} elements"
        )
    item = storage.dtype.itemsize
    view = np.lib.stride_tricks.as_strided(
        storage[offset:], shape=size, strides=tuple(s * item for s in stride), writeable=False
    )
    return np.array(view, order="C")


_GLOBALS: dict[tuple[str, str], Any] = {
    ("collections", "OrderedDict"): OrderedDict,
    ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor,
    **{("torch", name): _Storage(name) for name in _STORAGE_DTYPES},
}


class _Unpickler(pickle.Unpickler):
    def __init__(self, data: bytes, archive: zipfile.ZipFile, root: str, byteorder: str) -> None:
        import io

        super().__init__(io.BytesIO(data))
        self._archive, self._root = archive, root
        self._order = "<" if byteorder == "little" else ">"
        self._storages: dict[str, np.ndarray] = {}

    def find_class(self, module: str, name: str) -> Any:
        try:
            return _GLOBALS[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(
                f"checkpoint names {module}.{name}, which a weights-only read does not allow"
            ) from None

    def persistent_load(self, pid: Any) -> np.ndarray:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise pickle.UnpicklingError(f"unknown persistent id {pid!r}")
        _, kind, key, _location, numel = pid
        if not isinstance(kind, _Storage):
            raise pickle.UnpicklingError(f"storage of unsupported type {kind!r}")
        if key not in self._storages:
            raw = self._archive.read(f"{self._root}/data/{key}")
            dtype = kind.dtype.newbyteorder(self._order)
            if len(raw) < numel * dtype.itemsize:
                raise ValueError(
                    f"storage {key} holds {len(raw)} bytes, fewer than {numel} {kind.name} elements"
                )
            self._storages[key] = np.frombuffer(raw, dtype, count=numel).astype(kind.dtype)
        return self._storages[key]


def read_checkpoint(path: str | Path) -> Any:
    """The object ``torch.save`` wrote to ``path``, its tensors as numpy arrays."""
    path = Path(path)
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a torch zip checkpoint (torch.save since torch 1.6)")
    with zipfile.ZipFile(path) as archive:
        pickles = [n for n in archive.namelist() if n.endswith("/data.pkl") and n.count("/") == 1]
        if len(pickles) != 1:
            raise ValueError(f"{path}: expected one <root>/data.pkl, found {len(pickles)}")
        root = pickles[0].split("/")[0]
        names = set(archive.namelist())
        order = f"{root}/byteorder"
        byteorder = archive.read(order).decode().strip() if order in names else "little"
        if byteorder not in ("little", "big"):
            raise ValueError(f"{path}: unknown byte order {byteorder!r}")
        return _Unpickler(archive.read(pickles[0]), archive, root, byteorder).load()
