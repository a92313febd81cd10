"""Several casters in one graph: groups files, the bag's run configuration per group, and no cross-talk.

The ROS test plays a scenario of two trolley casters on one graph: different kicks, different passive
dampers; on the wire each group moves by its own kick, each damper answers its own group's states,
one sim publishes /clock and one bag holds both groups' topics and run configurations.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_shimmy

from shimmy_ros.bag.metadata import group_run_config
from shimmy_ros.errors import ShimmyError
from shimmy_ros.scenario import Scenario, group_namespace, load_groups, load_scenario, wheel_groups


def test_shipped_groups_files_load_with_their_namespaces_and_models():
    trolley = load_groups("trolley_front_casters")
    assert [g.namespace for g in trolley] == ["/front_left", "/front_right"]
    assert {g.model for g in trolley} == {"rigid_caster"}
    assert trolley[0].sim["initial_caster_angle"] != trolley[1].sim["initial_caster_angle"]
    side_by_side = load_groups("nose_gear_and_trolley")
    assert [g.model for g in side_by_side] == ["brush_sliding", "rigid_caster"]


@pytest.mark.parametrize(
    "entries, says",
    [
        ([{"namespace": "a"}, {"namespace": "/a/"}], "two groups have the namespace"),
        ([{"namespace": "a", "sim": {"real_time_factor": 2.0}}], "every sim of a graph shares"),
        ([{"namespace": "a", "sim": {"publish_clock": True}}], "every sim of a graph shares"),
        ([{"namespace": "a", "kicks": []}], "unknown keys kicks"),
        ([{"namespace": "9a"}], "no ROS name"),
        ([{"model": "rigid_caster"}], "needs a namespace"),
        ([], "non-empty list"),
    ],
)
def test_bad_groups_are_refused_with_the_reason(entries, says):
    with pytest.raises(ShimmyError, match=says):
        wheel_groups(entries)


def test_group_namespace_is_absolute_and_the_root_is_empty():
    assert group_namespace("front_left") == "/front_left"
    assert group_namespace("/a/b/") == "/a/b"
    assert group_namespace("/") == ""


def test_group_run_config_picks_the_group_of_a_topic_and_leaves_one_group_alone():
    config = {
        "scenario_name": "s",
        "groups": {"/front": {"model": "rigid_caster"}, "/front/inner": {"model": "creep_tyre"}},
    }
    assert group_run_config(config, "/front/caster/state") == {"scenario_name": "s", "model": "rigid_caster"}
    assert group_run_config(config, "/front/inner/caster/state")["model"] == "creep_tyre"
    assert group_run_config(config, "front")["model"] == "rigid_caster"
    assert group_run_config(config, "/rear/caster/state") == config
    single = {"model": "rigid_caster", "parameters": {"caster_length": 0.05}}
    assert group_run_config(single, "/front/caster/state") == single


def test_scenario_groups_inherit_the_scenario_and_scale_with_it():
    scenario = load_scenario("trolley_front_casters_kick")
    left, right = scenario.groups
    assert (left.namespace, right.namespace) == ("/front_left", "/front_right")
    assert left.speed_profile == scenario.speed_profile == right.speed_profile
    assert left.impulses[0][1] > right.impulses[0][1]
    half = scenario.scaled(scenario.duration / 2)
    assert half.groups[0].impulses[0][0] == pytest.approx(left.impulses[0][0] / 2)
    assert Scenario.from_dict(scenario.as_dict()) == scenario


def test_a_scenario_with_groups_is_played_offline_group_by_group():
    from shimmy_ros.scenario import play_offline

    scenario = load_scenario("trolley_front_casters_kick").scaled(2.0)
    with pytest.raises(ShimmyError, match="play each of scenario.groups"):
        play_offline(scenario)
    left, right = (play_offline(g, monitor=False) for g in scenario.groups)
    assert np.max(np.abs(left.position)) > 5 * np.max(np.abs(right.position))


def test_graph_takes_its_groups_option_before_the_ros_arguments():
    from shimmy_ros.nodes.graph import split_arguments

    argv = ["graph", "--groups", "trolley_front_casters", "--ros-args", "-p", "a:=1"]
    options, args = split_arguments(argv)
    assert options.groups == "trolley_front_casters"
    assert args == ["graph", "--ros-args", "-p", "a:=1"]
    assert split_arguments(["graph"])[0].groups is None


# ----------------------------------------------------------------- on the wire
KICKS_RAD_S = {"/left": 25.0, "/right": 5.0}  # at the bistable point: shimmy, and a kick that decays
DAMPING_NMS = {"/left": 2e-6, "/right": 5e-6}  # passive, small against the wheel's 3e-5 kg m^2


def _two_casters() -> Scenario:
    def group(ns: str) -> Scenario:
        return Scenario(
            name="two_casters",
            duration=3.0,
            model="rigid_caster",
            parameter_set="takacs2005_trolley",
            overrides={"caster_length": 0.05},
            speed_profile=((0.0, 5.0),),
            impulses=((0.5, KICKS_RAD_S[ns]),),
            damper=((0.0, {"mode": "passive", "passive_damping": DAMPING_NMS[ns]}),),
            namespace=ns,
        )

    return Scenario(
        name="two_casters",
        duration=3.0,
        model="rigid_caster",
        parameter_set="takacs2005_trolley",
        groups=(group("/left"), group("/right")),
    )


def _series(bag, decoders, topic):
    stamps, values = [], []
    for msg in bag.messages():
        if msg.topic != topic:
            continue
        m = decoders[msg.type_name](msg.data)
        stamp = m.clock if topic == "/clock" else m.header.stamp
        stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
        values.append(m)
    return np.array(stamps, dtype=np.int64), values


def test_two_groups_in_one_graph_move_by_their_own_kicks_and_dampers_answer_their_own_states(tmp_path):
    from shimmy_ros.bag import read_bag
    from shimmy_ros.bag.reader import schema_decoders
    from shimmy_ros.nodes.scenario_driver import run_scenario

    bag_dir = tmp_path / "bag"
    result, nodes = run_scenario(_two_casters(), bag_dir=str(bag_dir))
    assert result.status == 0
    sims = {ns: roles["sim"] for ns, roles in nodes["groups"].items()}
    assert sims["/left"].clock_pub is not None and sims["/right"].clock_pub is None

    bag = read_bag(bag_dir)
    decoders = schema_decoders(bag.mcap_path)
    for ns in KICKS_RAD_S:
        for topic in ("caster/state", "damper/torque_command", "monitor/estimate", "caster/kick"):
            assert bag.topics[f"{ns}/{topic}"].message_count > 0, f"{ns}/{topic}"
    # one /clock publisher: one offered QoS, stamps one per period, never twice
    clock = bag.topics["/clock"]
    assert len(clock.offered_qos_profiles) == 1
    clock_ns, _ = _series(bag, decoders, "/clock")
    assert np.all(np.diff(clock_ns) > 0)

    rates, stamps = {}, {}
    for ns in KICKS_RAD_S:
        stamps[ns], states = _series(bag, decoders, f"{ns}/caster/state")
        i = list(states[0].name).index("caster")
        angle = np.array([m.position[i] for m in states])
        rates[ns] = dict(zip(stamps[ns].tolist(), (m.velocity[i] for m in states), strict=True))
        after = (stamps[ns] - stamps[ns][0]) * 1e-9 > 1.5  # a second after the kicks
        peak = np.max(np.abs(angle[after]))
        if ns == "/left":
            assert peak > 0.8, f"the 25 rad/s kick grows into shimmy ({peak:.3f} rad)"
        else:
            assert peak < 0.1, f"the 5 rad/s kick decays ({peak:.3f} rad)"
    # one timeline: both sims stamp the same periods from one origin
    common = np.intersect1d(stamps["/left"], stamps["/right"]).size
    assert common > 0.95 * min(stamps["/left"].size, stamps["/right"].size)
    assert np.isin(stamps["/left"], clock_ns).mean() > 0.95

    for ns, other in (("/left", "/right"), ("/right", "/left")):
        command_ns, commands = _series(bag, decoders, f"{ns}/damper/torque_command")
        # The first command stamped with a recorded state's stamp answers that state; the others are the
        # watchdog's (when no state came for watchdog_timeout on this loaded machine: stamped with the
        # last state's stamp) or answer the first states, published before the recorder's subscription
        # matched.
        first = np.zeros(command_ns.size, dtype=bool)
        first[np.unique(command_ns, return_index=True)[1]] = True
        answers = np.isin(command_ns, stamps[ns]) & first
        assert answers.sum() > 25
        command_ns, commands = command_ns[answers], [m for m, k in zip(commands, answers, strict=True) if k]
        torque = np.array([m.wrench.torque.z for m in commands])
        own = np.array([-DAMPING_NMS[ns] * rates[ns][s] for s in command_ns.tolist()])
        theirs = np.array([-DAMPING_NMS[ns] * rates[other].get(s, np.nan) for s in command_ns.tolist()])
        scale = np.max(np.abs(own))
        assert scale > 0
        assert np.max(np.abs(torque - own)) < 1e-6 * scale
        differs = np.abs(theirs - own) > 0.1 * scale  # where the other wheel moves otherwise
        assert differs.sum() > 25
        assert np.all(np.abs(torque[differs] - theirs[differs]) > 0.05 * scale)

    config = bag.run_config
    assert set(config["groups"]) == set(KICKS_RAD_S)
    for ns, group in config["groups"].items():
        assert group["namespace"] == ns and group["model"] == "rigid_caster"
        assert group["sim"]["node"] == f"{ns}/shimmy_sim"
        assert group["sim"]["clock_origin_ns"] == config["clock_origin_ns"]
        assert group["scenario"]["impulses"][0][1] == pytest.approx(KICKS_RAD_S[ns])
        assert group["damper"]["passive_damping"] == pytest.approx(DAMPING_NMS[ns])
        assert group_run_config(config, f"{ns}/caster/state")["scenario"]["namespace"] == ns

    from shimmy_ros.report.run_data import load_run_data

    right = load_run_data(bag, "/right")
    assert right.roles["state"] == "/right/caster/state"
    assert right.run_config["damper"]["passive_damping"] == pytest.approx(DAMPING_NMS["/right"])
    assert right.diagnostics and all(name.startswith("/right/") for name in right.diagnostics)
    assert np.max(np.abs(right.state.angle_rad)) < np.max(np.abs(load_run_data(bag, "/left").state.angle_rad))

    # shimmy monitor picks a group by its topic and judges it with that group's model and map
    levels = {}
    for ns in KICKS_RAD_S:
        done = run_shimmy("monitor", str(bag_dir), "--topic", f"{ns}/caster/state", "--json")
        assert done.returncode == 0, done.stderr
        levels[ns] = {entry["level"] for entry in json.loads(done.stdout)["levels"]}
    assert "ERROR" in levels["/left"] and "ERROR" not in levels["/right"]
