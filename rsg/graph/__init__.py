"""The Robot Skill Graph: structure (networkx), TransH embedding, training, inference,
baselines and evaluation (paper sections 3.2-3.4, appendix algorithms 1-2 and F)."""
