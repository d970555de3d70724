"""The trace buffer: rows kept as dicts, columns built at the end with the schema's types and
defaults, exactly as writing each row into the column arrays would."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from ua_sumo.trace import COLUMNS, Column, TraceBuffer

EXTRA = (Column("det_warning", "bool", "-", "a detector's warning"),
         Column("det_score", "f8", "-", "its score"),
         Column("det_state", "str", "-", "its state"))  # fmt: skip


def test_columns_take_schema_types_and_defaults():
    buf = TraceBuffer(3, EXTRA)
    buf.append({"time_s": 0.02, "step": 0, "gear": 3, "det_warning": True, "det_state": "on"})
    buf.append({"time_s": 0.04, "step": 1, "lane": 1, "det_score": np.float32(0.5)})
    assert len(buf) == 2
    frame = buf.to_frame()
    assert list(frame.columns) == [c.name for c in COLUMNS + EXTRA]
    assert len(frame) == 2
    for c in COLUMNS + EXTRA:
        want = object if c.dtype == "str" else np.dtype(c.dtype)
        assert frame[c.name].dtype == want, c.name
    assert frame["time_s"].tolist() == [0.02, 0.04]
    assert frame["gear"].tolist() == [3, 0]  # an unfilled int is 0
    assert frame["lane"].tolist() == [0, 1]
    assert frame["det_warning"].tolist() == [True, False]
    assert frame["det_score"].iloc[1] == 0.5 and math.isnan(frame["det_score"].iloc[0])
    assert frame["det_state"].tolist() == ["on", ""]
    assert math.isnan(frame["speed_mps"].iloc[0])  # an unfilled float is NaN


def test_a_full_buffer_and_unknown_columns_are_refused():
    buf = TraceBuffer(1)
    buf.append({"time_s": 0.0})
    with pytest.raises(IndexError, match="full"):
        buf.append({"time_s": 0.02})
    bad = TraceBuffer(2)
    bad.append({"time_s": 0.0, "no_such_column": 1.0})
    with pytest.raises(KeyError, match="no_such_column"):
        bad.to_frame()


def test_an_empty_buffer_gives_the_empty_schema():
    frame = TraceBuffer(5, EXTRA).to_frame()
    assert len(frame) == 0 and list(frame.columns) == [c.name for c in COLUMNS + EXTRA]


def test_fixed_values_give_the_table_of_dict_rows_and_the_dict_overrides():
    """A row as a tuple of the fixed columns plus a dict builds the same table as the whole
    row as one dict; a dict value overrides the fixed one, and a missing dict key does not."""
    fixed = ("time_s", "gear", "leader_id", "collision", "det_score")
    rows = [
        ((0.02, 3, "a", True, 0.5), {"det_state": "on", "lane": 1}),
        ((0.04, 2, "", False, math.nan), {"gear": 4, "det_warning": True}),
        ((0.06, 1, "b", np.bool_(True), np.float32(0.25)), {}),
    ]
    whole, parts = TraceBuffer(4, EXTRA), TraceBuffer(4, EXTRA, fixed)
    for values, rest in rows:
        whole.append({**dict(zip(fixed, values, strict=True)), **rest})
        parts.append(rest, values)
    a, b = whole.to_frame(), parts.to_frame()
    pd.testing.assert_frame_equal(a, b)
    assert b["gear"].tolist() == [3, 4, 1]
    with pytest.raises(ValueError, match="5 fixed values"):
        parts.append({}, (0.0,))
    with pytest.raises(KeyError, match="fixed"):
        TraceBuffer(1, fixed=("no_such_column",))
