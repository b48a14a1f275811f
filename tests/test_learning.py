"""An agent that learns: tuned composites saved as skills of the user's library, grown into
its graph, executed by the next query of their kind, and forgotten again."""

import numpy as np
import pytest
import torch

from rsg.contexts import EnvQuery, TaskQuery
from tests.test_adapt import tiny_graph

FLOOR = EnvQuery(env_class="Indoor Floor", friction=0.6, flatness=0.0, slope_rad=0.0,
                 source="offline")


@pytest.fixture(scope="module")
def tiny_library(tmp_path_factory):
    """A tiny library with its graph (trained once for the module)."""
    root = tmp_path_factory.mktemp("tiny") / "library"
    graph, _ = tiny_graph(root)
    graph.save(root)
    return root


@pytest.fixture
def shipped(tiny_library, tmp_path, monkeypatch):
    """A copy of the tiny library standing in for the shipped one."""
    import shutil

    import rsg.graph.edit
    import rsg.paths

    root = shutil.copytree(tiny_library, tmp_path / "shipped")
    monkeypatch.setattr(rsg.paths, "SHIPPED_LIBRARY", root)
    monkeypatch.setattr(rsg.graph.edit, "SHIPPED_LIBRARY", root)
    return root


def agents_query(graph, env: EnvQuery = FLOOR) -> TaskQuery:
    """The query the agent asks for "Forward Walking" on ``env`` (``agent.profiles``)."""
    from agent.intents import TaskIntent
    from agent.profiles import intent_profile
    from rsg.graph.inference import env_scores

    return intent_profile(TaskIntent(task="Forward Walking"), graph.contexts,
                          env_scores(graph.ranker(), env))


def learned_walk(graph):
    """Both walks of the tiny library, weighted 0.7 / 0.3, learned on ``FLOOR``."""
    from rsg.adapt.composite import encode
    from rsg.adapt.learned import Learned

    parts = ("forward_walking--indoor_floor", "forward_walking--marble_slope_uphill")
    return Learned(parts, tuple(encode([0.7, 0.3])), "Forward Walking", "Indoor Floor",
                   ((FLOOR, agents_query(graph)),), progress_m=2.0)


def all_scores(graph, queries) -> np.ndarray:
    """S [Q, N] of every skill of ``graph`` for ``queries`` (env, task)."""
    return np.stack([[r.score for r in sorted(graph.infer(e, t, k=len(graph.contexts.skills))
                                              .ranked, key=lambda r: r.skill)]
                     for e, t in queries])


def test_a_learned_composite_goes_to_the_user_library_and_the_next_query_executes_it(shipped):
    from rsg.adapt.learned import save_learned
    from rsg.adapt.realize import PolicyRealizer
    from rsg.graph.cli import load_graph
    from rsg.graph.edit import edit_library
    from rsg.paths import library_to_write, user_library
    from rsg.skills.library import SkillLibrary

    shipped_manifest = (shipped / "manifest.json").read_bytes()
    before = load_graph(shipped)
    item = learned_walk(before)
    root = library_to_write()
    assert save_learned(root, [item], grow_steps=100) == [item.id]
    assert root == user_library() and (shipped / "manifest.json").read_bytes() == shipped_manifest
    library = SkillLibrary(root)
    record = library.record(item.id)
    assert (record.meta.family, record.meta.task) == ("composite", "learned Forward Walking")
    assert library.load(item.id).meta.parts == list(item.parts)
    np.testing.assert_allclose(record.meta.params, item.x)
    graph = load_graph(root)
    # its task label is not the table's: the next query of this kind is the same query
    query = agents_query(graph)
    np.testing.assert_allclose(query.array(), agents_query(before).array(), atol=1e-9)
    inference = graph.infer(FLOOR, query)
    chosen = PolicyRealizer(library).realize(inference, FLOOR, query)
    assert (chosen.name, chosen.mode) == (item.id, "execute") and chosen.score >= 0.9
    assert save_learned(root, [item], grow_steps=100) == []  # the same composite: one skill
    with pytest.raises(ValueError, match="shipped"), edit_library(shipped):
        pass


def test_forget_removes_a_grown_skill_alone_and_refuses_others(shipped):
    from rsg.adapt.learned import save_learned
    from rsg.cli import main
    from rsg.graph.cli import load_graph
    from rsg.graph.edit import forget
    from rsg.paths import library_to_write
    from rsg.skills.library import SkillLibrary

    root = library_to_write()
    before = load_graph(root)
    queries = [(FLOOR, agents_query(before)),
               (EnvQuery(friction=0.9, flatness=1.0, slope_rad=0.15),
                TaskQuery.from_array(before.contexts.task[0].mean(0)))]
    item = learned_walk(before)
    save_learned(root, [item], grow_steps=100)
    grown = load_graph(root)
    others = [k for k, s in enumerate(sorted(s.id for s in grown.contexts.skills))
              if s != item.id]
    np.testing.assert_allclose(all_scores(grown, queries)[:, others],
                               all_scores(before, queries), atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="no skill 'nope'"):
        forget(root, "nope")
    with pytest.raises(ValueError, match="ships with the package"):
        forget(root, "forward_walking--indoor_floor")
    assert item.id in SkillLibrary(root).ids  # a refused edit changes nothing
    assert main(["library", "forget", item.id]) == 0
    after = load_graph(root)
    assert item.id not in SkillLibrary(root).ids and SkillLibrary(root).verify() == []
    assert [s.id for s in after.contexts.skills] == [s.id for s in before.contexts.skills]
    np.testing.assert_allclose(all_scores(after, queries), all_scores(before, queries),
                               atol=1e-6, rtol=0)
    assert sorted(p.name for p in root.parent.iterdir()) == [".library.lock", "library"]


def test_the_tally_keeps_composites_that_moved_without_failing(shipped):
    from agent.learning import CompositeTally
    from rsg.adapt.composite import CompositePolicy
    from rsg.graph.cli import load_graph
    from rsg.skills.library import SkillLibrary

    library, graph = SkillLibrary(shipped), load_graph(shipped)
    walk = library.load("forward_walking--indoor_floor")
    good, fell, short = (CompositePolicy([walk, walk], [0.5, 0.5]) for _ in range(3))
    tally, query = CompositeTally(), agents_query(graph)
    for policy in (good, fell, short):
        tally.answered(policy, "compose", "Forward Walking", FLOOR, query)
    tally.answered(good, "compose", "Forward Walking", FLOOR, query)  # the same answer
    tally.answered(walk, "execute", "Forward Walking", FLOOR, query)  # not tuned: not kept
    for dx_m in (0.2, 0.2, 0.2):  # 0.6 m >= 0.5 m
        tally.moved(good, dx_m)
        tally.moved(fell, dx_m)
    tally.moved(short, 0.4)  # under 0.5 m
    tally.failed(fell)
    (learned,) = tally.learned()
    assert learned.parts == ("forward_walking--indoor_floor",) * 2
    assert learned.progress_m == pytest.approx(0.6) and learned.answers == ((FLOOR, query),)
    assert learned.x == tuple(good.params01.tolist())
    assert torch.equal(torch.tensor(learned.x, dtype=torch.float64), good.x.detach())
