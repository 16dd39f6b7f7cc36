"""Scenarios: the paper presets, the JSON format and its errors, the seeded generator."""

import json

import numpy as np
import pytest

from ltima_gym import PAPER_SCENARIOS, load_scenario, paper_scenario, random_street, save_scenario
from ltima_gym.scenarios import scenario_from_dict


def test_paper_presets():
    assert tuple(f"paper{i}" for i in range(1, 7)) == PAPER_SCENARIOS
    speeds = [paper_scenario(n).start_state[3] for n in PAPER_SCENARIOS]
    assert speeds == [12, 6, 12, 6, 12, 12]
    widths = [paper_scenario(n).world.street.width for n in PAPER_SCENARIOS]
    assert widths[4:] == [20.0, 10.0]
    for n in PAPER_SCENARIOS:
        sc = paper_scenario(n)
        assert sc.world.goal == (-100.0, 0.0, 0.0)
        np.testing.assert_array_equal(sc.start_state[:3], 0.0)
    assert len(paper_scenario("paper3").world.obstacles) == 1
    with pytest.raises(ValueError, match="paper1"):
        paper_scenario("paper7")


def test_json_round_trip(tmp_path):
    sc = paper_scenario("paper3")
    save_scenario(sc, tmp_path / "s.json")
    back = load_scenario(tmp_path / "s.json")
    assert back.to_dict() == sc.to_dict()


@pytest.mark.parametrize("patch, match", [
    ({"speed": 3}, "unknown keys"),
    ({"start": {"position": [0, 0, 0]}}, '"start"'),
    ({"goal": [1, 2]}, "3 numbers"),
    ({"goal_radius": "5"}, '"goal_radius" must be a number'),
    ({"goal_radius": True}, '"goal_radius" must be a number'),
    ({"street": {"width": "40"}}, '"street.width" must be a number'),
    ({"start": {"position": [0, 0, 0], "velocity": ["15", 0, 0]}}, '"start.velocity"'),
    ({"obstacles": [{"min": [0, "1", 0], "max": [5, 5, 5]}]}, r'"obstacles\[0\].min"'),
    ({"obstacles": [{"min": [-5, -5, -5], "max": [5, 5, 5]}]}, "start"),
    ({"obstacles": [{"lo": [0, 0, 0]}]}, "a box must be"),
    ({"format": "other/2"}, "format"),
])
def test_malformed_scenarios_name_the_problem(patch, match):
    data = paper_scenario("paper1").to_dict()
    data.update(patch)
    with pytest.raises(ValueError, match=match):
        scenario_from_dict(data)


def test_missing_key_and_bad_json(tmp_path):
    data = paper_scenario("paper1").to_dict()
    del data["goal"]
    with pytest.raises(ValueError, match="missing required key 'goal'"):
        scenario_from_dict(data)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_scenario(bad)


def test_generator_is_seeded_and_valid():
    a = random_street(np.random.default_rng(3), n_obstacles=6)
    b = random_street(np.random.default_rng(3), n_obstacles=6)
    c = random_street(np.random.default_rng(4), n_obstacles=6)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())
    assert json.dumps(a.to_dict()) != json.dumps(c.to_dict())
    for seed in range(30):
        sc = random_street(np.random.default_rng(seed), n_obstacles=(2, 8))
        w = sc.world
        assert not w.point_collides(sc.start_state[:3]) and not w.point_collides(w.goal)
        free = (w.street.y_min + w.safety_margin, w.street.y_max - w.safety_margin)
        for x in np.arange(-250.0, 250.0, 0.5):  # a >= 6 m passage at every x
            blocked = sorted((b.min[1] - 5.0, b.max[1] + 5.0) for b in w.obstacles
                             if b.min[0] - 5.0 < x < b.max[0] + 5.0)
            cursor, best = free[0], 0.0
            for y0, y1 in blocked:
                best, cursor = max(best, y0 - cursor), max(cursor, y1)
            assert not blocked or max(best, free[1] - cursor) >= 6.0 - 1e-9


def test_hard_set_cases_round_trip_through_scenario_files(tmp_path):
    from ltima_gym.hard_set import HARD_SET, hard_scenarios
    from ltima_gym.scenarios import load_scenario, save_scenario

    cases = hard_scenarios()
    assert tuple(cases) == HARD_SET and len(HARD_SET) == 14
    for name, sc in cases.items():
        save_scenario(sc, tmp_path / f"{name}.json")
        back = load_scenario(tmp_path / f"{name}.json")
        assert back.world == sc.world and (back.start_state == sc.start_state).all()


def _free_path_exists(world, start, goal, cell=0.25):
    """Flood fill over a grid of the free space (enlarged obstacles and walls): an oracle for
    'a way through exists' that shares no code with the generator."""
    m = world.safety_margin
    xs = np.arange(min(start[0], goal[0]) - 20, max(start[0], goal[0]) + 20, cell)
    ys = np.arange(world.street.y_min + m + cell / 2, world.street.y_max - m, cell)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    free = np.ones(X.shape, bool)
    for b in world.obstacles:
        free &= ~((b.min[0] - m < X) & (b.max[0] + m > X) & (b.min[1] - m < Y) & (b.max[1] + m > Y))
    def idx(p):
        return int(np.argmin(abs(xs - p[0]))), int(np.argmin(abs(ys - p[1])))
    seen = np.zeros_like(free)
    stack = [idx(start)]
    while stack:
        i, j = stack.pop()
        if 0 <= i < len(xs) and 0 <= j < len(ys) and free[i, j] and not seen[i, j]:
            seen[i, j] = True
            stack += [(i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)]
    gi, gj = idx(goal)
    return bool(seen[max(gi - 8, 0):gi + 8, max(gj - 8, 0):gj + 8].any())


def test_hard_streets_always_leave_a_way_through_and_tighten_with_difficulty():
    from ltima_gym.hard_set import hard_street

    narrowest = {}
    for seed in range(30):
        for d in (0.0, 1.0):
            sc = hard_street(np.random.default_rng(seed), d)
            w = sc.world
            assert _free_path_exists(w, sc.start_state[:2], w.goal[:2]), (seed, d)
            band = (w.street.y_min + 5.0, w.street.y_max - 5.0)
            gaps = [max(b.min[1] - 5.0 - band[0], band[1] - b.max[1] - 5.0) for b in w.obstacles]
            narrowest[d] = min(narrowest.get(d, np.inf), min(gaps))
    assert 2.0 - 1e-9 <= narrowest[1.0] <= 3.0 and narrowest[0.0] >= 6.0 - 1e-9
    with pytest.raises(ValueError, match="difficulty"):
        hard_street(np.random.default_rng(0), 1.5)


def test_a_scenario_file_missing_a_key_names_the_key_and_the_file(tmp_path):
    import json

    from ltima_gym.scenarios import load_scenario

    base = {"name": "t", "goal": [50, 0, 0], "street": {"width": 40}, "obstacles": [],
            "start": {"position": [0, 0, 0], "velocity": [5, 0, 0]}}
    for change, match in ((lambda d: d["street"].pop("width"), 'needs its "width"'),
                          (lambda d: d["start"].pop("velocity"), '"start" must be')):
        data = json.loads(json.dumps(base))
        change(data)
        path = tmp_path / "bad.json"
        path.write_text(json.dumps(data))
        with pytest.raises(ValueError, match=match) as info:
            load_scenario(path)
        assert str(path) in str(info.value)
