"""The `sim` node: steps the plant and publishes its state, rotor state, /clock and /diagnostics.

Lockstep (default): after publishing the state for period k the sim waits for the command that
answers it (and, with `wait_for_health`, the fault injector's rotor health for period k), then
advances one control period. Answers are paired by stamp: a command stamped t_k answers the state of
period k, a health message stamped t_k holds for period k; a command stamped 0 (a simple sender that
leaves the stamp empty) answers the period in arrival order (after period 0, as many stamp-0 commands
as copies of state 0 went out are late answers to those copies, and dropped). A command stamped for
another period is dropped and counted (`stale_commands`), never applied. While it waits, the sim re-sends the same state
(no command yet) and the same /clock (answered by the fault injector with this period's health, which
the sim or the controller may lack) every RESEND_S of wall time, so that a first message lost to late
DDS matching (volatile QoS: quadfail_ros/topics.py) is asked for again; the answers are idempotent by
stamp. Real time: a wall-clock timer advances the plant at the control rate
with whatever command arrived last (one stamped older than the last one applied is dropped); periods
without a new command are counted as late.

Delays (`delay:` of the scenario) as `quadfail eval` has them, in both modes: the state published for
period k is the measured state of period k - state_periods (stamped t_k, so lockstep pairs as without
delay), and the plant applies the command of period k - command_periods (its initial rotor speeds
before that); in real time these are ticks of the wall-clock timer. `jitter_s` acts in real time
only: each state goes out a uniform [0, jitter_s] of wall time after its tick (seeded per run);
lockstep ignores it, as eval does.
"""

from __future__ import annotations

import json
import time
from collections import deque
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from quadfail_core.scenario import load_scenario, plant_vehicle
from quadfail_core.state import N_STATES
from quadfail_core.wire import wire_time
from quadfail_eval.metrics import MetricsAccumulator
from quadfail_ros import convert, topics
from quadfail_ros.params import Param, declare, value
from quadfail_ros.process import run_node
from quadfail_ros.recorder_match import unmatched_topics
from quadfail_sim.command_input import FAILSAFE_POLICIES, CommandInput
from quadfail_sim.delay import DelayLine
from quadfail_sim.noise import SensorNoise
from quadfail_sim.simulator import TERMINATION_NAMES, BatchSimulator
from quadfail_sim.wind import scenario_wind

NAME = "sim"
PARAMS = (
    Param("scenario", "nominal", "scenario file or shipped name; supplies every default below", read_only=True),
    Param("run", 0, "run index in the scenario: its initial-state draw, sensor noise and plant draws", 0,
          1_000_000, read_only=True),
    Param("vehicle", "", "vehicle name or file; empty: the scenario's", read_only=True),
    Param("initial_state", [0.0], "12 initial states U V W P Q R phi theta psi Xn Yn Zn (SI); [0.0]: the scenario's",
          read_only=True),
    Param("sim_step_s", 0.0, "RK4 step [s]; 0: the scenario's", 0.0, 0.01, read_only=True),
    Param("control_period_s", 0.0, "control period [s]; 0: the scenario's", 0.0, 1.0, read_only=True),
    Param("duration_s", -1.0, "run length in sim time [s]; -1: the scenario's; 0: until stopped", -1.0, 1e7,
          read_only=True),
    Param("mode", "lockstep", "lockstep (advance when the command arrives) or realtime (wall-clock timer)",
          choices=("lockstep", "realtime"), read_only=True),
    Param("wait_for_health", True, "lockstep: also wait for the fault injector's rotor health each period",
          read_only=True),
    Param("command_timeout_s", 1.0, "wall-clock seconds without a valid command before the failsafe (lockstep: "
          "only once no controller publishes commands)", 0.001, 3600.0),
    Param("failsafe", "hold", "after the command timeout: hold (last valid command) or stop (rotors to zero)",
          choices=FAILSAFE_POLICIES),
    Param("wait_for_subscribers", 1, "subscribers to the state topic (controller, recorder) to wait for before "
          "the first period, at most 30 s of wall time; lockstep (if not 0) also waits for a command publisher",
          0, 100, read_only=True),
    Param("wait_for_recorder", False, "also wait until the recorder has matched every topic this node publishes "
          "(DDS matches each topic on its own)", read_only=True),
    Param("exit_on_end", False, "exit the process when the run ends (bring-up sets it)", read_only=True),
    Param("trajectory_out", "", "write the trajectory and metrics (.npz) here when the run ends", read_only=True),
)
DIAGNOSTIC_PERIOD_S = 1.0  # sim time between routine /diagnostics
START_WAIT_S = 30.0
ACK_WAIT_S = 10.0  # at the end, wall-clock seconds (in all) for subscribers to acknowledge what they lack
RECENT_INPUTS = 3  # a received message equal to one of the last 3 on its topic is a re-sent copy
RESEND_S = 0.5  # lockstep: wall-clock seconds without an answer before the state / clock of the period is re-sent


class SimNode(Node):
    def __init__(self) -> None:
        # The sim is the source of /clock: it stamps everything with plant time and does not listen to it.
        super().__init__(NAME)
        declare(self, PARAMS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.finished, self.exit_code = False, 0
        self.running = False  # until the first state goes out
        self.ended = False  # the run is over; the node may live on (without exit_on_end)
        self.health_wait_reported = False

        sc = load_scenario(value(self, "scenario"))
        run = value(self, "run")
        self.scenario = sc.with_overrides(
            vehicle=value(self, "vehicle") or None,
            sim_step_s=value(self, "sim_step_s") or None,
            control_rate_hz=(1.0 / value(self, "control_period_s")) if value(self, "control_period_s") else None,
        )
        self.vehicle = plant_vehicle(self.scenario, run)  # this run's plant, as `quadfail eval` flies it
        initial: list[float] | np.ndarray = list(value(self, "initial_state"))
        if initial == [0.0]:
            initial = self.scenario.initial_state_of(run)
        elif len(initial) != N_STATES:
            raise ValueError(f"initial_state must hold {N_STATES} numbers, got {len(initial)}")
        self.period = self.scenario.control_period_s
        duration = value(self, "duration_s")
        self.duration = self.scenario.duration_s if duration < 0 else duration
        self.lockstep = value(self, "mode") == "lockstep"
        self.wait_for_health = self.lockstep and value(self, "wait_for_health")

        wind = scenario_wind(self.scenario.wind, self.scenario.target.altitude_m, self.scenario.sim_step_s,
                             self.scenario.seed, 1, first_run=run)
        self.sim = BatchSimulator(self.vehicle, 1, step_s=self.scenario.sim_step_s, wind=wind)
        rotor_speed = self.scenario.initial_rotor_speed_radps
        self.sim.reset(np.asarray(initial, dtype=float)[None], None if rotor_speed is None else rotor_speed[None])
        self.noise = SensorNoise(self.scenario.sensor_noise_std, self.scenario.seed, 1, first_run=run)
        self.metrics = MetricsAccumulator(self.scenario, self.sim.state)
        self.commands = CommandInput(self.sim.rotor_speed[0], self.vehicle.rotor_speed_max_radps,
                                     value(self, "command_timeout_s"), value(self, "failsafe"))
        delay = self.scenario.delay
        self.state_delay = DelayLine(delay.state_periods)
        self.command_delay = DelayLine(delay.command_periods, first=self.sim.rotor_speed[0].copy())
        self.applied_command = self.sim.rotor_speed[0].copy()
        self.jitter_s = 0.0 if self.lockstep else delay.jitter_s
        self.jitter_rng = np.random.default_rng([self.scenario.seed, run, 6])
        self.jitter_timer: Timer | None = None  # real time: the state of this tick, not yet out
        self.health = np.ones(4)
        self.bad_health = 0
        self.late_commands = 0
        self.late_period_time_s: list[float] = []  # real time: the periods whose command missed its tick
        self.stale_commands = 0
        self.zero_stamped = 0  # lockstep: commands stamped 0 received, and how often state 0 went out
        self.state0_sent = 0
        self.resent = 0
        # What went on the wire (re-sent copies once), in every status: the recorder closes its bag when it
        # holds at least as much (quadfail_bag/recorder.py). Received: copies of one of the last few once.
        self.wire_counts = dict.fromkeys(
            (f"published {topics.STATE}", f"published {topics.CLOCK}", f"published {topics.ROTOR_STATE}",
             f"received {topics.ROTOR_CMD}", f"received {topics.ROTOR_HEALTH}"), 0)
        self.recent_inputs: dict[str, deque] = {topics.ROTOR_CMD: deque(maxlen=RECENT_INPUTS),
                                               topics.ROTOR_HEALTH: deque(maxlen=RECENT_INPUTS)}
        self.last_command_stamp = 0.0  # real time: the newest stamp applied
        self.state_msg: Odometry | None = None  # the state of this period as sent (re-sent as is)
        self.step_index = 0
        self.command_arrived = False
        self.resends_this_period = 0
        self.pending_health: deque = deque()  # real time: in arrival order
        self.health_by_period: dict[int, np.ndarray | None] = {}  # lockstep: by stamp
        self.waiting_since = time.monotonic()
        self.events: list[str] = []  # what went wrong since the last diagnostic: logged at WARN
        self.end_message = ""  # the run's end, in the last diagnostic (logged at INFO)
        self.state_sent_at: float | None = None
        self.monitors_due = False  # real time: /clock and rotor state of this period not yet out
        self.latencies: list[float] = []
        self.trajectory: dict[str, list] = {"time_s": [], "state": [], "rotor_speed": [], "rotor_speed_cmd": []}

        self.state_pub = self.create_publisher(Odometry, topics.STATE, topics.LOCKSTEP_QOS)
        self.clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, topics.LOCKSTEP_QOS)
        self.rotor_pub = self.create_publisher(JointState, topics.ROTOR_STATE, topics.MONITOR_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.MONITOR_QOS)
        self.cmd_sub = self.create_subscription(JointState, topics.ROTOR_CMD, self._on_command, topics.LOCKSTEP_QOS)
        self.create_subscription(JointState, topics.ROTOR_HEALTH, self._on_health, topics.LOCKSTEP_QOS)
        wall = self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            self.create_timer(0.05, self._check_lockstep_timeout, clock=wall)
        else:
            self.create_timer(self.period, self._realtime_tick, clock=wall)
        self.get_logger().info(
            f"{self.scenario.name} run {run}: {self.vehicle.name}, {'lockstep' if self.lockstep else 'real time'} at "
            f"{1.0 / self.period:g} Hz for {self.duration:g} s"
            + (f", delay {delay.state_periods} state / {delay.command_periods} command periods" if not delay.none
               else "") + (f", jitter up to {self.jitter_s:g} s" if self.jitter_s else ""))
        if self.lockstep and delay.jitter_s:
            self.get_logger().info(f"delay.jitter_s {delay.jitter_s:g} s is wall-clock only: ignored in lockstep")
        self.started_waiting = time.monotonic()
        self.start_timer = self.create_timer(0.02, self._start_when_subscribed, clock=wall)

    def _start_when_subscribed(self) -> None:
        wanted = value(self, "wait_for_subscribers")
        have = self.state_pub.get_subscription_count()
        # Lockstep also waits for a controller: a monitor or recorder subscribed to the state is no reason
        # to start a flight that nobody answers (it would fly its first periods on the failsafe).
        no_controller = self.lockstep and wanted > 0 and self.cmd_sub.get_publisher_count() == 0
        publishers = [self.state_pub, self.rotor_pub, self.clock_pub, self.diag_pub]
        unmatched = unmatched_topics(self, publishers) if value(self, "wait_for_recorder") else []
        ready = have >= wanted and not unmatched and not no_controller
        if not ready and time.monotonic() - self.started_waiting < START_WAIT_S:
            return
        if have < wanted:
            self.events.append(f"starting with {have} of {wanted} state subscribers after {START_WAIT_S:g} s")
        if no_controller:
            self.events.append(f"starting with no command publisher after {START_WAIT_S:g} s")
        if unmatched:
            self.events.append(f"starting before the recorder matched {', '.join(unmatched)} after {START_WAIT_S:g} s")
        self.destroy_timer(self.start_timer)
        self.running = True
        self.waiting_since = time.monotonic()
        if not self.lockstep:
            self.commands.arm(self.waiting_since)  # real time: no command at all is a timeout too
        self.get_logger().info(f"flying: first state out after {self.waiting_since - self.started_waiting:.2f} s "
                               f"waiting for {have} state subscribers")
        self._publish_step()

    # --- inputs -------------------------------------------------------------------------------
    def _count_received(self, topic: str, msg: JointState) -> None:
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec, tuple(msg.name), tuple(msg.velocity),
               tuple(msg.effort))
        if key not in self.recent_inputs[topic]:
            self.recent_inputs[topic].append(key)
            self.wire_counts[f"received {topic}"] += 1

    def _on_command(self, msg: JointState) -> None:
        now = time.monotonic()
        self._count_received(topics.ROTOR_CMD, msg)
        data, stamp_or_none, names_reason = convert.rotor_values(msg, "velocity")
        stamp = stamp_or_none or 0.0
        stamped = stamp != 0.0  # stamp 0: a sender that leaves it empty, paired in arrival order
        if self.lockstep:
            if self.running and not stamped:
                self.zero_stamped += 1
            if not self.running or self.ended or self.command_arrived or (
                    round(stamp / self.period) != self.step_index if stamped else
                    self.step_index > 0 and self.zero_stamped <= self.state0_sent):
                # For another period, or a second answer. Stamp 0 after period 0: the first ones are the
                # answers to the copies of state 0 the sim sent (at most one each), the rest arrival order.
                self.stale_commands += 1
                return
        elif stamped and stamp < self.last_command_stamp:
            self.stale_commands += 1  # older than the one applied
            return
        if self.state_sent_at is not None:  # latency from publishing a state to the command that answers it
            self.latencies.append(now - self.state_sent_at)
            self.state_sent_at = None
        reason = self.commands.receive(data, now, names_reason)
        if reason:
            self.events.append(f"rejected command ({reason}), holding the last valid one")
        elif stamped:
            self.last_command_stamp = stamp
        self.command_arrived = True
        if self.lockstep:
            self._try_advance()
        elif self.monitors_due:
            self._publish_monitors()

    def _on_health(self, msg: JointState) -> None:
        self._count_received(topics.ROTOR_HEALTH, msg)
        data, stamp, names_reason = convert.rotor_values(msg, "effort")
        health, reason = convert.check_rotor_array(data, limit=1.0)
        reason = names_reason or reason
        if reason:
            health = None
        if not self.lockstep:
            if reason:
                self.bad_health += 1
                self.events.append(f"rejected rotor health ({reason}), keeping the last")
            self.pending_health.append(health)
            return
        # The health of period j is stamped j T; a rejected one still stands for its period. Re-sent
        # copies of a period (and periods already flown) change nothing.
        period = round((stamp or 0.0) / self.period)
        if period < self.step_index or period in self.health_by_period:
            return
        if reason:
            self.bad_health += 1
            self.events.append(f"rejected rotor health ({reason}), keeping the last")
        self.health_by_period[period] = health
        self._try_advance()

    # --- time ---------------------------------------------------------------------------------
    def _try_advance(self) -> None:
        if (self.running and not self.ended and self.command_arrived
                and (self.step_index in self.health_by_period or not self.wait_for_health)):
            self._advance()

    def _resend(self, waited: float) -> None:
        """Ask again for what this period waits for: the same state (no command yet) and the same /clock
        (the fault injector answers a repeated tick with this period's health, which the controller may
        be the one missing)."""
        if waited < RESEND_S * (self.resends_this_period + 1):
            return
        self.resends_this_period += 1
        self.resent += 1
        if not self.command_arrived and self.state_msg is not None:
            self.state_pub.publish(self.state_msg)
            self.state0_sent += self.step_index == 0
        self.clock_pub.publish(convert.clock_msg(self._time()))

    def _check_lockstep_timeout(self) -> None:
        """A slow node is waited for, so lockstep stays deterministic; one that is gone (no publisher
        left on its topic) is not: after command_timeout_s the plant goes on without it."""
        if self.ended or not self.running:
            return
        waited = time.monotonic() - self.waiting_since
        self._resend(waited)
        if waited <= self.commands.timeout_s:
            return
        if self.command_arrived:  # only this period's rotor health is missing
            if self.count_publishers(topics.ROTOR_HEALTH) == 0:
                self.events.append("the fault injector is gone: going on with the last rotor health")
                self.wait_for_health = False
                self._try_advance()
            elif not self.health_wait_reported:
                self.health_wait_reported = True
                self.events.append(f"waiting for rotor health for {waited:.1f} s")
                self._publish_diagnostics()
            return
        if self.count_publishers(topics.ROTOR_CMD) == 0:
            if self.commands.enter_failsafe():
                self.events.append(f"no command for {waited:.1f} s and no controller: "
                                   f"failsafe '{self.commands.failsafe}'")
            self._advance()

    def _realtime_tick(self) -> None:
        if self.ended or not self.running:
            return
        if self.commands.check_timeout(time.monotonic()):
            self.events.append(f"no valid command for {self.commands.timeout_s:g} s: "
                               f"failsafe '{self.commands.failsafe}'")
        if not self.command_arrived:
            self.late_commands += 1
            self.late_period_time_s.append(self._time())
        if self.monitors_due:
            self._publish_monitors()
        self._advance()

    def _advance(self) -> None:
        # Lockstep takes the health of this period (stamped j T for period j); real time the latest.
        if self.lockstep:
            health = self.health_by_period.pop(self.step_index, None)
            if health is not None:
                self.health = health
            for period in [j for j in self.health_by_period if j <= self.step_index]:
                del self.health_by_period[period]
        while self.pending_health:
            health = self.pending_health.popleft()
            if health is not None:
                self.health = health
        cmd = self.command_delay.push(self.commands.command)  # the command of d_c periods ago
        self.applied_command = cmd
        self._sample(cmd)
        if (self.health != self.sim.effectiveness[0]).any():
            self.sim.set_effectiveness(self.health[None])
        self.sim.step(cmd[None], self.period)
        self.step_index += 1
        self.command_arrived = False
        self.resends_this_period = 0
        self.health_wait_reported = False
        self.waiting_since = time.monotonic()
        ended = not self.sim.active[0] or (self.duration > 0 and self.step_index >= round(self.duration / self.period))
        if not ended:
            self._publish_state()  # first: the controller is waiting for it
        self.metrics.update(self.sim.time_s, self.sim.state, self.sim.termination)
        if ended:
            self._finish()
        elif self.lockstep:
            self._publish_monitors()  # while the controller computes; the fault injector answers /clock
        else:
            self.monitors_due = True  # real time: once the command is in (or at the next tick), off its path

    # --- outputs ------------------------------------------------------------------------------
    def _time(self) -> float:
        return self.step_index * self.period

    def _sample(self, cmd) -> None:
        self.trajectory["time_s"].append(self._time())
        self.trajectory["state"].append(self.sim.state[0].copy())
        self.trajectory["rotor_speed"].append(self.sim.rotor_speed[0].copy())
        self.trajectory["rotor_speed_cmd"].append(np.array(cmd, dtype=float))

    def _publish_step(self) -> None:
        self._publish_state()
        self._publish_monitors()

    def _publish_state(self) -> None:
        self._send_jittered()  # a late one still pending goes out first, in order
        # Noise is drawn at the period it belongs to; the line hands back the one of d_s periods ago.
        measured = self.state_delay.push(self.noise.apply(self.sim.state)[0])
        self.state_msg = convert.odometry_from_state(measured, self._time())
        if self.jitter_s > 0.0:
            wait = float(self.jitter_rng.uniform(0.0, self.jitter_s))
            self.jitter_timer = self.create_timer(wait, self._send_jittered, clock=self.wall)
            return
        self._send_state()

    def _send_state(self) -> None:
        assert self.state_msg is not None
        self.state_pub.publish(self.state_msg)
        self.wire_counts[f"published {topics.STATE}"] += 1
        self.state0_sent += self.step_index == 0
        self.state_sent_at = time.monotonic()

    def _send_jittered(self) -> None:
        if self.jitter_timer is None:
            return
        self.destroy_timer(self.jitter_timer)
        self.jitter_timer = None
        self._send_state()

    def _publish_monitors(self) -> None:
        self.monitors_due = False
        t = self._time()
        self.clock_pub.publish(convert.clock_msg(t))
        self.rotor_pub.publish(convert.rotor_state_msg(self.sim.rotor_speed[0], self.health, t))
        self.wire_counts[f"published {topics.CLOCK}"] += 1
        self.wire_counts[f"published {topics.ROTOR_STATE}"] += 1
        every = max(1, round(DIAGNOSTIC_PERIOD_S / self.period))
        if self.events or self.step_index % every == 0:
            self._publish_diagnostics()

    def _status(self):
        counts = self.commands.counts()
        level = convert.OK
        if counts["rejected"] or self.bad_health or self.late_commands:
            level = convert.WARN
        if self.commands.in_failsafe or not self.sim.active[0]:
            level = convert.ERROR
        altitude = -self.sim.state[0, 11]
        message = self.events[-1] if self.events else self.end_message or (
            f"{TERMINATION_NAMES[int(self.sim.termination[0])] if not self.sim.active[0] else 'flying'}, "
            f"t {self._time():.2f} s, altitude {altitude:.2f} m")
        values = {"time_s": f"{self._time():.3f}", "altitude_m": f"{altitude:.3f}",
                  "termination": TERMINATION_NAMES[int(self.sim.termination[0])],
                  "touchdown_time_s": f"{self.sim.touchdown.time_s[0]:.4f}",
                  "touchdown_speed_mps": f"{self.sim.touchdown.vertical_speed_mps[0]:.4f}",
                  "saturated_periods": int(self.sim.saturated_commands[0]),
                  "late_commands": self.late_commands, "stale_commands": self.stale_commands,
                  "resent": self.resent, "rejected_health": self.bad_health,
                  "in_failsafe": self.commands.in_failsafe, **counts, **self.wire_counts}
        return convert.diagnostic(f"{NAME}: plant", level, message, values)

    def _publish_diagnostics(self) -> None:
        self.diag_pub.publish(convert.diagnostic_array(wire_time(self._time()), self._status()))
        for event in self.events:
            self.get_logger().warning(event)
        self.events.clear()

    def _finish(self) -> None:
        self.ended = True
        self._send_jittered()
        self._sample(self.applied_command)
        runs = self.metrics.finish(self.sim)
        self.end_message = f"run ended at {self._time():.2f} s: {runs[0].outcome}"
        # The final state is not published: each published state is answered by one command, so a run of
        # N periods puts exactly N states and N commands on the wire. It is in the trajectory and metrics.
        self.clock_pub.publish(convert.clock_msg(self._time()))
        self.wire_counts[f"published {topics.CLOCK}"] += 1
        self._publish_diagnostics()
        path = value(self, "trajectory_out")
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            # allow_pickle is numpy's default, named so that mypy knows the ** arrays cannot fill it
            np.savez(path, allow_pickle=True, **{k: np.asarray(v) for k, v in self.trajectory.items()},
                     metrics=json.dumps(runs[0].to_dict()), counts=json.dumps(self._status_counts()),
                     command_latency_s=np.asarray(self.latencies),
                     late_period_time_s=np.asarray(self.late_period_time_s))
        self.get_logger().info(f"run ended: {runs[0].outcome}")
        if value(self, "exit_on_end"):
            # Reliable delivery of the last messages needs the writers alive until subscribers have them: a
            # recorder that lags the loop (a loaded machine) still has its backlog in the writers' history.
            # The wait ends as soon as all is acknowledged.
            deadline = time.monotonic() + ACK_WAIT_S
            for pub in (self.diag_pub, self.clock_pub, self.rotor_pub, self.state_pub):
                pub.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))
            self.finished = True

    def _status_counts(self) -> dict:
        return {**self.commands.counts(), "late_commands": self.late_commands, "stale_commands": self.stale_commands,
                "resent": self.resent, "rejected_health": self.bad_health}

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            if p.name == "failsafe" and p.value not in FAILSAFE_POLICIES:
                return SetParametersResult(successful=False, reason=f"failsafe must be one of {FAILSAFE_POLICIES}")
            if p.name == "failsafe":
                self.commands.failsafe = p.value
            if p.name == "command_timeout_s":
                self.commands.timeout_s = p.value
        return SetParametersResult(successful=True)


def main(argv=None) -> int:
    return run_node(SimNode, NAME, "quadfail plant simulator node", argv)


if __name__ == "__main__":
    raise SystemExit(main())
