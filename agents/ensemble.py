"""One zip that flies the mean action of several law-skip students (``skip.LawSkipEnsembleSACPolicy``).

The students of a law-skip DAgger run (``agents.dagger``, ``law_skip``) share the interface (env settings,
skip gain, network shape); their actors are copied into one ensemble policy, and the zip carries the
students' env settings and names, so that the suite and ``load`` rebuild them like any agent's::

    python -m inversion_gym.agents.ensemble --out ENSEMBLE.zip logs/dagger/student_{11..25}.zip
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import torch

from .errors import CLIError
from .residual import ALGOS
from .skip import LawSkipEnsembleSACPolicy, LawSkipSACPolicy
from .zips import META_KEY

__all__ = ["ensemble_students"]


def ensemble_students(paths: list[str], out: str | Path):
    """Save the ensemble of the law-skip students at ``paths`` to ``out``; returns the model."""
    if len(paths) < 2:
        raise CLIError("students: give two or more zips")
    torch.set_num_threads(1)
    students = [ALGOS["sac"].load(p, device="cpu") for p in paths]
    meta = getattr(students[0], META_KEY)
    for path, s in zip(paths, students, strict=True):
        if not isinstance(s.policy, LawSkipSACPolicy) or isinstance(s.policy, LawSkipEnsembleSACPolicy):
            raise CLIError(f"{path} is not a law-skip student")
        if getattr(s, META_KEY) != meta or s.policy_kwargs != students[0].policy_kwargs:
            raise CLIError(f"{path} has another interface than {paths[0]}")
    model = ALGOS["sac"](
        LawSkipEnsembleSACPolicy,
        gym.make(meta["env_id"], **meta["env_kwargs"]),
        seed=0,
        device="cpu",
        policy_kwargs={**students[0].policy_kwargs, "members": len(students)},
        buffer_size=1,
    )
    for member, s in zip(model.policy.actor.members, students, strict=True):
        member.load_state_dict(s.policy.actor.state_dict())
    setattr(model, META_KEY, {**meta, "members": [Path(p).name for p in paths]})
    model.save(out)
    return model


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m inversion_gym.agents.ensemble", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("students", nargs="+", help="law-skip student zips of a DAgger run")
    parser.add_argument("--out", required=True, help="the ensemble's zip")
    args = parser.parse_args(argv)
    try:
        ensemble_students(args.students, args.out)
    except CLIError as exc:
        print(f"ensemble: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({len(args.students)} members)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
