"""Bad input is a clear error, files round-trip, and every action either steps or is refused."""

import copy
import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ltima.experts.paper import PAPER_CONFIG, run_scenario
from ltima_gym import XCELL, LTIMAEnv, Street, World, paper_scenario
from ltima_gym.hard_set import hard_street
from ltima_gym.scenarios import load_scenario, save_scenario, scenario_from_dict
from ltima_gym.trajectory import Trajectory
from ltima_gym.vector import LTIMAVectorEnv
from ltima_gym.world import MAX_COORDINATE


def _strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"{name} is not JSON")
    return json.loads(text, parse_constant=refuse)


# -- round trips ----------------------------------------------------------------------------
def test_a_trajectory_file_loads_back_exactly_with_its_maneuver_paths(tmp_path):
    # a split-S among its steps; the node budget decides (a 30 s clock): paper 3's slowest
    # decision (0.4-0.7 s alone) met the 1 s backstop under the full suite's load
    traj = run_scenario("paper3", dataclasses.replace(PAPER_CONFIG, time_limit=30.0)).trajectory
    traj.steps[0].extra["gap"] = math.inf
    traj.save(tmp_path / "t.json")
    data = _strict_json((tmp_path / "t.json").read_text())
    assert data["format"] == "ltima-trajectory/1" and data["steps"][0]["gap"] == "inf"
    assert data["world"]["street"] == {"width": 40.0, "center_y": 0.0, "length": 600.0,
                                       "wall_thickness": 10.0}
    back = Trajectory.load(tmp_path / "t.json")
    assert back.world == traj.world and back.arrival_time == traj.arrival_time
    assert back.steps[0].extra["gap"] == math.inf
    maneuvers = [i for i, s in enumerate(traj.steps) if s.maneuver is not None]
    assert maneuvers, "paper3 flies a split-S"
    for i in maneuvers:  # an independent checker gets the samples between entry and exit
        np.testing.assert_array_equal(back.steps[i].maneuver_path, traj.steps[i].maneuver_path)
        assert len(back.steps[i].path) > 2
    np.testing.assert_array_equal(back.path(), traj.path())
    assert back.min_clearance() == traj.min_clearance()
    assert back.to_dict() == _strict_json(json.dumps(traj.to_dict(), allow_nan=False))


@pytest.mark.parametrize("patch, match", [
    ({"format": None}, "format must be 'ltima-trajectory/1'"),
    ({"steps": [{"t": 0}]}, r"steps\[0\]: missing keys"),
    ({"world": {"goal": [0, 0, 0]}}, "missing key"),
    ({"final_state": [1, 2]}, "final_state"),
])
def test_a_bad_trajectory_file_names_the_problem(tmp_path, patch, match):
    env = LTIMAEnv("paper1")
    env.reset(seed=0)
    env.step({"maneuver": 0, "velocity": [12.0, 0.0]})
    data = env.trajectory.to_dict()
    data.update(patch)
    (tmp_path / "t.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match=match):
        Trajectory.load(tmp_path / "t.json")


def test_scenario_files_keep_the_street_length_and_wall_thickness(tmp_path):
    sc = hard_street(np.random.default_rng(1))
    world = World(goal=sc.world.goal, obstacles=sc.world.obstacles,
                  street=Street(width=sc.world.street.width, center_y=3.0, length=900.0,
                                wall_thickness=4.0))
    sc = type(sc)(sc.name, world, sc.start_state)
    save_scenario(sc, tmp_path / "s.json")
    assert load_scenario(tmp_path / "s.json").world.street == world.street


# -- bounds ---------------------------------------------------------------------------------
@pytest.mark.parametrize("patch, match", [
    ({"goal_radius": 1e308}, "goal_radius must be > 0 m and <= 1000 m"),
    ({"safety_margin": 2000}, "safety_margin"),
    ({"goal": [-1e308, 0, 0]}, "within 100000 m"),
    ({"start": {"position": [0, 0, 0], "velocity": [1e308, 0, 0]}}, "1000 m/s"),
    ({"street": {"width": 40, "center_y": 99990}}, "walls must lie within"),
    ({"obstacles": [{"min": [0, 0, -1e6], "max": [1, 1, 1]}]}, "within 100000 m"),
    ({"obstacles": [{"min": [0, 0, 0], "max": [0, 1, 1]}] * 100_001}, "at most 100000"),
])
def test_lengths_and_counts_are_bounded(patch, match):
    data = paper_scenario("paper1").to_dict()
    data.update(patch)
    with pytest.raises(ValueError, match=match):
        scenario_from_dict(data)


_VALID = [paper_scenario("paper3").to_dict(), hard_street(np.random.default_rng(2)).to_dict()]
_json = st.recursive(
    st.none() | st.booleans() | st.integers(-10**12, 10**12)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=4)
    | st.sampled_from([0, 1, 5, 40, -100, 1e308, -1e-9]),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner,
                                                               max_size=3),
    max_leaves=8)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(base=st.sampled_from(range(len(_VALID))), pick=st.integers(0, 10**6),
       op=st.sampled_from(["replace", "delete", "add"]), value=_json, key=st.text(max_size=6))
def test_every_mutated_scenario_file_loads_or_names_the_key(base, pick, op, value, key):
    data = copy.deepcopy(_VALID[base])
    paths = [p for p in _paths(data) if p]
    path = paths[pick % len(paths)]
    parent = data
    for k in path[:-1]:
        parent = parent[k]
    if op == "replace":
        parent[path[-1]] = value
    elif op == "delete":
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[key] = value
        path = path[:-1] + (key,)
    else:
        parent.append(value)
    try:
        scenario_from_dict(data, source="fuzz.json")
    except ValueError as err:
        msg = str(err).lower()
        top = str(path[0]).lower()
        assert msg.startswith("fuzz.json: ")
        named = (top in msg or repr(path[0]).lower() in msg or "lies inside" in msg
                 or "leaves no room" in msg)
        assert named, f"{path}: {err}"



_action_values = st.one_of(
    st.integers(-3, 5), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=3),
    st.booleans(), st.none(),
    st.lists(st.one_of(st.floats(-30, 30), st.text(max_size=2), st.booleans()), max_size=4),
    st.dictionaries(st.sampled_from(["maneuver", "velocity", "x"]), st.integers(0, 2),
                    max_size=3))

@settings(max_examples=200, deadline=None)
@given(maneuver=_action_values, velocity=_action_values, extra=st.booleans())
def test_env_actions_step_or_raise_a_value_error_without_corrupting_the_state(maneuver,
                                                                              velocity, extra):
    env = LTIMAEnv("paper1")
    env.reset(seed=0)
    before = env.state.copy()
    action = {"maneuver": maneuver, "velocity": velocity} | ({"foo": 1} if extra else {})
    def numbers(v):
        return (isinstance(v, list) and len(v) == 2
                and all(isinstance(c, float) and math.isfinite(c) for c in v))

    valid = (not extra and type(maneuver) is int and 0 <= maneuver <= 2
             and numbers(velocity) and max(map(abs, velocity)) <= XCELL.v_max)
    try:
        env.step(action)
    except ValueError as err:
        assert "action" in str(err) or "maneuver" in str(err) or "velocity" in str(err)
        np.testing.assert_array_equal(env.state, before)
        assert env.trajectory.steps == []
        assert not valid, err
    else:
        assert valid, f"accepted {action!r}"


@settings(max_examples=150, deadline=None)
@given(maneuver=st.one_of(_action_values, st.just(np.array([1.9, 0.0])),
                          st.just(np.array(["a", "b"]))),
       velocity=st.one_of(_action_values, st.just(np.zeros((2, 2))), st.just(np.zeros((3, 2)))))
def test_vector_env_actions_step_or_raise_a_value_error(maneuver, velocity):
    env = LTIMAVectorEnv(2, scenario="paper1")
    env.reset(seed=0)
    before = env.state.copy()
    man = np.asarray(maneuver) if isinstance(maneuver, (list, np.ndarray)) else None
    vel = np.asarray(velocity) if isinstance(velocity, (list, np.ndarray)) else None
    valid = (man is not None and man.shape == (2,) and man.dtype.kind in "iu"
             and bool(((man >= 0) & (man <= 2)).all())
             and vel is not None and vel.shape == (2, 2) and vel.dtype.kind in "iuf"
             and bool(np.isfinite(vel).all()) and bool((np.abs(vel) <= XCELL.v_max).all()))
    try:
        env.step({"maneuver": maneuver, "velocity": velocity})
    except ValueError as err:
        assert any(w in str(err) for w in ("action", "maneuver", "velocity"))
        np.testing.assert_array_equal(env.state, before)
        assert not valid, err
    else:
        assert valid, f"accepted maneuver {maneuver!r}, velocity {velocity!r}"


def test_a_coordinate_at_the_bound_is_accepted_and_one_beyond_is_not():
    World(goal=(MAX_COORDINATE, 0.0, 0.0))
    with pytest.raises(ValueError, match="within 100000 m"):
        World(goal=(MAX_COORDINATE * 1.0001, 0.0, 0.0))


# -- the env's API: seeds, arguments, calls out of order -----------------------------------
def test_the_vector_env_refuses_to_step_before_reset():
    import gymnasium as gym

    env = LTIMAVectorEnv(2, scenario="random")
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step({"maneuver": np.zeros(2, int), "velocity": np.zeros((2, 2))})


@pytest.mark.parametrize("seed", [1.5, True, -1, "3", []])
def test_a_bad_seed_is_named(seed):
    with pytest.raises(ValueError, match="seed must be"):
        LTIMAEnv("random").reset(seed=seed)
    with pytest.raises(ValueError, match="seed must be"):
        LTIMAVectorEnv(2, scenario="random").reset(seed=seed)


def test_a_list_of_seeds_seeds_each_env_and_an_integer_keeps_its_stream():
    both = LTIMAVectorEnv(2, scenario="random")
    both.reset(seed=[3, 7])
    for i, s in enumerate((3, 7)):
        one = LTIMAVectorEnv(1, scenario="random")
        one.reset(seed=s)
        assert one.scenarios[0].world == both.scenarios[i].world
        np.testing.assert_array_equal(one.state[0], both.state[i])
    shared = LTIMAVectorEnv(2, scenario="random")  # an integer: one stream, as before
    shared.reset(seed=3)
    assert shared.scenarios[0].world == both.scenarios[0].world
    assert shared.scenarios[1].world != both.scenarios[1].world
    with pytest.raises(ValueError, match="a list of 2"):
        both.reset(seed=[1, 2, 3])


@pytest.mark.parametrize("kwargs, match", [
    ({"max_time": "60"}, "max_time must be a number"), ({"max_time": True}, "max_time must be"),
    ({"max_time": float("inf")}, "max_time must be finite"), ({"ray_range": None}, "ray_range"),
])
def test_bad_env_arguments_are_named(kwargs, match):
    import gymnasium as gym

    with pytest.raises(ValueError, match=match):
        gym.make("ltima/RandomStreet-v0", **kwargs)


def test_render_before_reset_says_to_reset():
    import gymnasium as gym

    env = LTIMAEnv("paper1", render_mode="rgb_array")
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.render()


# -- files a user hands us: encodings, names, the stated limits ----------------------------
def test_files_that_are_not_utf8_are_named(tmp_path):
    data = paper_scenario("paper1").to_dict()
    data["description"] = "caf\u00e9"
    path = tmp_path / "latin1.json"
    path.write_bytes(json.dumps(data, ensure_ascii=False).encode("latin-1"))
    with pytest.raises(ValueError, match="latin1.json: not UTF-8 text"):
        load_scenario(path)
    traj = LTIMAEnv("paper1")
    traj.reset(seed=0)
    traj.step({"maneuver": 0, "velocity": np.array([5.0, 0.0], dtype=np.float32)})
    tpath = tmp_path / "t.json"
    traj.trajectory.save(tpath)
    tpath.write_bytes(tpath.read_bytes().replace(b'"paper1"', b'"caf\xe9"'))
    with pytest.raises(ValueError, match="t.json: not UTF-8 text"):
        Trajectory.load(tpath)


def test_a_maneuver_that_is_a_number_is_refused(tmp_path):
    env = LTIMAEnv("paper1")
    env.reset(seed=0)
    env.step({"maneuver": 0, "velocity": np.array([5.0, 0.0], dtype=np.float32)})
    path = tmp_path / "t.json"
    env.trajectory.save(path)
    data = json.loads(path.read_text())
    data["steps"][0]["maneuver"] = 7
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="maneuver must be a name"):
        Trajectory.load(path)


def test_the_start_position_bound_is_checked():
    data = paper_scenario("paper1").to_dict()
    data["start"]["position"] = [1e308, 0, 0]
    with pytest.raises(ValueError, match="start position must lie within 100000 m"):
        scenario_from_dict(data)
    data["start"]["position"] = [MAX_COORDINATE, 0, 0]
    data["street"] = None
    data["goal"] = [MAX_COORDINATE - 50.0, 0, 0]
    scenario_from_dict(data)  # at the bound: accepted
