"""False nearest neighbours (Kennel et al. 1992) on systems of known dimension, and on MA."""

import numpy as np

from ua_sumo.detect.fnn import (
    delay_embedding,
    false_nearest_neighbours,
    henon_x,
    lorenz_x,
)


def test_delay_embedding_rows():
    e = delay_embedding(np.arange(10.0), 3, 2)
    np.testing.assert_array_equal(e[0], [0, 2, 4])
    assert e.shape == (6, 3)


def test_sine_needs_two_dimensions():
    rng = np.random.default_rng(1)
    t = np.arange(3000) * 0.05
    x = np.sin(t) + 1e-3 * rng.standard_normal(len(t))
    r = false_nearest_neighbours(x, 4, delay=31, theiler=5)  # a quarter period
    assert r.fraction[0] > 0.3  # the rising and the falling branch fold onto each other
    assert r.embedding_dimension(0.01) == 2


def test_henon_map_needs_two():
    r = false_nearest_neighbours(henon_x(2000), 4, delay=1)
    assert r.fraction[0] > 0.5
    assert r.embedding_dimension(0.01) == 2


def test_lorenz_needs_three():
    r = false_nearest_neighbours(lorenz_x(4000)[::2], 4, delay=8, theiler=10)
    assert r.fraction[1] > 0.02  # two dimensions still cross the attractor
    assert r.embedding_dimension(0.01) == 3


def test_modified_acceleration_of_the_drives_needs_at_least_three(table):
    """Fig. 2.13: the dissertation finds an embedding dimension of at least three for MA.

    On the scripted drives (points every 0.1 s, one trial's MA after another) the false share
    falls below 10 % only at d >= 3, as in the text."""
    ma = np.concatenate([s.ma for s in table.series])
    r = false_nearest_neighbours(ma, 6, delay=1, theiler=3)
    assert np.all(np.diff(r.fraction) <= 0.02)  # falls with d (up to noise)
    assert r.embedding_dimension(0.10) >= 3
