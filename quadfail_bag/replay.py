"""The `replay` node (`quadfail replay BAG`): a recorded bag back onto the graph, with its timing.

Each message goes out as the serialized bytes that were recorded (`Publisher.publish(bytes)`), on
its recorded topic, with the QoS offered when it was recorded (the channel's offered_qos_profiles;
reliable, volatile, depth 100 where the bag has none), at its log time: the recorder's log time is
sim time, so message k goes out (t_k - t_start) / rate wall-clock seconds after playback starts.

    quadfail replay BAG [--rate R] [--topics T ...] [--loop] [--clock] [--start S] [--duration D]
    ros2 run quadfail replay --ros-args -p bag:=BAG -p rate:=2.0 ...

/clock is played only with --clock (then the recorded /clock, so nodes with use_sim_time follow the
recording); otherwise it is skipped. --start/--duration play the slice [S, S + D) in sim seconds from
the bag's first message. The node exits when the slice has been played (and every reliable
subscriber has acknowledged it), or never with --loop (each pass starts D / R, or the slice's
length / R, after the previous one).

The timing, slicing and topic selection below (`PlayOptions`, `make_plan`, `Player`) are plain Python,
without ROS, so they are tested without a graph.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from quadfail_core.errors import UserError

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

    from quadfail_bag.writer import QosProfile

CLOCK_TOPIC = "/clock"
MIN_LOOP_SPAN_S = 0.01  # a looped slice whose messages share one time still takes this long per pass
NS = 1_000_000_000


# --- the core, without ROS -------------------------------------------------------------------

class PlaybackError(UserError, ValueError):
    """A playback request the bag cannot serve (a bad rate or slice, a topic it lacks)."""


@dataclass(frozen=True)
class PlayOptions:
    rate: float = 1.0
    topics: tuple[str, ...] = ()  # empty: every recorded topic (but /clock, see `clock`)
    loop: bool = False
    clock: bool = False  # play the recorded /clock
    start_s: float = 0.0  # slice start, sim seconds after the bag's first message
    duration_s: float | None = None  # slice length in sim seconds; None: to the end

    def check(self) -> None:
        if not self.rate > 0:
            raise PlaybackError(f"rate must be > 0, got {self.rate}")
        if self.start_s < 0:
            raise PlaybackError(f"start must be >= 0 s, got {self.start_s}")
        if self.duration_s is not None and not self.duration_s > 0:
            raise PlaybackError(f"duration must be > 0 s, got {self.duration_s}")


@dataclass
class Plan:
    items: list  # (offset_s, message): wall-clock seconds after playback starts, in order
    period_s: float  # one pass of the slice, for --loop
    topics: list[str]  # topics played, in first-played order

    def __len__(self) -> int:
        return len(self.items)


def played_topics(recorded: Sequence[str], opts: PlayOptions) -> list[str]:
    """The recorded topics that play under opts; PlaybackError names a requested topic the bag lacks."""
    missing = [t for t in opts.topics if t not in recorded]
    if missing:
        raise PlaybackError(f"not in the bag: {', '.join(missing)} (it has {', '.join(recorded)})")
    chosen = [t for t in recorded if (not opts.topics or t in opts.topics) and t != CLOCK_TOPIC]
    if opts.clock and CLOCK_TOPIC in recorded:
        chosen.append(CLOCK_TOPIC)
    return chosen


def make_plan(messages: Sequence, bag_start_ns: int, opts: PlayOptions,
              recorded_topics: Sequence[str] | None = None) -> Plan:
    """messages: objects with .topic and .log_time_ns (reader.RecordedMessage), in any order; the plan
    plays the selected ones in log-time order (stable among equal times)."""
    opts.check()
    if recorded_topics is None:
        recorded_topics = list(dict.fromkeys(m.topic for m in messages))
    topics = set(played_topics(recorded_topics, opts))
    origin = bag_start_ns + round(opts.start_s * NS)
    end = None if opts.duration_s is None else origin + round(opts.duration_s * NS)
    chosen = sorted((m for m in messages if m.topic in topics and m.log_time_ns >= origin
                     and (end is None or m.log_time_ns < end)), key=lambda m: m.log_time_ns)
    items = [((m.log_time_ns - origin) / NS / opts.rate, m) for m in chosen]
    last_s = (chosen[-1].log_time_ns - origin) / NS if chosen else 0.0
    span = opts.duration_s if opts.duration_s is not None else last_s
    order = list(dict.fromkeys(m.topic for m in chosen))
    return Plan(items, max(span, MIN_LOOP_SPAN_S) / opts.rate, order)


def schedule(plan: Plan, loop: bool) -> Iterator[tuple[float, object]]:
    """(due_s, message) in order; with loop, pass k is shifted by k * period_s, without end."""
    shift = 0.0
    while True:
        for offset, msg in plan.items:
            yield shift + offset, msg
        if not loop or not plan.items:
            return
        shift += plan.period_s


@dataclass
class PlayStats:
    published: int = 0
    passes: int = 0
    max_lag_s: float = 0.0  # how far behind its due time the latest message went out
    wall_s: float = 0.0


class Player:
    """Publishes a plan on time: sleeps until each message is due, never drops one (a message that is
    late goes out at once, and the lag is recorded)."""

    def __init__(self, plan: Plan, publish: Callable[[object], None], loop: bool = False,
                 clock: Callable[[], float] = time.monotonic, stop: threading.Event | None = None):
        self.plan, self.publish, self.loop, self.clock = plan, publish, loop, clock
        self.stop = stop or threading.Event()
        self.stats = PlayStats()

    def run(self) -> PlayStats:
        t0 = self.clock()
        n = len(self.plan.items)
        for i, (due, msg) in enumerate(schedule(self.plan, self.loop)):
            wait = t0 + due - self.clock()
            if wait > 0 and self.stop.wait(wait):
                break
            if self.stop.is_set():
                break
            self.publish(msg)
            self.stats.published += 1
            self.stats.max_lag_s = max(self.stats.max_lag_s, self.clock() - (t0 + due))
            if (i + 1) % n == 0:
                self.stats.passes += 1
        self.stats.wall_s = self.clock() - t0
        return self.stats


# --- the node ----------------------------------------------------------------------------------

NAME = "replay"
WAIT_FOR_SUBSCRIBERS_S = 30.0
ACK_TIMEOUT_S = 5.0


def _params():
    from quadfail_ros.params import Param

    return (
        Param("bag", "", "bag directory to play", read_only=True),
        Param("rate", 1.0, "playback speed: sim seconds per wall-clock second", 0.001, 1000.0, read_only=True),
        Param("topics", "", "comma-separated topics to play; empty: every recorded topic (/clock only with clock)",
              read_only=True),
        Param("loop", False, "play the slice again and again", read_only=True),
        Param("clock", False, "also play the recorded /clock (otherwise it is skipped)", read_only=True),
        Param("start_s", 0.0, "slice start: sim seconds after the bag's first message", 0.0, 1e9, read_only=True),
        Param("duration_s", -1.0, "slice length in sim seconds; -1: to the end", -1.0, 1e9, read_only=True),
        Param("wait_for_subscribers", 0, "before playing, wait (at most 30 s) until one played topic has this many "
              "subscribers", 0, 100, read_only=True),
    )


def ros_qos(profiles: Sequence[QosProfile]) -> QoSProfile:
    """rclpy QoS from the bag's offered profiles (writer.QosProfile list); defaults where there are none."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if not profiles:
        return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    # Several publishers may have offered different QoS: the most permissive for late and reliable readers.
    reliable = all(p.reliability != "best_effort" for p in profiles)
    latched = all(p.durability == "transient_local" for p in profiles)
    keep_all = any(p.history == "keep_all" for p in profiles)
    depth = max((p.depth for p in profiles), default=0) or 100
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _make_node_class():
    from rclpy.duration import Duration
    from rclpy.node import Node

    from quadfail_bag.reader import NotABagError, load_bag
    from quadfail_bag.recorder import message_class
    from quadfail_ros.params import declare, value

    class ReplayNode(Node):
        def __init__(self) -> None:
            super().__init__(NAME)
            declare(self, _params())
            self.finished, self.exit_code = False, 0
            self.stop = threading.Event()
            self.thread = None
            self.stats = PlayStats()
            log = self.get_logger()
            try:
                bag_path = value(self, "bag")
                if not bag_path:
                    raise ValueError("parameter 'bag' (the bag directory) is required")
                topics = tuple(t.strip() for t in value(self, "topics").split(",") if t.strip())
                duration = value(self, "duration_s")
                self.opts = PlayOptions(rate=value(self, "rate"), topics=topics, loop=value(self, "loop"),
                                        clock=value(self, "clock"), start_s=value(self, "start_s"),
                                        duration_s=None if duration < 0 else duration)
                self.opts.check()
                bag = load_bag(bag_path)
                self.plan = make_plan(bag.messages, bag.start_ns, self.opts, list(bag.topics))
            except (NotABagError, ValueError, OSError) as exc:
                log.error(f"cannot replay: {exc}")
                self.finished, self.exit_code = True, 2
                return
            self.publishers_by_topic = {}
            for topic in self.plan.topics:
                info = bag.topics[topic]
                try:
                    self.publishers_by_topic[topic] = self.create_publisher(message_class(info.type_name), topic,
                                                                            ros_qos(info.qos))
                except (ImportError, AttributeError, ValueError) as exc:
                    log.warning(f"cannot play {topic} ({info.type_name}): {exc}")
            self.plan.items = [(t, m) for t, m in self.plan.items if m.topic in self.publishers_by_topic]
            log.info(f"playing {bag.directory}: {len(self.plan)} messages on "
                     f"{', '.join(self.publishers_by_topic) or 'no topic'}"
                     f" at rate {self.opts.rate:g}{', looped' if self.opts.loop else ''}")
            self.thread = threading.Thread(target=self._play, name="replay", daemon=True)
            self.thread.start()

        def _publish(self, msg) -> None:
            self.publishers_by_topic[msg.topic].publish(msg.data)

        def _wait_for_subscribers(self) -> None:
            wanted = value(self, "wait_for_subscribers")
            if not wanted or not self.publishers_by_topic:
                return
            deadline = time.monotonic() + WAIT_FOR_SUBSCRIBERS_S
            while not self.stop.is_set():
                have = max(p.get_subscription_count() for p in self.publishers_by_topic.values())
                if have >= wanted:
                    return
                if time.monotonic() > deadline:
                    self.get_logger().warning(f"playing with {have} of {wanted} subscribers after "
                                              f"{WAIT_FOR_SUBSCRIBERS_S:g} s")
                    return
                self.stop.wait(0.01)

        def _play(self) -> None:
            try:
                self._wait_for_subscribers()
                if self.plan.items and not self.stop.is_set():
                    self.stats = Player(self.plan, self._publish, self.opts.loop, stop=self.stop).run()
                for pub in self.publishers_by_topic.values():  # reliable readers have it all before we go
                    if self.stop.is_set():
                        break
                    pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
                if not self.stop.is_set():
                    self.get_logger().info(f"replayed {self.stats.published} messages in {self.stats.wall_s:.3f} s "
                                           f"(latest {self.stats.max_lag_s * 1e3:.1f} ms behind schedule at worst)")
            except Exception as exc:  # reported, and the process exits non-zero
                if not self.stop.is_set() and self.context.ok():  # (not Ctrl-C shutting rclpy down under us)
                    self.get_logger().error(f"replay failed: {type(exc).__name__}: {exc}")
                    self.exit_code = 1
            finally:
                self.finished = True

        def destroy_node(self) -> None:
            self.stop.set()
            if self.thread is not None:
                self.thread.join(timeout=5.0)
            return super().destroy_node()

    return ReplayNode


def _ros_param(name: str, val) -> list[str]:
    if isinstance(val, bool):
        text = "true" if val else "false"
    elif isinstance(val, float):
        text = repr(val)
    elif isinstance(val, int):
        text = str(val)
    else:
        text = json.dumps(str(val))  # quoted, so YAML keeps it a string ("123", "true", "a: b")
    return ["-p", f"{name}:={text}"]


def cli_parser(prog: str = "replay"):
    import argparse

    p = argparse.ArgumentParser(prog=prog, description="Play a recorded bag back onto the ROS 2 graph with its "
                                "recorded timing (sim time, scaled by --rate).",
                                epilog="ROS arguments follow --ros-args, e.g. --ros-args -p rate:=2.0")
    p.add_argument("bag", nargs="?", help="bag directory (or set the 'bag' parameter)")
    p.add_argument("--rate", type=float, help="playback speed, sim seconds per wall second (default 1)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics (default: all but /clock)")
    p.add_argument("--loop", action="store_true", default=None, help="play again and again (never exits)")
    p.add_argument("--clock", action="store_true", default=None, help="also play the recorded /clock")
    p.add_argument("--start", type=float, metavar="S", help="start S sim seconds after the bag's first message")
    p.add_argument("--duration", type=float, metavar="D", help="play D sim seconds")
    p.add_argument("--wait-for-subscribers", type=int, metavar="N",
                   help="wait (at most 30 s) until a played topic has N subscribers")
    return p


def node_argv(args, ros_args: Sequence[str] = ()) -> list[str]:
    """The --ros-args list for the node from the parsed command line (given options only)."""
    params = []
    for name, val in (("bag", args.bag), ("rate", args.rate), ("loop", args.loop), ("clock", args.clock),
                      ("start_s", args.start), ("duration_s", args.duration),
                      ("wait_for_subscribers", args.wait_for_subscribers),
                      ("topics", ",".join(args.topics) if args.topics else None)):
        if val is not None:
            params += _ros_param(name, float(val) if name in ("rate", "start_s", "duration_s") else val)
    return ["--ros-args", *ros_args, *params]


def main(argv: list[str] | None = None) -> int:
    from quadfail_ros.process import run_node

    argv = list(sys.argv if argv is None else argv)
    prog, rest = argv[0], argv[1:]
    ros_args: list[str] = []
    if "--ros-args" in rest:
        i = rest.index("--ros-args")
        rest, ros_args = rest[:i], rest[i + 1:]
    parser = cli_parser()
    args = parser.parse_args(rest)
    try:
        PlayOptions(rate=1.0 if args.rate is None else args.rate, start_s=args.start or 0.0,
                    duration_s=args.duration).check()
    except ValueError as exc:
        parser.error(str(exc))
    return run_node(_make_node_class(), NAME, "quadfail replay: a bag back onto the graph",
                    [prog, *node_argv(args, ros_args)])


if __name__ == "__main__":
    raise SystemExit(main())
