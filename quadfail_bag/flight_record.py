"""What a recorded flight holds, decoded: the run's description and its time histories.

Read with the `mcap` reader and rclpy's deserializer; used by `resim` and `report`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message

from quadfail_bag.reader import NotABagError, torn_bag_error
from quadfail_ros import convert, topics


@dataclass
class FlightRecord:
    bag: Path
    scenario_yaml: str
    scenario_path: str
    run: int
    controller: str
    software: str
    state_time_s: np.ndarray  # (N,)
    state: np.ndarray  # (N, 12) as recorded: measured state, decoded from Odometry
    command: np.ndarray  # (N, 4) rotor-speed commands, in order
    health: np.ndarray  # (M, 4) message j = health of period j
    rotor_time_s: np.ndarray
    rotor_speed: np.ndarray  # (N, 4) actual speeds from JointState
    switches: list[tuple[float, str, str]] = field(default_factory=list)  # (time, from, to)
    fault_events: list[tuple[float, str]] = field(default_factory=list)  # (time, message)
    sim_final: dict[str, str] = field(default_factory=dict)  # values of the sim's last diagnostic

    def scenario_dict(self) -> dict:
        return yaml.safe_load(self.scenario_yaml)


def mcap_file(bag: Path) -> Path:
    bag = Path(bag)
    if bag.is_file() and bag.suffix == ".mcap":
        return bag
    files = sorted(bag.glob("*.mcap")) if bag.is_dir() else []
    if not files:
        raise NotABagError(f"{bag} is not a bag: no .mcap file" + ("" if bag.exists() else " (it does not exist)"))
    return files[0]


def _message_class(type_name: str):
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def load_flight_record(bag: Path) -> FlightRecord:
    path = mcap_file(bag)
    states, state_times, commands, healths, rotor_times, rotor_speeds = [], [], [], [], [], []
    switches, fault_events, sim_final, meta = [], [], {}, {}
    classes = {}
    with open(path, "rb") as stream:
        try:
            reader = make_reader(stream)
            header = reader.get_header()
        except Exception as exc:  # mcap raises several types for a file that is not MCAP
            raise NotABagError(f"{path} is not an MCAP file: {exc}") from exc
        if header.profile != "ros2":
            raise NotABagError(f"{path} is MCAP with profile {header.profile!r}, not a ROS 2 bag")
        try:
            for record in reader.iter_metadata():
                meta[record.name] = dict(record.metadata)
            for schema, channel, message in reader.iter_messages():
                if channel.topic not in classes:
                    assert schema is not None, f"{path}: channel {channel.topic} has no schema"  # rosbag2 writes one
                    classes[channel.topic] = _message_class(schema.name)
                msg = deserialize_message(message.data, classes[channel.topic])
                if channel.topic == topics.STATE:
                    states.append(convert.state_from_odometry(msg))
                    state_times.append(convert.msg_time(msg.header.stamp))
                elif channel.topic == topics.ROTOR_CMD:
                    commands.append(np.asarray(msg.data, dtype=float))
                elif channel.topic == topics.ROTOR_HEALTH:
                    healths.append(np.asarray(msg.data, dtype=float))
                elif channel.topic == topics.ROTOR_STATE:
                    rotor_times.append(convert.msg_time(msg.header.stamp))
                    rotor_speeds.append(np.asarray(msg.velocity, dtype=float))
                elif channel.topic == topics.DIAGNOSTICS:
                    t = convert.msg_time(msg.header.stamp)
                    for status in msg.status:
                        values = {kv.key: kv.value for kv in status.values}
                        if status.message.startswith("switched controller"):
                            switches.append((t, values.get("from", ""), values.get("to", "")))
                        elif status.name.startswith("fault_injector"):
                            fault_events.append((t, status.message))
                        elif status.name == "sim: plant":
                            sim_final = values
        except McapError as exc:  # a torn tail: no summary, a record cut short
            raise torn_bag_error(path, f"{type(exc).__name__}: {exc}".rstrip(": ")) from exc
    scenario = meta.get("quadfail_scenario", {})
    if not scenario.get("yaml"):
        raise NotABagError(f"{path} holds no quadfail_scenario metadata: not a quadfail flight")
    return FlightRecord(
        bag=Path(bag), scenario_yaml=scenario["yaml"], scenario_path=scenario.get("path", ""),
        run=int(scenario.get("run", 0)), controller=scenario.get("controller", ""),
        software=meta.get("quadfail_software", {}).get("version", ""),
        state_time_s=np.asarray(state_times), state=np.asarray(states).reshape(-1, 12),
        command=np.asarray(commands).reshape(-1, 4), health=np.asarray(healths).reshape(-1, 4),
        rotor_time_s=np.asarray(rotor_times), rotor_speed=np.asarray(rotor_speeds).reshape(-1, 4),
        switches=switches, fault_events=fault_events, sim_final=sim_final,
    )
