"""Skills: structured policies (gait generators, phase-based motions) behind one torch
interface, their parameter optimisation with CMA-ES, and their collection into a library."""
