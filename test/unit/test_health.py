"""K_tau estimator: converges on a closed loop, follows a fault after restart, stays bounded."""
from mrr_ftc_nodes.core.controller import AdaptiveController
from mrr_ftc_nodes.core.health import EffectivenessEstimator
from mrr_ftc_nodes.core.params import ControllerConfig, HealthConfig, NominalModel
from mrr_ftc_nodes.core.trajectory import paper_sec5
from test.unit.single_joint import SingleJoint

DT = 0.001


def closed_loop(seconds, fault_at, k_after, restart_on_fault=True, gravity_load=100.0):
    plant = SingleJoint(gravity_load=gravity_load)
    nominal = NominalModel()
    ctrl = AdaptiveController(ControllerConfig(), nominal)
    est = EffectivenessEstimator(HealthConfig(), nominal, 100.0, DT)
    traj = paper_sec5()
    tau_applied = 0.0
    history = []
    for k in range(int(seconds / DT)):
        t = k * DT
        if t >= fault_at and plant.k_tau != k_after:
            plant.k_tau = k_after
            if restart_on_fault:
                est.restart()
        k_hat = est.update(DT, plant.qdot, plant.tau_j, tau_applied)
        history.append((t, k_hat, plant.k_tau))
        out = ctrl.update(DT, plant.q, plant.qdot, plant.tau_j, *traj(t))
        tau_applied = out.tau_c
        plant.advance(out.tau_c, DT)
    return history


def worst_error(history, t0, t1):
    return max(abs(k_hat - k) for t, k_hat, k in history if t0 <= t < t1)


def test_estimates_effectiveness_before_and_after_a_fault():
    history = closed_loop(16.0, fault_at=8.0, k_after=0.4)
    assert worst_error(history, 3.0, 8.0) < 0.05
    assert worst_error(history, 10.0, 16.0) < 0.05     # within 2 s of the change


def test_pure_inertia_load_leaves_k_tau_to_the_prior():
    """Documented limit: with tau_J proportional to qddot, K_tau and M trade off along a
    direction the data do not see, so the estimate is off (here by more than 0.1)."""
    history = closed_loop(8.0, fault_at=99.0, k_after=1.0, gravity_load=0.0)
    assert worst_error(history, 3.0, 8.0) > 0.1


def test_estimate_stays_in_its_physical_range():
    history = closed_loop(12.0, fault_at=4.0, k_after=0.1, restart_on_fault=False)
    assert all(0.0 <= k_hat <= 1.5 for _, k_hat, _ in history)
