"""The SOCP layer: each cone's problem in Clarabel's standard form (its rows) and the
Clarabel solvers that solve it, updated in place from one cone to the next."""
