"""One zip that flies the mean action of several law-skip students (``agents.skip.LawSkipEnsembleSACPolicy``).

The students of ``bench/distill_mpc.py --law-skip`` share the interface (env settings, skip gain, network
shape); their actors are copied into one ensemble policy, and the zip carries the students' env settings
and names, so the suite and ``load`` rebuild them like any agent's::

    python bench/ensemble_students.py --out ENSEMBLE.zip logs/distill6/student_{11..25}.zip
"""

from __future__ import annotations

import argparse
from pathlib import Path


def ensemble(paths: list[str], out: str | Path):
    """Save the ensemble of the law-skip students at ``paths`` to ``out``; returns the model."""
    import gymnasium as gym
    import torch
    from inversion_gym.agents.io import META_KEY
    from inversion_gym.agents.skip import LawSkipEnsembleSACPolicy, LawSkipSACPolicy
    from stable_baselines3 import SAC

    import inversion_gym  # noqa: F401  (registers the ids)

    torch.set_num_threads(1)
    students = [SAC.load(p, device="cpu") for p in paths]
    meta = getattr(students[0], META_KEY)
    for path, s in zip(paths, students, strict=True):
        if not isinstance(s.policy, LawSkipSACPolicy) or isinstance(s.policy, LawSkipEnsembleSACPolicy):
            raise SystemExit(f"ensemble_students.py: {path} is not a law-skip student")
        if getattr(s, META_KEY) != meta or s.policy_kwargs != students[0].policy_kwargs:
            raise SystemExit(f"ensemble_students.py: {path} has another interface than {paths[0]}")
    model = SAC(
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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("students", nargs="+", help="law-skip student zips of bench/distill_mpc.py")
    parser.add_argument("--out", required=True, help="the ensemble's zip")
    args = parser.parse_args(argv)
    if len(args.students) < 2:
        parser.error("students: give two or more zips")
    ensemble(args.students, args.out)
    print(f"wrote {args.out} ({len(args.students)} members)")


if __name__ == "__main__":
    main()
