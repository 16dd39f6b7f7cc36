"""The shield and the filter: kernel checks, the watchdog, never a collision."""

import numpy as np
import pytest

from ltima.training.policies.baselines import RandomPolicy
from ltima.training.policies.shield import ShieldedPolicy, proposal_is_safe
from ltima_gym import XCELL, LTIMAEnv, Scenario, World, kernel


# -- the shield
# -------------------------------------------------------------------------------------
def test_step_then_brake_agrees_with_the_braking_distance():
    """Flying at a wall across open space: safe exactly when the braking distance (the sum of
    the zero-command steps' displacements) ends short of the wall's margin."""
    v0 = np.array([0.0, 0.0, 0.0, 12.0, 0.0, 0.0])
    s, travelled = v0.copy(), 0.0
    while np.hypot(s[3], s[4]) >= kernel.STOPPED_SPEED:
        nxt = XCELL.lti_step(s, (0.0, 0.0)).state
        travelled += nxt[0] - s[0]
        s = nxt
    for gap, safe in ((travelled + 0.05, True), (travelled - 0.05, False)):
        from ltima_gym import Box

        wall = Box((gap + 5.0, -50.0, -100.0), (gap + 15.0, 50.0, 100.0))  # margin at x = gap
        env = LTIMAEnv(Scenario("wall", World(goal=(-200.0, 0.0, 0.0), obstacles=(wall,)), v0))
        env.reset()
        assert proposal_is_safe(env, {"maneuver": 0, "velocity": np.zeros(2)}) is safe


def test_shielded_random_policy_never_collides():
    env = LTIMAEnv("paper4", max_time=30.0)
    shield = ShieldedPolicy(RandomPolicy(3), XCELL)
    obs, _ = env.reset()
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(shield.act(obs, env))
        done = term or trunc
    assert not env.trajectory.collided and shield.fallbacks > 0


class _Reckless:
    """Always full speed at +x, into whatever lies ahead."""

    def reset(self) -> None:
        pass

    def act(self, observation, env):
        return {"maneuver": 0, "velocity": np.array([20.0, 0.0], np.float32)}


class _NoExpert:
    def reset(self) -> None:
        pass

    def decide(self, *args):
        raise AssertionError("the filter called the expert")


def test_filter_never_collides_and_never_calls_the_expert():
    from ltima.training.policies.shield import command_candidates

    c = command_candidates(np.array([12.0, 5.0]), XCELL.v_max)
    np.testing.assert_allclose(c[0], [9.0, 3.75])  # the learner's command, 3/4 of it first
    assert np.all(np.linalg.norm(c, axis=1) <= XCELL.v_max + 1e-9)
    assert (np.linalg.norm(c, axis=1) == 0).any()  # hover (braking) is always among them
    from ltima_gym import Box

    wall = Box((100.0, -50.0, -100.0), (110.0, 50.0, 100.0))
    scenario = Scenario("wall", World(goal=(200.0, 0.0, 0.0), obstacles=(wall,)),
                        (0.0, 0.0, 0.0, 10.0, 0.0, 0.0))
    env = LTIMAEnv(scenario, max_time=40.0)
    shield = ShieldedPolicy(_Reckless(), XCELL, expert=_NoExpert(), candidates=True)
    obs, _ = env.reset()
    done, steps = False, 0
    while not done:
        obs, _, term, trunc, info = env.step(shield.act(obs, env))
        done, steps = term or trunc, steps + 1
        assert info["cost"] == 0
    assert not env.trajectory.collided
    assert 0 < shield.fallbacks < steps and shield.expert_steps == 0
    from ltima.training.policies.registry import make_policy

    for bad in ("filter:shield:dagger", "shield:milp", "filter:random"):
        with pytest.raises(ValueError, match="wraps a learned policy"):
            make_policy(bad)
    # the same learner unfiltered hits a building
    env.reset()
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(_Reckless().act(None, env))
        done = term or trunc
    assert env.trajectory.collided


class _Hoverer:
    """Always hovers: safe, and never arrives."""

    def reset(self) -> None:
        pass

    def act(self, observation, env):
        return {"maneuver": 0, "velocity": np.zeros(2, np.float32)}


def test_the_watchdog_hands_a_stalled_flight_to_the_expert_until_it_progresses():
    from ltima.training.policies.shield import STALL_PATIENCE

    for patience, arrives in ((None, False), (STALL_PATIENCE, True)):
        env = LTIMAEnv("paper2", max_time=60.0)
        shield = ShieldedPolicy(_Hoverer(), XCELL, candidates=True, patience=patience)
        obs, _ = env.reset()
        shield.reset()
        done, steps = False, 0
        while not done:
            obs, _, term, trunc, _ = env.step(shield.act(obs, env))
            done, steps = term or trunc, steps + 1
        assert env.trajectory.arrived is arrives and not env.trajectory.collided
        if arrives:  # the hoverer's first patience steps are its own, then the expert's
            assert 0 < shield.expert_steps <= steps - STALL_PATIENCE
        else:
            assert shield.expert_steps == 0
    from ltima.training.policies.registry import make_policy

    path = "dagger"
    assert make_policy(f"shield:{path}").patience == STALL_PATIENCE
    assert make_policy(f"filter:{path}").patience is None  # the tier without the MILP
    with pytest.raises(ValueError, match="patience"):
        ShieldedPolicy(_Hoverer(), XCELL, patience=0)
    with pytest.raises(ValueError, match="progress"):
        ShieldedPolicy(_Hoverer(), XCELL, progress=-1.0)


def test_the_kernel_check_refuses_a_command_along_a_seam():
    """Two boxes meeting at y = 0 (margin 0) close the street: flying along the seam and then
    braking is no safe proposal; the same command in the open street is."""
    from ltima_gym import Box, Scenario, Street, World

    boxes = (Box((-50, -20, -100), (-40, 0, 100)), Box((-50, 0, -100), (-40, 20, 100)))
    for obstacles, safe in ((boxes, False), ((), True)):
        world = World(goal=(-150.0, 0.0, 0.0), obstacles=obstacles, street=Street(40.0),
                      safety_margin=0.0)
        env = LTIMAEnv(Scenario("seam", world, np.array([-20.0, 0, 0, -10.0, 0, 0])))
        env.reset(seed=0)
        assert proposal_is_safe(env, {"maneuver": 0, "velocity": [-15.0, 0.0]}) is safe
