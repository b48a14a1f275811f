"""The agent: natural-language commands and sketches to task queries, and the loop that runs
the robot through a course (perceive, query the skill graph, execute, recover)."""
