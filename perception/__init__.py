"""Perception: camera frames to environment queries (multimodal LLM clients, answer parsing,
an offline estimator that needs no network)."""
