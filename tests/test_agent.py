"""The agent loop end to end on a short course: a stubbed LLM that fails (offline fallback);
fake Gemini intents and a fake terrain model driving the skills chosen per segment, a mode
switch and a recovery; stalls, steering, fall causes and the perception hand-over."""

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
import torch
from test_adapt import TINY_SKILLS, assert_clear_ranking, tiny_graph

from agent.intents import parse_command
from agent.loop import Agent, AgentConfig
from agent.steering import steered_command
from perception.errors import ModelUnavailable
from perception.fake import ScriptedTerrainModel
from perception.offline import OfflineTerrainModel
from rsg.adapt.realize import PolicyRealizer
from rsg.cli import main
from rsg.contexts import EnvQuery
from rsg.graph.inference import Thresholds, env_scores
from rsg.skills.collect import make_skill
from sim.course import Course, Segment
from sim.terrain import ENV_CLASSES

COURSE = Course(name="short", width_m=4.0, spawn_x_m=1.0, segments=[
    Segment(env_class="Indoor Floor", length_m=3.5),
    Segment(env_class="Marble Slope Uphill", length_m=4.0, friction=0.9, flatness=2.4,
            slope_rad=0.18)])


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    root = tmp_path_factory.mktemp("lib")
    graph, library = tiny_graph(root)
    assert_clear_ranking(graph, "Indoor Floor", "Forward Walking", "forward_walking--indoor_floor")
    assert_clear_ranking(graph, "Marble Slope Uphill", "Forward Walking",
                         "forward_walking--marble_slope_uphill")
    library.add(make_skill("Standup", "Indoor Floor"))
    library.add(make_skill("Backward Walking", "Indoor Floor"))
    from rsg.graph.data import GraphContexts

    graph.save(root)
    return graph, library, GraphContexts


def test_the_loop_falls_back_perceives_chooses_and_recovers(small, tmp_path):
    graph, library, _ = small
    llm = ScriptedTerrainModel([ModelUnavailable("fake timeout")])
    config = AgentConfig(max_sim_s=9.0, video=True, pushes=False,
                         thresholds=Thresholds(execute=0.0, compose=0.0))
    agent = Agent(graph, library, llm, config, fallback=OfflineTerrainModel())
    summary = agent.run(parse_command("walk forward").intents, COURSE, seed=0, out=tmp_path,
                        knock_at_s=3.0, until_end=True)
    log = [json.loads(line) for line in (tmp_path / "decisions.jsonl").read_text().splitlines()]
    queries = [r for r in log if r["event"] == "query"]
    assert queries[0]["segment"] == "Indoor Floor"
    assert queries[0]["query"]["env_class"] == "Indoor Floor"
    assert queries[0]["query"]["source"] == "offline"  # the failing LLM fell back
    assert queries[0]["skill"] == "forward_walking--indoor_floor"
    # the tiny library's two Forward Walking skills: a named task ranks its own
    assert [r["task"] for r in queries[0]["top3"]] == ["Forward Walking"] * 2
    assert {"score_task", "score_env"} <= set(queries[0]["top3"][0])
    assert llm.calls and summary["perception_failures"] == len(llm.calls)
    assert summary["distance_m"] > 1.0  # it walked
    events = [r["event"] for r in log]
    assert "knock" in events and "fall" in events
    fall = next(r for r in log if r["event"] == "fall")
    assert fall["skill"] == "standup--indoor_floor" and fall["mode"] == "recover"
    after = events[events.index("fall"):]
    assert after[1] in ("recovered", "recovery_retry") and "query" in after  # it resumed
    # the knock's fall is the first; a stumble later on the marble may add one
    assert summary["falls"] >= 1 and summary["recoveries"] >= (after[1] == "recovered")
    video = cv2.VideoCapture(str(tmp_path / "run.mp4"))  # plays in real time
    assert video.get(cv2.CAP_PROP_FPS) == pytest.approx(12.5)
    frames = video.get(cv2.CAP_PROP_FRAME_COUNT)
    assert frames == pytest.approx(summary["sim_s"] * 12.5, abs=2)
    assert json.loads((tmp_path / "summary.json").read_text()) == summary


def test_a_garbage_command_exits_2_and_writes_nothing(small, tmp_path, capsys):
    assert main(["run", "zorg blarp", "--path", "/nonexistent", "--out",
                 str(tmp_path / "out")]) == 2
    assert "did not understand 'zorg', 'blarp'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_compose_mode_builds_and_caches_a_composite(small):
    graph, library, _ = small
    config = AgentConfig(max_sim_s=1.0, video=False, pushes=False, compose_evaluations=2,
                         compose_episode_s=0.3, thresholds=Thresholds(execute=1.0,
                                                                      compose=0.0))
    agent = unchecked(Agent(graph, library, OfflineTerrainModel(), config))
    summary = agent.run(parse_command("walk forward").intents, COURSE, seed=1)
    assert summary["modes_used"] == ["compose"]
    assert summary["skills_used"][0].startswith("composite(")
    assert agent.realizer.n_composed == 1 and np.isfinite(summary["distance_m"])
    # checked on the task's measure against the first skill alone: 0.3 s episodes end
    # before the first second a gait's tracking is judged after, both score 0, and the
    # first skill acts alone
    agent = Agent(graph, library, OfflineTerrainModel(), config)
    summary = agent.run(parse_command("walk forward").intents, COURSE, seed=1)
    assert summary["modes_used"] == ["compose"] and agent.realizer.n_composed == 1
    assert summary["skills_used"][0] == "forward_walking--indoor_floor"


def unchecked(agent: Agent) -> Agent:
    """``agent`` with composites acting as BO left them, not checked against their skills
    alone (``RealizeConfig.check_episodes`` 0)."""
    agent.realizer = PolicyRealizer(agent.library, replace(agent.realizer.config,
                                                           check_episodes=0))
    return agent


def test_a_stalled_composite_hands_over_to_the_next_ranked_skills(small, tmp_path):
    graph, library, _ = small
    config = AgentConfig(max_sim_s=2.5, video=False, pushes=False, compose_evaluations=2,
                         compose_episode_s=0.3, stall_s=1.0, stall_progress_m=100.0,
                         thresholds=Thresholds(execute=1.0, compose=0.0), k=2)
    unchecked(Agent(graph, library, OfflineTerrainModel(), config)).run(
        parse_command("walk forward").intents, COURSE, seed=1, out=tmp_path)
    log = [json.loads(line) for line in (tmp_path / "decisions.jsonl").read_text().splitlines()]
    stall = next(k for k, r in enumerate(log) if r.get("event") == "stall")
    first = log[stall - 1]
    assert first["event"] == "query" and first["mode"] == "compose"
    assert len(first["weights"]) == 2 and sum(first["weights"]) == pytest.approx(1.0, abs=2e-3)
    assert log[stall]["skill"] == first["skill"] and log[stall]["parts"] == first["parts"]
    assert len(first["parts"]) == 2  # stalled once the 1 s window (less 0.1 s) has passed
    assert log[stall]["t_s"] == pytest.approx(0.9, abs=0.03)
    # three locomotion skills in the graph (the two jumps are not ranked for a walk): the one
    # not tried acts alone
    after = log[stall + 1]
    assert after["event"] == "query" and after["mode"] == "execute"
    assert len(after["parts"]) == 1 and not set(after["parts"]) & set(first["parts"])


def test_a_second_stall_at_the_same_place_backs_off_before_the_next_skills(tmp_path):
    from agent.loop import BACK_OFF_S

    # three jumps for a jump intent: two stall (jumps stay about in place), the third is left
    graph, library = tiny_graph(tmp_path / "lib", (*TINY_SKILLS, ("Jump Left", "Indoor Floor")))
    library.add(make_skill("Backward Walking", "Indoor Floor"))
    # every 0.5 s window counts as a stall: the second comes within 0.5 m of the first
    config = AgentConfig(max_sim_s=3.0, video=False, pushes=False, stall_s=0.5,
                         stall_progress_m=100.0, thresholds=Thresholds(execute=0.0,
                                                                       compose=0.0))
    summary = Agent(graph, library, OfflineTerrainModel(), config).run(
        parse_command("jump forward for 3 s").intents, COURSE, seed=1, out=tmp_path)
    log = [json.loads(line) for line in (tmp_path / "decisions.jsonl").read_text().splitlines()]
    stalls = [r for r in log if r["event"] == "stall"]
    assert [r["again"] for r in stalls[:2]] == [False, True]
    k = log.index(stalls[1])
    back = log[k + 1]
    assert back["event"] == "back_off" and back["skill"] == "backward_walking--indoor_floor"
    after = log[k + 2]  # the next-ranked skills re-approach once the back-off is over
    assert after["event"] == "query" and after["t_s"] == pytest.approx(
        back["t_s"] + BACK_OFF_S, abs=0.03)
    assert after["x_m"] < back["x_m"]  # it walked back
    assert not set(after["parts"]) & set(stalls[0]["parts"] + stalls[1]["parts"])
    assert summary["stalls"] >= 2


def test_a_straight_intent_steers_walking_skills_and_leaves_others_alone():
    forward_right = torch.tensor([0.4, -0.3, 0.5], dtype=torch.float64)
    straight, turning = (0.5, 0.0, 0.0), (0.5, 0.0, 0.8)
    # 0.2 rad off: yaw rate 1.5 x -0.2, forward speed 0.4 cos(0.2) = 0.392
    torch.testing.assert_close(steered_command(forward_right, straight, -0.2),
                               torch.tensor([0.392, 0.0, -0.3], dtype=torch.float64), atol=1e-3,
                               rtol=0)
    # facing away (2.5 rad off): turn on the spot at the largest correction
    torch.testing.assert_close(steered_command(forward_right, straight, 2.5),
                               torch.tensor([0.0, 0.0, 0.8], dtype=torch.float64))
    for base, intent in ((forward_right, turning), (-forward_right, straight)):
        torch.testing.assert_close(steered_command(base, intent, -0.2), base)
    assert forward_right[1] == -0.3  # the skill's own command is not changed in place


def test_a_stalled_named_task_with_nothing_else_that_answers_asks_its_kind():
    """Forward Walking's own skills first; once the stair walk (0.92) stalled and the next
    of the task scores 0.5, under the compose threshold 0.6, the kind's ranking, where
    Forward Noise of the stairs (0.91) is next; with a walk of the task at 0.7 left, the
    task's own."""
    from agent.run_state import RunState
    from rsg.graph.inference import Inference, RankedSkill

    def ranked(*scores: tuple[str, float]) -> Inference:
        return Inference(ranked=[RankedSkill(skill=s, task=s.split("--")[0], env_class="X",
                                             score=v, score_task=1.0, score_env=v)
                                 for s, v in scores], mode="execute")

    class Graph:
        def __init__(self, second: float) -> None:
            self.second = second

        def infer(self, env, profile, k, thresholds, kind, named=None):
            if named == "Forward Walking":
                return ranked(("forward_walking--upstairs", 0.92),
                              ("forward_walking--marble", self.second))
            return ranked(("forward_walking--upstairs", 0.92),
                          ("forward_noise--upstairs", 0.91))

    run = RunState(parse_command("walk forward").intents, False, FLOOR)
    profile, thresholds = None, Thresholds(0.8, 0.6)
    first = run.ask(Graph(0.5), profile, 5, thresholds)
    assert first.ranked[1].skill == "forward_walking--marble"  # nothing stalled yet
    run.skip = {"forward_walking--upstairs"}
    assert run.ask(Graph(0.5), profile, 5, thresholds).ranked[1].skill == (
        "forward_noise--upstairs")
    assert run.ask(Graph(0.7), profile, 5, thresholds).ranked[1].skill == (
        "forward_walking--marble")


def test_new_terrain_seen_twice_gives_stalled_skills_another_chance():
    from agent.run_state import RunState
    from rsg.contexts import EnvQuery

    def seen(env_class: str, slope_rad: float = 0.0) -> EnvQuery:
        return EnvQuery(env_class=env_class, friction=0.75, flatness=0.0, slope_rad=slope_rad)

    run = RunState(parse_command("walk forward").intents, False, seen("Indoor Floor"))
    run.skip = {"forward_walking--indoor_floor"}
    run.perceived(seen("Ice Surface"), 1, 2.0)  # one odd frame: not believed yet
    assert run.env_query.env_class == "Indoor Floor" and run.skip
    run.perceived(seen("Ice Surface"), 1, 2.0)  # the same answer again is not a second look
    assert run.env_query.env_class == "Indoor Floor" and run.skip
    run.perceived(seen("Ice Surface"), 2, 2.0)  # level to level: at once
    assert run.env_query.env_class == "Ice Surface" and not run.skip


def test_the_top_of_the_stairs_is_handed_over_once_the_hind_legs_are_off_them():
    from agent.run_state import HANDOVER_M, RunState
    from rsg.contexts import EnvQuery

    stairs = EnvQuery(env_class="UpStairs", friction=1.3, flatness=8.0, slope_rad=0.3)
    floor = EnvQuery(env_class="Indoor Floor", friction=0.8, flatness=0.0, slope_rad=0.0)
    run = RunState(parse_command("walk forward").intents, False, floor)
    run.perceived(stairs, 1, 7.4)
    run.perceived(stairs, 2, 7.5)  # steeper ground: its skill at once, for the front legs
    assert run.env_query.env_class == "UpStairs"
    run.perceived(floor, 3, 10.8)
    run.perceived(floor, 4, 10.9)  # believed at 10.9, taken over 0.47 m on
    assert pytest.approx(2 * 0.183 + 0.1) == HANDOVER_M
    run.perceived(floor, 5, 11.2)
    run.perceived(None, 5, 10.9 + HANDOVER_M - 0.01)
    assert run.env_query.env_class == "UpStairs"
    run.perceived(None, 5, 10.9 + HANDOVER_M)
    assert run.env_query.env_class == "Indoor Floor" and run.handover is None
    run.perceived(stairs, 6, 12.0)
    run.perceived(stairs, 7, 12.1)
    run.perceived(floor, 8, 12.2)  # the steeper class seen again: the hand-over is called off
    run.perceived(floor, 9, 12.3)
    run.perceived(stairs, 10, 12.4)
    run.perceived(None, 10, 13.0)
    assert run.env_query.env_class == "UpStairs" and run.handover is None


def test_a_robot_reared_up_on_its_hind_legs_counts_as_down():
    import math

    import mujoco

    from agent.falls import FALL_TILT_RAD, fall_cause
    from sim.core import SimConfig
    from sim.env import QuadrupedEnv

    env = QuadrupedEnv(config=SimConfig(pushes=False))
    env.reset(seed=0, options={"course": COURSE})
    env.step(np.zeros(12, dtype=np.float32))
    assert fall_cause(env) is None  # standing at the start
    for pitch, cause in ((FALL_TILT_RAD - 0.15, None), (FALL_TILT_RAD + 0.15, "tilted"),
                         (math.pi - 0.3, "flipped")):
        env.reset(seed=0, options={"course": COURSE})
        env.data.qpos[3:7] = [math.cos(-pitch / 2), 0.0, math.sin(-pitch / 2), 0.0]  # nose up
        env.data.qpos[2] = 0.45  # high enough that no part of the trunk touches the floor
        env.data.qvel[:] = 0.0
        mujoco.mj_forward(env.sim.models[0], env.data)
        env.step(np.zeros(12, dtype=np.float32))
        assert -env.sim.state.projected_gravity[0, 2] == pytest.approx(math.cos(pitch), abs=0.03)
        assert fall_cause(env) == cause
    env.close()


def test_scheduled_perception_hands_each_answer_over_after_its_latency():
    from agent.perception_worker import PerceptionWorker

    answers = ["[Indoor Floor, 0.75, 0, 0]", "[Ice Surface, 0.05, 0, 0]",
               "[Grassland, 0.6, 2, 0]"]
    worker = PerceptionWorker(ScriptedTerrainModel(answers), latency_steps=5)
    try:
        worker.submit([], step=0)
        assert worker.wait_first().env_class == "Indoor Floor"  # the first frame at once
        worker.submit([], step=10)
        worker.submit([], step=12)  # scheduled: queued behind the first, not replacing it
        seen = {step: worker.latest(step).env_class for step in (14, 15, 16, 17, 40)}
    finally:
        worker.close()
    assert seen == {14: "Indoor Floor", 15: "Ice Surface", 16: "Ice Surface",
                    17: "Grassland", 40: "Grassland"}
    assert worker.answers == 3


def test_a_seed_gives_one_run(small, tmp_path):
    graph, library, _ = small
    config = AgentConfig(max_sim_s=3.0, video=False, pushes=True, perception_hz=5.0)
    runs = []
    for k in range(2):
        agent = Agent(graph, library, OfflineTerrainModel(), config)
        summary = agent.run(parse_command("walk forward").intents, COURSE, seed=3,
                            out=tmp_path / str(k))
        runs.append((summary["distance_m"], summary["perception_answers"],
                     (tmp_path / str(k) / "decisions.jsonl").read_text()))
    assert runs[0] == runs[1] and runs[0][1] >= 10  # 5 Hz for 3 s, the first frame too


def test_free_running_perception_answers_the_newest_frame():
    import threading

    from agent.perception_worker import PerceptionWorker

    busy, go_on = threading.Event(), threading.Event()

    class Slow(ScriptedTerrainModel):
        def perceive(self, frames):
            busy.set()
            go_on.wait(5.0)  # busy until the test has queued the later frames
            return super().perceive(frames)

    model = Slow(["[Indoor Floor, 0.75, 0, 0]", "[Ice Surface, 0.05, 0, 0]"])
    worker = PerceptionWorker(model)
    try:
        worker.submit(["first"])
        assert busy.wait(5.0)
        worker.submit(["second"])  # waiting ...
        worker.submit(["third", "frames"])  # ... replaced by this one
        go_on.set()
        for _ in range(250):
            if worker.answers == 2:
                break
            threading.Event().wait(0.02)
    finally:
        worker.close()
    assert worker.latest().env_class == "Ice Surface" and worker.answers == 2
    assert [calls[2] for calls in model.calls] == [1, 2]  # the first frame, then the third


class ColourTerrain:
    """A fake terrain model that answers from what the camera sees, through the real parser:
    the white marble or the brown floor."""

    def perceive(self, frames):
        from perception.parsing import parse_terrain_answer

        bright = frames[-1].rgb[frames[-1].rgb.shape[0] // 2:].mean() > 160
        return parse_terrain_answer("[Marble Slope Uphill, 0.9, 2.4, 0.18]" if bright
                                    else "[Indoor Floor, 0.75, 0, 0]")


def test_fake_llms_drive_the_loop_over_two_segments_with_a_mode_switch_and_a_recovery(
        small, tmp_path):
    from fake_gemini import FakeGemini, Reply

    from agent.llm_intents import LLMIntentModel
    from agent.profiles import intent_profile
    from perception.gemini import GeminiClient
    from perception.llm import LLMConfig
    from perception.parsing import parse_terrain_answer
    from rsg.graph.inference import env_scores

    graph, library, _ = small
    answer = '{"intents": [{"task": "Forward Walking", "text": "walk to the end"}]}'
    with FakeGemini([Reply.text(answer)]) as fake:
        client = GeminiClient(LLMConfig(api_key="k", base_url=fake.url, attempts=1))
        parsed = LLMIntentModel(client).parse("walk to the end of the course")
    assert parsed.source == "llm"
    def top_score(text: str) -> float:  # as the agent asks: the profile meant on that ground
        query = parse_terrain_answer(text)
        profile = intent_profile(parsed.intents[0], graph.contexts,
                                 env_scores(graph.ranker(), query))
        return graph.infer(query, profile).ranked[0].score

    top = {"floor": top_score("[Indoor Floor, 0.75, 0, 0]"),
           "marble": top_score("[Marble Slope Uphill, 0.9, 2.4, 0.18]")}
    # the threshold between them (execute, then compose) with room on both sides
    assert top["floor"] - top["marble"] >= 0.02, top
    config = AgentConfig(max_sim_s=14.0, video=False, pushes=False, compose_evaluations=2,
                         compose_episode_s=0.3, perception_hz=4.0,
                         thresholds=Thresholds(execute=(top["floor"] + top["marble"]) / 2,
                                               compose=0.0))
    # unchecked: with 2 BO evaluations of 0.3 s the check's verdict is noise, and a part
    # that beat the composite may be the floor walk already acting (no switch to compose)
    summary = unchecked(Agent(graph, library, ColourTerrain(), config)).run(
        parsed.intents, COURSE, seed=0, out=tmp_path, knock_at_s=3.0, until_end=True)
    log = [json.loads(line) for line in (tmp_path / "decisions.jsonl").read_text().splitlines()]
    queries = [r for r in log if r["event"] == "query"]
    assert queries[0]["segment"] == "Indoor Floor" and queries[0]["mode"] == "execute"
    assert queries[0]["parts"] == ["forward_walking--indoor_floor"]
    on_marble = next(r for r in queries if r["query"]["env_class"] == "Marble Slope Uphill")
    assert on_marble["mode"] == "compose" and on_marble["x_m"] > 2.0  # seen ahead of x 3.5
    assert on_marble["parts"] == [r["skill"] for r in on_marble["top3"]]  # unchecked
    assert summary["modes_used"] == ["compose", "execute"]
    events = [r["event"] for r in log]
    knock = next(r for r in log if r["event"] == "knock")
    assert knock["x_m"] < 3.5  # knocked over on the floor, where the stand-up is reliable
    assert events.index("knock") < events.index("fall") and summary["recoveries"] >= 1


def test_recovery_tries_another_class_then_a_roll(small, tmp_path):
    from rsg.skills.library import SkillLibrary

    graph, _, _ = small
    library = SkillLibrary(tmp_path)
    for task, cls in (("Standup", "Indoor Floor"), ("Standup", "Grassland"),
                      ("Roll", "Indoor Floor")):
        library.add(make_skill(task, cls))
    agent = Agent(graph, library, OfflineTerrainModel(), AgentConfig(video=False))
    grass = EnvQuery(env_class="Grassland", friction=0.6, flatness=4.0, slope_rad=0.0)
    # the perceived class, then the graph's two classes by their best S_env, then the rest
    # in the table's order (the anchor, Indoor Floor, is already among the graph's)
    s_env = env_scores(graph.ranker(), grass)
    skills = graph.ranker().skills
    best = {c: max(s for i, s in zip(skills, s_env, strict=True) if i.env_class == c)
            for c in ("Indoor Floor", "Marble Slope Uphill")}
    near = agent.classes_near(grass)
    assert near[:3] == ["Grassland", *sorted(best, key=lambda c: -best[c])]
    assert sorted(near) == sorted(ENV_CLASSES) and near[3] == "Ice Surface"
    # stand-ups: Grassland's (rank 0), Indoor Floor's (rank 1), then round again (2 % 2 = 0)
    plan = [agent._recovery_skill(k, grass).meta.id for k in range(4)]
    assert plan == ["standup--grassland", "standup--indoor_floor", "roll--indoor_floor",
                    "standup--grassland"]
    floor = grass.model_copy(update={"env_class": "Indoor Floor"})
    assert agent._recovery_skill(1, floor).meta.id == "standup--grassland"


def test_a_recovery_that_cannot_stand_up_is_counted_once_and_gives_up(small, tmp_path):
    graph, library, _ = small
    # 0.1 s per attempt cannot stand a robot on its side up: every attempt times out
    config = AgentConfig(max_sim_s=6.0, video=False, pushes=False, standup_s=0.1,
                         thresholds=Thresholds(execute=0.0, compose=0.0))
    summary = Agent(graph, library, OfflineTerrainModel(), config).run(
        parse_command("walk forward").intents, COURSE, seed=0, out=tmp_path, knock_at_s=1.0,
        until_end=True)
    log = [json.loads(line) for line in (tmp_path / "decisions.jsonl").read_text().splitlines()]
    events = [r["event"] for r in log]
    assert events[events.index("knock"):] == ["knock", "fall", "recovery_retry",
                                              "recovery_retry", "recovery_retry",
                                              "recovery_failed"]
    assert summary["falls"] == 1 and summary["falls_per_class"] == {"Indoor Floor": 1}
    assert summary["recovery_failed"] == 1 and summary["recoveries"] == 0
    # the run ends where it gave up: four attempts of 0.1 s after the knock
    assert summary["sim_s"] == pytest.approx(1.0 + 4 * 0.1, abs=0.1)
    assert not summary["completed"]


def on_its_back():
    """A stand-in for the env as ``Recovery.watch`` reads it: a robot on its back (its state
    fields can be set), and its fallen() that says so while gravity points up the trunk."""
    from types import SimpleNamespace

    state = SimpleNamespace(projected_gravity=np.array([[0.0, 0.0, 1.0]]),
                            base_height=np.array([0.08]))
    return SimpleNamespace(sim=SimpleNamespace(state=state, fallen=lambda: np.array(
        [state.projected_gravity[0, 2] > 0])), data=SimpleNamespace(qpos=np.zeros(19)))


FLOOR = EnvQuery(env_class="Indoor Floor", friction=0.75, flatness=0.0, slope_rad=0.0)


def test_lying_during_a_commanded_roll_or_stand_up_is_not_a_fall(small):
    from agent.run_state import RunState

    graph, library, _ = small
    env = on_its_back()
    run = RunState(parse_command("roll, then get up, then walk forward").intents, False, FLOOR)
    agent = Agent(graph, library, OfflineTerrainModel(), AgentConfig(video=False))
    for index in (0, 1):  # Roll, Standup: lying is what was asked for
        run.index = index
        agent.recovery.watch(run, env, 1.0, 1.0, "Indoor Floor")
        assert run.falls == 0 and run.attempt == -1
    run.index = 2  # the walk catches a robot still down
    agent.recovery.watch(run, env, 5.0, 1.0, "Indoor Floor")
    assert run.falls == 1 and run.attempt == 0


def test_a_stand_up_counts_only_once_the_robot_has_stood_level_for_half_a_second(small):
    from agent.falls import STOOD_HOLD_S, UPRIGHT_HEIGHT_M
    from agent.run_state import RunState

    graph, library, _ = small
    env = on_its_back()
    state = env.sim.state
    run = RunState(parse_command("walk forward").intents, True, FLOOR)
    agent = Agent(graph, library, OfflineTerrainModel(), AgentConfig(video=False))
    agent.recovery.watch(run, env, 0.0, 1.0, "Indoor Floor")
    assert run.falls == 1 and run.attempt == 0
    # level at 0.20 m (above 0.18) from 1.0 s, tipped at 1.875 s, level again from 2.0 s:
    # 0.5 s level in a row (and 2 s since the attempt began), so it stood at 2.5 s
    level, tipped = np.array([[0.0, 0.0, -1.0]]), np.array([[0.0, 0.7, -0.71]])
    stood_at = None
    for t in np.arange(1.0, 5.0, 0.125):  # steps exact in binary
        state.projected_gravity = tipped if t == 1.875 else level
        state.base_height = np.array([0.20])
        agent.recovery.watch(run, env, float(t), 1.0, "Indoor Floor")
        if run.attempt < 0:
            stood_at = float(t)
            break
    assert UPRIGHT_HEIGHT_M < 0.20 and STOOD_HOLD_S == 0.5
    assert stood_at == 2.5 and run.recoveries == 1 and run.falls == 1


def test_stand_still_holds_the_standing_pose(small, tmp_path):
    graph, library, _ = small
    config = AgentConfig(max_sim_s=8.0, video=False, pushes=False,
                         thresholds=Thresholds(execute=0.0, compose=0.0))
    intents = parse_command("walk forward 1 m then stand still for 2 s").intents
    summary = Agent(graph, library, OfflineTerrainModel(), config).run(
        intents, COURSE, seed=0, out=tmp_path)
    log = [json.loads(line) for line in (tmp_path / "decisions.jsonl").read_text().splitlines()]
    hold = next(r for r in log if r["event"] == "hold")
    assert hold["x_m"] > 1.0 + 0.9  # after the metre's walk, from the spawn at 1 m
    assert summary["modes_used"] == ["execute", "hold"] and summary["falls"] == 0
    assert summary["end_height_m"] > 0.24  # standing: the default pose is about 0.27 m
    # the walk's metre at 0.6 m/s, then the 2 s hold, give the run's length
    assert summary["sim_s"] == pytest.approx(1.0 / 0.6 + 2.0, abs=0.6)


def test_roll_over_is_one_full_turn():
    from agent.run_state import RunState

    run = RunState(parse_command("roll over, then get up").intents, False, FLOOR)
    run.intent_roll_rad = -6.2  # a little short of 2 pi, after 1.5 s of its 4 s
    assert not run.advance(1.5, 1.0) and run.index == 0
    run.intent_roll_rad = -6.3
    assert not run.advance(1.52, 1.0) and run.index == 1 and run.intent_roll_rad == 0.0
    timed = RunState(parse_command("roll for 2 s").intents + parse_command("get up").intents,
                 False, FLOOR)
    timed.intent_roll_rad = 20.0  # a roll given a duration runs for it, whatever it turned
    assert not timed.advance(1.9, 1.0) and timed.index == 0
    assert not timed.advance(2.0, 1.0) and timed.index == 1


def test_a_hung_model_endpoint_costs_one_deadline_then_the_offline_path_runs(tmp_path,
                                                                            monkeypatch, capsys):
    from fake_gemini import FakeGemini, Reply

    from rsg.cli import main

    deadline_s = 1.5
    with FakeGemini([Reply.text("[]")]) as fake:
        fake.replies[0].delay_s = 60.0  # accepts the connection and never answers in time
        monkeypatch.setenv("GEMINI_API_KEY", "k")
        monkeypatch.setenv("GOOGLE_GEMINI_BASE_URL", fake.url)
        monkeypatch.setenv("RSG_LLM_DEADLINE_S", str(deadline_s))
        assert main(["run", "walk forward 1 m", "--llm", "gemini", "--no-video", "--no-pushes",
                     "--out", str(tmp_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    first = json.loads((tmp_path / "decisions.jsonl").read_text().splitlines()[0])
    assert summary["intents_source"].startswith("offline (LLM failed: Gemini gave no answer "
                                                "within the 1.5 s deadline")
    assert 0.9 <= summary["distance_m"] <= 1.3 and summary["falls"] == 0
    # one deadline for the command, none for perception: the endpoint is not asked again
    assert "no answer within the 1.5 s deadline" in first["query"]["corrections"][0]
    assert first["query"]["source"] == "offline"
    assert summary["startup_wall_s"] < deadline_s + 6.0  # the graph loads meanwhile
    assert summary["first_action_wall_s"] < 3.0
