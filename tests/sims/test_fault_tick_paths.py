"""The fault loop's per-tick shortcuts give the numbers of the plain steps they replace: the
2 x 2 observability bound against the eigen-decomposition, the bank's consistency in one max
against its loop, and the planar camera's preallocated kinematics against its np.stack form."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from factorgraph_ai.models.sensors import Sensor
from factorgraph_ai.sims.faults.batch import surely_definite
from factorgraph_ai.sims.faults.loop import _decide


def _eigen_blind(info: np.ndarray, tolerance: float) -> np.ndarray:
    return np.linalg.eigvalsh(info).min(axis=-1) < tolerance


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-8.0, 2.0),
    st.floats(-8.0, 2.0),
    st.floats(-3.0, 3.0),
    st.floats(-1.0, 1.0),
)
def test_the_2x2_bound_never_passes_a_matrix_the_eigen_test_finds_blind(log_a, log_d, angle, corr):
    """surely_definite is only a shortcut: where it says yes, the eigenvalues clear twice the
    tolerance, so the eigen-decomposition's test could not have found a blind direction."""
    tolerance = 1e-6
    values = np.array([10.0**log_a, 10.0**log_d])
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    info = rotation @ np.diag(values) @ rotation.T + corr * 1e-7 * np.ones((2, 2))
    sure = surely_definite(info[None], tolerance)[0]
    if sure:
        assert np.linalg.eigvalsh(info).min() >= 2.0 * tolerance * (1 - 1e-6)
        assert not _eigen_blind(info, tolerance)
    if np.linalg.eigvalsh(info).min() >= 3.0 * tolerance and values.max() < 1e2:
        assert sure  # and it is not useless: a well-conditioned definite matrix passes


def test_the_bound_on_larger_matrices_is_all_or_nothing():
    assert surely_definite(np.eye(3)[None] * 5.0, 1e-6).all()
    assert surely_definite(np.eye(2)[None] * 5.0, 1e-6).all()
    assert not surely_definite(np.array([[[1.0, 1.0], [1.0, 1.0]]]), 1e-6).any()  # singular
    nearly_blind = np.stack([np.eye(7), np.diag([1.0] * 6 + [1.5e-6])])
    assert not surely_definite(nearly_blind, 1e-6).any()  # one doubtful matrix: eigh for all


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-7.0, 2.0), min_size=7, max_size=7), st.integers(0, 2**16))
def test_the_7x7_bound_never_passes_a_matrix_the_eigen_test_finds_blind(log_values, seed):
    tolerance = 1e-6
    rotation, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((7, 7)))
    info = rotation @ np.diag(10.0 ** np.array(log_values)) @ rotation.T
    sure = surely_definite(info[None], tolerance)[0]
    if sure:
        assert np.linalg.eigvalsh(info).min() >= 2.0 * tolerance * (1 - 1e-6)
        assert not _eigen_blind(info, tolerance)
    if min(log_values) >= np.log10(3.0 * tolerance):
        assert sure


def _decide_by_loop(ratio, B, E, K, blind=()):
    consistency = np.empty((K, E))
    for k in range(K):
        kept = [s for s in range(K) if s != k]
        consistency[k] = ratio[B + k * E : B + (k + 1) * E][:, kept].max(axis=1)
    consistency[list(blind)] = np.inf
    bank, unique = np.full(B, -1), np.zeros(B, bool)
    bank[:E], unique[:E] = np.argmin(consistency, axis=0), np.sum(consistency < 1.0, axis=0) == 1
    return bank, unique


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 8), st.integers(1, 5), st.integers(0, 4), st.integers(0, 2**16))
def test_the_banks_consistency_in_one_max_is_the_loops(K, E, extra, seed):
    B = E + extra
    ratio = np.random.default_rng(seed).uniform(0.0, 2.0, (B + K * E, K))
    blind = [K - 1] if seed % 2 else []
    for got, want in zip(_decide(ratio, B, E, K, blind), _decide_by_loop(ratio, B, E, K, blind)):
        np.testing.assert_array_equal(got, want)


def test_the_planar_camera_is_its_stacked_kinematics():
    l1, l2 = 0.5, 0.35
    camera = Sensor.planar_camera((l1, l2), 1e-4)
    q = np.random.default_rng(3).uniform(-3, 3, (5, 4, 2))
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    position = np.stack([l1 * np.cos(q1) + l2 * np.cos(q12), l1 * np.sin(q1) + l2 * np.sin(q12)], -1)
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
    jacobian = np.stack(
        [np.stack([-l1 * s1 - l2 * s12, -l2 * s12], -1), np.stack([l1 * c1 + l2 * c12, l2 * c12], -1)], -2
    )
    np.testing.assert_array_equal(camera.mean(q), position)
    assert camera.jacobian is not None
    np.testing.assert_array_equal(camera.jacobian(q), jacobian)
