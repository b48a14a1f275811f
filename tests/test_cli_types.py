"""Counts and seeds on the command line: out of bounds, refused with a one-line message
naming the limit and exit 2."""

import pytest

from rsg.cli import main


@pytest.mark.parametrize(("argv", "message"), [
    (["query", "--env", "Grassland", "--task", "Forward Walking", "--k", "0"],
     "argument --k: a number of episodes, seeds, frames or candidates is from 1 to 10000, "
     "not 0"),
    (["parkour", "--seed", "-1"], "argument --seed: a seed is from 0 to 4294967295, not -1"),
    (["library", "report", "--episodes", "0"], "argument --episodes: a number of episodes"),
    (["library", "report", "--episodes", "1000000000"], "from 1 to 10000, not 1000000000"),
    (["train", "graph", "--steps", "-5"],
     "argument --steps: a number of steps is from 1 to 1000000000, not -5"),
    (["bench", "parkour", "--seeds", "1.5"], "argument --seeds: '1.5' is not a whole number"),
    (["bench", "parkour", "--workers", "1000"], "workers is from 1 to 64, not 1000"),
])
def test_counts_out_of_bounds_and_negative_seeds_exit_2_before_anything_runs(argv, message,
                                                                              capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2 and message in capsys.readouterr().err
