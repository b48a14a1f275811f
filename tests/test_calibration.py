"""The mode thresholds calibrated to a ranker's scores (``rsg.graph.calibration``) and how the
trained graph keeps them."""

import json

import numpy as np
import pytest

from rsg.graph.calibration import (
    CONTEXTS_PER_SKILL,
    calibrated_thresholds,
    in_distribution_top_scores,
)
from rsg.graph.data import GraphContexts, SkillInfo, kinds_of, tasks_of
from rsg.graph.inference import Thresholds
from rsg.graph.trained import GraphLoadError, TrainedGraph

SKILLS = (SkillInfo("walk--a", "Forward Walking", "Grassland"),
          SkillInfo("fast--a", "Forward Walking Fast", "Grassland"),
          SkillInfo("jump--a", "Jump Forward", "Grassland"),
          SkillInfo("up--a", "Standup", "Grassland"),
          SkillInfo("walk--a--learned-1", "learned Forward Walking", "Grassland"))


class FrictionRanker:
    """S_env of the walk = the query's friction, of the fast walk and the jump 1, of the
    stand-up and the learned walk 0; S_task 1."""

    skills = SKILLS
    kinds, tasks = kinds_of(SKILLS), tasks_of(SKILLS)

    def scores(self, env: np.ndarray, task: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        zero, one = np.zeros(len(env)), np.ones(len(env))
        s_env = np.stack([env[:, 0], one, one, zero, zero], 1)
        return s_env, np.ones_like(s_env)


def friction_contexts() -> GraphContexts:
    """Every skill's 10 environment contexts at frictions 0.1, 0.2, ..., 1.0."""
    env = np.zeros((len(SKILLS), CONTEXTS_PER_SKILL, 3))
    env[:, :, 0] = np.arange(1, CONTEXTS_PER_SKILL + 1) / 10
    return GraphContexts(SKILLS, env, np.zeros((len(SKILLS), CONTEXTS_PER_SKILL, 11, 7)))


def test_the_top_score_is_among_the_querys_task_and_poses_are_left_out():
    """The walk's queries score their friction (the fast walk's 1 is another task's, as a
    named task ranks its own skills), the fast walk's and the jump's their own 1; the
    stand-up, always executed, and the learned walk, whose task names no query, ask nothing:
    30 scores."""
    tops = in_distribution_top_scores(FrictionRanker(), friction_contexts())
    frictions = np.arange(1, 11) / 10
    np.testing.assert_allclose(tops, np.concatenate([frictions, np.ones(20)]))


def test_alpha_high_is_the_quantile_and_alpha_low_keeps_the_papers_ratio():
    """Sorted, the 30 top scores are 0.1, 0.2, ..., 1.0 and twenty 1.0: the 20 % quantile
    lies 0.2 * 29 = 5.8 places in, 0.6 + 0.8 * (0.7 - 0.6) = 0.68; 0.68 * 0.7 / 0.9 =
    0.5289. The 5 % quantile lies 0.05 * 29 = 1.45 places in: 0.2 + 0.45 * (0.3 - 0.2) =
    0.245."""
    ranker, contexts = FrictionRanker(), friction_contexts()
    assert calibrated_thresholds(ranker, contexts, 0.2) == Thresholds(0.68, 0.5289)
    assert calibrated_thresholds(ranker, contexts).execute == pytest.approx(0.245)


def test_a_graph_saves_its_thresholds_and_growth_keeps_them(tmp_path):
    """Computed once on the trained graph, written to graph.json and read back; growing a
    skill leaves them (no other query may change mode); a manifest with the compose
    threshold above the execute one is refused with the file named."""
    from test_adapt import tiny_graph

    from rsg.graph.cli import load_graph

    graph, _ = tiny_graph(tmp_path)
    expected = calibrated_thresholds(graph.ranker(), graph.contexts)
    assert graph.thresholds == expected
    graph.save(tmp_path)
    manifest = json.loads((tmp_path / "graph" / "graph.json").read_text())
    assert manifest["thresholds"] == [expected.execute, expected.compose]
    loaded = load_graph(tmp_path)
    assert loaded.thresholds == expected
    info = SkillInfo("walk_copy--indoor_floor", "Forward Walking", "Indoor Floor")
    loaded.grow(info, loaded.contexts.env[0], loaded.contexts.task[0], steps=5)
    assert loaded.thresholds == expected
    manifest["thresholds"] = [0.5, 0.8]
    (tmp_path / "graph" / "graph.json").write_text(json.dumps(manifest))
    with pytest.raises(GraphLoadError,
                       match=r"(?s)graph\.json: not a valid graph.*0 <= compose <= execute"):
        TrainedGraph.load(tmp_path, graph.contexts)
