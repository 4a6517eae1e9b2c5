"""The model: the cost terms of eqs. (8)–(13), the options beyond the paper (flight
cost, cross-section clearance, an uncertain apex) and the cvxpy models that check
each cone's problem (DCP)."""
