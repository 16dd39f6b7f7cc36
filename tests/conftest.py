import warnings

import pytest

warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")


@pytest.fixture(scope="session")
def xcell():
    from ltima_gym import XCELL

    return XCELL
