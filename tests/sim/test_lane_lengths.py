"""``lane_lengths_m`` parses a network once as it stands and answers from that after."""

from __future__ import annotations

import os
import shutil

from ua_sumo.road import net_path
from ua_sumo.sim.sumo_world import _lane_lengths, lane_lengths_m


def test_read_once_and_again_when_the_file_changes(tmp_path):
    net = tmp_path / "n.net.xml"
    shutil.copy(net_path("oval_climb"), net)
    first = lane_lengths_m(net)
    assert first["e0"] == 201.66 and len(first) == 42
    hits = _lane_lengths.cache_info().hits
    first["e0"] = -1.0  # the caller's copy: the next answer is the file's
    assert lane_lengths_m(net)["e0"] == 201.66
    assert _lane_lengths.cache_info().hits == hits + 1
    # The same path rewritten with another length: read again.
    text = net.read_text().replace('length="201.66"', 'length="201.70"', 1)
    net.write_text(text)
    os.utime(net, ns=(1, 1))  # a new modification time even within the clock's resolution
    assert lane_lengths_m(net)["e0"] == 201.70
