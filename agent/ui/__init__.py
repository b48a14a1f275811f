"""``rsg ui``: the sketch pad, a local web page to draw a CoM path, pick a terrain, see the
skills the graph ranks for them and run the agent on it (``agent.ui.app``; FastAPI, the
``ui`` extra)."""
