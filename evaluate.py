#!/usr/bin/env python
"""Evaluate the inversion baseline and trained agents: ``paper``, ``suite``, ``seeds``, ``enjoy``, ``jumps``.

    python evaluate.py paper
    python evaluate.py suite --agent agents/retired/sac_residual_phi_alpha_beta.zip --agent-envelope

The subcommands and flags are ``python evaluate.py --help``'s; the work is ``inversion_gym.agents.evaluation``'s.
"""

import sys

from inversion_gym.agents.cli import evaluate_main

if __name__ == "__main__":
    sys.exit(evaluate_main())
