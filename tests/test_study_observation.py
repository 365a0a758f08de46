"""Which observation of the team a learned model reads in a study (``obs_knowledge``): the one
it was trained on (its saved ``env_config.json``) unless the study asks for one, and the stored
runs say which."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

import patrol_env
from patrol_env.study.runner import run_study
from patrol_env.study.spec import StudyError, StudySpec
from patrol_env.study.store import load_results

pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")

MODELS = Path(__file__).resolve().parents[1] / "examples" / "models"
SHORT = {"map": "cumberland", "duration": 40.0}


def honest_copy(tmp_path: Path, name: str = "mappo_cumberland_3m") -> Path:
    """A shipped model whose saved config says it was trained on the honest observation."""
    out = tmp_path / f"{name}_honest"
    shutil.copytree(MODELS / name, out)
    meta = json.loads((out / "env_config.json").read_text())
    meta["patrol_config"]["obs_knowledge"] = "channels"
    (out / "env_config.json").write_text(json.dumps(meta, indent=2))
    return out


def by_algorithm(jobs) -> dict[str, str | None]:
    return {j.algorithm: j.config.get("obs_knowledge") for j in jobs}


@pytest.mark.slow
def test_a_model_reads_its_training_observation_unless_the_study_asks(tmp_path):
    honest = f"ppo:{honest_copy(tmp_path)}"
    oracle = f"ppo:{MODELS / 'mappo_cumberland_3m'}"
    algs = ("CR", honest, oracle)
    jobs = StudySpec(name="s", algorithms=algs, seeds=(0,), config=SHORT).jobs()
    # the saved config's observation (a model saved before the field existed: the oracle one);
    # a classic runs on the study's (the default), which changes none of its episodes
    assert by_algorithm(jobs) == {"CR": "team", honest: "channels", oracle: "team"}
    shipped = f"ppo:{MODELS / 'mappo_cumberland_honest'}"  # trained on the honest observation
    one = StudySpec(name="s", algorithms=(shipped,), seeds=(0,), config=SHORT).jobs()
    assert by_algorithm(one) == {shipped: "channels"}
    for asked in ("team", "channels"):
        spec = StudySpec(
            name="s", algorithms=algs, seeds=(0,), config={**SHORT, "obs_knowledge": asked}
        )
        assert set(by_algorithm(spec.jobs()).values()) == {asked}
    grid = StudySpec(
        name="s",
        algorithms=(honest,),
        seeds=(0,),
        config=SHORT,
        grid={"obs_knowledge": ("team", "channels")},
    )
    assert sorted(j.config["obs_knowledge"] for j in grid.jobs()) == ["channels", "team"]


def test_job_ids_leave_out_the_oracle_observation_only(tmp_path):
    """Runs on "team" keep the ids they had before the field existed; "channels" runs differ."""
    honest = f"ppo:{honest_copy(tmp_path)}"
    jobs = StudySpec(name="s", algorithms=("CR", honest), seeds=(0,), config=SHORT).jobs()
    cr, model = jobs
    no_field = {k: v for k, v in cr.config.items() if k != "obs_knowledge"}
    assert cr.job_id == dataclasses.replace(cr, config=no_field).job_id
    as_team = {**model.config, "obs_knowledge": "team"}
    assert model.job_id != dataclasses.replace(model, config=as_team).job_id


def test_a_model_with_team_wide_columns_cannot_be_asked_for_the_honest_observation():
    spec = StudySpec(
        name="s",
        algorithms=(f"ppo:{MODELS / 'graph_cumberland_vs'}",),
        seeds=(0,),
        config={**SHORT, "obs_knowledge": "channels"},
    )
    with pytest.raises(StudyError, match="graph_cumberland_vs.*obs_knowledge"):
        spec.jobs()


def test_a_study_run_is_the_episode_on_the_training_observation(tmp_path):
    """The stored run of a model trained on the honest observation is its rollout on that
    observation (not on the oracle one), and the stored config names it."""
    path = honest_copy(tmp_path)
    alg = f"ppo:{path}"
    spec = StudySpec(name="s", algorithms=(alg,), seeds=(3,), config=SHORT)
    db = tmp_path / "s.sqlite"
    assert run_study(spec, db, workers=1, quiet=True).done == 1
    df = load_results(db)
    assert list(df["obs_knowledge"]) == ["channels"]
    policy = patrol_env.policies.resolve_policy(alg)
    options = {k: v for k, v in spec.jobs()[0].config.items() if k != "map"}
    runs = {}
    for mode in ("channels", "team"):
        env = patrol_env.make("cumberland", **{**options, "obs_knowledge": mode})
        runs[mode] = patrol_env.rollout(env, policy, seed=3)["time_avg_idleness"]
    assert df["time_avg_idleness"].iloc[0] == pytest.approx(runs["channels"], rel=1e-12)
    assert runs["channels"] != runs["team"]  # else this test could not tell them apart
