import warnings

import pytest

warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")


@pytest.fixture(scope="session")
def xcell():
    from ltima_gym import XCELL

    return XCELL


@pytest.fixture(scope="session")
def demos(tmp_path_factory):
    """Three training streets flown by the expert: a demonstrations folder."""
    from ltima.training.imitation.demos import generate, train_cases

    root = tmp_path_factory.mktemp("demos")
    counts = generate(root, train_cases(3), workers=1, progress=False)
    assert counts["written"] == 3
    return root


@pytest.fixture(scope="session")
def paper_spec():
    """The env spec of paper scenario 1's env (what a checkpoint trained there records)."""
    from ltima.training.common.envs import env_spec
    from ltima_gym import LTIMAEnv

    return env_spec(LTIMAEnv("paper1"))
