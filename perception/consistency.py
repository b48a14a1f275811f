"""The consistency rule: a terrain answer whose slope contradicts its class is corrected, not
used as is (``consistent``, a pure function)."""

from __future__ import annotations

from collections.abc import Mapping

from rsg.contexts import EnvQuery
from sim.terrain import ENV_CLASSES, LEVEL_SLOPE_RAD, EnvClass

SLOPE_TOL_RAD = LEVEL_SLOPE_RAD  # level ground is |slope| <= this; the slack on every range
_EPS = 1e-9
_FIELDS = ("friction", "flatness", "slope_rad")
SPANS = tuple(max(getattr(c, f)[1] for c in ENV_CLASSES.values())
              - min(getattr(c, f)[0] for c in ENV_CLASSES.values())
              for f in _FIELDS)  # each property's span over the table, as nearest_class scales


def slope_range(cls: EnvClass) -> tuple[float, float]:
    """The class's slope range less the level band |slope| < 0.05: stairs that neither climb
    nor descend are level ground (``sim.terrain`` builds them flat), so UpStairs is
    [0.05, 0.4] and DownStairs [-0.26, -0.05]; every other range is the table's."""
    lo, hi = cls.slope_rad
    if lo >= 0.0 < hi:
        return max(lo, SLOPE_TOL_RAD), hi
    if hi <= 0.0 > lo:
        return lo, min(hi, -SLOPE_TOL_RAD)
    return lo, hi


def slope_window(cls: EnvClass) -> tuple[float, float]:
    """The slopes that fit ``cls``: ``slope_range`` widened by 0.05 rad each way, but never
    across level: [-0.05, 0.05] for the level classes, e.g. [0.1, 0.3] for Marble Slope
    Uphill, [0.05, 0.45] for UpStairs."""
    lo, hi = slope_range(cls)
    lo = max(lo - SLOPE_TOL_RAD, SLOPE_TOL_RAD) if lo > 0.0 else lo - SLOPE_TOL_RAD
    hi = min(hi + SLOPE_TOL_RAD, -SLOPE_TOL_RAD) if hi < 0.0 else hi + SLOPE_TOL_RAD
    return lo, hi


def slope_fits(cls: EnvClass, slope: float) -> bool:
    """True when ``slope`` lies in ``slope_window(cls)``."""
    lo, hi = slope_window(cls)
    return lo - _EPS <= slope <= hi + _EPS


def _rank(cls: EnvClass, query: EnvQuery) -> tuple[float, float]:
    """``sim.terrain.nearest_class``'s distance (to each range, over the table's span,
    squared) on friction and slope, then on flatness to break ties."""
    d_friction, d_flatness, d_slope = (
        (max(lo - v, 0.0, v - hi) / span) ** 2
        for v, (lo, hi), span in zip((query.friction, query.flatness, query.slope_rad),
                                     (cls.friction, cls.flatness, cls.slope_rad), SPANS,
                                     strict=True))
    return d_friction + d_slope, d_flatness


def consistent(query: EnvQuery, probabilities: Mapping[str, float] | None = None
               ) -> EnvQuery:
    """The query with its class and values made to agree: the class follows the slope, the
    values follow the class, except a slope beyond every class, which stays as measured.

    * The slope fits a class when it lies within 0.05 rad of the class's range and on the
      class's side of level ground (``slope_window``): |slope| <= 0.05 for the six level
      classes, >= 0.05 with the range's sign for the stairs and slopes (the table's stair
      ranges reach 0 only as the limit where the stairs are flat ground).
    * A slope that fits the named class keeps it. One that contradicts it selects, among
      the classes it fits, the nearest on friction and slope (``nearest_class``'s scaled
      distance without flatness; flatness breaks ties): the surface's material as the
      answer gave it, the geometry as measured. Only a slope that fits no class (above 0.45
      or below -0.35 rad) keeps the named class.
    * With ``probabilities`` (class name -> probability, the offline classifier's; missing
      classes count 0) the contradicted class is replaced by the most probable class the
      slope fits instead, the ranking above breaking ties: the offline estimator's friction
      is only its class's midpoint, so the nearest on friction is the class nearest the
      wrong class (flat floor read as UpStairs would become Uneven Terrains, friction 1.2,
      where the classifier's runner-up, Indoor Floor, is right). Without them (an LLM's
      answer, whose friction is its own reading) the ranking above decides.
    * Friction and flatness never change the class: no camera measures friction (the
      offline estimator takes the class's middle, an LLM's is clamped into its class by the
      parser), and the depth fit reads flatness 12 to 40 wherever one plane spans a change of
      slope (every segment change of the default course), which would rank UpStairs, the
      inclined class with the largest flatness range, first at the crest of a slope.
    * Every value is then clamped into the chosen class's ranges (the slope into
      ``slope_range``), except a slope that fits no class: the graph then sees the slope the
      robot stands on. Within a class's window the difference is the depth fit's noise
      (0.05 rad), and kept it cost RSG on the decision benchmark's in-range pairs (median
      regret 0.006 -> 0.019: level ground read off its skills' slope 0 scored below the
      execute threshold, and RSG composed in 128 pairs instead of 26);
      beyond every class it is the terrain: clamped, a 0.42 rad descent on marble reached
      the graph as Marble Slope Downhill's -0.3, and RSG ranked that class's own skills as
      lookup does (docs/design.md, "Perception consistency").

    Each change is one line appended to ``corrections``, once (a slope that fits no class is
    noted at the first pass only). A query with nothing to change is returned as it is; one
    with no class passes through (its class is the nearest already).
    """
    if query.env_class is None:
        return query
    chosen, notes = _class_for_slope(ENV_CLASSES[query.env_class], query, probabilities)
    values = {}
    ranges = {"friction": chosen.friction, "flatness": chosen.flatness}
    if slope_fits(chosen, query.slope_rad):
        ranges["slope_rad"] = slope_range(chosen)
    for field, (lo, hi) in ranges.items():
        value = getattr(query, field)
        values[field] = min(max(value, lo), hi)
        if values[field] != value:
            notes.append(f"{field} {value:.4g} clamped to {values[field]:g} "
                         f"(range {lo:g} to {hi:g})")
    notes = [n for n in notes if n not in query.corrections]  # a slope no class fits, again
    if not notes:
        return query
    return query.model_copy(update={"env_class": chosen.name, **values,
                                    "corrections": (*query.corrections, *notes)})


def _class_for_slope(named: EnvClass, query: EnvQuery,
                     probabilities: Mapping[str, float] | None) -> tuple[EnvClass, list[str]]:
    """``consistent``'s class: ``named`` when the slope fits it, else the class chosen
    among those it fits; with the note of the change."""
    if slope_fits(named, query.slope_rad):
        return named, []
    lo, hi = slope_window(named)
    why = (f"{named.name} contradicted by slope_rad {query.slope_rad:.4g} "
           f"(fits {lo:.4g} to {hi:.4g})")
    fitting = [c for c in ENV_CLASSES.values() if slope_fits(c, query.slope_rad)]
    if fitting and probabilities is not None:
        chosen = max(fitting, key=lambda c: (probabilities.get(c.name, 0.0),
                                             tuple(-d for d in _rank(c, query))))
        return chosen, [f"{why}: read as {chosen.name}, the most probable class it fits "
                        f"(p {probabilities.get(chosen.name, 0.0):.3g})"]
    if fitting:
        chosen = min(fitting, key=lambda c: _rank(c, query))
        return chosen, [f"{why}: read as {chosen.name}, the nearest class it fits"]
    return named, [f"{why}, and no class fits it: {named.name} kept"]
