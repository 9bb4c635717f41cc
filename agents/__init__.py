"""Agents: the inversion expert, residual SB3 learning and behaviour cloning."""

from .expert import InversionExpert

__all__ = ["InversionExpert"]
