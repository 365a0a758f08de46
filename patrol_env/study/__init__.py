"""Studies at scale: a grid of episodes, run locally or on Dask, stored in SQLite, reported.

::

    from patrol_env.study import StudySpec, run_study, load_results, write_report
    spec = StudySpec(name="small", algorithms=("RAND",), seeds=(0, 1),
                     grid={"noise": (0.0, 0.1)}, config={"duration": 600.0})
    run_study(spec, "results/small.sqlite", workers=2)
    df = load_results("results/small.sqlite")          # one row per run
    write_report("results/small.sqlite", "results/small-report")

The CLI is ``patrol-env study``, ``patrol-env report``, ``patrol-env export`` and
``patrol-env demo`` (:mod:`patrol_env.study.cli`); see docs/study.md.
"""

from __future__ import annotations

from patrol_env.study.runner import StudyRun, run_job, run_study
from patrol_env.study.spec import (
    PRESETS,
    Job,
    StudyError,
    StudySpec,
    available_algorithms,
    load_toml,
    preset,
)
from patrol_env.study.store import ResultStore, export, load_results, read_table

__all__ = [
    "PRESETS",
    "Job",
    "ResultStore",
    "StudyError",
    "StudyRun",
    "StudySpec",
    "available_algorithms",
    "export",
    "load_results",
    "load_toml",
    "preset",
    "read_table",
    "run_job",
    "run_study",
    "write_report",
]


def write_report(*args, **kwargs):
    """Render the Markdown + HTML report (see :func:`patrol_env.study.report.write_report`)."""
    from patrol_env.study.report import write_report as _write

    return _write(*args, **kwargs)
