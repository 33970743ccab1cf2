"""``wmr_replay BAG``: publish a recorded run again, with its recorded timing (like ``ros2 bag play``).

Every message of the bag (a rosbag2 directory or a bare ``.mcap``, read with
:func:`wmr_slip_control.bag.reader.read_bag`, so that a truncated bag replays what is readable)
is published on its topic in log-time order (equal log times in the order the recorder wrote
them), as the raw CDR bytes that were recorded, at wall time
``start + (log_time - bag_start - offset) / rate`` (:mod:`.replay_timeline`, which decides when
each message and each generated ``/clock`` goes out; :mod:`.replay_node` publishes).

Types: a topic is published with the type it was recorded with. One of the topic contract whose
recorded type is not the contract's is named in a warning (declared and expected type), as are
messages of a second type on the same topic (not replayed) and messages whose bytes are not a
valid message of their type (skipped, counted); ``--strict`` refuses such a bag (exit 2).

QoS per topic: reliable, depth 100; transient-local where the recorded offered QoS (the bag's
``metadata.yaml``, else the MCAP channel metadata) was transient-local, so that late joiners
get the latched topics (``/reference/path``, ``/sim/done``); without recorded QoS those two are
latched.

``--clock`` publishes ``rosgraph_msgs/Clock`` with the bag time before each message (when the
time has advanced) and ``--clock-rate`` times per wall second in between; the bag's own
``/clock`` is then not replayed. Nodes started with ``use_sim_time:=true`` follow the bag.

The tool is a node run like the package's other nodes: it ends with 0 at the end of the bag
(after the subscribers have acknowledged the last messages) and on SIGINT/SIGTERM, prints how
many messages it published per topic, and exits with 2 and one line on stderr for a bag that
cannot be read or a bad option. See docs/replay.md.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..bag.contract import CONTRACT_TYPES
from ..bag.reader import BagReadError, Deserializer, MessageDecodeError, read_bag
from ..core.timebase import NS_PER_S
from ..messages import message_class_of
from .interrupts import sigterm_as_interrupt
from .replay_timeline import Timing

PROG = "wmr_replay"
PROJECT_LATCHED = ("/reference/path", "/sim/done")
"""Topics latched in this project: transient-local when the bag does not say how they were offered."""


class ReplayError(RuntimeError):
    """A bad option or a bag with nothing to replay; the message is one line."""


@dataclass
class Track:
    """One output topic: its publisher's type and QoS, and what was published on it."""

    topic: str
    msgtype: str
    latched: bool
    sources: list[str] = field(default_factory=list)
    message_class: Any = None
    published: int = 0


@dataclass
class Plan:
    """What to publish: the tracks, the schedule (bag ns after the bag's first message at
    ``bag_start_ns``, track index, bytes; in publication order), how to time it, and the
    warnings about the bag."""

    path: Path
    bag_start_ns: int
    tracks: list[Track]
    schedule: list[tuple[int, int, bytes]]
    timing: Timing
    warnings: list[str]


# ------------------------------------------------------------------------------------- options

class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise ReplayError(message)


def _number(text: str, minimum_ok: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and (value > 0 or (minimum_ok and value == 0))):
        raise argparse.ArgumentTypeError(f"must be a finite number {'>=' if minimum_ok else '>'} 0, not {text!r}")
    return value


def _positive(text: str) -> float:
    return _number(text, minimum_ok=False)


def _non_negative(text: str) -> float:
    return _number(text, minimum_ok=True)


def _remap(text: str) -> tuple[str, str]:
    source, sep, target = text.partition(":=")
    if not sep or not source or not target:
        raise argparse.ArgumentTypeError(f"{text!r} is not FROM:=TO")
    return source, target


def _wait_spec(text: str) -> tuple[str | None, int]:
    topic, sep, count = text.rpartition(":")
    try:
        n = int(count)
    except ValueError:
        n = -1
    if n < 0 or (sep and not topic):
        raise argparse.ArgumentTypeError(f"{text!r} is neither N nor TOPIC:N (N >= 0)")
    return (topic if sep else None), n


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description=__doc__.split("\n\n")[0],
                epilog="Options taking lists (--topics, --exclude, --remap, --wait-for-subscribers) go after BAG. "
                       "ROS arguments follow --ros-args.")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")
    p.add_argument("--rate", type=_positive, default=1.0, metavar="FACTOR",
                   help="playback speed (2.0: twice as fast)")
    p.add_argument("--clock", action="store_true",
                   help="publish /clock from the bag time (the bag's own /clock is then not replayed)")
    p.add_argument("--clock-rate", type=_positive, default=100.0, metavar="HZ",
                   help="/clock messages per wall second between messages (default 100)")
    p.add_argument("--topics", nargs="+", metavar="T", help="replay only these topics (bag names)")
    p.add_argument("--exclude", nargs="+", default=[], metavar="T", help="do not replay these topics")
    p.add_argument("--remap", type=_remap, nargs="+", action="extend", default=[], metavar="FROM:=TO",
                   help="publish bag topic FROM on TO (repeatable)")
    p.add_argument("--start-offset", type=_non_negative, default=0.0, metavar="SECONDS",
                   help="skip the first SECONDS of the bag")
    p.add_argument("--loop", action="store_true", help="replay again and again until interrupted")
    p.add_argument("--wait-for-subscribers", type=_wait_spec, nargs="+", default=[], metavar="N|TOPIC:N",
                   help="before starting, wait until every replayed topic and /clock (N) or the given "
                        "output topic (TOPIC:N) has N subscribers")
    p.add_argument("--wait-timeout", type=_positive, default=30.0, metavar="SECONDS",
                   help="give up waiting for subscribers after SECONDS and start anyway (default 30)")
    p.add_argument("--strict", action="store_true",
                   help="refuse a bag whose topics do not have the topic contract's types or whose messages "
                        "do not decode, instead of warning")
    return p


def _check_topic_name(name: str) -> str:
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        full = expand_topic_name(name, PROG, "/")
        validate_full_topic_name(full)
    except (InvalidTopicNameException, ValueError) as exc:
        reason = str(exc).splitlines()[0].split(", at ")[0]
        raise ReplayError(f"invalid topic name {name!r}: {reason}") from None
    return full


# ------------------------------------------------------------------------------------- the bag

def _undecodable(messages: list[Any], msgtype: str, deserialize: Deserializer) -> tuple[set[int], bool]:
    """The storage positions of the messages whose bytes are not a valid ``msgtype``, and whether
    they could be checked at all (the typestore or the bag must define the type)."""
    if not deserialize.knows(msgtype):
        return set(), False
    bad = set()
    for message in messages:
        try:
            deserialize(message)
        except MessageDecodeError:
            bad.add(message.sequence)
    return bad, True


def load(args: argparse.Namespace) -> Plan:
    """Read the bag and decide what to publish where and when.

    Raises:
        BagReadError: the bag cannot be read.
        ReplayError: the options do not fit the bag, nothing is left to replay, or (``--strict``)
            the bag's types or bytes do not fit the topic contract.
    """
    remaps = {_check_topic_name(source): _check_topic_name(target) for source, target in args.remap}
    args.topics = [_check_topic_name(t) for t in args.topics] if args.topics is not None else None
    args.exclude = [_check_topic_name(t) for t in args.exclude]
    args.wait_for_subscribers = [(None if t is None else _check_topic_name(t), n) for t, n in args.wait_for_subscribers]
    contents = read_bag(args.bag)
    warnings = list(contents.warnings)
    problems: list[str] = []
    every = [m for messages in contents.messages.values() for m in messages]
    if not every:
        raise ReplayError(f"{args.bag}: no messages to replay")
    bag_start = min(m.log_time_ns for m in every)
    topics = set(contents.messages)
    wanted = set(args.topics) if args.topics is not None else set(topics)
    for topic in sorted(set(args.topics or []) - topics):
        warnings.append(f"--topics {topic}: not in the bag")
    for topic in sorted(set(args.exclude) - topics):
        warnings.append(f"--exclude {topic}: not in the bag")
    for topic in sorted(set(remaps) - topics):
        warnings.append(f"--remap {topic}: not in the bag")
    wanted -= set(args.exclude)
    if args.clock and "/clock" in wanted:
        wanted.discard("/clock")
    deserialize = Deserializer(contents.schemas)
    tracks: dict[str, Track] = {}
    index_of_topic: dict[str, int] = {}
    type_of_topic: dict[str, str] = {}
    undecodable: set[int] = set()
    for topic in sorted(wanted & topics):
        info = contents.topics[topic]
        out = remaps.get(topic, topic)
        expected = CONTRACT_TYPES.get(out)
        # A topic recorded with several types is published with the contract's, if it is one of them.
        msgtype = expected if expected in info.types else info.msgtype
        try:
            message_class = message_class_of(msgtype)
        except (ImportError, AttributeError, ValueError):
            warnings.append(f"{topic}: message type {msgtype} is not installed here; not replayed")
            continue
        named = out if out == topic else f"{out} (from {topic})"
        if expected is not None and msgtype != expected:
            problems.append(f"{named}: recorded as {msgtype}, the topic contract expects {expected}")
        for other, count in info.types.items():
            if other != msgtype:
                problems.append(f"{topic}: {count} message(s) recorded as {other or '(no type)'}, not replayed "
                                f"(the topic is published as {msgtype})")
        chosen = [m for m in contents.messages[topic] if m.msgtype == msgtype]
        bad, checked = _undecodable(chosen, msgtype, deserialize)
        if not checked:
            problems.append(f"{topic}: {msgtype} is defined neither by the ROS 2 Jazzy typestore nor by the bag; "
                            "its bytes are not checked")
        elif bad:
            problems.append(f"{topic}: skipped {len(bad)} of {len(chosen)} message(s) whose bytes are not a valid "
                            f"{msgtype}")
            undecodable |= bad
        latched = info.latched
        if latched is None:
            latched = topic in PROJECT_LATCHED
        track = tracks.get(out)
        if track is None:
            track = tracks[out] = Track(out, msgtype, latched, message_class=message_class)
        elif track.msgtype != msgtype:
            raise ReplayError(f"--remap: {topic} ({msgtype}) and {', '.join(track.sources)} ({track.msgtype}) "
                              f"would share {out}")
        track.latched = track.latched or latched
        track.sources.append(topic)
        index_of_topic[topic] = list(tracks).index(out)
        type_of_topic[topic] = msgtype
    if problems and args.strict:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise ReplayError(f"--strict: {problems[0]}{more}")
    warnings += problems
    # Equal log times go out in the order the recorder wrote them: in a lockstep bag the estimate
    # of step k and the odometry of step k + 1 share a log time, and a tracker with sync: exact
    # needs the estimate first.
    schedule = [(m.log_time_ns - bag_start, index_of_topic[m.topic], m.data) for m in contents.in_order()
                if m.topic in index_of_topic and m.msgtype == type_of_topic[m.topic] and m.sequence not in undecodable]
    timing = Timing(rate=args.rate, start_offset_ns=round(args.start_offset * NS_PER_S), loop=args.loop,
                    clock_period=1.0 / args.clock_rate if args.clock else None)
    if not schedule or schedule[-1][0] < timing.start_offset_ns:
        hints = "".join(f"; {w}" for w in warnings if w.startswith("--"))
        raise ReplayError(f"{args.bag}: nothing to replay with these options "
                          f"({sum(len(v) for v in contents.messages.values())} messages in the bag{hints})")
    outputs = {track.topic for track in tracks.values()} | ({"/clock"} if args.clock else set())
    for topic, _n in args.wait_for_subscribers:
        if topic is not None and topic not in outputs:
            raise ReplayError(f"--wait-for-subscribers {topic}: not a replayed topic")
    return Plan(args.bag, bag_start, list(tracks.values()), schedule, timing, warnings)


# ------------------------------------------------------------------------------------- entry point

def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """The tool's own arguments and the ROS ones (each ``--ros-args`` section up to ``--``).

    Only the ROS sections reach ``rclpy.init``: rcl would take the tool's ``FROM:=TO`` for a
    deprecated remapping rule of its own."""
    own: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == "--ros-args":
            inside = True
            ros.append(arg)
        elif inside and arg == "--":
            inside = False
        else:
            (ros if inside else own).append(arg)
    return own, ros


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        with sigterm_as_interrupt():
            from rclpy.utilities import remove_ros_args

            own, ros = split_ros_args(argv)
            try:
                remove_ros_args([PROG, *ros])
            except Exception as exc:  # noqa: BLE001 - rcl's parse error of malformed --ros-args
                raise ReplayError(str(exc).split(", at ")[0].splitlines()[0]) from None
            args = parser().parse_args(own)
            plan = load(args)
    except (ReplayError, BagReadError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    except Exception as exc:  # noqa: BLE001 - anything else the storage libraries raise: one line
        print(f"{PROG}: cannot read {argv[0] if argv else 'the bag'}: {type(exc).__name__}: {exc}".splitlines()[0],
              file=sys.stderr)
        return 2
    for warning in plan.warnings:
        print(f"{PROG}: warning: {warning}", file=sys.stderr, flush=True)

    from ..nodes.runtime import run
    from .replay_node import ReplayNode

    return run(lambda: ReplayNode(plan, args.wait_for_subscribers, args.wait_timeout), [PROG, *ros])


if __name__ == "__main__":
    sys.exit(main())
