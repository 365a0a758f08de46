"""The report tables' best mark: bold only beyond the 95 % interval (overlap rule)."""

from patrol_env.study.tables import interval_marks, t_interval, t_stats


def test_a_best_mean_inside_another_interval_is_italic_not_bold():
    # 1811 ± 4716 (two seeds) is the lowest mean but its interval covers the others
    stats = [t_stats(1811.0, 4716.0), t_stats(2000.0, 30.0), t_stats(2100.0, 20.0)]
    assert interval_marks(stats, higher=False) == {0: 2}


def test_bold_when_the_interval_is_clear_of_every_other():
    stats = [t_stats(10.0, 1.0), t_stats(14.0, 2.0), t_stats(20.0, 0.5)]
    assert interval_marks(stats, higher=False) == {0: 1}
    # higher is better: 0.9 ± 0.01 against 0.8 ± 0.05: clear
    assert interval_marks([t_stats(0.8, 0.05), t_stats(0.9, 0.01)], higher=True) == {1: 1}
    # touching intervals (11 = 11) overlap: not bold
    assert interval_marks([t_stats(10.0, 1.0), t_stats(12.0, 1.0)], higher=False) == {0: 2}


def test_rows_without_an_interval_and_ties():
    # a single run has no interval: it can be at most italic; as a rival it counts as its mean
    assert interval_marks([t_stats(5.0, None), t_stats(9.0, 1.0)], higher=False) == {0: 2}
    assert interval_marks([t_stats(5.0, 1.0), t_stats(5.5, None)], higher=False) == {0: 2}
    assert interval_marks([t_stats(5.0, 1.0), t_stats(6.5, None)], higher=False) == {0: 1}
    # a tie for the best mean marks both in italics; missing values are never marked
    assert interval_marks([t_stats(3.0, 0.1), t_stats(3.0, 0.1), None], higher=False) == {
        0: 2,
        1: 2,
    }
    assert interval_marks([None, t_stats(float("nan"), 1.0)], higher=False) == {}


def test_marks_from_runs_by_hand():
    """Three runs each: A = 10, 11, 12 (mean 11, t half-width 4.303 * 1 / sqrt 3 = 2.48);
    B = 20, 21, 22 (mean 21): [8.5, 13.5] lies below [18.5, 23.5], so A is bold."""
    a, b = t_interval([10, 11, 12]), t_interval([20, 21, 22])
    assert abs(a[1] - 4.302652729911275 / 3**0.5) < 1e-9
    assert interval_marks([t_stats(*a[:2]), t_stats(*b[:2])], higher=False) == {0: 1}


def test_long_model_names_do_not_collapse_the_panels(tmp_path):
    """Tick labels of model specs are the kind and the model's folder name (at most
    TICK_CHARS characters), so matplotlib's constrained layout still fits the panels."""
    import warnings

    import pandas as pd

    from patrol_env.study import plots

    long = "ppo:/a/very/long/path/to/examples/models/graph_cumberland_ft"
    assert plots.tick_label(long) == "ppo:graph_cumberland_ft"
    assert plots.tick_label("ppo:runs/x/model.zip") == "ppo:x"
    cut = plots.tick_label("mappo:examples/models/mappo_cumberland_3m")
    assert len(cut) == plots.TICK_CHARS and "…" in cut and cut.startswith("mappo:")
    algs = [long, long.replace("_ft", "_vs"), "CR", "SEBS", "DTAG", "CBLS", "RAND", "HCR"]
    df = pd.DataFrame(
        [
            {"algorithm": a, "noise": 0.0, "algebraic_connectivity": s + 1.0}
            for a in algs
            for s in (0, 1)
        ]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "constrained_layout not applied" is a UserWarning
        plots.connectivity_boxplot(df, algs, [0.0], tmp_path / "c")
