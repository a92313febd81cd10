"""Example: a vehicle stack's own node tested against shimmy_ros's sim, launch-free, in pytest.

The "stack" here is one node, written below: it watches ``caster/state`` and publishes a
``std_msgs/Bool`` on ``steering_lock``, true while the caster angle exceeds a threshold. The tests
start it beside the package's sim node in one process, kick the caster and check what the stack
publishes. Copy this file and ``conftest.py`` into your suite and replace the node with yours.

Run: ``python -m pytest examples -q`` (with shimmy_ros and a ROS 2 Jazzy rclpy importable).
"""

import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from shimmy_ros.testing import RosHarness

# The ROS tests of this suite share one pytest-xdist worker (`-n 2 --dist loadgroup`), one after
# another, so their real-time nodes do not compete for the CPU with each other.
pytestmark = pytest.mark.xdist_group("ros")

THRESHOLD_RAD = 0.02
# The trolley (rigid caster, l = 0.05 m, 5 m/s: a lightly damped 7.1 Hz swing): a 5 rad/s blow swings
# the caster to 0.044 rad, a 0.5 rad/s one to 0.0044 rad (the model offline), below the threshold.
SIM_PARAMETERS = {"params.caster_length": 0.05, "params.towing_speed": 5.0, "publish_clock": False}
LARGE_KICK_RAD_S = 5.0
SMALL_KICK_RAD_S = 0.5


class SteeringLockNode(Node):
    """Publish ``steering_lock`` (Bool): true while |caster angle| > ``threshold`` [rad], on each change."""

    def __init__(self, context=None, **kwargs):
        super().__init__("steering_lock", context=context, **kwargs)
        self.threshold_rad = self.declare_parameter("threshold", 0.1).value
        self.locked: bool | None = None
        self.lock_pub = self.create_publisher(Bool, "steering_lock", 10)
        self.create_subscription(JointState, "caster/state", self._on_state, 100)

    def _on_state(self, msg: JointState) -> None:
        angle = msg.position[list(msg.name).index("caster")]
        locked = abs(angle) > self.threshold_rad
        if locked != self.locked:
            self.locked = locked
            self.lock_pub.publish(Bool(data=locked))


def start_stack(harness: RosHarness):
    """Start the sim and the stack on ``harness``; return the collector of ``steering_lock``."""
    harness.node("sim", parameters=SIM_PARAMETERS)
    harness.node(SteeringLockNode, parameters={"threshold": THRESHOLD_RAD})
    lock = harness.collect("steering_lock", Bool)
    # The stack's first state gives its first answer: unlocked, the caster rolls straight.
    assert lock.wait_for(1, timeout=10.0), "the stack published nothing"
    assert lock[-1].data is False
    return lock


def test_a_large_kick_locks_the_steering(ros_harness):
    lock = start_stack(ros_harness)
    ros_harness.kick(LARGE_KICK_RAD_S)
    assert lock.wait_until(lambda msgs: msgs[-1].data, timeout=5.0), [m.data for m in lock]


def test_a_small_kick_does_not_lock_on_the_events_executor(ros_events_harness):
    lock = start_stack(ros_events_harness)
    ros_events_harness.kick(SMALL_KICK_RAD_S)
    # Half a second is three and a half swings of the caster: any lock would have been published.
    ros_events_harness.spin_for(0.5)
    assert [m.data for m in lock] == [False]
    ros_events_harness.kick(LARGE_KICK_RAD_S)
    assert lock.wait_until(lambda msgs: msgs[-1].data, timeout=5.0), [m.data for m in lock]
