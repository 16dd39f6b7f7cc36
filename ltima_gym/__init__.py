"""ltima-gym: the LTI-maneuver automaton of Schouwenaars et al. as a Gymnasium environment.

Importing the package registers ``ltima/Helicopter-v0``, ``ltima/PaperScenario1-v0`` ...
``ltima/PaperScenario6-v0`` and ``ltima/RandomStreet-v0``.
"""

from ltima_gym.env import LTIMAEnv, RewardWeights
from ltima_gym.maneuvers import HAMMERHEAD, SPLIT_S, Maneuver
from ltima_gym.modes import CRUISE, HOVER, ClimbDynamics, LTIMode
from ltima_gym.registration import ENV_IDS, register_envs
from ltima_gym.scenarios import (
    PAPER_SCENARIOS,
    Scenario,
    load_scenario,
    paper_scenario,
    random_street,
    save_scenario,
)
from ltima_gym.trajectory import StepRecord, Trajectory
from ltima_gym.vector import LTIMAVectorEnv
from ltima_gym.vehicle import XCELL, LTIStep, Vehicle
from ltima_gym.world import Box, Street, World
from ltima_gym.wrappers import DiscreteAction, FlatBoxAction

__all__ = [
    "LTIMAEnv", "RewardWeights", "Maneuver", "SPLIT_S", "HAMMERHEAD", "LTIMode", "HOVER",
    "CRUISE", "ClimbDynamics", "ENV_IDS", "register_envs", "PAPER_SCENARIOS", "Scenario",
    "load_scenario", "paper_scenario", "random_street", "save_scenario", "StepRecord",
    "Trajectory", "Vehicle", "LTIStep", "XCELL", "Box", "Street", "World", "FlatBoxAction",
    "DiscreteAction", "LTIMAVectorEnv",
]
__version__ = "0.2.0"

register_envs()
