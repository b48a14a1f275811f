"""Adapting to new scenes (section 3.4, appendices B-C): the composite policy of the top
inferred skills, the target reward, composition by BO or CMA-ES, PPO fine-tuning."""
