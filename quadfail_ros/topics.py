"""Every topic of the graph, with its type and QoS, in one place (docs/ros-interface.md, "Topics, types and QoS").

Lockstep topics (state, command, health, clock) are RELIABLE so no control period is lost, and
TRANSIENT_LOCAL so that a subscriber that matches a moment late still gets the first message.
Monitoring topics (rotor state, diagnostics, detections) are RELIABLE and TRANSIENT_LOCAL too: the
recorder may match a publisher a moment after its first message (Fast DDS matches each topic on its
own), and a bag must lose nothing; volatile monitors still match and simply skip the past.
Depth 1000: a recorder stalled for a few seconds of sim time catches up without loss (with 100 it lost
periods under load). The cost: a controller that joins a running flight late receives up to that many old
states first.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STATE = "/quadfail/state"  # nav_msgs/Odometry, sim -> controller
ROTOR_CMD = "/quadfail/rotor_cmd"  # std_msgs/Float64MultiArray, controller -> sim, 4 rotor speeds [rad/s]
ROTOR_STATE = "/quadfail/rotor_state"  # sensor_msgs/JointState, sim -> monitors, actual speeds after lag
ROTOR_HEALTH = "/quadfail/rotor_health"  # std_msgs/Float64MultiArray, fault injector -> sim (and controller)
CLOCK = "/clock"  # rosgraph_msgs/Clock, sim
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray, every node
FAULT_DETECTION = "/quadfail/fault_detection"  # std_msgs/Float64MultiArray, controller's detector -> monitors,
# estimated effectiveness of the 4 rotors, one message per period (only where the detector runs)

WORLD_FRAME = "world_ned"  # pose: NED world frame
BODY_FRAME = "base_link_frd"  # twist: body FRD frame
ROTOR_JOINTS = ("rotor_1", "rotor_2", "rotor_3", "rotor_4")

QUEUE_DEPTH = 1000

LOCKSTEP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
MONITOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
