"""``biped_sim.Model`` on numpy: the Rust model's results against an independent float64
reference written here from the documented conventions (point masses, angles clockwise
from the vertical, Lagrange's equations), batches against single states, and errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import biped_sim
from biped_sim import Model, ModelError, Params

P = Params.RABBIT
RNG = np.random.default_rng(11)


def u(theta):
    return np.array([np.sin(theta), np.cos(theta)])


def points(q, p=P):
    """Positions (float64) of torso, thigh L/R, shank L/R masses and both feet."""
    x0, y0, a, bl, br, gl, gr = q
    torso = np.array([x0, y0])
    hip = torso - p.r0 * u(a)
    out = {"torso": torso, "hip": hip}
    for side, b, g in (("left", bl, gl), ("right", br, gr)):
        t1, t2 = a - b, a - b + g
        knee = hip - p.l1 * u(t1)
        out[f"{side}_thigh"] = hip - p.r1 * u(t1)
        out[f"{side}_knee"] = knee
        out[f"{side}_shank"] = knee - p.r2 * u(t2)
        out[f"{side}_foot"] = knee - p.l2 * u(t2)
    return out


MASSES = {"torso": P.m0, "left_thigh": P.m1, "right_thigh": P.m1, "left_shank": P.m2, "right_shank": P.m2}


def jacobian(q, name, h=1e-6):
    J = np.zeros((2, 7))
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        J[:, i] = (points(q + dq)[name] - points(q - dq)[name]) / (2 * h)
    return J


def mass_matrix_ref(q):
    return sum(m * jacobian(q, n).T @ jacobian(q, n) for n, m in MASSES.items())


def potential_ref(q):
    return P.g * sum(m * points(q)[n][1] for n, m in MASSES.items())


def rhs_ref(q, qd, torques, forces, h=1e-5):
    """``b = Q - (dA/dt) q' + 1/2 d(q'^T A q')/dq - dV/dq`` by central differences."""
    A_dot = sum(
        (mass_matrix_ref(q + h * e) - mass_matrix_ref(q - h * e)) / (2 * h) * qd[i]
        for i, e in enumerate(np.eye(7))
    )
    dT = np.array([
        0.5 * qd @ (mass_matrix_ref(q + h * e) - mass_matrix_ref(q - h * e)) @ qd / (2 * h)
        for e in np.eye(7)
    ])
    dV = np.array([(potential_ref(q + h * e) - potential_ref(q - h * e)) / (2 * h) for e in np.eye(7)])
    Q = np.zeros(7)
    Q[3:] = torques  # the joint rows are linear in M with unit coefficients
    Q += jacobian(q, "left_foot").T @ forces[:2] + jacobian(q, "right_foot").T @ forces[2:]
    return Q - A_dot @ qd + dT - dV


def random_states(n):
    q = np.zeros((n, 7))
    q[:, 0] = RNG.uniform(-1, 1, n)
    q[:, 1] = RNG.uniform(0.5, 1.0, n)
    q[:, 2] = RNG.uniform(-0.5, 0.5, n)
    q[:, 3:5] = RNG.uniform(-0.8, 0.8, (n, 2))
    q[:, 5:7] = RNG.uniform(0.15, 1.5, (n, 2))  # knees bent: A is regular
    qd = RNG.uniform(-2, 2, (n, 7))
    return q, qd


def test_params_dataclass_has_the_rabbit_default():
    assert dataclasses.is_dataclass(Params)
    assert Params() == Params.RABBIT
    assert (P.m0, P.m1, P.m2, P.l1, P.l2) == pytest.approx((12.0, 6.8, 3.2, 0.4, 0.4))
    assert P.g == pytest.approx(9.81)
    heavy = dataclasses.replace(P, m0=20.0)
    assert Model(heavy).mass_matrix(random_states(1)[0][0])[0, 0] == pytest.approx(20 + 2 * 6.8 + 2 * 3.2)
    with pytest.raises(ModelError, match="R1"):
        Model(dataclasses.replace(P, r1=1.0))
    with pytest.raises(ModelError, match="M0"):
        Model(dataclasses.replace(P, m0=float("nan")))


def test_kinematics_energy_and_mass_matrix_against_the_reference():
    m = Model()
    q, qd = random_states(20)
    k = m.kinematics(q, qd)
    A = m.mass_matrix(q)
    e = m.energy(q, qd)
    assert k.shape == (20, 11, 4) and A.shape == (20, 7, 7) and e.shape == (20, 2)
    for i in range(20):
        ref = points(q[i])
        for j, name in enumerate(biped_sim.KINEMATIC_POINTS[:-1]):
            np.testing.assert_allclose(k[i, j, :2], ref[name], atol=2e-5, err_msg=name)
            np.testing.assert_allclose(k[i, j, 2:], jacobian(q[i], name) @ qd[i], atol=2e-4, err_msg=name)
        Ar = mass_matrix_ref(q[i])
        np.testing.assert_allclose(A[i], Ar, atol=1e-4 * np.abs(Ar).max())
        np.testing.assert_allclose(e[i], [0.5 * qd[i] @ Ar @ qd[i], potential_ref(q[i])], rtol=1e-4, atol=1e-3)


def test_rhs_forward_and_inverse_dynamics_against_the_reference():
    m = Model()
    q, qd = random_states(12)
    tq = RNG.uniform(-50, 50, (12, 4))
    f = RNG.uniform(-100, 300, (12, 4))
    b = m.rhs(q, qd, tq, f)
    qdd = m.forward_dynamics(q, qd, tq, f)
    for i in range(12):
        br = rhs_ref(q[i], qd[i], tq[i], f[i])
        np.testing.assert_allclose(b[i], br, rtol=2e-3, atol=2e-2)
        # q'' solves the reference's A q'' = b.
        np.testing.assert_allclose(mass_matrix_ref(q[i]) @ qdd[i], br, rtol=2e-3, atol=5e-2)
    torques, residual = m.inverse_dynamics(q, qd, qdd, f)
    np.testing.assert_allclose(torques, tq, atol=5e-2)
    assert residual.shape == (12, 3)
    np.testing.assert_allclose(residual, 0, atol=5e-2)


def test_batches_equal_single_states_and_accept_any_dtype():
    m = Model()
    q, qd = random_states(50)
    batch = m.forward_dynamics(q, qd)
    assert batch.dtype == np.float32 and batch.shape == (50, 7)
    for i in (0, 17, 49):
        one = m.forward_dynamics(q[i], qd[i])
        assert one.shape == (7,)
        np.testing.assert_array_equal(one, batch[i])
    # Free fall, as in the crate's documentation.
    s = np.zeros(7)
    s[1], s[5], s[6] = 1.0, 0.2, 0.2
    assert m.forward_dynamics(s, np.zeros(7))[1] == pytest.approx(-9.81, abs=1e-4)
    # One torque row broadcasts over the batch.
    np.testing.assert_array_equal(
        m.forward_dynamics(q, qd, np.ones(4)), m.forward_dynamics(q, qd, np.ones((50, 4)))
    )


def test_errors_name_the_argument_and_the_row():
    m = Model()
    q, qd = random_states(10)
    bad = q.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ModelError, match=r"forward_dynamics: q\[3\]"):
        m.forward_dynamics(bad, qd)
    badv = qd.copy()
    badv[7, 4] = np.inf
    with pytest.raises(ModelError, match=r"qd\[7\]"):
        m.energy(q, badv)
    tq = np.zeros((10, 4))
    tq[5, 0] = np.nan
    with pytest.raises(ModelError, match=r"torques\[5\]"):
        m.rhs(q, qd, tq)
    with pytest.raises(ModelError, match=r"mass_matrix: q\[3\]"):
        m.mass_matrix(bad)
    f = np.zeros((10, 4))
    f[9, 3] = np.nan
    with pytest.raises(ModelError, match=r"forces\[9\]"):
        m.inverse_dynamics(q, qd, np.zeros((10, 7)), f)
    # Every segment vertical: the point masses on one line, A singular.
    straight = np.zeros((2, 7))
    straight[:, 1] = 1.0
    straight[0, 5:] = 0.3
    with pytest.raises(ModelError, match=r"q\[1\].*not positive definite"):
        m.forward_dynamics(straight, np.zeros((2, 7)))
    with pytest.raises(ValueError, match=r"q: expected shape"):
        m.forward_dynamics(np.zeros((10, 6)), qd)
    with pytest.raises(ValueError, match=r"qd: 9 rows, but q has 10"):
        m.forward_dynamics(q, qd[:9])
