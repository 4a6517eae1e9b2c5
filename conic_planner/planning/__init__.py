"""Planning: :class:`~conic_planner.Planner` (one SOCP per cone, the cheapest cone
selected, §III.D–E), the horizon plan (§V) and what a plan returns."""
