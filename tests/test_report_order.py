"""The report leads with what its preset is for: the purpose line, the fault-free condition
first among the per-condition sections."""

import pandas as pd

from patrol_env.study.report import PURPOSES, _ordered_scenarios, _purpose


def test_conditions_are_ordered_fault_free_first_then_by_name():
    df = pd.DataFrame(
        {
            "condition": ["loss_0.9", "none", "both", "failures"],
            "noise": [0.0] * 4,
            "seed": [0] * 4,
            "algorithm": ["CR"] * 4,
        }
    )
    labels = [label for label, _ in _ordered_scenarios(df)]
    assert labels == [
        "condition=none",
        "condition=both",
        "condition=failures",
        "condition=loss_0.9",
    ]


def test_purpose_by_study_name_or_the_only_study():
    assert _purpose("resilience", {}) == PURPOSES["resilience"]
    assert _purpose(None, {"reference": {}}) == PURPOSES["reference"]
    assert _purpose(None, {"reference": {}, "demo": {}}) == ""  # which one: not said
    assert _purpose("my_sweep", {}) == ""
