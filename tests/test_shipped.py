"""The library and graph shipped with the package: complete, checksummed, usable."""

import numpy as np
import pytest
import torch

from rsg.contexts import EnvQuery, TaskQuery
from rsg.graph.cli import load_graph
from rsg.graph.data import named_task_profile
from rsg.paths import SHIPPED_LIBRARY
from rsg.skills.library import LibraryError, SkillLibrary
from sim.tasks import TASKS
from sim.terrain import ENV_CLASSES

pytestmark = pytest.mark.skipif(not (SHIPPED_LIBRARY / "manifest.json").is_file(),
                                reason="no shipped library")


def test_the_shipped_library_is_complete_and_every_file_matches_its_checksum():
    library = SkillLibrary(SHIPPED_LIBRARY)
    assert 300 <= len(library) <= 340
    records = library.manifest.skills
    assert {r.meta.env_class for r in records} == set(ENV_CLASSES)
    assert {r.meta.task for r in records} == set(TASKS)
    for skill_id in library.ids:
        arrays = library.arrays(skill_id)  # raises on a checksum mismatch
        assert arrays["env_contexts"].shape == (100, 3)
        assert arrays["task_contexts"].shape == (100, 11, 7)
    skill = library.load("forward_walking--grassland")
    skill.reset(2)
    with torch.no_grad():
        mean, std = skill(torch.zeros(2, 44))
    assert mean.shape == std.shape == (2, 12) and torch.isfinite(mean).all()


def test_a_changed_file_is_refused(tmp_path):
    import shutil

    shutil.copytree(SHIPPED_LIBRARY, tmp_path / "lib")
    library = SkillLibrary(tmp_path / "lib")
    path = tmp_path / "lib" / library.record("crawl--indoor_floor").file
    data = bytearray(path.read_bytes())
    data[-10] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(LibraryError, match="checksum"):
        library.load("crawl--indoor_floor")


def test_a_graph_whose_weights_hold_nan_is_refused(tmp_path):
    """NaN weights with a matching checksum (a hostile or broken save) are refused on load,
    not turned into null scores and mode finetune."""
    import shutil

    from test_graph import rewrite_weights

    from rsg.graph.trained import GraphLoadError

    shutil.copytree(SHIPPED_LIBRARY, tmp_path / "lib")

    def poison(weights):
        first = sorted(weights)[0]
        weights[first] = np.full_like(weights[first], np.nan)

    name = sorted(rewrite_weights(tmp_path / "lib" / "graph", poison))[0]
    with pytest.raises(GraphLoadError, match=f"non-finite or non-positive values in {name}"):
        load_graph(tmp_path / "lib")


def test_a_query_is_the_same_with_the_networkx_structure_built():
    """A loaded graph ranks from its arrays; building its networkx structure (``rsg graph
    info``) changes no score."""
    graph = load_graph(SHIPPED_LIBRARY)
    env = EnvQuery(friction=0.8, flatness=3.0, slope_rad=0.05)

    def ranking() -> list[tuple[str, float, float, float]]:
        result = graph.infer(env, graph.named_task("Forward Walking", env),
                             k=len(graph.contexts.skills))
        return [(r.skill, r.score, r.score_task, r.score_env) for r in result.ranked]

    before = ranking()
    assert graph.structure.graph.number_of_nodes() == 201 * len(graph.contexts.skills)
    after = ranking()
    assert [r[0] for r in after] == [r[0] for r in before]
    np.testing.assert_allclose([r[1:] for r in after], [r[1:] for r in before], rtol=0,
                               atol=1e-9)


def test_the_shipped_graph_answers_a_query():
    graph = load_graph(SHIPPED_LIBRARY)
    assert len(graph.contexts.skills) == len(SkillLibrary(SHIPPED_LIBRARY))
    # Ice's own friction (its midpoint, 0.055, is also Grass and Pebble's friction at its
    # lowest roughness: the two classes overlap there)
    env = EnvQuery(env_class="Ice Surface", friction=0.03, flatness=0.0, slope_rad=0.0)
    task = TaskQuery.from_array(named_task_profile(graph.contexts, "Sidestep Left"))
    result = graph.infer(env, task, k=5)
    # S_env knows the class; the product may rank a better task fit of a neighbour first
    # (Grass and Pebble's Sidestep Left, 0.79 against Ice's 0.78, after the last retraining)
    assert max(result.ranked, key=lambda r: r.score_env).env_class == "Ice Surface"
    assert "Ice Surface" in {r.env_class for r in result.ranked[:2]}
    assert result.ranked[0].task.startswith("Sidestep Left")
    scores = [r.score for r in result.ranked]
    assert scores == sorted(scores, reverse=True) and np.isfinite(scores).all()


@pytest.mark.parametrize(("env_class", "at_least"), [("UpStairs", 8), ("DownStairs", 9)])
def test_the_shipped_stair_walks_take_five_steps_of_10_cm(env_class, at_least):
    """In ``at_least`` of 10 seeded episodes (measured: 9 and 10; `rsg library report`
    gives 18 and 20 of 20)."""
    from rsg.skills.report import stair_steps

    skill = SkillLibrary(SHIPPED_LIBRARY).load(f"forward_walking--{env_class.lower()}")
    steps = [stair_steps(skill, seed) for seed in range(10)]
    assert sum(s >= 5 for s in steps) >= at_least, steps


def test_a_composed_skill_grown_into_the_shipped_graph_is_inferred_first(tmp_path):
    """Issue 6: a composite of Marble Slope Uphill's walks, saved with its contexts and grown
    into (a copy of) the shipped graph, is inferred first for its own query, S >= 0.9
    (measured 0.988; the next skill 0.66)."""
    import shutil

    from rsg.adapt.composite import CompositePolicy
    from rsg.adapt.new_skill import add_new_skill

    shutil.copytree(SHIPPED_LIBRARY, tmp_path / "lib")
    library = SkillLibrary(tmp_path / "lib")
    parts = [library.load(f"{task}--marble_slope_uphill")
             for task in ("forward_right", "forward_walking", "forward_noise")]
    env = EnvQuery(env_class="Marble Slope Uphill", friction=0.9, flatness=2.4, slope_rad=0.18)
    info = add_new_skill(load_graph(tmp_path / "lib"), library,
                         CompositePolicy(parts, [0.4, 0.35, 0.25]), "composed--new",
                         "Forward Walking", env)
    own_task = TaskQuery.from_array(library.arrays(info.id)["task_contexts"].mean(0))
    top = load_graph(tmp_path / "lib").infer(env, own_task, k=2).ranked
    assert top[0].skill == "composed--new" and top[0].score >= 0.9
    assert top[1].score < top[0].score - 0.1
