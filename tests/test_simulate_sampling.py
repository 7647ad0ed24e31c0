"""gaitopt.simulate.map_samples: a function at every sample of a run, by maps cached per size
(a run's last chunk padded up to a power of two), the parameters passed once."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gaitopt import simulate


@pytest.fixture
def fun():
    """A function of (x, p) with a 2 x 2 output, so the layout of its columns shows."""
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    return ca.Function("f", [x, p], [ca.reshape(ca.vertcat(ca.sin(x) * p[0], p[1]), 2, 2)])


@pytest.mark.parametrize("n", [1, 63, 64, 65, 1000, simulate.MAP_CHUNK + 1])
def test_map_samples_is_the_function_at_every_sample(fun, n):
    """Each sample's output matrix side by side, as fun.map(n) lays them out, for sizes on
    and off the mapped ones and across a chunk's end; exact (the same function's
    arithmetic, whatever the size of its map or the padding)."""
    rng = np.random.default_rng(n)
    states, p = rng.normal(size=(3, n)), np.array([2.0, -0.5])
    expected = np.asarray(fun.map(n)(states, np.tile(p[:, None], (1, n))))
    np.testing.assert_array_equal(simulate.map_samples(fun, states, p), expected)


def test_maps_are_built_once_per_size(fun, monkeypatch):
    """Runs of many lengths meet at most the power-of-two sizes from MAP_SMALLEST to
    MAP_CHUNK: no map is built for a run whose size class was met before."""
    built = []
    original = ca.Function.map

    def counting(self, *args):
        built.append(args[2])               # map(name, parallelization, n, reduce_in, ...)
        return original(self, *args)

    monkeypatch.setattr(ca.Function, "map", counting)
    p = np.array([1.0, 0.0])
    for n in (100, 101, 127, 128, 9000, 9001, 3000):
        simulate.map_samples(fun, np.zeros((3, n)), p)
    assert sorted(built) == [128, 1024, 4096]
    assert simulate.map_size(1) == simulate.MAP_SMALLEST
    assert simulate.map_size(simulate.MAP_CHUNK) == simulate.MAP_CHUNK
