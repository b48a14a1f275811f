"""The offline command parser: what each phrase of the grammar becomes."""

import contextlib
import math
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.intents import IntentError, TaskIntent, parse_command


def tasks(command: str) -> list[str | None]:
    return [i.task for i in parse_command(command).intents]


@pytest.mark.parametrize(("command", "expected"), [
    ("walk forward slowly, then turn left and jump forward",
     ["Forward Walking Slow", "Spin Counter-clockwise Slow", "Jump Forward"]),
    ("sidestep right twice", ["Sidestep Right", "Sidestep Right"]),
    ("go backward then stand up", ["Backward Walking", "Standup"]),
    ("crawl; trot; pace", ["Crawl", "Trot", "Pace"]),
    ("spin clockwise", ["Spin Clockwise"]),
    ("jump three times", ["Jump in Place"] * 3),
    ("walk forward fast", ["Forward Walking Fast"]),
    ("run fast", ["Gallop"]),
    ("take small steps", ["Small Steps"]),
    ("walk forward turning right", ["Forward Right"]),
    ("roll", ["Roll"]),
    ("step left slowly", ["Sidestep Left Slow"]),
    ("go forward", ["Forward Walking"]),
    ("walk backwards slowly", ["Backward Walking Slow"]),
    ("sidestep left", ["Sidestep Left"]),
    ("strafe right slowly", ["Sidestep Right Slow"]),
    ("spin counter-clockwise slowly", ["Spin Counter-clockwise Slow"]),
    ("rotate clockwise", ["Spin Clockwise Slow"]),
    ("jump left then jump right", ["Jump Left", "Jump Right"]),
    ("hop backward", ["Jump Backward"]),
    ("jump in place twice", ["Jump in Place", "Jump in Place"]),
    ("gallop", ["Gallop"]),
    ("back up", ["Backward Walking"]),
    ("stand up, then walk forward", ["Standup", "Forward Walking"]),
])
def test_phrases_map_to_table_tasks(command, expected):
    assert tasks(command) == expected


def test_free_descriptions_carry_their_numbers():
    (i,) = parse_command("walk forward at 0.45 m/s for 3 s").intents
    assert (i.task, i.vx_mps, i.vy_mps, i.duration_s) == (None, 0.45, 0.0, 3.0)
    (d,) = parse_command("walk diagonally left").intents
    assert d.vx_mps == pytest.approx(0.6 / math.sqrt(2)) == pytest.approx(d.vy_mps)
    assert d.command == (d.vx_mps, d.vy_mps, 0.0)


def test_amounts_set_how_long_an_intent_runs():
    (turn,) = parse_command("turn right 180 degrees").intents
    assert turn.task == "Spin Clockwise Slow"
    assert turn.seconds() == pytest.approx(math.pi / 0.8)  # the slow spin's 0.8 rad/s
    (quarter,) = parse_command("turn left").intents
    assert quarter.seconds() == pytest.approx(math.pi / 2 / 0.8)
    (walk,) = parse_command("walk backward 1.2 m").intents
    assert walk.seconds() == pytest.approx(1.2 / 0.6)
    (until,) = parse_command("walk until the stairs").intents
    assert until.until_env == "UpStairs" and until.task == "Forward Walking"


def test_unknown_words_are_named_and_an_empty_command_is_refused():
    parsed = parse_command("walk forward like a penguin")
    assert parsed.unknown_words == ["like", "penguin"] and tasks("walk forward") == [
        "Forward Walking"]
    with pytest.raises(IntentError, match="'moonwalk'"):
        parse_command("moonwalk please")
    with pytest.raises(IntentError):
        parse_command("   ")


def test_intents_validate_their_names():
    assert TaskIntent(task="forward walking").task == "Forward Walking"
    with pytest.raises(ValueError, match="unknown task"):
        TaskIntent(task="Moonwalk")
    with pytest.raises(ValueError, match="environment class"):
        TaskIntent(task="Crawl", until_env="Lava")



@pytest.mark.parametrize("command", ["stand still", "stop", "wait 3 s", "stay", "stand",
                                     "hold still for 2 seconds", "pause"])
def test_holding_still_is_its_own_intent(command):
    (hold,) = parse_command(command).intents
    assert hold.hold and hold.task is None and hold.command == (0.0, 0.0, 0.0)
    assert not parse_command(command).unknown_words


def test_number_words_carry_units():
    (walk,) = parse_command("walk forward for three meters").intents
    assert (walk.task, walk.distance_m) == ("Forward Walking", 3.0)
    (side,) = parse_command("sidestep left for two seconds").intents
    assert (side.task, side.duration_s) == ("Sidestep Left", 2.0)
    (turn,) = parse_command("turn left ninety degrees").intents
    assert turn.seconds() == pytest.approx(math.pi / 2 / 0.8)  # a quarter turn at 0.8 rad/s


@pytest.mark.parametrize("command", ["jump 1000000000000 times", "jump 0 times",
                                     "jump 2.5 times", "jump thirty times"])
def test_repeat_counts_outside_1_to_20_are_refused(command):
    with pytest.raises(IntentError, match="a repeat count is a whole number from 1 to 20"):
        parse_command(command)


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet="0123456789. mstuniltheabckwr,;", max_size=10_000))
def test_any_command_parses_or_is_refused_within_a_tenth_of_a_second(command):
    assert parse_seconds(command) < 0.1


@pytest.mark.parametrize("command", ["1" * 1000, "walk " + "until " * 199,
                                     "9" * 995 + " m", "then" * 250])
def test_worst_case_commands_parse_in_linear_time(command):
    assert parse_seconds(command) < 0.1  # 8000 digits took 15 s with the old amount regex


def parse_seconds(command: str) -> float:
    """Wall seconds to parse ``command`` or refuse it."""
    start = time.perf_counter()
    with contextlib.suppress(IntentError):
        parse_command(command)
    return time.perf_counter() - start


def test_a_command_over_1000_characters_is_refused():
    with pytest.raises(IntentError, match="at most 1000 characters, this one has 1001"):
        parse_command("walk forward " + "a" * 988)


def test_plan_only_prints_the_plan_and_runs_nothing(tmp_path, capsys):
    import json

    from rsg.cli import main

    out = tmp_path / "out"
    assert main(["run", "walk back for two meters, then turn right", "--plan-only", "--json",
                 "--out", str(out)]) == 0
    walk, turn = json.loads(capsys.readouterr().out)["intents"]
    assert (walk["task"], walk["distance_m"], walk["command"]["vx_mps"]) == (
        "Backward Walking", 2.0, -0.6)
    assert walk["seconds"] == pytest.approx(2.0 / 0.6, abs=1e-3)
    assert turn["task"] == "Spin Clockwise Slow"
    assert turn["seconds"] == pytest.approx(math.pi / 2 / 0.8, abs=1e-3)  # a quarter turn
    assert not out.exists()
    assert main(["run", "zorg", "--plan-only"]) == 2


# 71 commands as people type them, each sequence checked by hand for what the person meant
# (None: a free description or a hold)
@pytest.mark.parametrize(("command", "expected"), [
    ('please walk forward', ['Forward Walking']),
    ('walk forward for 2 meters', ['Forward Walking']),
    ('walk ahead 3 m', ['Forward Walking']),
    ('go straight ahead slowly', ['Forward Walking Slow']),
    ('move forward quickly', ['Forward Walking Fast']),
    ('run', ['Forward Walking Fast']),
    ('run forward fast', ['Gallop']),
    ('walk backwards for two meters', ['Backward Walking']),
    ('step back slowly', ['Backward Walking Slow']),
    ('move back and to the left', ['Backward Left']),
    ('go forward and to the left', ['Forward Left']),
    ('walk forward and right', ['Forward Right']),
    ('sidestep to the left', ['Sidestep Left']),
    ('strafe left for three seconds', ['Sidestep Left']),
    ('shuffle right', ['Sidestep Right']),
    ('step to the right', ['Sidestep Right']),
    ('turn right', ['Spin Clockwise Slow']),
    ('turn left 45 degrees', ['Spin Counter-clockwise Slow']),
    ('turn around', ['Spin Counter-clockwise Slow']),
    ('spin', ['Spin Counter-clockwise']),
    ('spin clockwise slowly', ['Spin Clockwise Slow']),
    ('rotate anticlockwise', ['Spin Counter-clockwise Slow']),
    ('spin counter-clockwise fast', ['Spin Counter-clockwise']),
    ('walk forward turning left', ['Forward Left']),
    ('walk backward turning right', ['Backward Right']),
    ('jump', ['Jump in Place']),
    ('jump forward', ['Jump Forward']),
    ('hop to the left', ['Jump Left']),
    ('leap right', ['Jump Right']),
    ('jump backward twice', ['Jump Backward', 'Jump Backward']),
    ('jump in place three times', ['Jump in Place', 'Jump in Place', 'Jump in Place']),
    ('jump forward, then jump backward', ['Jump Forward', 'Jump Backward']),
    ('roll', ['Roll']),
    ('roll over', ['Roll']),
    ('stand up', ['Standup']),
    ('get up', ['Standup']),
    ('stand still', [None]),
    ('wait for 2 seconds', [None]),
    ('stop', [None]),
    ('crawl forward', ['Crawl']),
    ('trot', ['Trot']),
    ('pace slowly', ['Pace']),
    ('gallop', ['Gallop']),
    ('take small steps', ['Small Steps']),
    ('walk forward until the stairs', ['Forward Walking']),
    ('walk until you reach the ice', ['Forward Walking']),
    ('walk forward half a meter', ['Forward Walking']),
    ('go back for a meter', ['Backward Walking']),
    ('walk diagonally right', [None]),
    ('walk forward at 0.3 m/s', [None]),
    ('crawl, then trot, then pace', ['Crawl', 'Trot', 'Pace']),
    ('walk forward slowly and then stop', ['Forward Walking Slow', None]),
    ('turn left then walk forward 1 m then turn right',
     ['Spin Counter-clockwise Slow', 'Forward Walking', 'Spin Clockwise Slow']),
    ('jump forward twice and then stand still', ['Jump Forward', 'Jump Forward', None]),
    ('roll over, then get up', ['Roll', 'Standup']),
    ('back up then turn around', ['Backward Walking', 'Spin Counter-clockwise Slow']),
    ('walk backward slowly', ['Backward Walking Slow']),
    ('sidestep right slowly', ['Sidestep Right Slow']),
    ('walk forward 2 m then stand still for 3 s', ['Forward Walking', None]),
    ('hop in place', ['Jump in Place']),
    ('go left', ['Sidestep Left']),
    ('go right slowly', ['Sidestep Right Slow']),
    ("move back", ["Backward Walking"]),
    ("go back", ["Backward Walking"]),
    ("walk back slowly", ["Backward Walking Slow"]),
    ("walk forward and to the right", ["Forward Right"]),
    ("go forward and left", ["Forward Left"]),
    ("back and left", ["Backward Left"]),
    ("walk backwards and to the right", ["Backward Right"]),
    ("jump four times", ["Jump in Place"] * 4),
    ("hop forward twelve times", ["Jump Forward"] * 12),
])
def test_a_table_of_commands_in_varied_phrasing(command, expected):
    parsed = parse_command(command)
    assert [i.task for i in parsed.intents] == expected and not parsed.unknown_words


def test_words_for_amounts_and_what_was_ignored():
    (half,) = parse_command("walk forward half a meter").intents
    assert half.distance_m == 0.5
    (second,) = parse_command("sidestep left for a second").intents
    assert second.duration_s == 1.0
    (around,) = parse_command("turn around").intents
    assert around.seconds() == pytest.approx(math.pi / 0.8)  # a half turn at 0.8 rad/s
    assert parse_command("please walk forward to the stairs").ignored_words == [
        "please", "to", "the"]
