"""The fault runs' speed-ups give the numbers of the runs they replace: several runs in one
batch, the compiled site camera and its numpy twin, the gates set on given rows, the sensor
bank's gradient, and the Panda batch's MuJoCo ports."""

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from factorgraph_ai.models import ObservabilityError
from factorgraph_ai.models.sensors import SensorBank
from factorgraph_ai.sims.faults import Fault, Reference, Scenario, Step, run_batch
from factorgraph_ai.sims.faults import _site_kernel as kernel
from factorgraph_ai.sims.faults.batch import Gates
from factorgraph_ai.sims.faults.loop import Part, run_batches
from factorgraph_ai.sims.faults.setup import arm_3d_camera, arm_camera, arm_rig
from factorgraph_ai.sims.faults.site_camera import _MujocoKinematics, hinge_chain
from factorgraph_ai.sims.panda.model import load_panda
from factorgraph_ai.sims.panda.sim import PandaSim

SCENARIOS = [
    Scenario((0.6, -0.4), name="healthy"),
    Scenario((-0.5, 0.8), faults=(Fault("encoder", 1, "stuck", at=0.35),), name="stuck"),
    Scenario((0.9, 0.2), faults=(Fault("camera", None, "bias", at=0.3),), name="camera bias"),
    Scenario((0.3, 0.5), faults=(Fault("encoder", 2, "noise", at=0.3),), name="noise burst"),
]
FIELDS = ("alarms", "detected_at", "blamed", "excluded", "unobservable", "rmse_after_onset", "isolated_at")


def _same(a, b) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.alarm_times == b.alarm_times
    assert a.traces.keys() == b.traces.keys()
    for key in a.traces:
        np.testing.assert_array_equal(a.traces[key], b.traces[key], err_msg=key)
    for name in ("revised", "blamed_rule", "alarm_ticks", "parity_alarms", "on_at_onset"):
        np.testing.assert_array_equal(getattr(a.supervisor, name), getattr(b.supervisor, name), err_msg=name)


@pytest.mark.parametrize("kind", ["u-AIC", "AIC"])
def test_runs_in_one_batch_give_each_run_the_numbers_it_has_alone(kind):
    schedules = (Reference(0.5), Step())
    parts = [
        Part(SCENARIOS, rec, schedule, record=rec == "none")
        for schedule in schedules
        for rec in ("none", "exclude", "precision-learning")
    ]
    # 0.5 s (was 0.7): the faults start at 0.3-0.35 s, and by 0.5 s "exclude" has excluded a
    # sensor in each faulty run, so the batch still carries recoveries that act (asserted below)
    shared = run_batches(kind, parts, T=0.5, confirm=0.05)
    for part, result in zip(parts, shared):
        alone = run_batch(kind, part.scenarios, T=0.5, recovery=part.recovery, schedule=part.schedule,
                          record=part.record, confirm=0.05)  # fmt: skip
        _same(result, alone)
    assert any(np.any(r.excluded >= 0) for r in shared)  # recovery acted, so the test can fail


def test_a_panda_batch_of_runs_gives_each_run_its_numbers():
    from factorgraph_ai.sims.faults.panda_rig import POSE, panda_rig

    rig = panda_rig()
    goal = tuple(POSE + np.r_[0.2, 0.0, 0.0, -0.2, 0.0, 0.0, 0.0])
    scenarios = [Scenario(goal), Scenario(goal, faults=(Fault("camera", None, "bias", at=0.15),))]
    parts = [Part(scenarios, rec, Reference(0.3)) for rec in ("exclude", "precision-learning")]
    shared = run_batches("u-AIC", parts, rig, T=0.3, confirm=0.02)
    for part, result in zip(parts, shared):
        _same(result, run_batch("u-AIC", scenarios, rig, T=0.3, recovery=part.recovery,
                                schedule=part.schedule, confirm=0.02))  # fmt: skip


@pytest.fixture(scope="module")
def flange():
    panda = load_panda()
    site = mujoco.mj_name2id(panda.model, mujoco.mjtObj.mjOBJ_SITE, "flange")
    chain = hinge_chain(panda.model, site, panda.qpos_adr, panda.dof_adr)
    return chain, _MujocoKinematics(panda.model, site, panda.qpos_adr, panda.dof_adr)


def test_the_site_chain_and_its_numpy_twin_are_mujocos_kinematics(flange):
    chain, mujoco_kin = flange
    assert chain is not None
    q = np.random.default_rng(3).uniform(-2.5, 2.5, (40, 7))
    q[0] = 0.0  # the identity shortcuts
    twin_p, twin_j = np.empty((40, 3)), np.empty((40, 3, 7))
    kernel.kinematics_numpy(q, *chain, twin_p, twin_j)
    np.testing.assert_allclose(twin_p, mujoco_kin.position(q), rtol=0, atol=1e-15)
    np.testing.assert_allclose(twin_j, mujoco_kin.jacobian(q), rtol=0, atol=1e-15)
    if kernel.KINEMATICS is not None:  # the compiled path: the twin's steps, the same numbers
        p, j = np.empty((40, 3)), np.empty((40, 3, 7))
        kernel.KINEMATICS(q, *chain, p, j)
        np.testing.assert_allclose(p, twin_p, rtol=0, atol=1e-15)
        np.testing.assert_allclose(j, twin_j, rtol=0, atol=1e-15)


def test_a_chain_with_a_joint_that_q_does_not_drive_is_left_to_mujoco(flange):
    panda = load_panda()
    site = mujoco.mj_name2id(panda.model, mujoco.mjtObj.mjOBJ_SITE, "flange")
    assert hinge_chain(panda.model, site, panda.qpos_adr[:6], panda.dof_adr[:6]) is None


@settings(max_examples=25, deadline=None)
@given(st.lists(st.sampled_from([0.0, 1e-9, 1e-6, 3e-6, 0.01, 1.0]), min_size=24, max_size=24))
def test_the_gates_see_observability_as_the_controller_does(values):
    c = arm_rig().make_controller("u-AIC", "paper")
    c.reset(np.random.default_rng(1).uniform(-1.5, 1.5, (8, 2)), np.zeros((8, 2)))
    v = np.reshape(values, (8, 3))
    c.gate_encoder[:], c.gate_sensors[:] = v[:, :2], v[:, 2:]
    rows = np.array([0, 2, 3, 5, 7])
    np.testing.assert_array_equal(Gates(c).observable(rows), c.observable()[rows])


def test_gates_change_their_rows_only_and_refuse_to_lose_a_joint():
    c = arm_rig().make_controller("AIC", "paper")
    c.reset(np.zeros((4, 2)), np.zeros((4, 2)))
    gates = Gates(c)
    gates.exclude("encoder", 0, rows=np.array([1]))
    assert c.gate_encoder.tolist() == [[1, 1], [0, 1], [1, 1], [1, 1]]
    gates.exclude("camera", rows=np.array([2]))
    with pytest.raises(ObservabilityError, match="joint"):
        gates.exclude("encoder", 1, rows=np.array([2]))  # no camera left: joint 2 would be lost
    assert c.gate_encoder[2].tolist() == [1, 1]
    gates.set_precision_scale("encoder", 1.0, 0, rows=np.array([1]))
    assert c.gate_encoder[1].tolist() == [1, 1] and c.gate_sensors[:, 0].tolist() == [1, 1, 0, 1]


@pytest.mark.parametrize("camera", ["planar", "3d", "flange"])
def test_the_bank_gradient_and_residual_of_a_nonlinear_sensor_are_its_compiled_graphs(camera):
    from factorgraph_ai.sims.faults.panda_rig import panda_rig

    sensor, n = {"planar": (arm_camera(), 2), "3d": (arm_3d_camera(variance=3e-5), 2)}.get(camera) or (
        panda_rig().camera,
        7,
    )
    rng = np.random.default_rng(5)
    q = rng.uniform(-1.5, 1.5, (30, n))
    y = sensor.mean(q) + 1e-3 * rng.standard_normal((30, sensor.dim))
    bank = SensorBank([sensor], n)
    bank.read({"camera": y})
    fe = bank._fe[0][0]
    grad = fe.gradient({"q": q}, {"camera": y}, wrt=["q", "camera"])
    compiled = (grad["q"], np.einsum("...dn,...d->...n", bank.jacobian(sensor, q), grad["camera"]))
    for a, b in zip(bank.gradients(q)[0], compiled):
        np.testing.assert_array_equal(a, b)
    z, w = fe.pack_beliefs({"q": q})[0], fe.pack_data({"camera": y})[0]
    np.testing.assert_array_equal(bank.residuals(q)["camera"], fe.term_quadratic("p(camera|q)", z, w))


def test_the_panda_batch_senses_and_steps_as_its_sims(monkeypatch):
    from factorgraph_ai.sims.faults import panda_rig as rig_module

    monkeypatch.setattr(rig_module.PandaBatch, "NOISE_CHUNK", 7)  # chunk boundaries within the test
    noise = np.full(7, 1e-3)
    batch = rig_module.PandaBatch(2, 4, noise)
    sims = [PandaSim(load_panda(), noise_q=noise, noise_dq=noise, seed=4000 + b) for b in range(2)]
    for sim in sims:
        sim.reset(rig_module.POSE)
    rng = np.random.default_rng(0)
    for _ in range(20):
        y_q, y_dq = batch.sense()
        alone = [sim.sense() for sim in sims]
        np.testing.assert_array_equal(y_q, np.stack([a[0] for a in alone]))
        np.testing.assert_array_equal(y_dq, np.stack([a[1] for a in alone]))
        u = rng.normal(0.0, 60.0, (2, 7))  # some beyond the torque limits: MuJoCo's clamp is the clip
        batch.step(u)
        for sim, tau in zip(sims, u):
            sim.step(tau)
        np.testing.assert_array_equal(batch.q, np.stack([sim.q for sim in sims]))
        np.testing.assert_array_equal(batch.dq, np.stack([sim.dq for sim in sims]))
