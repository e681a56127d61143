"""The compiled car-like flow (`systems/car_like_kernels.py`) against the numpy flow it twins.

The numpy `flow_with_steering_stop` is itself checked against solve_ivp (tests/systems/test_systems.py
via `CarLike.flow`, and tests/systems/test_kinematic_models.py for the stop); here the compiled
kernel must reproduce it to rounding, on both drives, across the stop, for zero steering
rates, batch shapes and non-finite inputs. Not bitwise: numpy's float64 tan is its own SIMD
routine, which differs from libm's (numba's) in the last bit for ~0.5 % of arguments; every
other operation is the same, in the same order."""

import math
import warnings

import numpy as np
import pytest

from nonholonomic_envs.systems import car_like_kernels as ck
from nonholonomic_envs.systems.car_like import CarLike, flow_with_steering_stop


def _numpy_flow(system, q, u, dt):
    return flow_with_steering_stop(system.free_qdot, q, u, dt, 3, float(system.params.phi_max), system.substeps)


@pytest.mark.parametrize("drive", ["rear", "front"])
def test_compiled_flow_is_the_numpy_flow(drive):
    system = CarLike(drive=drive, l=0.7, phi_max=1.0)
    rng = np.random.default_rng(4)
    B = 400
    q = np.column_stack([rng.uniform(-3, 3, (B, 3)), rng.uniform(-1.0, 1.0, B)])
    u = rng.uniform(-3, 3, (B, 2))
    u[:10, 1] = 0.0  # no steering: no hitting time
    q[10:20, 3] = 1.0  # on the stop, pushing in or out
    q[20:30, 3] = -1.0
    u[30:40, 0] = 0.0
    for dt in (0.05, 0.4):
        ref = _numpy_flow(system, q, u, dt)
        got = ck.car_flow(q, u, dt, 0.7, 1.0, system.substeps, drive == "rear")
        np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-15)
        assert np.mean(np.all(got == ref, axis=1)) > 0.9  # mostly bitwise (tan aside)
        assert np.array_equal(system.flow(q, u, dt), got)
    hits = np.abs(ref[:, 3]) == 1.0
    assert hits.sum() > 20  # the two-piece branch was exercised


def test_compiled_flow_batch_shapes_and_broadcasting():
    system = CarLike()
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (3, 5, 4))
    u = rng.uniform(-2, 2, (5, 2))
    ref = _numpy_flow(system, q, u, 0.05)
    np.testing.assert_allclose(system.flow(q, u, 0.05), ref, rtol=1e-14, atol=1e-15)
    assert np.array_equal(system.flow(q[1, 2], u[2], 0.05), system.flow(q, u, 0.05)[1, 2])
    assert system.flow(q[1, 2], u[2], 0.05).shape == (4,)


def test_compiled_flow_non_finite_inputs_as_numpy():
    system = CarLike()
    q = np.array([[0, 0, 0, np.nan], [0, 0, np.nan, 0.1], [np.inf, 0, 0, 0.1], [0, 0, 0, 0.1], [0, 0, 0, 0.1], [0, 0, 0, 0.1]])
    u = np.array([[1, 1], [1, 1], [1, 1], [np.nan, 1], [1, np.nan], [1e308, 1e308]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ref = _numpy_flow(system, q, u, 0.05)
    got = system.flow(q, u, 0.05)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-15)  # NaN where numpy has NaN


def test_overridden_rhs_uses_the_numpy_flow():
    class Scaled(CarLike):
        def free_qdot(self, q, u):
            return 2.0 * super().free_qdot(q, u)

    q = np.array([0.1, 0.2, 0.3, 0.2])
    u = np.array([1.0, 0.5])
    s = Scaled()
    assert np.array_equal(s.flow(q, u, 0.05), _numpy_flow(s, q, u, 0.05))
    assert not np.allclose(s.flow(q, u, 0.05), CarLike().flow(q, u, 0.05))
    assert math.isfinite(float(s.flow(q, u, 0.05)[0]))
