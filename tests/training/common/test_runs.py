"""Run folders: their names, and the validation log across a resume."""



def test_the_validation_log_keeps_the_best_across_a_resume(tmp_path):
    from ltima.training.common.runs import ValidationLog, read_curve

    log = ValidationLog(tmp_path)
    assert log.record(100, 1.0, {"success": 0.5, "collision": 0.2, "mean_return": 1.0})
    assert not log.record(200, 2.0, {"success": 0.6, "collision": 0.4, "mean_return": 2.0})
    again = ValidationLog(tmp_path)  # a resumed run reads the best back
    assert not again.record(300, 3.0, {"success": 0.3, "collision": 0.0, "mean_return": 0.0})
    assert again.record(400, 4.0, {"success": 0.4, "collision": 0.0, "mean_return": 0.0})
    assert list(read_curve(tmp_path)["global_step"]) == [100, 200, 300, 400]


def test_two_runs_started_in_the_same_second_get_their_own_folders(tmp_path):
    from ltima.training.common.runs import run_dir

    first, second = run_dir("hppo", 0, tmp_path), run_dir("hppo", 0, tmp_path)
    assert first != second and first.is_dir() and second.is_dir()
