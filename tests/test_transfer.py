"""Cross-class selection: the margins a candidate must clear, a skill that adopts a
clearly better policy of another class, keeping its identity and environment contexts, and
verdicts that go stale when a policy they judged changes."""

import json

import numpy as np

from rsg.skills.collect import make_skill
from rsg.skills.gait import DEFAULT_PARAMS
from rsg.skills.library import SkillLibrary
from rsg.skills.transfer import (
    TRANSFER_FILE,
    Judged,
    TransferConfig,
    Verdict,
    adoptions_due,
    candidate_ids,
    choose,
    clearly_better,
    is_stale,
    transfer,
)
from rsg.skills.tune import TuneConfig
from sim.terrain import get_env_class


def judged(source: str, falls: int, error: float = 0.0, fitness: float = 0.0,
           task: str = "") -> Judged:
    return Judged(source=source, falls=falls, error=error, fitness=fitness, task=task)


def test_a_candidate_must_clear_a_margin():
    own = judged("own", falls=1, error=0.30, fitness=10.0)
    # one fall fewer (5 instances) with no worse tracking: better
    assert clearly_better(own, judged("a", 0, error=0.30), locomotion=True)
    # one fall fewer but tracking worse than own's 0.30 and than the tolerance 0.15: not
    assert not clearly_better(own, judged("b", 0, error=0.31), locomotion=True)
    # as many falls: a gait needs an error lower by 0.05 (0.30 - 0.05 = 0.25)
    assert clearly_better(own, judged("c", 1, error=0.24), locomotion=True)
    assert not clearly_better(own, judged("d", 1, error=0.26), locomotion=True)
    # more falls never
    assert not clearly_better(own, judged("e", 2, error=0.0, fitness=99.0), locomotion=True)
    # a motion needs 10 % more of its objective: 10.0 * 1.1 = 11.0
    assert clearly_better(own, judged("f", 1, fitness=11.5), locomotion=False)
    assert not clearly_better(own, judged("g", 1, fitness=10.5), locomotion=False)


def test_choose_keeps_its_own_unless_one_is_clearly_better():
    own = judged("own", falls=0, error=0.10, fitness=5.0)
    assert choose([own, judged("a", 0, error=0.08), judged("b", 0, error=0.12)],
                  locomotion=True) is None
    # of the two clearly better ones, the held-out choice: both within tolerance, more return
    pick = choose([judged("own", 2, error=0.4), judged("a", 0, error=0.10, fitness=3.0),
                   judged("b", 0, error=0.12, fitness=4.0)], locomotion=True)
    assert pick == "b"


def test_a_jump_is_judged_by_its_travel_score_which_charges_its_falls():
    """Jump Right on Grassland Slope Downhill: its own policy 0.560 with no fall in 20, Jump
    Left's mirrored 0.697 with one (the score charges it -2 / 20 = -0.1 already)."""
    own = judged("own", falls=0, fitness=0.560)
    mirror = judged("mirror:left", falls=1, fitness=0.697)
    assert not clearly_better(own, mirror, locomotion=False)  # falls first
    assert clearly_better(own, mirror, locomotion=False, falls_charged=True)
    # 10 % more is 0.616: not enough at 0.61; two falls more never
    assert not clearly_better(own, judged("a", 0, fitness=0.61), False, falls_charged=True)
    assert not clearly_better(own, judged("b", 2, fitness=1.5), False, falls_charged=True)
    # fewer falls alone do not make it better: its score must be higher too
    assert not clearly_better(judged("own", 3, fitness=0.5), judged("c", 0, fitness=0.5),
                              False, falls_charged=True)
    assert choose([own, mirror], locomotion=False, falls_charged=True) == "mirror:left"


def test_a_policy_of_another_task_must_keep_the_skills_style():
    """Crawl's objective pays for its low trunk: a Forward Walking Slow policy that falls
    less but scores below it does not replace it; one that scores as much does."""
    own = judged("crawl", falls=2, error=0.10, fitness=20.0, task="Crawl")
    assert not clearly_better(own, judged("fws", 0, error=0.10, fitness=19.0,
                                          task="Forward Walking Slow"), locomotion=True)
    assert clearly_better(own, judged("fws", 0, error=0.10, fitness=20.0,
                                      task="Forward Walking Slow"), locomotion=True)
    # of its own task, the objective only breaks ties of falls
    assert clearly_better(own, judged("c", 0, error=0.10, fitness=1.0, task="Crawl"),
                          locomotion=True)


def test_the_candidates_are_the_task_everywhere_and_the_commands_tasks_on_the_class(tmp_path):
    library = SkillLibrary(tmp_path)
    for task, env_class in (("Forward Walking", "Grassland"), ("Forward Walking", "Ice Surface"),
                            ("Forward Mass", "Grassland"), ("Forward Mass", "Ice Surface"),
                            ("Forward Walking Fast", "Grassland"), ("Crawl", "Grassland")):
        _skill_with_contexts(library, env_class, list(DEFAULT_PARAMS), task)
    # Forward Mass of Ice Surface: another task of the command, but another class too
    assert candidate_ids(library, "forward_walking--grassland") == [
        "forward_walking--grassland", "forward_mass--grassland", "forward_walking--ice_surface"]
    assert candidate_ids(library, "crawl--grassland") == ["crawl--grassland"]


def _skill_with_contexts(library: SkillLibrary, env_class: str, params: list[float],
                         task: str = "Forward Walking") -> None:
    skill = make_skill(task, env_class, params)
    rng = np.random.default_rng(0)
    env = np.array([[p.friction, p.flatness, p.slope_rad]
                    for p in (get_env_class(env_class).sample(rng) for _ in range(4))])
    library.add(skill, {"env_contexts": env.astype(np.float32),
                        "task_contexts": np.zeros((4, 11, 7), dtype=np.float32)})


def test_a_skill_adopts_a_clearly_better_policy_and_keeps_its_identity(tmp_path):
    library = SkillLibrary(tmp_path)
    _skill_with_contexts(library, "Indoor Floor", list(DEFAULT_PARAMS))
    _skill_with_contexts(library, "Grassland", [0.0] * len(DEFAULT_PARAMS))  # crouched, slow
    env_before = library.arrays("forward_walking--grassland")["env_contexts"]
    config = TransferConfig(instances=2, episode_s=3.0, workers=1)
    verdicts = transfer(library, config)

    grass = verdicts["forward_walking--grassland"]
    assert [c.source for c in grass.candidates] == ["forward_walking--grassland",
                                                    "forward_walking--indoor_floor"]
    own, other = grass.candidates
    assert other.error < own.error - 0.05, (own, other)
    assert grass.adopt == "forward_walking--indoor_floor"
    assert verdicts["forward_walking--indoor_floor"].adopt is None

    library = SkillLibrary(tmp_path)
    meta = library.record("forward_walking--grassland").meta
    assert meta.adopted_from == "forward_walking--indoor_floor"
    assert meta.env_class == "Grassland" and meta.id == "forward_walking--grassland"
    assert np.allclose(meta.params, DEFAULT_PARAMS)
    arrays = library.arrays("forward_walking--grassland")
    assert np.array_equal(arrays["env_contexts"], env_before)
    assert arrays["task_contexts"].shape == (4, 11, 7)
    assert arrays["task_contexts"][:, :, 0].mean() > 0.1  # recorded anew: it walks forward
    assert len(json.loads((tmp_path / TRANSFER_FILE).read_text())) == 2

    manifest = (tmp_path / "manifest.json").read_text()
    # the adoption changed a policy both verdicts judged: both stale, so judged again, and
    # now the two skills hold one policy, neither clearly better than the other
    assert all(is_stale(v, library) for v in verdicts.values())
    again = transfer(library, config)
    assert {sid: v.adopt for sid, v in again.items()} == {
        "forward_walking--grassland": None, "forward_walking--indoor_floor": None}
    assert not any(is_stale(v, library) for v in again.values())
    assert (tmp_path / "manifest.json").read_text() == manifest
    # named, a skill is judged again (after a rebuild), an adopted one too: its policy is
    # now the floor's, which is not clearly better than itself, so it keeps it
    (tmp_path / TRANSFER_FILE).unlink()
    again = transfer(library, config, ids=["forward_walking--indoor_floor",
                                           "forward_walking--grassland"])
    assert sorted(again) == ["forward_walking--grassland", "forward_walking--indoor_floor"]
    assert [v.adopt for v in again.values()] == [None, None]
    own, floor = again["forward_walking--grassland"].candidates
    assert (own.falls, own.error) == (floor.falls, floor.error)  # one policy, one seed
    assert (tmp_path / "manifest.json").read_text() == manifest


def test_the_hard_classes_are_judged_on_more_instances():
    config, gait = TransferConfig(), TuneConfig()
    assert [config.instances_on(c, gait) for c in ("DownStairs", "Grass and Pebble",
                                                   "Indoor Floor", "Marble Slope Uphill")
            ] == [20, 20, 5, 5]
    # a directional jump everywhere
    assert config.instances_on("Indoor Floor", TuneConfig(fitness="jump_travel")) == 40


def test_a_sideways_jump_is_judged_on_its_whole_tuning_episode():
    from rsg.skills.budgets import BuildConfig, budget

    config, build = TransferConfig(), BuildConfig()
    episode = {name: config.episode_on(budget(name, "Grassland", True, build).tune)
               for name in ("Forward Walking", "Jump Forward", "Jump Left", "Jump Right",
                            "Standup")}
    # 6 s for a 10 s gait, a forward jump's 5 s, the sideways jumps' 10 s, a stand-up's 5 s
    assert episode == {"Forward Walking": 6.0, "Jump Forward": 5.0, "Jump Left": 10.0,
                       "Jump Right": 10.0, "Standup": 5.0}


def test_a_motion_with_fewer_falls_must_keep_its_objective():
    """Jumps' travel score already pays -2 a fall: one fall fewer and a lower score is worse."""
    own = judged("own", falls=1, fitness=0.49)
    assert not clearly_better(own, judged("a", 0, fitness=0.24), locomotion=False)
    assert clearly_better(own, judged("b", 0, fitness=0.49), locomotion=False)


def test_a_policy_is_adopted_as_judged_and_not_from_a_candidate_adopting_another(tmp_path):
    library = SkillLibrary(tmp_path)
    for env_class, value in (("Indoor Floor", 0.5), ("Grassland", 0.0), ("Ice Surface", 1.0)):
        _skill_with_contexts(library, env_class, [value] * len(DEFAULT_PARAMS))
    floor, grass, ice = (f"forward_walking--{c}" for c in ("indoor_floor", "grassland",
                                                            "ice_surface"))

    def fresh(sid: str, adopt: str | None) -> Verdict:
        candidates = [sid, *sorted({floor, grass, ice} - {sid})]
        return Verdict(skill=sid, adopt=adopt, candidates=[
            Judged(source=c, policy=library.record(c).policy_fingerprint(), falls=0,
                   error=0.0, fitness=0.0) for c in candidates])

    # grassland would take the floor's policy, but the floor takes the ice's in this run:
    # only the floor adopts; grassland's verdict is then stale and judged again next run
    verdicts = {floor: fresh(floor, ice), grass: fresh(grass, floor), ice: fresh(ice, None)}
    assert adoptions_due(verdicts, library) == [(floor, ice)]
    # a verdict judged on other policies (no fingerprint: a file from before them) is stale
    # and adopts nothing; one that adopts what the skill holds already has nothing to do
    legacy = fresh(grass, floor).model_copy(update={"candidates": [
        c.model_copy(update={"policy": ""}) for c in fresh(grass, floor).candidates]})
    assert is_stale(legacy, library) and not is_stale(fresh(grass, floor), library)
    assert adoptions_due({grass: legacy, ice: fresh(ice, None)}, library) == []
    assert adoptions_due({grass: fresh(grass, grass)}, library) == []


def test_a_sideways_jump_may_adopt_the_other_ways_policy_mirrored(tmp_path):
    from rsg.adapt.composite import CompositePolicy
    from rsg.skills.motion import JUMP_STARTS, mirrored_jump
    from rsg.skills.transfer import MIRROR, adopted, candidate_record

    library = SkillLibrary(tmp_path)
    left = list(JUMP_STARTS["Jump Left"])
    _skill_with_contexts(library, "Indoor Floor", left, task="Jump Left")
    _skill_with_contexts(library, "Grassland", list(JUMP_STARTS["Jump Right"]), task="Jump Right")
    _skill_with_contexts(library, "Indoor Floor", list(JUMP_STARTS["Jump Right"]),
                         task="Jump Right")
    assert candidate_ids(library, "jump_right--grassland") == [
        "jump_right--grassland", "jump_right--indoor_floor", MIRROR + "jump_left--indoor_floor"]
    # a grown composite of the other way is no mirror candidate: only structured jumps are
    grown = CompositePolicy([library.load("jump_right--indoor_floor")], [1.0])
    grown.named("jump_right--grown", "Jump Right", "Indoor Floor", train_return=1.0)
    library.add(grown)
    assert candidate_ids(library, "jump_left--indoor_floor") == [
        "jump_left--indoor_floor", MIRROR + "jump_right--grassland",
        MIRROR + "jump_right--indoor_floor"]
    mirror = candidate_record(library, MIRROR + "jump_left--indoor_floor")
    assert mirror.meta.task == "Jump Right" and mirror.meta.params == mirrored_jump(left)
    assert mirror.policy_fingerprint() != library.record("jump_left--indoor_floor"
                                                         ).policy_fingerprint()

    skill, extra = adopted(str(tmp_path), "jump_right--grassland",
                           MIRROR + "jump_left--indoor_floor")
    library.add(skill, extra)
    meta = library.record("jump_right--grassland").meta
    assert (meta.id, meta.task, meta.env_class) == ("jump_right--grassland", "Jump Right",
                                                    "Grassland")
    assert meta.adopted_from == MIRROR + "jump_left--indoor_floor"
    loaded = library.load("jump_right--grassland")
    np.testing.assert_allclose(loaded.params01.numpy(), mirrored_jump(left))
    assert meta.params == mirrored_jump(left)
    # it now holds the policy judged as the mirror's
    assert (library.record("jump_right--grassland").policy_fingerprint()
            == mirror.policy_fingerprint())
