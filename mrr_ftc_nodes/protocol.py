"""Topics, QoS profiles and message conversions shared by the module nodes and the bridge.

Every module ``<m>`` lives in the namespace ``/mrr/<m>``; inside a node the names are relative
so that namespacing and remapping work:

===================  ===============================  =========================================
topic                type                             content
===================  ===============================  =========================================
``encoder``          ``sensor_msgs/JointState``       ``position[0]`` q [rad], ``velocity[0]``
                                                      qdot [rad/s], ``effort[0]`` (optional)
                                                      the command applied over the period
                                                      this sample ends [N m], 0 while the
                                                      joint is held; stamp = sample time
``torque``           ``geometry_msgs/WrenchStamped``  raw torque-sensor output in
                                                      ``wrench.torque.z``; same stamp
``command``          ``sensor_msgs/JointState``       ``effort[0]`` tau_c [N m, motor side];
                                                      stamp = the measurement it answers
``fault``            ``std_msgs/Bool``                latched fault flag (transient local)
``residual``         ``sensor_msgs/JointState``       the module's view of the step for plots
                                                      and records: named values (see
                                                      ``RESIDUAL_FIELDS``) in ``position``
``/diagnostics``     ``diagnostic_msgs/DiagnosticArray``  one status per module
``/clock``           ``rosgraph_msgs/Clock``          simulated time (bridge)
===================  ===============================  =========================================

Lockstep: the bridge publishes every module's ``encoder`` and ``torque`` with the stamp of step
k, waits for each live module's ``command`` carrying that stamp, applies the commands and steps
the physics. The command stream carries a liveliness lease (``LIVELINESS_LEASE_S``) so that the
bridge notices a killed module within that time instead of the 20 s DDS participant lease.
"""
from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from sensor_msgs.msg import JointState

from mrr_ftc_nodes.core import timebase
from mrr_ftc_nodes.core.names import (  # noqa: F401 (the topic names, re-exported)
    COMMAND,
    DIAGNOSTICS,
    ENCODER,
    FAULT,
    NAMESPACE_ROOT,
    RESIDUAL,
    RESIDUAL_FIELDS,
    TORQUE,
    namespace,
    topic,
)

MODULE_NODE = "joint_module"     # node name of every module, in namespace(module)

LIVELINESS_LEASE_S = 0.2
MAX_MODULES = 64


# Lockstep streams must not lose a sample: reliable, keep-last deep enough for every module.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=MAX_MODULES,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

# The per-step record stream (``residual``) is read by recorders that may lag behind a fast
# lockstep run: a deep history on both ends so a burst is not overwritten before it is read.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

# The command stream also proves the module is alive (liveliness lease, see module docstring).
# TRANSIENT_LOCAL: a bridge (re)started next to running modules matches each command writer
# on its side before the writer has matched the bridge's reader; a command written in between
# would never reach it (measured: the first steps of a restarted bridge timed out), while
# with a history the writer delivers it once it matches. Older commands delivered the same
# way carry old stamps, which the bridge counts as late or wrong and ignores.
# MANUAL_BY_TOPIC, asserted by the module every LIVELINESS_ASSERT_S: with AUTOMATIC the
# assertion goes through the participant's shared liveliness writer, which a SIGKILLed peer
# (a reader that never acknowledges) could hold up past the lease, so healthy modules were
# reported lost together with the killed one. The command writer's only reader is the bridge.
LIVELINESS_ASSERT_S = 0.05
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=MAX_MODULES,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
                         liveliness_lease_duration=Duration(seconds=LIVELINESS_LEASE_S))

# Latched state: a late `topic echo` still sees the current flag.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def to_stamp(t: float) -> Time:
    """Seconds -> builtin_interfaces/Time, rounded to the nanosecond."""
    ns = timebase.to_ns(t)
    return Time(sec=ns // timebase.NS_PER_S, nanosec=ns % timebase.NS_PER_S)


def from_stamp(stamp: Time) -> float:
    return timebase.ns_to_time(stamp.sec * timebase.NS_PER_S + stamp.nanosec)


def stamp_key(stamp: Time) -> int:
    """Exact integer key of a stamp (nanoseconds), for matching samples to commands."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def encoder_msg(module: str, t: float, q: float, qdot: float,
                applied: float | None = None) -> JointState:
    msg = JointState()
    msg.header.stamp = to_stamp(t)
    msg.header.frame_id = module
    msg.name = [module]
    msg.position = [q]
    msg.velocity = [qdot]
    if applied is not None:
        msg.effort = [applied]
    return msg


def torque_msg(module: str, t: float, tau_s: float) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = to_stamp(t)
    msg.header.frame_id = module
    msg.wrench.torque.z = tau_s
    return msg


def command_msg(module: str, stamp: Time, tau_c: float) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = module
    msg.name = [module]
    msg.effort = [tau_c]
    return msg


def residual_msg(module: str, stamp: Time, **values: float) -> JointState:
    """The ``residual`` message: every field of ``RESIDUAL_FIELDS``, by keyword."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = module
    msg.name = list(RESIDUAL_FIELDS)
    msg.position = [float(values[k]) for k in RESIDUAL_FIELDS]
    return msg


def residual_values(msg: JointState) -> dict[str, float]:
    return dict(zip(msg.name, msg.position, strict=False))
