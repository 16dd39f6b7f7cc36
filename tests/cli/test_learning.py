"""The learning commands (ltima evaluate, demos, train): their arguments and refusals."""

import pytest

from ltima.training.common.features import feature_size
from ltima.training.policies.learned import load_policy

FEATS = ("route", "local")


def test_train_bc_cli_takes_the_trunk_mirror_and_features(demos, tmp_path, capsys):
    from ltima.cli import main

    assert main(["train", "bc", "--data", str(demos), "--out", str(tmp_path), "--epochs", "2",
                 "--hidden", "16", "8", "--mirror", "--features", "route", "--features",
                 "local"]) == 0
    path = capsys.readouterr().out.split("wrote ")[-1].strip()
    policy = load_policy(path)
    args = policy.meta["args"]
    assert args["hidden"] == [16, 8] and args["mirror"] and policy.features == FEATS
    assert policy.net.trunk[0].in_features == policy.spec["obs_size"] + feature_size(FEATS)




def test_cli_refuses_unknown_policy_and_suite(capsys):
    from ltima.cli import main

    assert main(["evaluate", "--policy", "no/such.pt"]) == 2
    assert "no policy checkpoint" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["evaluate", "--suite", "mine"])
    assert main(["demos", "--episodes", "1", "--first-seed", "2000000"]) == 2
    assert "heldout" in capsys.readouterr().err
