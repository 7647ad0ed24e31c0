"""gaitopt.simulate's sampling: map_samples (a function at every sample of a run, by maps
cached per size, a run's last chunk padded up to a power of two, the parameters passed once)
and call_buffered (CasADi's function buffer, no DM conversions)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gaitopt import simulate
from gaitopt.model.dynamics import build_model
from gaitopt.model.parameters import Topology

from .conftest import make_problem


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


def test_buffered_calls_equal_ordinary_calls_and_raise_as_they_do():
    """call_buffered gives an ordinary call's numbers to the bit, and a failed evaluation
    (CVODES out of steps) raises the same RuntimeError."""
    x, p = ca.MX.sym("x", 2), ca.MX.sym("p")
    dae = {"x": x, "p": p, "ode": ca.vertcat(x[1], -p * x[0])}
    opts = {"disable_internal_warnings": True}
    grid = [0.5 * k for k in range(1, 5)]
    ok = ca.integrator("ok", "cvodes", dae, 0.0, grid, opts)
    x0, p0 = np.array([1.0, 0.0]), np.array([4.0])
    np.testing.assert_array_equal(simulate.call_buffered(ok, {"x0": x0, "p": p0}, "xf"),
                                  np.asarray(ok(x0=x0, p=p0)["xf"]))
    starved = ca.integrator("starved", "cvodes", dae, 0.0, grid, {**opts, "max_num_steps": 2})
    with pytest.raises(RuntimeError, match="CV_TOO_MUCH_WORK"):
        starved(x0=x0, p=p0)
    with pytest.raises(RuntimeError, match="CV_TOO_MUCH_WORK"):
        simulate.call_buffered(starved, {"x0": x0, "p": p0}, "xf")


def test_a_cvodes_failure_is_a_simulation_error(monkeypatch):
    """Through the simulator (its chunks evaluated buffered): a run out of steps between two
    samples is a SimulationError naming the cause, not a crash."""
    problem = make_problem("paper_fig5.yaml")
    model = build_model(Topology.of(problem.robot))
    p = simulate.parameter_vector(problem, model)
    monkeypatch.setattr(simulate, "MAX_STEPS_PER_SAMPLE", 1)
    sim = simulate.Simulator(model)
    with pytest.raises(simulate.SimulationError, match="more than 1 steps"):
        sim.run(simulate.initial_state(problem, model, p), p, 0.05, 4)
