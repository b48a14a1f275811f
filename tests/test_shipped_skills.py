"""Slow acceptance checks of the shipped skills against their criteria, on the seeded
episodes of ``rsg library report`` (``make test-slow``; CI runs them after ``make test``)."""

import pytest

from rsg.paths import SHIPPED_LIBRARY
from rsg.skills.library import SkillLibrary
from rsg.skills.report import report

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not (SHIPPED_LIBRARY / "manifest.json").is_file(),
                                 reason="no shipped library")]
EPISODES = 20
PASS = 16  # of EPISODES


@pytest.fixture(scope="module")
def jumps() -> list[dict]:
    library = SkillLibrary(SHIPPED_LIBRARY)
    ids = [r.meta.id for r in library.manifest.skills if r.meta.family == "jump"]
    return report(library, ids, episodes=EPISODES, workers=2, progress=False)


def test_every_jump_flies_and_lands_upright(jumps):
    assert len(jumps) == 40  # 5 jumps on the 8 classes that jump
    short = [(r["id"], r["airborne_s"]) for r in jumps if r["airborne_s"] < 0.15]
    tipped = [(r["id"], r["landed_upright"]) for r in jumps if r["landed_upright"] < PASS]
    assert not short and not tipped


def test_every_directional_jump_travels_its_way(jumps):
    directional = [r for r in jumps if r["task"] != "Jump in Place"]
    assert len(directional) == 32
    # 0.20 m a jump along its direction within 0.10 m of its line (``rsg.skills.flight``)
    short = [(r["id"], r["travelled"], round(r["travel_m"], 2)) for r in directional
             if r["travelled"] < PASS]
    assert not short
