"""Seed ranges, kept apart so that no held-out draw is ever trained or selected on.

* training: seeds in [0, ``TRAIN_SEED_LIMIT``); its evaluation draws (``EvalCallback``) are the training
  seed + ``EVAL_SEED_OFFSET``;
* held-out draws from ``SUITE_MIN_SEED`` up: checkpoints are selected on ``VALIDATION_SEED`` + i and
  results reported on ``TEST_SEED`` + i (``evaluate.py suite``'s default).
"""

TRAIN_SEED_LIMIT = 400_000
EVAL_SEED_OFFSET = 500_000
SUITE_MIN_SEED = 900_000
VALIDATION_SEED = 950_000
TEST_SEED = 1_000_000

__all__ = ["TRAIN_SEED_LIMIT", "EVAL_SEED_OFFSET", "SUITE_MIN_SEED", "VALIDATION_SEED", "TEST_SEED"]
