#!/usr/bin/env python
"""Train a residual (or direct) SB3 agent on an inversion_gym env, with rl_zoo3's conventions.

    python train.py --algo sac --env InversionGym/PhiAlphaBeta-v0 -n 100000 --seed 0 \\
        --conf-file agents/hyperparams/sac_residual_phi_alpha_beta.yml --eval-freq 10000

The flags and the run folder are ``python train.py --help``'s; the work is ``inversion_gym.agents.experiment``'s.
"""

import sys

from inversion_gym.agents.cli import train_main

if __name__ == "__main__":
    sys.exit(train_main())
