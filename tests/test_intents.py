"""The offline command parser: what each phrase of the grammar becomes."""

import math

import pytest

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

