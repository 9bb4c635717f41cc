"""Agents: the inversion expert and residual SB3 policies."""
