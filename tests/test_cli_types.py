"""Counts and seeds on the command line: refused with a one-line message and exit 2."""

import pytest

from rsg.cli import main


@pytest.mark.parametrize(("argv", "message"), [
    (["query", "--env", "Grassland", "--task", "Forward Walking", "--k", "0"],
     "argument --k: a count is at least 1, not 0"),
    (["parkour", "--seed", "-1"], "argument --seed: a seed is at least 0, not -1"),
    (["library", "report", "--episodes", "0"], "argument --episodes: a count is at least 1"),
    (["train", "graph", "--steps", "-5"], "argument --steps: a count is at least 1, not -5"),
    (["bench", "parkour", "--seeds", "1.5"], "argument --seeds: '1.5' is not a whole number"),
])
def test_counts_below_1_and_negative_seeds_exit_2_before_anything_runs(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2 and message in capsys.readouterr().err
