"""The torch-free checkpoint reader against ``torch.load(weights_only=True)``."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import zipfile
from collections import OrderedDict

import numpy as np
import pytest

from ua_sumo.detect.checkpoint import read_checkpoint
from ua_sumo.detect.default import default_weights_dir

torch = pytest.importorskip("torch")


def _same(ours, ref) -> None:
    """``ours`` (numpy) holds the same values, types and layout as ``ref`` (torch)."""
    if isinstance(ref, torch.Tensor):
        assert isinstance(ours, np.ndarray)
        want = ref.detach().contiguous().numpy()
        assert ours.dtype == want.dtype and ours.shape == want.shape
        assert ours.tobytes() == want.tobytes()
    elif isinstance(ref, dict):
        assert type(ours) is type(ref) and list(ours) == list(ref)
        for k in ref:
            _same(ours[k], ref[k])
    elif isinstance(ref, (list, tuple)):
        assert type(ours) is type(ref) and len(ours) == len(ref)
        for a, b in zip(ours, ref, strict=True):
            _same(a, b)
    else:
        assert type(ours) is type(ref) and (ours == ref or (ours != ours and ref != ref))


def test_the_shipped_weights_read_as_torch_reads_them():
    path = default_weights_dir() / "model.pt"
    _same(read_checkpoint(path), torch.load(path, weights_only=True))


def test_views_dtypes_and_plain_values(tmp_path):
    g = torch.Generator().manual_seed(3)
    base = torch.randn(5, 7, generator=g, dtype=torch.float64)
    blob = {
        "format": "x",
        "n": 3,
        "nan": float("nan"),
        "flags": [True, None, (1, 2.5)],
        "state": OrderedDict(
            [
                ("w", base),
                ("wt", base.t()),  # strides (1, 7) on a shared storage
                ("row", base[2]),  # an offset into it
                ("cols", base[:, 1:6:2]),
                ("f32", torch.randn(4, generator=g)),
                ("i64", torch.arange(-3, 9)),
                ("b", torch.tensor([True, False, True])),
                ("empty", torch.zeros(0, 3)),
                ("scalar", torch.tensor(2.75)),
            ]
        ),
    }
    path = tmp_path / "m.pt"
    torch.save(blob, path)
    _same(read_checkpoint(path), torch.load(path, weights_only=True))


def test_a_global_outside_the_list_is_refused_by_name(tmp_path):
    path = tmp_path / "bad.pt"
    torch.save({"w": torch.ones(2)}, path)
    with zipfile.ZipFile(path) as z:
        items = {n: z.read(n) for n in z.namelist()}
    pkl = next(n for n in items if n.endswith("/data.pkl"))
    items[pkl] = pickle.dumps({"w": os.getcwd}, protocol=2)  # names posix.getcwd
    with zipfile.ZipFile(path, "w") as z:
        for n, data in items.items():
            z.writestr(n, data)
    with pytest.raises(pickle.UnpicklingError, match="getcwd"):
        read_checkpoint(path)
    legacy = tmp_path / "legacy.pt"
    torch.save({"w": torch.ones(2)}, legacy, _use_new_zipfile_serialization=False)
    with pytest.raises(ValueError, match="not a torch zip checkpoint"):
        read_checkpoint(legacy)


def test_building_the_default_detector_imports_no_torch():
    code = (
        "import sys\n"
        "from ua_sumo.detect.config import DetectorConfig, build_detectors\n"
        "build_detectors(DetectorConfig(kinds=('sequential',)))\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
