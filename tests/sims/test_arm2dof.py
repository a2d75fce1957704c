"""The analytic 2-DOF arm and its MuJoCo twin."""

import dataclasses

import mujoco
import numpy as np
import pytest

from factorgraph_ai.sims.arm2dof.mujoco_plant import MujocoArm2Dof, build_model
from factorgraph_ai.sims.arm2dof.plant import (
    Q0,
    Arm2Dof,
    Arm2DofParams,
    SensorNoise,
    coriolis_matrix,
    energy,
    forward_dynamics,
    gravity_torque,
    mass_matrix,
)

P = Arm2DofParams()


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-3, 3, (n, 2)), rng.normal(0, 50, (n, 2))


# ---------------------------------------------------------------------- parameters


def test_default_parameters_are_the_papers():
    assert (P.I1z, P.I2z, P.m1, P.m2) == (1.0209, 1.0218, 2.1368, 2.2418)
    assert (P.L1, P.L2, P.Lg1, P.Lg2, P.g) == (1.0446, 1.0111, 0.5451, 0.5075, 9.81)
    assert P.D == (101.519, 103.8566)
    assert Q0 == (-np.pi / 2, 0.0)


def test_parameters_are_frozen_and_checked():
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.m1 = 3.0
    with pytest.raises(ValueError, match="m2"):
        Arm2DofParams(m2=-1.0)
    with pytest.raises(ValueError, match="D"):
        Arm2DofParams(D=(1.0, -2.0))


# ---------------------------------------------------------------------- closed form


def test_mass_matrix_entries_symmetric_positive_definite():
    q, _, _ = random_states(200)
    M = mass_matrix(P, q)
    c2 = np.cos(q[:, 1])
    np.testing.assert_allclose(
        M[:, 0, 0], P.I1z + P.I2z + P.m1 * P.Lg1**2 + P.m2 * (P.L1**2 + P.Lg2**2 + 2 * P.L1 * P.Lg2 * c2)
    )
    np.testing.assert_allclose(M[:, 0, 1], P.I2z + P.m2 * (P.Lg2**2 + P.L1 * P.Lg2 * c2))
    np.testing.assert_array_equal(M[:, 0, 1], M[:, 1, 0])
    assert np.all(np.linalg.eigvalsh(M) > 0.1)


def test_plant_acceleration_equals_the_equations_of_motion():
    q, dq, tau = random_states(300)
    plant = Arm2Dof(300, noise_std=0)
    got = plant.acceleration(tau, q, dq)
    # Direct evaluation M q'' = tau - C q' - D q' - G, entry by entry, generic solve.
    M = mass_matrix(P, q)
    C = coriolis_matrix(P, q, dq)
    rhs = tau - np.einsum("bij,bj->bi", C, dq) - np.array(P.D) * dq - gravity_torque(P, q)
    want = np.linalg.solve(M, rhs[..., None])[..., 0]
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-10)
    np.testing.assert_allclose(got, forward_dynamics(P, q, dq, tau), rtol=1e-11, atol=1e-10)


def test_gravity_only_free_fall_acceleration():
    # From rest with no torque, q'' = -M^-1 G; from the horizontal, both links fall (q'' < 0 for q1).
    q = np.array([[0.0, 0.0], [0.3, -0.7], [-np.pi / 2, 0.0]])
    plant = Arm2Dof(3, noise_std=0, q0=q)
    qdd = plant.acceleration(np.zeros((3, 2)))
    want = -np.linalg.solve(mass_matrix(P, q), gravity_torque(P, q)[..., None])[..., 0]
    np.testing.assert_allclose(qdd, want, rtol=1e-12, atol=1e-12)
    assert qdd[0, 0] < 0
    np.testing.assert_allclose(qdd[2], 0.0, atol=1e-12)  # hanging straight down is an equilibrium
    G = gravity_torque(P, q[0])
    np.testing.assert_allclose(G, [P.g * (P.m1 * P.Lg1 + P.m2 * (P.Lg2 + P.L1)), P.g * P.m2 * P.Lg2])


def test_mdot_minus_2c_is_skew_symmetric():
    q, dq, _ = random_states(50, seed=3)
    eps = 1e-6
    Mdot = (mass_matrix(P, q + eps * dq) - mass_matrix(P, q - eps * dq)) / (2 * eps)
    S = Mdot - 2 * coriolis_matrix(P, q, dq)
    np.testing.assert_allclose(S + np.swapaxes(S, 1, 2), 0.0, atol=1e-7)


def _energy_drift(dt, T=0.5):
    params = Arm2DofParams(D=(0.0, 0.0))
    plant = Arm2Dof(1, params=params, q0=[0.0, 0.0], dt=dt, noise_std=0)
    E0 = energy(params, plant.q, plant.dq)[0]
    for _ in range(int(round(T / dt))):
        plant.step(np.zeros(2))
    return energy(params, plant.q, plant.dq)[0] - E0, plant


def test_undamped_free_fall_conserves_energy_to_first_order():
    d1, plant = _energy_drift(2e-4)
    d2, _ = _energy_drift(1e-4)
    assert np.all(np.abs(plant.dq) > 0.1)  # it really moved
    # Explicit Euler gains energy, and the drift halves with the step (first order).
    assert d1 > 0 and d2 > 0
    assert abs(d1) < 0.05 and 1.7 < d1 / d2 < 2.3


def test_damping_dissipates_the_expected_power():
    plant = Arm2Dof(1, q0=[0.0, 0.5], dt=1e-4, noise_std=0)
    E = [energy(P, plant.q, plant.dq)[0]]
    diss = 0.0
    for _ in range(3000):
        diss += 1e-4 * float(np.sum(np.array(P.D) * plant.dq[0] ** 2))
        plant.step(np.zeros(2))
    E.append(energy(P, plant.q, plant.dq)[0])
    assert E[1] < E[0]
    np.testing.assert_allclose(E[0] - E[1], diss, rtol=2e-2)


def test_one_euler_step_uses_the_old_velocity():
    q, dq, tau = random_states(5, seed=7)
    plant = Arm2Dof(5, noise_std=0, q0=q, dq0=dq)
    qdd = plant.acceleration(tau)
    plant.step(tau)
    np.testing.assert_allclose(plant.q, q + 1e-3 * dq, rtol=0, atol=1e-15)
    np.testing.assert_allclose(plant.dq, dq + 1e-3 * qdd, rtol=0, atol=1e-13)


def test_blocked_trials_are_frozen_others_unaffected():
    q, dq, tau = random_states(4, seed=2)
    plant = Arm2Dof(4, noise_std=0, q0=q, dq0=dq)
    free = Arm2Dof(4, noise_std=0, q0=q, dq0=dq)
    blocked = np.array([True, False, True, False])
    for _ in range(20):
        plant.step(tau, blocked)
        free.step(tau)
    np.testing.assert_array_equal(plant.q[blocked], q[blocked])
    np.testing.assert_array_equal(plant.dq[blocked], 0.0)
    np.testing.assert_array_equal(plant.q[~blocked], free.q[~blocked])
    np.testing.assert_array_equal(plant.dq[~blocked], free.dq[~blocked])
    with pytest.raises(ValueError, match="blocked"):
        plant.step(tau, np.zeros(3, dtype=bool))


def test_batch_equals_a_loop_of_single_trials_with_noise():
    q, dq, tau = random_states(3, seed=5)
    batch = Arm2Dof(3, q0=q, dq0=dq, seed=11)
    singles = [Arm2Dof(1, q0=q[b], dq0=dq[b], seed=11, trial_ids=[b]) for b in range(3)]
    for _ in range(30):
        yq, ydq = batch.sense()
        batch.step(tau)
        for b, s in enumerate(singles):
            sq, sdq = s.sense()
            np.testing.assert_array_equal(sq[0], yq[b])
            np.testing.assert_array_equal(sdq[0], ydq[b])
            s.step(tau[b])
    np.testing.assert_array_equal(np.vstack([s.q for s in singles]), batch.q)


# ---------------------------------------------------------------------- sensors


def test_noise_seed_reproducible_and_distributed():
    a, b, c = (Arm2Dof(50, seed=s) for s in (1, 1, 2))
    ra = np.array([np.hstack(a.sense()) for _ in range(1000)])
    rb = np.array([np.hstack(b.sense()) for _ in range(1000)])
    rc = np.array([np.hstack(c.sense()) for _ in range(1000)])
    np.testing.assert_array_equal(ra, rb)
    assert not np.allclose(ra, rc)
    err_q = ra[:, :, :2] - np.array(Q0)
    err_dq = ra[:, :, 2:]
    assert abs(err_q.std() - 1e-3) < 2e-5 and abs(err_dq.std() - 1e-3) < 2e-5
    assert abs(err_q.mean()) < 1e-5
    # Independent per joint and tick: correlations are small.
    flat = np.concatenate([err_q, err_dq], axis=2).reshape(-1, 4)
    cc = np.corrcoef(flat.T)
    assert np.all(np.abs(cc - np.eye(4)) < 0.02)  # 50000 samples: 4.5 sigma


def test_noise_does_not_depend_on_the_chunk_size():
    x = SensorNoise(3, seed=4, chunk=7)
    y = SensorNoise(3, seed=4, chunk=1000)
    np.testing.assert_array_equal(
        np.array([x.draw().copy() for _ in range(40)]), np.array([y.draw().copy() for _ in range(40)])
    )


def test_zero_noise_gives_exact_readings():
    plant = Arm2Dof(2, noise_std=0.0, q0=[0.1, 0.2], dq0=[0.3, 0.4])
    yq, ydq = plant.sense()
    np.testing.assert_array_equal(yq, plant.q)
    np.testing.assert_array_equal(ydq, plant.dq)
    yq[0, 0] = 99.0  # the readings are copies
    assert plant.q[0, 0] == 0.1


# ---------------------------------------------------------------------- MuJoCo twin


def test_mujoco_model_options():
    m = build_model()
    assert m.opt.timestep == 1e-3
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    np.testing.assert_array_equal(m.opt.gravity, [0.0, -9.81, 0.0])
    np.testing.assert_array_equal(m.dof_damping, P.D)
    np.testing.assert_array_equal(m.dof_armature, 0.0)
    assert not m.jnt_limited.any()
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 1.0)
    assert not m.actuator_ctrllimited.any()
    np.testing.assert_allclose(m.body_mass[1:3], [P.m1, P.m2])


def test_mujoco_dynamics_equal_the_analytic_ones():
    m = build_model()
    d = mujoco.MjData(m)
    q, dq, tau = random_states(40, seed=9)
    for k in range(40):
        d.qpos[:] = q[k]
        d.qvel[:] = dq[k]
        d.ctrl[:] = tau[k]
        mujoco.mj_forward(m, d)
        M = np.zeros((2, 2))
        mujoco.mj_fullM(m, d, M)
        np.testing.assert_allclose(M, mass_matrix(P, q[k]), atol=1e-12)
        np.testing.assert_allclose(d.qacc, forward_dynamics(P, q[k], dq[k], tau[k]), rtol=1e-10, atol=1e-10)


def _figure_case_torques(N=10000):
    """PD torques computed from the analytic plant's state, with the protocol's delay."""
    goal = np.array([-0.2, 0.3])
    plant = Arm2Dof(1, noise_std=0)
    qs = np.empty((N, 2))
    taus = np.empty((N, 2))
    u_prev = np.zeros(2)
    for i in range(N):
        qs[i] = plant.q[0]
        u = 250.0 * (goal - plant.q[0]) - 60.0 * plant.dq[0]
        taus[i] = u_prev
        plant.step(u_prev)
        u_prev = u
    return qs, taus


def test_mujoco_replay_of_the_figure_case_agrees_with_the_analytic_plant():
    qs, taus = _figure_case_torques()
    for explicit, tol in ((False, 1e-2), (True, 1e-9)):
        mj = MujocoArm2Dof(1, noise_std=0, explicit_euler=explicit)
        diff = 0.0
        for i in range(len(taus)):
            diff = max(diff, float(np.abs(mj.q[0] - qs[i]).max()))
            mj.step(taus[i])
        assert diff < tol, (explicit, diff)
    assert np.abs(qs[-1] - [-0.2, 0.3]).max() < 0.3  # the run went somewhere near the goal


@pytest.mark.parametrize("mode", ["path", "clamp"])
def test_mujoco_obstacle_stops_the_arm(mode):
    goal = np.array([[-0.2, 0.3], [0.8, -1.0]])
    mj = MujocoArm2Dof(2, noise_std=0, mode=mode)
    mj.set_goal(goal)
    tc, dur = 0.6, 1.0
    u_prev = np.zeros((2, 2))
    hist = []
    for i in range(2500):
        t = i * 1e-3
        blocked = np.full(2, tc < t < tc + dur)
        u = 250.0 * (goal - mj.q) - 60.0 * mj.dq
        mj.step(u_prev, blocked)
        u_prev = u
        hist.append((t, mj.q.copy(), mj.dq.copy(), [mj.contact_count(b) for b in range(2)]))
    ts = np.array([h[0] for h in hist])
    q = np.array([h[1] for h in hist])
    dq = np.array([h[2] for h in hist])
    ncon = np.array([h[3] for h in hist])
    inside = (ts > tc + 0.2) & (ts < tc + dur - 0.01)  # after the impact transient
    before = (ts > tc - 0.1) & (ts < tc)
    assert np.abs(dq[before]).max() > 0.3  # it was moving when the window opened
    assert np.all(ncon[inside] >= 1)
    assert np.abs(dq[inside]).max() < 0.02
    assert np.ptp(q[inside], axis=0).max() < 5e-3
    after = ts > tc + dur + 0.2
    assert np.all(ncon[after] == 0)
    assert np.abs(q[-1] - q[inside][-1]).max() > 0.05  # free again, it moves on


def test_mujoco_obstacle_at_rest_goes_to_the_goal_side():
    # t_c = 0: the arm is at rest, the obstacle goes on the side of the goal and holds it.
    goal = np.array([[0.5, 0.8]])
    mj = MujocoArm2Dof(1, noise_std=0)
    mj.set_goal(goal)
    u_prev = np.zeros((1, 2))
    for _ in range(800):
        u = 250.0 * (goal - mj.q) - 60.0 * mj.dq
        mj.step(u_prev, np.array([True]))
        u_prev = u
    assert np.abs(mj.q[0] - np.array(Q0)).max() < 0.02
    assert mj.contact_count(0) >= 1
    pos = mj.obstacle_positions(0)
    assert np.sum(pos[:, 2] < 1.0) == 2  # two spheres in the plane ("path" mode)
    mj.step(u_prev, np.array([False]))
    assert np.all(mj.obstacle_positions(0)[:, 2] >= 50.0)


def test_the_compiled_plant_step_matches_the_numpy_step():
    """With numba (a core dependency) the step runs compiled; both paths agree to 1e-12."""
    from factorgraph_ai.sims.arm2dof import _plant_kernel
    from factorgraph_ai.sims.arm2dof.plant import Arm2Dof

    if not _plant_kernel.available():
        pytest.skip("numba is not installed: only the numpy step runs")
    rng = np.random.default_rng(3)
    fast, slow = Arm2Dof(8, noise_std=0.0), Arm2Dof(8, noise_std=0.0)
    compiled = _plant_kernel.STEP
    for i in range(300):
        tau = rng.normal(scale=20.0, size=(8, 2))
        blocked = (np.arange(8) % 3 == 0) if 100 <= i < 150 else None
        fast.step(tau, blocked)
        _plant_kernel.STEP = None
        try:
            slow.step(tau, blocked)
        finally:
            _plant_kernel.STEP = compiled
    np.testing.assert_allclose(fast.q, slow.q, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fast.dq, slow.dq, rtol=1e-12, atol=1e-12)
