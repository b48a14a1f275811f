"""The Robot Skill Graph: skills, their contexts, the TransH-embedded graph, inference,
composition and fine-tuning (paper sections 3.2-3.4). Also home of the ``rsg`` command line."""
