"""What the bridge does with the joint of a module whose node is not live (``detach_policy``).

* ``brake``  -- the joint is locked (``plant.set_joint_locked``) and commanded zero torque;
  released when the module is attached again;
* ``limp``   -- zero command, the joint free;
* ``detach`` -- the joint is braked at once; once the module's node has left the ROS graph,
  or it stayed silent for ``detach_grace`` (DETACH_GRACE_S), the module and every link
  distal to it (with the tip payload they carry) are removed: :func:`truncated_plant`
  rebuilds the plant from the truncated hardware list. A module that answers within the
  grace is released instead: a node that stalled past its liveliness lease is not a dead
  one.
  Removed hardware is gone for the rest of the run: a node that comes back is logged, not
  attached.
"""
from __future__ import annotations

from collections.abc import Mapping

from mrr_sim_bridge.physics import ChainPlant

DETACH_GRACE_S = 1.0
DETACH_PENDING = "brake (detach pending)"


def truncated_plant(old: ChainPlant, index: int, seed: int,
                    sensor_faults: Mapping[str, Mapping[str, float | bool]]) -> ChainPlant:
    """The chain of ``old`` without module ``index`` and those distal to it (index > 0).

    Carried over for the remaining joints: q, q_dot, K_tau, sensor faults and brake
    state; their encoder filters restart from the true velocity and the sensor-noise
    generator restarts from ``seed``. ``old`` is closed."""
    q, v, _ = old.true_state()
    new = ChainPlant(old.hardware[:index], gravity=old.gravity, physics_dt=old.physics_dt,
                     seed=seed, q0=q[:index], qdot0=v[:index])
    for j, name in enumerate(new.names):
        new.set_actuator_effectiveness(j, old.actuator_effectiveness[j])
        new.set_joint_locked(j, old.locked[j])
        for key, value in sensor_faults.get(name, {}).items():
            new.set_sensor_fault(j, key, value)
    new.set_payload_mass(0.0)      # the payload hung on the removed links
    old.close()
    return new
