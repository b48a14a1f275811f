import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering, before mujoco is imported


@pytest.fixture(autouse=True)
def _user_home(tmp_path_factory, monkeypatch):
    """Every test writes into its own user data folder (``rsg.paths.user_home``) and starts
    with no model endpoint marked as failed."""
    import perception.llm

    monkeypatch.setenv("RSG_HOME", str(tmp_path_factory.mktemp("rsg_home")))
    monkeypatch.setattr(perception.llm, "_failed_at", {})
