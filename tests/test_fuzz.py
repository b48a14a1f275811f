"""Fuzzing the edges a user's files and arguments come in through: whatever they hold, the
result is a value or the error the command line turns into one line and exit status 2
(``rsg.errors.report``), never another exception."""

import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rsg.cli import build_parser
from rsg.errors import USAGE, report

FUZZ = settings(max_examples=500, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                    lambda inner: st.lists(inner, max_size=4)
                    | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=20)
CLASSES = st.sampled_from(["Indoor Floor", "UpStairs", "Grass and Sand", "Lava", ""])
NUMBER = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**6, 10**6)
SEGMENT = st.fixed_dictionaries({"env_class": CLASSES, "length_m": NUMBER},
                                optional={"friction": NUMBER, "flatness": NUMBER,
                                          "slope_rad": NUMBER, "extra": JSON})
COURSE = st.fixed_dictionaries({"segments": st.lists(SEGMENT, max_size=6)},
                               optional={"width_m": NUMBER, "spawn_x_m": NUMBER,
                                         "name": st.text(max_size=8)})


def refused_as_usage(err: Exception) -> None:
    """The error is one the CLI reports in one line with exit status 2."""
    line, status = report(err)
    assert status == USAGE and "\n" not in line, (type(err), line)


@FUZZ
@given(st.one_of(COURSE, JSON))
def test_course_files(tmp_path_factory, data):
    from sim.course import Course, load_course

    path = tmp_path_factory.mktemp("course") / "course.json"
    path.write_text(json.dumps(data))
    try:
        course = load_course(path)
    except ValueError as err:
        refused_as_usage(err)
    else:
        assert isinstance(course, Course) and course.spawn_x_m <= course.length_m - 1.0


@FUZZ
@given(st.one_of(st.lists(st.lists(NUMBER, max_size=8), max_size=12), JSON,
                 st.text(max_size=40)))
def test_task_profiles(data):
    from rsg.contexts import TaskQuery

    text = data if isinstance(data, str) else json.dumps(data)
    try:
        query = TaskQuery.from_json(text)
    except ValueError as err:
        refused_as_usage(err)
    else:
        assert query.array().shape == (11, 7)


@FUZZ
@given(st.one_of(JSON, st.fixed_dictionaries(
    {"version": st.integers(0, 2), "skills": st.lists(st.fixed_dictionaries(
        {"meta": JSON, "command": JSON, "file": st.text(max_size=20),
         "sha256": st.text(max_size=8)}), max_size=3)})))
def test_library_and_graph_manifests(tmp_path_factory, data):
    from pydantic import ValidationError

    from rsg.graph.trained import GraphManifest
    from rsg.skills.library import LibraryError, SkillLibrary

    root = tmp_path_factory.mktemp("lib")
    (root / "manifest.json").write_text(json.dumps(data))
    try:
        SkillLibrary(root)
    except LibraryError as err:
        refused_as_usage(err)
    try:
        GraphManifest.model_validate(data)
    except ValidationError as err:
        refused_as_usage(err)


WORDS = st.sampled_from(["query", "run", "parkour", "library", "train", "eval", "bench",
                         "perceive", "--k", "--seed", "--steps", "--episodes", "--workers",
                         "--seeds", "--env", "--task", "--json", "info", "graph", "0", "-1",
                         "5", "x", "1e9", "-5", "--path", "walk forward"])


@FUZZ
@given(st.lists(WORDS | st.text(max_size=6), max_size=6))
def test_command_line_arguments(argv):
    """argparse either accepts the words or exits 2 (counts >= 1 and seeds >= 0 included)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:
        assert stop.code == 2
    else:
        for name in ("k", "steps", "episodes", "workers", "seeds"):
            value = getattr(args, name, None)
            assert value is None or value >= 1
        assert getattr(args, "seed", 0) >= 0
