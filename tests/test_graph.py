"""The skill graph: scores, triples, losses and kappa against hand values; training,
persistence, inference modes, growth and the command line on small synthetic graphs."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from rsg.cli import main
from rsg.contexts import ContextScale, EnvQuery, TaskQuery, constant_profile, kappa_env, kappa_task
from rsg.graph.arrays import EmbeddingArrays
from rsg.graph.data import GraphContexts, SkillInfo, kinds_of, tasks_of
from rsg.graph.evaluation import metrics, score_matrix
from rsg.graph.inference import SimilarityRanker, Thresholds, best_by_scores, infer
from rsg.graph.model import EmbeddingConfig, GraphEmbedding, orthonormal
from rsg.graph.scoring import (
    all_pairs_score,
    contrastive_loss,
    project,
    transh_constraints,
    triple_score,
)
from rsg.graph.store import SkillGraph
from rsg.graph.topk import top_k
from rsg.graph.trained import TrainedGraph
from rsg.graph.training import Tensors, TrainConfig, step_loss
from rsg.graph.triples import KAPPA_TASK_MAX, ContextArrays, sample_triples
from rsg.paths import SHIPPED_LIBRARY
from rsg.skills.collect import make_skill
from rsg.skills.library import SkillLibrary
from sim.tasks import get_task
from sim.terrain import ENV_CLASSES

ENVS = ("Indoor Floor", "Ice Surface", "Grassland")
TASKS = ("Forward Walking", "Sidestep Left", "Spin Clockwise")


def synthetic(envs=ENVS, tasks=TASKS, m=40, seed=0) -> GraphContexts:
    """Skills of every (task, env): env contexts drawn from the class, task contexts the
    task's constant command with noise."""
    rng = np.random.default_rng(seed)
    skills, env, task = [], [], []
    for e in envs:
        for t in tasks:
            vx, vy, _, _, _, wz = get_task(t).command
            skills.append(SkillInfo(f"{t}--{e}".lower().replace(" ", "_"), t, e))
            env.append([[p.friction, p.flatness, p.slope_rad] for p in
                        (ENV_CLASSES[e].sample(rng) for _ in range(m))])
            base = constant_profile(vx, vy, wz)
            task.append(base + rng.normal(0, 0.03, size=(m, *base.shape)))
    return GraphContexts(tuple(skills), np.array(env), np.array(task))


# a small, fast configuration for the synthetic graphs (9 skills)
QUICK = TrainConfig(steps=600, batch=256, lr=5e-3, delta_scale_task=3.0,
                    embedding=EmbeddingConfig(task_hidden=(128, 64)))


@pytest.fixture(scope="module")
def trained():
    train, held = synthetic().split(0.25, seed=1)
    return TrainedGraph.train(train, QUICK, progress=False), held


def test_the_transh_score_by_hand():
    w, d = torch.tensor([0.0, 1.0]), torch.tensor([0.5, 0.0])
    h, t = torch.tensor([[1.0, 2.0]]), torch.tensor([[3.0, 5.0]])
    # h_perp = (1, 0), t_perp = (3, 0): ||(1.5 - 3, 0)|| = 1.5
    assert triple_score(h, t, w, d).item() == pytest.approx(math.exp(-4.5))
    assert triple_score(h, t, None, d).item() == pytest.approx(math.exp(-3 * math.hypot(1.5, 3)))
    heads, tails, d6 = torch.randn(4, 6), torch.randn(5, 6), torch.randn(6)
    w6 = torch.nn.functional.normalize(torch.randn(6), dim=0)
    pairs = all_pairs_score(heads, tails, w6, d6)
    assert pairs.shape == (4, 5)
    np.testing.assert_allclose(pairs[2, 4], triple_score(heads[2:3], tails[4:5], w6, d6)[0],
                               rtol=1e-5)
    assert torch.allclose(project(heads, w6) @ w6, torch.zeros(4), atol=1e-6)
    # Two normals remove two directions: (1, 2, 3) keeps only its z.
    w2 = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    torch.testing.assert_close(project(torch.tensor([[1.0, 2.0, 3.0]]), w2),
                               torch.tensor([[0.0, 0.0, 3.0]]))
    # h = (1, 1, 0), t = (0, 0, 1), d = (0, 0, 0.5): ||(0, 0, 0.5) - (0, 0, 1)|| = 0.5
    assert triple_score(torch.tensor([[1.0, 1.0, 0.0]]), torch.tensor([[0.0, 0.0, 1.0]]), w2,
                        torch.tensor([0.0, 0.0, 0.5])).item() == pytest.approx(math.exp(-1.5))
    rows = orthonormal(torch.tensor([[2.0, 0.0, 0.0], [1.0, 1.0, 0.0]]))
    torch.testing.assert_close(rows, w2)  # Gram-Schmidt: same span, first row kept in line
    # TransH's constraint with two normals: d = (1, 0, 1) lies half along the normals.
    aux = transh_constraints(torch.zeros(1, 3), w2[None], torch.tensor([[1.0, 0.0, 1.0]]))
    assert aux["orthogonal"].item() == pytest.approx(0.5 - 1e-6)


def test_the_loss_terms_by_hand():
    terms = contrastive_loss(torch.tensor([0.9, 1.0]), torch.tensor([0.1, 0.3]),
                             torch.tensor([0.5, 0.2]), torch.tensor([0.6, 0.5]))
    assert terms["positive"].item() == pytest.approx(0.005)
    assert terms["negative"].item() == pytest.approx(0.05)
    assert terms["soft"].item() == pytest.approx(0.05)  # relu(0.1) and relu(-0.3), halved
    weighted = contrastive_loss(torch.tensor([0.9, 1.0]), torch.tensor([0.1, 0.3]),
                                torch.tensor([0.5, 0.2]), torch.tensor([0.6, 0.5]),
                                torch.tensor([3.0, 5.0]))
    assert weighted["soft"].item() == pytest.approx(0.15)  # 3 * 0.1 and 5 * 0, halved


def test_kappa_by_hand():
    o, n = np.array([0.6, 5.0, 0.1]), np.array([0.9, 0.0, -0.1])
    # slope term 0.2 / 2 = 0.1; ||(-0.3 / 1.5, 5 / 25)|| / sqrt(2) = 0.2
    assert kappa_env(o, n, np.array([1.5, 25.0, 0.4])) == pytest.approx(0.2)
    assert kappa_env(o, o, np.array([1.5, 25.0, 0.4])) == 0.0
    ahead_left, side_right = constant_profile(0.6, 0.0, 0.4), constant_profile(0.0, 0.6, -0.4)
    assert kappa_task(ahead_left, side_right) == pytest.approx(22.0)  # signs flip at 11 points
    assert kappa_task(ahead_left, constant_profile(1.0, 0.0, 0.8)) == 0.0  # eq. 6 ignores speed
    assert kappa_task(constant_profile(0.6, 0, 0), constant_profile(0, 0.6, 0)) == 11.0


def test_each_triple_kind_is_drawn_as_specified():
    ctx = synthetic(m=10)
    rng = np.random.default_rng(0)
    env = ctx.env_arrays()
    batch = sample_triples(env, 500, rng, delta_scale=3.0, env=True, env_max=np.ones(3))
    assert (env.skill[batch.pos] == batch.skill).all()
    assert (env.label[batch.soft] != env.label[batch.pos]).all()  # another class's context
    expected = np.minimum(1.0, 3.0 * kappa_env(env.values[batch.pos], env.values[batch.soft],
                                               np.ones(3)))
    np.testing.assert_allclose(batch.delta, expected)
    task = ctx.task_arrays()
    tb = sample_triples(task, 500, rng, delta_scale=1.0, env=False)
    assert (task.label[tb.soft] != task.label[tb.pos]).all()
    np.testing.assert_allclose(tb.delta, np.minimum(1.0, kappa_task(
        task.values[tb.pos], task.values[tb.soft]) / KAPPA_TASK_MAX))
    assert tb.other.min() >= 0 and tb.other.max() < len(task)
    with pytest.raises(ValueError, match="two classes"):
        ContextArrays(np.zeros((4, 3)), np.zeros(4, int), np.zeros(4, int)
                      ).rows_of_other_classes(np.arange(4), rng)


def test_the_loss_weights_scale_their_terms_alone():
    """One minibatch (same seed), the soft and positive weights changed: those two terms
    scale by exactly their weights' ratios, the negative term and the constraints stay; the
    soft term weighted per relation is the sum of each relation's part by its weight."""
    contexts = synthetic(m=10)
    scale = contexts.scale()
    data = Tensors.of(contexts, scale)
    model = GraphEmbedding(len(contexts.skills), QUICK.embedding, seed=0)

    def terms(config: TrainConfig) -> dict[str, float]:
        loss = step_loss(model, data, np.random.default_rng(0), config,
                         np.asarray(scale.env_max))
        return {k: v.item() for k, v in loss.items()}

    base = terms(replace(QUICK, soft_weight_env=1.0, soft_weight_task=1.0, positive_weight=1.0))
    weighted = terms(replace(QUICK, soft_weight_env=3.0, soft_weight_task=3.0,
                             positive_weight=9.0))
    env_part = terms(replace(QUICK, soft_weight_env=1.0, soft_weight_task=0.0))["soft"]
    task_part = terms(replace(QUICK, soft_weight_env=0.0, soft_weight_task=1.0))["soft"]
    split = terms(replace(QUICK, soft_weight_env=2.0, soft_weight_task=5.0))["soft"]
    assert base["soft"] > 0 and base["positive"] > 0 and env_part > 0 and task_part > 0
    assert weighted["soft"] == pytest.approx(3.0 * base["soft"])
    assert env_part + task_part == pytest.approx(base["soft"])
    assert split == pytest.approx(2.0 * env_part + 5.0 * task_part)
    assert weighted["positive"] == pytest.approx(9.0 * base["positive"])
    for key in ("negative", "scale", "orthogonal"):
        assert weighted[key] == pytest.approx(base[key])


def test_an_environment_soft_head_is_the_nearest_of_its_draws():
    """With ``env_draws`` = 8 each soft head is still another class's context, its margin is
    eq. (5)'s for it, and it lies nearer than a single uniform draw's (smaller mean kappa;
    on three classes of 10 contexts each, the nearest of 8 is at most the first)."""
    ctx = synthetic(m=10)
    env = ctx.env_arrays()
    one = sample_triples(env, 2000, np.random.default_rng(0), delta_scale=1.0, env=True,
                         env_max=np.ones(3))
    near = sample_triples(env, 2000, np.random.default_rng(0), delta_scale=1.0, env=True,
                          env_max=np.ones(3), env_draws=8)
    np.testing.assert_array_equal(near.pos, one.pos)  # the same facts, other soft heads
    assert (env.label[near.soft] != env.label[near.pos]).all()
    kappa = kappa_env(env.values[near.pos], env.values[near.soft], np.ones(3))
    np.testing.assert_allclose(near.delta, np.minimum(1.0, kappa))
    first = kappa_env(env.values[one.pos], env.values[one.soft], np.ones(3))
    assert (kappa <= first + 1e-12).all() and kappa.mean() < 0.8 * first.mean()


def test_training_separates_the_skills_and_keeps_the_normals_unit(trained):
    graph, held = trained
    w = graph.model.normals  # [2 relations, K, D], orthonormal rows per relation
    eye = torch.eye(w.shape[1]).expand(2, -1, -1)
    assert torch.allclose(w @ w.transpose(1, 2), eye, atol=1e-5)
    s, truth = score_matrix(graph.ranker(), held)
    m = metrics(s, truth, [k.group for k in held.skills])
    assert m["top1"] >= 0.95 and m["self_median"] > 0.8 and m["other_median"] < 0.1


def test_save_and_load_give_identical_scores(trained, tmp_path):
    graph, held = trained
    graph.save(tmp_path)
    loaded = TrainedGraph.load(tmp_path, graph.contexts)
    a = graph.ranker().scores(held.env[:, 0], held.task[:, 0])
    b = loaded.ranker().scores(held.env[:, 0], held.task[:, 0])
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    (weights,) = (tmp_path / "graph").glob("weights-*.npz")
    weights.write_bytes(weights.read_bytes()[:-1] + b"x")
    with pytest.raises(ValueError, match="checksum"):
        TrainedGraph.load(tmp_path, graph.contexts)


def test_scores_from_the_arrays_match_the_torch_module(trained):
    graph, held = trained
    env, task = held.env[:, 0], held.task[:, 0]
    s_env, s_task = graph.ranker().scores(env, task)
    t_env, t_task = graph.model.scores(torch.as_tensor(graph.scale.env(env), dtype=torch.float32),
                                       torch.as_tensor(graph.scale.task(task),
                                                       dtype=torch.float32))
    np.testing.assert_allclose(s_env, t_env.numpy(), rtol=0, atol=1e-5)
    np.testing.assert_allclose(s_task, t_task.numpy(), rtol=0, atol=1e-5)


def test_the_scan_scores_by_hand():
    """D = 2, encoders of one linear layer: env head (1, 2), task head (1, 2), skill (3, 5)."""
    env_layers = ((np.array([[1.0, 0, 0], [0, 1, 0]]), np.zeros(2)),)
    task_layers = ((np.zeros((2, 77)), np.array([1.0, 2.0])),)
    skills, translations = np.array([[3.0, 5.0]]), np.array([[0.5, 0.0], [0.0, 0.5]])
    normals = np.array([[[0.0, 1.0]], [[1.0, 0.0]]])
    env, task = np.array([[1.0, 2.0, 0.0]]), np.zeros((1, 77))
    transh = EmbeddingArrays(env_layers, task_layers, skills, normals, translations, 3.0)
    s_env, s_task = transh.scores(env, task)
    # env: (1, 0) + (0.5, 0) against (3, 0), 1.5 apart; task: (0, 2) + (0, 0.5) against (0, 5)
    np.testing.assert_allclose([s_env[0, 0], s_task[0, 0]], [math.exp(-4.5), math.exp(-7.5)],
                               rtol=1e-12)
    transe = EmbeddingArrays(env_layers, task_layers, skills, None, translations, 3.0)
    s_env, s_task = transe.scores(env, task)
    # (1.5, 2) against (3, 5) and (1, 2.5) against (3, 5)
    np.testing.assert_allclose([s_env[0, 0], s_task[0, 0]], [math.exp(-3 * math.hypot(1.5, 3)),
                                                              math.exp(-3 * math.hypot(2, 2.5))],
                               rtol=1e-12)


def definition_scores(a: EmbeddingArrays, env: np.ndarray, task: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``exp(-lambda ||h_perp + d_r - t_perp||)`` term by term, from the differences."""
    def forward(layers, x):
        for i, (weight, bias) in enumerate(layers):
            x = x @ weight.T + bias
            x = np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))) if i < len(layers) - 1 else x
        return x

    def perp(x, r):
        return x if a.normals is None else x - (x @ a.normals[r].T) @ a.normals[r]

    def pairs(heads, r):
        diff = perp(heads, r)[:, None] + a.translations[r] - perp(a.skills, r)[None]
        return np.exp(-a.lam * np.linalg.norm(diff, axis=-1))

    return pairs(forward(a.env_layers, env), 0), pairs(forward(a.task_layers, task), 1)


@pytest.mark.skipif(not (SHIPPED_LIBRARY / "manifest.json").is_file(),
                    reason="no shipped library")
def test_the_shipped_graph_scores_as_defined_single_and_batched():
    """The scan's scores within 1e-6 of the definition on the shipped graph's own contexts
    (distances near zero, where the expansion of the square loses digits), one query at a
    time and in a batch."""
    from rsg.graph.cli import load_graph

    graph = load_graph(SHIPPED_LIBRARY)
    ranker = graph.ranker()
    env = ranker.scale.env(graph.contexts.env[:, ::25].reshape(-1, 3))
    task = ranker.scale.task(graph.contexts.task[:, ::25].reshape(-1, 11, 7))
    want_env, want_task = definition_scores(ranker.arrays, env, task)
    got_env, got_task = ranker.arrays.scores(env, task)
    # a query near its own skill (the task factor tops out at 0.979 with its soft weight 5)
    assert want_env.max() > 0.98 and want_task.max() > 0.95
    np.testing.assert_allclose(got_env, want_env, rtol=0, atol=1e-6)
    np.testing.assert_allclose(got_task, want_task, rtol=0, atol=1e-6)
    for i in (0, 17, len(env) - 1):
        one_env, one_task = ranker.arrays.scores(env[i:i + 1], task[i:i + 1])
        np.testing.assert_allclose(one_env[0], want_env[i], rtol=0, atol=1e-6)
        np.testing.assert_allclose(one_task[0], want_task[i], rtol=0, atol=1e-6)


def _brute_best(ranker, env, task, k, among):
    s_env, s_task = (s[0] for s in ranker.scores(env[None], task[None]))
    total = s_env * s_task
    rows = np.arange(len(total)) if among is None else among
    rows = rows[np.argsort(-total[rows], kind="stable")[:k]]
    return rows, s_env[rows], s_task[rows]


@pytest.mark.parametrize("n_skills", [340, 5000, 100_000])
def test_the_float32_scan_finds_the_exact_best(n_skills):
    """``best`` (a float32 scan bounding the candidates, float64 on those) returns what
    ranking every skill's float64 scores returns: the same skills, scores within 1e-9."""
    from rsg.graph.latency import synthetic_ranker

    ranker = synthetic_ranker(n_skills)
    rng = np.random.default_rng(3)
    # skills close together, so that the float32 sums of many are near the k-th
    ranker.arrays.skills[:] = ranker.arrays.skills[0] + 1e-4 * rng.normal(
        size=ranker.arrays.skills.shape)
    ranker.arrays.__dict__.pop("_scan", None)
    for q in range(4):
        env = np.array([rng.uniform(0.1, 1.4), rng.uniform(0, 10), rng.uniform(-0.3, 0.3)])
        task = constant_profile(rng.uniform(-1, 1), rng.uniform(-0.5, 0.5), rng.uniform(-1, 1))
        among = None if q % 2 else np.flatnonzero(rng.random(n_skills) < 0.3)
        got, want = ranker.best(env, task, 5, among), _brute_best(ranker, env, task, 5, among)
        assert got[0].tolist() == want[0].tolist()
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-9)
        np.testing.assert_allclose(got[2], want[2], rtol=0, atol=1e-9)


def test_top_k_is_the_stable_sorts_first_k():
    values = np.array([0.5, 0.9, 0.9, 0.1, 0.9])
    assert top_k(values, 2).tolist() == [1, 2]  # ties in index order
    assert top_k(values, 9).tolist() == [1, 2, 4, 0, 3]
    assert top_k(values, 2, np.array([0, 3, 4])).tolist() == [4, 0]
    rng = np.random.default_rng(0)
    for _ in range(50):
        v = rng.integers(0, 5, size=rng.integers(1, 40)).astype(float)  # many ties
        among = np.flatnonzero(rng.random(len(v)) < 0.5)
        k = int(rng.integers(1, 8))
        order = np.argsort(-v, kind="stable")
        assert top_k(v, k).tolist() == order[:k].tolist()
        assert top_k(v, k, among).tolist() == [i for i in order if i in among][:k]
    # past the sampled bound: ties, and the largest values where the sample does not look
    many = rng.integers(0, 50, size=5000).astype(float)
    hidden = np.zeros(5000)
    hidden[1::4] = np.arange(1250)  # the sample takes every 4th value from the first
    for v in (many, hidden, -hidden):
        for k in (1, 5, 300):
            assert top_k(v, k).tolist() == np.argsort(-v, kind="stable")[:k].tolist()


def rewrite_weights(folder, edit) -> dict:
    """Replace the saved graph's weights in ``folder`` by ``edit(weights)`` (a dict of
    arrays, changed in place) with a matching checksum: a save that passes the checksum.
    Returns the weights written."""
    import hashlib
    import io

    manifest = json.loads((folder / "graph.json").read_text())
    with np.load(folder / manifest["weights_file"]) as data:
        weights = {k: data[k] for k in data.files}
    edit(weights)
    buffer = io.BytesIO()
    np.savez(buffer, **weights)
    (folder / manifest["weights_file"]).write_bytes(buffer.getvalue())
    manifest["weights_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    (folder / "graph.json").write_text(json.dumps(manifest))
    return weights


def test_weights_of_the_wrong_shape_are_refused_on_load(trained, tmp_path):
    graph, _ = trained
    folder = graph.save(tmp_path)

    def cut(weights):
        weights["translations"] = weights["translations"][:, :-1]

    rewrite_weights(folder, cut)
    with pytest.raises(ValueError, match=r"do not fit the graph.*translations"):
        TrainedGraph.load(tmp_path, graph.contexts)


def test_modes_follow_the_thresholds():
    t = Thresholds()
    assert [t.mode(s) for s in (1.0, 0.9, 0.899, 0.7, 0.699, 0.0)] == [
        "execute", "execute", "compose", "compose", "finetune", "finetune"]
    assert Thresholds(0.8, 0.5).mode(0.6) == "compose"
    assert [t.mode(0.1, kind) for kind in ("standup", "roll", "jump", "locomotion")] == [
        "execute", "execute", "finetune", "finetune"]
    with pytest.raises(ValueError):
        Thresholds(0.5, 0.8)


class FixedRanker:
    """Scores set by hand: S_env 1 everywhere, S_task per skill."""

    def __init__(self, skills: list[SkillInfo], s_task: list[float]) -> None:
        self.skills, self.s_task = tuple(skills), np.array([s_task])
        self.kinds, self.tasks = kinds_of(self.skills), tasks_of(self.skills)

    def scores(self, env, task):
        return np.ones_like(self.s_task), self.s_task

    best = best_by_scores


def test_an_intents_kind_restricts_the_ranking_and_poses_are_executed():
    skills = [SkillInfo("forward_right--x", "Forward Right", "X"),
              SkillInfo("jump_forward--x", "Jump Forward", "X"),
              SkillInfo("pace--x", "Pace", "X"),
              SkillInfo("standup--x", "Standup", "X"),
              SkillInfo("own--x", "learned Jump Forward", "X"),
              SkillInfo("path--x", "my sketch", "X")]
    ranker = FixedRanker(skills, [0.95, 0.8, 0.9, 0.75, 0.6, 0.85])
    env = EnvQuery(friction=0.5, flatness=0.0, slope_rad=0.0)
    task = TaskQuery.from_array(constant_profile(1, 0, 0))
    assert [s.kind for s in skills] == ["locomotion", "jump", "locomotion", "standup", "jump",
                                        "locomotion"]
    every = infer(ranker, env, task, k=3)
    assert ([r.skill for r in every.ranked], every.mode, every.kind) == (
        ["forward_right--x", "pace--x", "path--x"], "execute", None)
    jump = infer(ranker, env, task, k=3, kind="jump")
    # 0.8 < 0.9: composed, and only of jumps (the learned one counts as its task's kind)
    assert ([r.skill for r in jump.ranked], jump.mode) == (
        ["jump_forward--x", "own--x"], "compose")
    stand = infer(ranker, env, task, k=3, kind="standup")
    assert ([r.skill for r in stand.ranked], stand.mode) == (["standup--x"], "execute")
    assert infer(ranker, env, task, k=1, kind="roll").ranked[0].skill == "forward_right--x"


def test_a_named_task_ranks_its_own_skills_where_the_graph_has_any():
    """Pace (0.9) alone for Pace, though Forward Right scores 0.95; for Jump Forward its
    skill and the one learned for it (0.6), not the learned jump of Jump Left; the kind's
    skills for a named task no skill has; the kind found from the skills when none is
    given."""
    skills = [SkillInfo("forward_right--x", "Forward Right", "X"),
              SkillInfo("pace--x", "Pace", "X"),
              SkillInfo("jump_forward--x", "Jump Forward", "X"),
              SkillInfo("own--x", "learned Jump Forward", "X"),
              SkillInfo("left--x", "learned Jump Left", "X")]
    ranker = FixedRanker(skills, [0.95, 0.9, 0.8, 0.6, 0.85])
    env = EnvQuery(friction=0.5, flatness=0.0, slope_rad=0.0)
    task = TaskQuery.from_array(constant_profile(1, 0, 0))
    pace = infer(ranker, env, task, k=3, kind="locomotion", named="Pace")
    assert ([r.skill for r in pace.ranked], pace.mode, pace.task) == (
        ["pace--x"], "execute", "Pace")
    jump = infer(ranker, env, task, k=3, named="Jump Forward")
    assert ([r.skill for r in jump.ranked], jump.mode, jump.kind) == (
        ["jump_forward--x", "own--x"], "compose", "jump")
    crawl = infer(ranker, env, task, k=3, kind="locomotion", named="Crawl")
    assert ([r.skill for r in crawl.ranked], crawl.task) == (
        ["forward_right--x", "pace--x"], None)


def test_infer_ranks_with_both_factors(trained):
    graph, held = trained
    k = [s.id for s in held.skills].index("sidestep_left--ice_surface")
    env = EnvQuery(friction=held.env[k, 0, 0], flatness=held.env[k, 0, 1],
                   slope_rad=held.env[k, 0, 2])
    result = graph.infer(env, TaskQuery.from_array(held.task[k, 0]), k=3)
    top = result.ranked[0]
    assert top.skill == "sidestep_left--ice_surface"
    assert top.score == pytest.approx(top.score_task * top.score_env)
    assert [r.score for r in result.ranked] == sorted([r.score for r in result.ranked],
                                                      reverse=True)


def copy_of(graph: TrainedGraph) -> TrainedGraph:
    model = GraphEmbedding(graph.model.n_skills, graph.config.embedding)
    model.load_state_dict(graph.model.state_dict())
    return TrainedGraph(graph.contexts, model, graph.scale, graph.config)


def own_hits(graph: TrainedGraph, held: GraphContexts) -> float:
    """Share of a skill's held-out pairs for which it is ranked first."""
    hits = [graph.infer(EnvQuery(friction=e[0], flatness=e[1], slope_rad=e[2]),
                        TaskQuery.from_array(t), k=1).ranked[0].skill == held.skills[0].id
            for e, t in zip(held.env[0], held.task[0], strict=True)]
    return float(np.mean(hits))


@pytest.mark.parametrize(("env", "task", "fine_tune_steps", "share"), [
    ("Grassland", "Backward Walking", 0, 0.9),  # a new task on a known class: the vector
    # a new class, then a brief fine-tune; its instances of flatness < 0.6 are near-ties
    # with Grassland and Indoor Floor (2 of the 10 held out)
    ("Grass and Sand", "Sidestep Left", 300, 0.8),
])
def test_a_grown_skill_is_found_first_for_its_own_contexts(trained, env, task,
                                                           fine_tune_steps, share):
    graph = copy_of(trained[0])
    train, held = synthetic(envs=(env,), tasks=(task,), m=40, seed=5).split(0.25, seed=2)
    before = {k: v.clone() for k, v in graph.model.state_dict().items()}
    graph.grow(train.skills[0], train.env[0], train.task[0], fine_tune_steps=fine_tune_steps)
    if not fine_tune_steps:  # the others, encoders and relations are untouched
        after = graph.model.state_dict()
        assert torch.equal(after["skills"][:-1], before["skills"])
        assert all(torch.equal(after[k], v) for k, v in before.items() if k != "skills")
    assert graph.model.n_skills == len(graph.contexts.skills) == 10
    assert own_hits(graph, held) >= share
    with pytest.raises(ValueError, match="already"):
        graph.grow(train.skills[0], train.env[0], train.task[0])


def test_a_refit_skill_moves_alone(trained):
    graph = copy_of(trained[0])
    info = graph.contexts.skills[3]
    renewed, held = synthetic(envs=(info.env_class,), tasks=(info.task,), m=40,
                              seed=11).split(0.25, seed=2)
    before = {k: v.clone() for k, v in graph.model.state_dict().items()}
    nodes = graph.structure.graph.number_of_nodes()
    graph.refit(info.id, renewed.env[0], renewed.task[0])
    after = graph.model.state_dict()
    others = torch.arange(graph.model.n_skills) != 3
    assert torch.equal(after["skills"][others], before["skills"][others])
    assert not torch.equal(after["skills"][3], before["skills"][3])
    # encoders, normals and translations exactly as they were: other skills score the same
    assert all(torch.equal(after[k], v) for k, v in before.items() if k != "skills")
    assert np.array_equal(graph.contexts.env[3], renewed.env[0])
    assert not np.array_equal(trained[0].contexts.env[3], renewed.env[0])  # a copy changed
    assert graph.structure.graph.number_of_nodes() == nodes
    assert own_hits(graph, held) >= 0.9
    with pytest.raises(ValueError, match="not in the graph"):
        graph.refit("no_such_skill", renewed.env[0], renewed.task[0])


def test_sbm_scores_one_at_a_skills_centroid():
    ctx = synthetic(m=10)
    sbm = SimilarityRanker(ctx)
    centroid_env = ctx.env[4].mean(0, keepdims=True)
    centroid_task = ctx.task[4].mean(0, keepdims=True)
    s_env, s_task = sbm.scores(centroid_env, centroid_task)
    assert s_env[0, 4] == pytest.approx(1.0) and s_task[0, 4] == pytest.approx(1.0)
    assert s_env.max() <= 1.0 and s_env.min() >= math.exp(-3.0)


def test_sbm_normalises_by_the_largest_context_to_centroid_distance():
    from rsg.graph.inference import _largest_distance

    # contexts of two skills, centroids (0, 0) and (1, 1): the farthest pair is the context
    # (4, 5) of the second skill and the first's centroid, sqrt(16 + 25)
    values = np.array([[[-1.0, 0.0], [1.0, 0.0]], [[-2.0, -3.0], [4.0, 5.0]]])
    assert _largest_distance(values, values.mean(axis=1)) == pytest.approx(math.sqrt(41.0))


def test_context_scale_and_task_query_validation():
    scale = ContextScale.fit(np.array([[0.5, 10.0, -0.2], [1.0, 5.0, 0.1]]),
                             constant_profile(0.6, 0.0, 2.0)[None])
    assert scale.env_max == (1.0, 10.0, 0.2)
    assert scale.speed_max == pytest.approx(0.6) and scale.yaw_rate_max == 2.0
    assert scale.task(constant_profile(0.6, 0.0, 2.0)).shape == (77,)
    with pytest.raises(ValueError, match="11 rows of 7"):
        TaskQuery(profile=((0.0,) * 7,) * 10)
    with pytest.raises(ValueError, match="finite"):
        TaskQuery.from_array(np.full((11, 7), np.nan))


def test_structure_counts_and_export(tmp_path):
    ctx = synthetic(m=5)
    structure = SkillGraph.from_contexts(ctx)
    counts = structure.counts()
    assert counts["skills_per_env_class"] == {e: 3 for e in ENVS}
    assert counts["env_nodes_per_class"]["Grassland"] == 15
    assert counts["facts_per_relation"] == {"env_to_skill": 45, "task_to_skill": 45}
    structure.export(tmp_path / "g.graphml")
    structure.export(tmp_path / "g.json")
    assert len(json.loads((tmp_path / "g.json").read_text())["nodes"]) == 9 + 90


def test_query_and_train_from_the_command_line(tmp_path, capsys):
    ctx = synthetic(envs=("Indoor Floor", "Grassland"), tasks=("Forward Walking", "Crawl"),
                    m=20)
    library = SkillLibrary(tmp_path)
    for k, info in enumerate(ctx.skills):
        skill = make_skill(info.task, info.env_class)
        library.add(skill, {"env_contexts": ctx.env[k].astype(np.float32),
                            "task_contexts": ctx.task[k].astype(np.float32)})
    assert main(["train", "graph", "--path", str(tmp_path), "--steps", "600"]) == 0
    capsys.readouterr()
    assert main(["query", "--path", str(tmp_path), "--env", "Grassland", "--task", "Crawl",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["ranked"][0]["skill"] == "crawl--grassland"
    assert {r["task"] for r in result["ranked"]} == {"Crawl"}  # a named task ranks its own
    # first by a margin, not by rounding another CPU could flip (600 steps: with 300 and the
    # nearest of 4 environment soft heads, Forward Walking ranked first)
    assert result["ranked"][0]["score"] - result["ranked"][1]["score"] >= 0.1
    # the mode by the thresholds saved with the graph, unless both are given
    saved = json.loads((tmp_path / "graph" / "graph.json").read_text())["thresholds"]
    top = result["ranked"][0]["score"]
    assert result["mode"] == ("execute" if top >= saved[0] else
                              "compose" if top >= saved[1] else "finetune")
    query = ["query", "--path", str(tmp_path), "--env", "Grassland", "--task", "Crawl"]
    assert main([*query, "--execute", "1.0", "--compose", "0.0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mode"] == "compose"
    assert main(query) == 0
    assert capsys.readouterr().out.startswith("ranked among the skills of Crawl\n")
    assert main([*query, "--execute", "0.5"]) == 2
    assert "give both --execute and --compose" in capsys.readouterr().err
    assert main(["query", "--path", str(tmp_path), "--env", "Lava", "--task", "Crawl"]) == 2
    assert "unknown environment class" in capsys.readouterr().err
    assert main(["graph", "info", "--path", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["skills_per_task"] == {"Forward Walking": 2,
                                                                       "Crawl": 2}
    out = tmp_path / "export" / "g.graphml"
    assert main(["graph", "export", "--path", str(tmp_path), "--out", str(out)]) == 0
    import networkx as nx

    exported = nx.read_graphml(out)
    assert sorted(exported.nodes) == sorted(
        [f"skill:{s.id}" for s in ctx.skills] + ["class:Indoor Floor", "class:Grassland",
                                                 "task:Forward Walking", "task:Crawl"])
    edge = exported.edges["skill:crawl--grassland", "class:Grassland"]
    # the edge's score is the S_env the query above ranked with (Grassland's midpoint)
    assert edge["relation"] == "in_environment"
    assert edge["score"] == pytest.approx(result["ranked"][0]["score_env"], abs=1e-6)
    assert exported.nodes["class:Grassland"]["friction_min"] == ENV_CLASSES["Grassland"].friction[0]
    arrays = np.load(out.with_suffix(".contexts.npz"), allow_pickle=False)
    ids = [s.id for s in ctx.skills]
    assert sorted(arrays["skill"]) == sorted(ids)
    for row, sid in enumerate(arrays["skill"]):  # in the library's order
        np.testing.assert_allclose(arrays["task"][row], ctx.task[ids.index(sid)].astype(np.float32))
    assert main(["graph", "export", "--path", str(tmp_path), "--out", "g.csv"]) == 2


def test_refit_from_the_command_line_keeps_every_other_vector(tmp_path, capsys):
    ctx = synthetic(envs=("Indoor Floor", "Grassland"), tasks=("Forward Walking", "Crawl"),
                    m=20)
    library = SkillLibrary(tmp_path)
    for k, info in enumerate(ctx.skills):
        library.add(make_skill(info.task, info.env_class),
                    {"env_contexts": ctx.env[k].astype(np.float32),
                     "task_contexts": ctx.task[k].astype(np.float32)})
    assert main(["train", "graph", "--path", str(tmp_path), "--steps", "200"]) == 0
    before = TrainedGraph.load(tmp_path, GraphContexts.from_library(library))
    rebuilt = "crawl--grassland"  # new contexts for one skill, as a rebuild records them
    renewed = synthetic(envs=("Grassland",), tasks=("Crawl",), m=20, seed=3)
    library.add(library.load(rebuilt), {"env_contexts": renewed.env[0].astype(np.float32),
                                        "task_contexts": renewed.task[0].astype(np.float32)})
    assert main(["train", "graph", "--path", str(tmp_path), "--refit", rebuilt]) == 0
    after = TrainedGraph.load(tmp_path, GraphContexts.from_library(SkillLibrary(tmp_path)))
    ids = [s.id for s in after.contexts.skills]
    assert ids == [s.id for s in before.contexts.skills]
    moved = [i for i in ids if not torch.equal(after.model.skills[ids.index(i)],
                                               before.model.skills[ids.index(i)])]
    assert moved == [rebuilt]
    capsys.readouterr()
    assert main(["train", "graph", "--path", str(tmp_path), "--refit", "no_such_skill"]) == 2
    assert "no skill no_such_skill" in capsys.readouterr().err


def test_an_older_graphs_settings_load_and_unknown_ones_are_named():
    """A graph saved with one soft weight weights both relations by it; JSON lists are the
    embedding's tuples again; a setting this version does not know is named."""
    saved = json.loads(json.dumps(TrainConfig().to_dict()))
    embedding = saved.pop("embedding")
    del saved["soft_weight_env"], saved["soft_weight_task"]
    config = TrainConfig.from_saved({**saved, "soft_weight": 3.0}, embedding)
    assert (config.soft_weight_env, config.soft_weight_task) == (3.0, 3.0)
    assert config.embedding == EmbeddingConfig()
    with pytest.raises(ValueError, match="unknown training settings: colour, width"):
        TrainConfig.from_saved({**saved, "colour": 1}, {**embedding, "width": 2})
