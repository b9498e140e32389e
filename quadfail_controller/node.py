"""The `controller` node: answers every state with a rotor-speed command from the active controller.

The active controller is the parameter `controller`, a name from the registry; setting it while
flying swaps controllers at the next control period (no period is skipped) and reports the switch
on /diagnostics. Every controller is built and warmed up at start-up (`prepare_controllers`), so a
swap never stalls the loop; one that is not prepared is built in a background thread while the
active controller flies on, and the switch comes the period after it is ready (swap.py).

Every command (sensor_msgs/JointState, velocity = rotor speeds) is stamped with the sim time of the
state it answers. Where the scenario tells the controller about faults (`use_rotor_health`), in
lockstep each state is paired with the fault injector's health message of the same stamp, exactly as
`quadfail eval` pairs them; in real time the newest state is answered with the newest health. A state
that comes again (the lockstep sim re-sends the state it still waits for) is not computed again: its
answer is re-sent as it was if it may have been lost (sent before this node's command publisher had
matched the sim), else the copy is ignored. Where the scenario runs a fault detector instead
(`detector`), the controller is never
told: the detector estimates rotor health from the states and the node's own commands, the estimate
goes out every period on /quadfail/fault_detection, and a detection is reported on /diagnostics; the
fault-tolerant controller takes over from its nominal law on the detector's word.

`landing` (settable while flying) starts an emergency landing: the target descends from the next
period on (quadfail_controller/landing.py); setting it false again holds the altitude reached.
"""

from __future__ import annotations

import functools
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from quadfail_controller.base import Controller, Observation
from quadfail_controller.delay_compensation import compensated
from quadfail_controller.landing import Landing
from quadfail_controller.registry import UnknownControllerError, available_controllers, check_known, make_controller
from quadfail_controller.swap import ControllerSwap
from quadfail_core.errors import UserError
from quadfail_core.scenario import controller_vehicle, load_scenario
from quadfail_fault.detector import FaultDetector
from quadfail_ros import convert, topics
from quadfail_ros.params import Param, declare, value
from quadfail_ros.process import run_node
from quadfail_ros.recorder_match import RecorderGate

NAME = "controller"
SIM_NODE = "sim"  # quadfail_sim/node.py NAME: the subscriber a command must reach
PARAMS = (
    Param("scenario", "nominal", "scenario file or shipped name: vehicle, target, control period", read_only=True),
    Param("controller", "", "active controller, by registry name; empty: the scenario's. Settable while flying"),
    Param("use_rotor_health", True, "give the controller rotor health (the scenario tells the controller of "
          "faults)", read_only=True),
    Param("mode", "lockstep", "lockstep: pair the k-th state with the k-th health message, as eval does; "
          "realtime: use the latest health", choices=("lockstep", "realtime"), read_only=True),
    Param("control_period_s", 0.0, "control period [s]; 0: the scenario's", 0.0, 1.0, read_only=True),
    Param("state_timeout_s", 1.0, "wall-clock seconds without a state before it is reported stale", 0.001, 3600.0),
    Param("detector", False, "estimate rotor health with the fault detector (never told); needs "
          "use_rotor_health false", read_only=True),
    Param("wait_for_recorder", False, "answer the first state only once the recorder has matched every topic "
          "this node publishes (bring-up sets it when recording)", read_only=True),
    Param("prepare_controllers", True, "build and warm up every registered controller at start-up, so that a "
          "swap takes effect at the next period; false: build a swap's controller in the background",
          read_only=True),
    Param("landing", False, "emergency landing: descend to the ground from the next period on. Settable while "
          "flying; false again holds the altitude reached"),
)


class ControllerNode(Node):
    def __init__(self):
        super().__init__(NAME, parameter_overrides=[rclpy.parameter.Parameter("use_sim_time", value=True)])
        declare(self, PARAMS)
        self.finished, self.exit_code = False, 0
        sc = load_scenario(value(self, "scenario"))
        self.vehicle = controller_vehicle(sc)
        self.target = sc.target  # in force now: the scenario's, or where a landing has got to
        self.landing_at_s = sc.landing_at_s
        self.delay = sc.delay  # with `compensate`, each controller predicts over it
        self.landing: Landing | None = None
        self.landing_requested = False
        self.period = value(self, "control_period_s") or sc.control_period_s
        self.use_health = value(self, "use_rotor_health")
        if value(self, "detector") and self.use_health:
            raise ValueError("detector needs use_rotor_health false: the controller is told or it detects, not both")
        self.detector = FaultDetector(self.vehicle, 1, self.period) if value(self, "detector") else None
        self.last_cmd = None
        self.lockstep = value(self, "mode") == "lockstep"
        self.latest_health = np.ones(4)
        name = value(self, "controller") or sc.controller
        self.swap = ControllerSwap(self._build, self.target, self.period)
        if value(self, "prepare_controllers"):
            self.swap.prepare(available_controllers())
            self.get_logger().info("prepared " + ", ".join(f"{n} ({s:.2f} s)" for n, s in self.swap.prepare_s.items()))
        if name in self.swap.unavailable:
            raise UserError(f"controller {name!r}: {self.swap.unavailable[name]}")
        self.active = self.swap.get(name)
        if value(self, "controller") != name:
            self.set_parameters([rclpy.parameter.Parameter("controller", value=name)])
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)

        self.states: deque = deque()
        self.healths: dict[int, np.ndarray] = {}  # lockstep: by period (stamp / period)
        self.answered_period = -1  # the last period answered, its command and whether it surely reached the sim
        self.answer_msg: JointState | None = None
        self.answer_delivered = False
        self.sim_matched = False
        self.last_state_wall = time.monotonic()
        self.stale_reported = False
        self.answered = 0
        # What a swap says (its log line, its diagnostic) costs ~0.5 ms each (rcutils logging, /rosout):
        # said after the period's command is out, not before it.
        self.after_answer: list[Callable[[], None]] = []

        self.cmd_pub = self.create_publisher(JointState, topics.ROTOR_CMD, topics.LOCKSTEP_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.MONITOR_QOS)
        self.detection_pub = (self.create_publisher(JointState, topics.FAULT_DETECTION, topics.MONITOR_QOS)
                              if self.detector is not None else None)
        publishers = [self.cmd_pub, self.diag_pub] + ([self.detection_pub] if self.detection_pub else [])
        self.gate = RecorderGate(self, publishers, value(self, "wait_for_recorder"), self._on_recorder_matched)
        self.create_subscription(Odometry, topics.STATE, self._on_state, topics.LOCKSTEP_QOS)
        if self.use_health:
            self.create_subscription(JointState, topics.ROTOR_HEALTH, self._on_health, topics.LOCKSTEP_QOS)
        self.create_timer(0.1, self._check_stale, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"controller '{self.active.name}' for {self.vehicle.name}, "
                               f"available: {', '.join(available_controllers())}")

    def _build(self, name: str) -> Controller:
        return compensated(make_controller(name, self.vehicle, self.target), self.delay)

    def _on_landing(self, landing: bool) -> None:
        self.landing_requested = landing  # starts at the next period
        if not landing:
            self.landing = None  # self.target keeps the altitude reached

    # --- parameters ---------------------------------------------------------------------------
    def _validate(self, params) -> SetParametersResult:
        for p in params:
            if p.name == "controller":
                try:
                    check_known(p.value)
                except UnknownControllerError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
            if p.name == "controller" and p.value in self.swap.unavailable:
                return SetParametersResult(successful=False, reason=(
                    f"controller {p.value!r} cannot fly this vehicle: {self.swap.unavailable[p.value]}"))
        return SetParametersResult(successful=True)

    def _apply(self, params) -> None:
        for p in params:
            if p.name == "controller":  # the last set wins; setting the active name cancels a pending swap
                event = self.swap.request(p.value, active=self.active.name)
                if self.swap.pending is not None:  # when it was asked, beside when it took effect ("switched")
                    asked = (f"swap {self.active.name} -> {p.value} asked after the period of "
                             f"{self.answered_period * self.period:.3f} s")
                    self.after_answer.append(functools.partial(self.get_logger().info, asked))
                if event is not None:
                    self._diagnose(convert.OK, event.message, None, {"to": p.value})
            elif p.name == "landing":
                self._on_landing(p.value)

    # --- control ------------------------------------------------------------------------------
    def _on_state(self, msg: Odometry) -> None:
        self.last_state_wall = time.monotonic()
        self.stale_reported = False
        time_s = convert.msg_time(msg.header.stamp)
        if self.lockstep and self._period(time_s) <= self.answered_period:
            self._answer_again(self._period(time_s))
            return
        self.states.append((time_s, convert.state_from_odometry(msg)))
        self._answer()

    def _period(self, time_s: float) -> int:
        return round(time_s / self.period)

    def _answer_again(self, period: int) -> None:
        """A state already answered came again: re-send its answer only where it may have been lost."""
        if period == self.answered_period and not self.answer_delivered and self.answer_msg is not None:
            self.answer_delivered = self._reaches_sim()
            self.cmd_pub.publish(self.answer_msg)

    def _reaches_sim(self) -> bool:
        """Has the command publisher matched the sim's subscription (and every other one discovered)? Then
        reliable delivery holds; a command published before that is lost to a volatile subscription."""
        if not self.sim_matched:
            infos = self.get_subscriptions_info_by_topic(topics.ROTOR_CMD)
            self.sim_matched = (any(i.node_name == SIM_NODE for i in infos)
                                and self.cmd_pub.get_subscription_count() >= len(infos))
        return self.sim_matched

    def _on_health(self, msg: JointState) -> None:
        data, stamp, names_reason = convert.rotor_values(msg, "effort")
        health, _ = convert.check_rotor_array(data, limit=1.0)
        period = self._period(stamp or 0.0)
        if self.lockstep and (period <= self.answered_period or period in self.healths):
            return  # a copy (re-sent for a repeated /clock): changes nothing
        # A malformed health message still stands for its period; the controller keeps the last good one.
        if health is not None and names_reason is None:
            self.latest_health = health
        if self.lockstep:
            self.healths[period] = self.latest_health
            self._answer()

    def _on_recorder_matched(self, unmatched: list[str]) -> None:
        if unmatched:
            self._diagnose(convert.WARN, f"answering before the recorder matched {', '.join(unmatched)}", None, {})
        self._answer()  # the states that came while the gate was shut

    def _answer(self) -> None:
        if not self.gate.is_open:
            return
        if not self.lockstep:  # real time: answer the newest state with the newest health, drop the rest
            while len(self.states) > 1:
                self.states.popleft()
        while self.states:
            period = self._period(self.states[0][0])
            if self.lockstep and period <= self.answered_period:
                self.states.popleft()  # a copy queued while the gate was shut
                continue
            if self.lockstep and self.use_health and period not in self.healths:
                break
            time_s, state = self.states.popleft()
            if not self.use_health:
                health = None
            else:
                health = (self.healths.pop(period) if self.lockstep else self.latest_health)[None]
                for old in [j for j in self.healths if j < period]:
                    del self.healths[old]
            self._take_swap(time_s)
            obs = Observation(time_s=time_s, state=state[None], rotor_health=health)
            if self.detector is not None:
                self._detect(obs)
            self._steer(time_s)
            cmd = self.active.act(obs, self.period)
            self.answer_msg = convert.rotor_command_msg(cmd[0], time_s)
            self.answer_delivered = self._reaches_sim()
            self.cmd_pub.publish(self.answer_msg)
            self.answered_period = period
            self.last_cmd = cmd
            self.answered += 1
            self._say_after_answer()

    def _take_swap(self, time_s: float) -> None:
        """Switch to a swap's controller at this period if it is ready (the outgoing one answered until now)."""
        ready, failed = self.swap.take(self.target)
        if failed is not None:
            self._diagnose(convert.ERROR, f"{failed}; {self.active.name} flies on", time_s, {})
            self.set_parameters([rclpy.parameter.Parameter("controller", value=self.active.name)])
        if ready is not None:
            previous, self.active = self.active.name, ready
            message = f"switched controller {previous} -> {self.active.name} at {time_s:.3f} s"
            values = {"from": previous, "to": self.active.name}
            self.after_answer.append(lambda: self._diagnose(convert.OK, message, time_s, values))

    def _say_after_answer(self) -> None:
        said, self.after_answer = self.after_answer, []
        for say in said:
            say()

    def _detect(self, obs: Observation) -> None:
        """Estimate rotor health from this state and the command the plant held since the last one."""
        before = int(self.detector.detected_rotor[0])
        self.detector.update(obs.time_s, obs.state, self.last_cmd)
        obs.rotor_health = self.detector.health_estimate.copy()
        self.detection_pub.publish(convert.rotor_health_msg(obs.rotor_health[0], obs.time_s))
        rotor = int(self.detector.detected_rotor[0])
        if rotor and not before:
            effectiveness = float(self.detector.effectiveness_estimate[0])
            self._diagnose(convert.WARN, f"fault detected: rotor {rotor} at {effectiveness:.0%} effectiveness "
                           f"at {obs.time_s:.3f} s; {self.active.name} flies its fault-tolerant law", obs.time_s,
                           {"rotor": rotor, "effectiveness": effectiveness,
                            "detection_time_s": float(self.detector.detection_time_s[0])})

    def _steer(self, time_s: float) -> None:
        """The landing's target for this period, if a landing is on (the scenario's or the parameter's)."""
        if self.landing is None and self.landing_at_s is not None and time_s >= self.landing_at_s - 1e-9:
            self.landing_at_s = None
            self.set_parameters([rclpy.parameter.Parameter("landing", value=True)])
        if not self.landing_requested:
            return
        if self.landing is None:
            self.landing = Landing(self.target, time_s)
            self._diagnose(convert.WARN, f"emergency landing from {self.target.altitude_m:.1f} m at {time_s:.3f} s",
                           time_s, {"from_altitude_m": self.target.altitude_m})
        self.target = self.landing.target_at(time_s)
        self.active.set_target(self.target)

    def _check_stale(self) -> None:
        self._say_after_answer()  # a swap asked when no state comes any more
        age = time.monotonic() - self.last_state_wall
        if age > value(self, "state_timeout_s") and not self.stale_reported:
            self.stale_reported = True
            self._diagnose(convert.ERROR, f"stale state: none for {age:.1f} s", None, {"answered": self.answered})

    def _diagnose(self, level, message: str, time_s, values: dict) -> None:
        stamp = time_s if time_s is not None else self.get_clock().now().nanoseconds * 1e-9
        status = convert.diagnostic(f"{NAME}: {self.active.name}", level, message,
                                    {"controller": self.active.name, **values})
        self.diag_pub.publish(convert.diagnostic_array(stamp, status))
        self.get_logger().info(message)


def main(argv=None) -> int:
    return run_node(ControllerNode, NAME, "quadfail controller node (registry: baseline, dp, ddpg, ...)", argv)


if __name__ == "__main__":
    raise SystemExit(main())
