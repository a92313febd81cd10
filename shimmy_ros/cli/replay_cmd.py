"""``shimmy replay BAG``: republish a recorded bag over ROS 2 with its recorded timing, scaled by a rate."""

from __future__ import annotations

import argparse
import json
import time

# Discovery of a subscriber that is already up took 0.07-2.6 s on the test machines; the replay
# starts as soon as every topic has one, so a longer limit only delays a topic nobody listens to.
DEFAULT_WAIT_FOR_SUBSCRIBERS_S = 3.0
DEFAULT_ACK_TIMEOUT_S = 10.0  # as shimmy_ros.nodes.replay_node


def _run(args: argparse.Namespace) -> int:
    # Imported here so `shimmy --help` and the pure-core subcommands work without a ROS installation.
    from shimmy_ros.bag.reader import read_bag
    from shimmy_ros.nodes.replay_node import ReplayNode, check_options, select_topics
    from shimmy_ros.nodes.runner import run_nodes

    check_options(args.rate, args.clock_rate, args.wait_for_subscribers, args.start_offset, args.subscribers)
    bag = read_bag(args.bag)
    select_topics(bag, args.topics)  # an unknown topic fails here, before ROS starts
    nodes: list[ReplayNode] = []

    def factory(context):
        nodes.append(
            ReplayNode(
                bag,
                rate=args.rate,
                topics=args.topics,
                clock_rate_hz=args.clock_rate,
                wait_for_subscribers_s=args.wait_for_subscribers,
                min_subscribers=args.subscribers,
                start_offset_s=args.start_offset,
                ack_timeout_s=args.ack_timeout,
                context=context,
            )
        )
        return nodes[0]

    started = time.monotonic()
    result = run_nodes(
        [factory], ["shimmy_replay", *args.ros_args], until=lambda: bool(nodes) and nodes[0].done
    )
    wall = time.monotonic() - started
    if not nodes:
        return result.status or 2
    node = nodes[0]
    published = node.published
    duration_ns = (node.last_log_ns - node.origin_ns) if node.last_log_ns is not None else 0
    summary = {
        "bag": str(bag.directory),
        "rate": args.rate,
        "completed": node.done,
        "topics": published,
        "messages": sum(published.values()),
        "clock": node.clock_source,
        "clock_messages": node.clock_messages,
        "replayed_log_time_s": round(duration_ns / 1e9, 6),
        "expected_wall_time_s": round(duration_ns / 1e9 / args.rate, 6),
        "wall_time_s": round(node.play_wall_time_s, 6),
        "waited_for_subscribers_s": round(node.waited_s, 3),
        "unacknowledged_topics": node.unacknowledged_at_exit,
        "total_wall_time_s": round(wall, 3),
        "exit_status": result.status,
    }
    print(json.dumps(summary, indent=2))
    return result.status


def add_parser(subparsers) -> None:
    """Register the ``replay`` subcommand."""
    parser = subparsers.add_parser(
        "replay",
        help="republish a bag's messages with their recorded timing",
        description=(
            "Republish the raw messages of a finished bag, one publisher per topic with the recorded type "
            "and QoS. The wall time between two messages is their log-time difference divided by --rate. "
            "Without a recorded /clock among the replayed topics, /clock is generated from the bag's log "
            "time so use_sim_time nodes follow. Prints a JSON summary."
        ),
        epilog="Arguments from --ros-args on go to rclpy (remaps -r, namespace -r __ns:=...).",
    )
    parser.add_argument("bag", help="bag directory (rosbag2 MCAP; run `shimmy bag recover` on a crashed one)")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor, > 0 (default 1)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics (default all)")
    parser.add_argument(
        "--clock-rate",
        type=float,
        default=100.0,
        metavar="HZ",
        help="rate [Hz] of the generated /clock when no recorded /clock is replayed; 0 = off (default 100)",
    )
    parser.add_argument(
        "--wait-for-subscribers",
        type=float,
        default=DEFAULT_WAIT_FOR_SUBSCRIBERS_S,
        metavar="S",
        help="wait up to S [s] for --subscribers subscribers on every replayed topic before the first "
        f"message (default {DEFAULT_WAIT_FOR_SUBSCRIBERS_S:g})",
    )
    parser.add_argument(
        "--subscribers",
        type=int,
        default=1,
        metavar="N",
        help="wait for at least N subscribers on every replayed topic (default 1)",
    )
    parser.add_argument(
        "--ack-timeout",
        type=float,
        default=DEFAULT_ACK_TIMEOUT_S,
        metavar="S",
        help="after the last message, wait up to S [s] for every reliable subscriber to acknowledge "
        f"all messages before exiting (default {DEFAULT_ACK_TIMEOUT_S:g})",
    )
    parser.add_argument(
        "--start-offset",
        type=float,
        default=0.0,
        metavar="S",
        help="skip the first S [s] of log time (default 0)",
    )
    parser.set_defaults(func=_run)
