"""Agents: the inversion expert, residual SB3 learning and behaviour cloning."""

from .expert import IncrementalExpert, InversionExpert

__all__ = ["InversionExpert", "IncrementalExpert"]
