"""Slow acceptance checks of the shipped skills on the seeded episodes of ``rsg library
report`` (``make test-slow``; CI runs them after ``make test``).

The jumps' criterion (a flight of 0.15 s, upright in 16 of 20 episodes, and for the
directional ones 0.20 m a jump along their direction within 0.10 m of it in 16 of 20) is met
by every jump's flight, by all 40 landings and by all 32 directional jumps' travel
(``docs/results.md``, "Skill report"); the floors below hold today's figures with a margin
of two skills, so a change that loses them fails here."""

import pytest

from rsg.paths import SHIPPED_LIBRARY
from rsg.skills.library import SkillLibrary
from rsg.skills.report import report

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not (SHIPPED_LIBRARY / "manifest.json").is_file(),
                                 reason="no shipped library")]
EPISODES = 20
PASS = 16  # episodes of EPISODES
LANDING_FLOOR = 38  # of 40 jumps land upright in PASS episodes (40 today)
TRAVEL_FLOOR = 30  # of 32 directional jumps travel in PASS episodes (32 today)


@pytest.fixture(scope="module")
def jumps() -> list[dict]:
    library = SkillLibrary(SHIPPED_LIBRARY)
    ids = [r.meta.id for r in library.manifest.skills if r.meta.family == "jump"]
    return report(library, ids, episodes=EPISODES, workers=2, progress=False)


def test_every_jump_flies_and_nearly_every_one_lands_upright(jumps):
    assert len(jumps) == 40  # 5 jumps on the 8 classes that jump
    assert not [(r["id"], r["airborne_s"]) for r in jumps if r["airborne_s"] < 0.15]
    assert sum(r["landed_upright"] >= PASS for r in jumps) >= LANDING_FLOOR


def test_the_directional_jumps_travel_their_way(jumps):
    directional = [r for r in jumps if r["task"] != "Jump in Place"]
    assert len(directional) == 32
    # 0.20 m a jump along the direction within 0.10 m of its line (``rsg.skills.flight``)
    assert sum(r["travelled"] >= PASS for r in directional) >= TRAVEL_FLOOR
    # and nearly all move their way on average: all 32 today
    assert sum(r["travel_m"] > 0.0 for r in directional) >= 30
