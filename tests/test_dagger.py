"""DAgger (agents.dagger): the teacher's labels, flown as the student's actions, are the teacher's flight; the
run's options and its ensembles (agents.ensemble)."""

import math

import numpy as np
import pytest
from inversion_gym.agents import dagger as distill
from inversion_gym.agents import ensemble, mpc
from inversion_gym.agents.errors import CLIError

from inversion_gym.envs import ManeuverEnv


@pytest.mark.slow
def test_the_labels_fly_the_offset_free_mpc():
    """On a draw whose ailerons saturate, the teacher's labels (its surface commands as residuals at the
    student's scale, twice the position limits) flown in the student's env give the offset-free MPC's own
    episode (flown at its 90 deg residual scale) to 1e-3 of its error, and every
    label lies in the action space."""
    seed, short = 950_003, {"duration": 3.0}  # the draw's roll saturates the ailerons within 3 s
    job = (seed, None, {**distill.COMMAND_KWARGS, **short}, 0.0, None)
    observations, labels, rms, termination = distill.teacher_episode(job)
    assert termination == "time_limit" and np.all(np.abs(labels) <= 1.0)
    assert observations.shape == (len(labels), 52)  # with the mismatch and the command
    env = ManeuverEnv(**{**distill.ENV_KWARGS, **short, "residual_scale_deg": (mpc.SCALE_DEG,) * 3})
    info, failures = mpc.fly(env, seed, distill.TEACHER)
    direct = float(np.sqrt(np.mean(np.square(info["rms_error_deg_per_output"]))))
    assert failures == 0 and abs(rms - direct) <= 1e-3 * direct, (rms, direct)
    law = ManeuverEnv(**distill.ENV_KWARGS, **short)
    law.reset(seed=seed)
    while True:  # the zero residual is the hedged law, which this draw saturates: the labels are not zero
        _, _, terminated, truncated, law_info = law.step(np.zeros(3, np.float32))
        if terminated or truncated:
            break
    assert law_info["rms_error_deg"] > 2 * info["rms_error_deg"]


@pytest.mark.slow
def test_the_mixture_flies_the_teacher_at_its_share(tmp_path):
    """With ``teacher_share`` 1 the student's flight is the teacher's own (same states, same labels); with 0
    a zero-initialised student flies the law, so its labels differ."""
    kwargs = {**distill.COMMAND_KWARGS, "duration": 1.5}
    student = distill.new_student(0, [16, 16], kwargs)
    student.save(tmp_path / "student.zip")
    path = str(tmp_path / "student.zip")
    seed = 950_003
    x_teacher, y_teacher, *_ = distill.teacher_episode((seed, None, kwargs, 0.0, None))
    x_mix, y_mix, *_ = distill.teacher_episode((seed, path, kwargs, 1.0, None))
    np.testing.assert_array_equal(x_mix, x_teacher)
    np.testing.assert_array_equal(y_mix, y_teacher)
    x_own, _, *_ = distill.teacher_episode((seed, path, kwargs, 0.0, None))
    assert x_own.shape == x_teacher.shape and np.abs(x_own - x_teacher).max() > 1e-3


def test_a_law_skip_student_sets_the_surfaces_itself():
    """``law_skip``: the gain is the limits over the student's residual scale (0.5), and the zero-initialised
    actor commands zero surfaces (not a zero residual): with ideal actuators the law's saturated command
    never reaches them (at one control step an agent step; over a longer one the law's command moves under
    the held action)."""
    from inversion_gym.agents.skip import LawSkipActor

    kwargs = {**distill.COMMAND_KWARGS, "actuators": "ideal", "duration": 1.0, "action_repeat": 1}
    student = distill.new_student(0, [16, 16], kwargs, law_skip=True)
    assert isinstance(student.actor, LawSkipActor) and student.actor.skip_gain == (0.5, 0.5, 0.5)
    env = ManeuverEnv(**kwargs)
    obs, _ = env.reset(seed=950_003)
    law_max = 0.0
    for _ in range(20):
        obs, _, terminated, truncated, info = env.step(student.predict(obs, deterministic=True)[0])
        law_max = max(law_max, float(np.abs(info["u_inv"]).max()))
        np.testing.assert_allclose(info["u_applied"], 0.0, atol=1e-6)
    assert law_max > math.radians(5.0)


def test_refit_fits_a_fresh_law_skip_student_to_the_resumed_data(tmp_path, monkeypatch):
    """``resume`` with ``refit`` and ``law_skip``: a fresh law-skip student is fitted to the resumed run's
    labels (its fit beats the zero-initialised actor's), saved beside the run's last iteration and recorded
    as a refit row; the run opens one pool of workers, the refit's validation flying in it."""
    import json

    import torch
    from inversion_gym.agents.skip import LawSkipActor
    from stable_baselines3 import SAC

    run, out = tmp_path / "run", tmp_path / "out"
    run.mkdir()
    kwargs = {**distill.COMMAND_KWARGS, "duration": 1.0}
    x, y, *_ = distill.teacher_episode((950_003, None, kwargs, 0.0, None))
    np.savez_compressed(run / "data.npz", observations=x, labels=y)
    distill.new_student(0, [16, 16], kwargs).save(run / "student_4.zip")
    (run / "history.json").write_text(json.dumps({"iterations": [{"iteration": 4}]}))
    monkeypatch.setattr(distill, "COMMAND_KWARGS", kwargs)
    config = distill.DAggerConfig(
        refit=True, law_skip=True, observe_command=True, iterations=0, validation_episodes=1, net_arch=(16, 16)
    )
    opened = []

    class Counted(_InProcess):
        def __init__(self, workers):
            opened.append(workers)

    monkeypatch.setattr(distill, "Pool", Counted)
    distill.run(config, out, resume=run)
    assert opened == [config.workers]
    row = json.loads((out / "history.json").read_text())["iterations"][-1]
    assert row["iteration"] == 4 and row["flown_by"] == "refit" and row["samples"] == len(x)
    student = SAC.load(out / "student_4_refit.zip", device="cpu")
    assert isinstance(student.actor, LawSkipActor)
    fresh = distill.new_student(0, [16, 16], kwargs, law_skip=True)
    obs = torch.as_tensor(x)
    with torch.no_grad():
        fitted = float(torch.mean((student.actor(obs, deterministic=True) - torch.as_tensor(y)) ** 2))
        start = float(torch.mean((fresh.actor(obs, deterministic=True) - torch.as_tensor(y)) ** 2))
    assert fitted < 0.5 * start and abs(fitted - row["final_bc_mse"]) < 0.5 * row["final_bc_mse"] + 1e-6


def test_a_train_envelope_draws_the_training_maneuvers_from_it(monkeypatch, capsys):
    """``train_envelope``: a training flight's commanded maneuver (lambda_c and phi*, read from the observed
    command) lies in the given ranges, where the same seed's default draw does not; a bad range is refused
    in one line before any flight."""
    from inversion_gym.envs.layout import OBS, OBS_SCALE

    kwargs = {**distill.COMMAND_KWARGS, "duration": 0.1}
    envelope = {"phi": [100.0, 110.0], "lambda_c": [2.5, 2.6]}
    seed = 950_003

    def command(train_envelope):
        first = distill.teacher_episode((seed, None, kwargs, 0.0, train_envelope))[0][0]
        value = first * OBS_SCALE[0]  # the observation's scales for the task phi_alpha_beta
        phi_star = value[OBS["command"]][0] + value[OBS["command_to_go"]][0]
        return value[OBS["command_lambda"]][0], math.degrees(phi_star)

    lam, phi_star = command(envelope)
    assert 2.5 <= lam <= 2.6 and 100.0 <= phi_star <= 110.0, (lam, phi_star)
    lam, phi_star = command(None)
    assert not (2.5 <= lam <= 2.6 and 100.0 <= phi_star <= 110.0), (lam, phi_star)
    assert distill.main(["--out", "unused", "--train-envelope", "lambda_c:[2,300]"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "train envelope" in err[0] and "lambda_c" in err[0] and "300" in err[0], err


def test_an_iteration_records_the_training_envelope_it_drew_from(tmp_path, monkeypatch):
    """Each iteration's history row names the training envelope its new maneuvers came from (None: the
    default envelope), so that a run resumed with another envelope stays readable."""
    import json

    monkeypatch.setattr(distill, "COMMAND_KWARGS", {**distill.COMMAND_KWARGS, "duration": 0.2})
    monkeypatch.setattr(distill, "Pool", _InProcess)
    argv = ["--out", str(tmp_path / "out"), "--observe-command", "--iterations", "1"]
    argv += ["--episodes", "1", "--workers", "1", "--validation-episodes", "1", "--epochs", "1"]
    argv += ["--net-arch", "16", "16", "--train-envelope", "lambda_c:[2.5,2.6]"]
    assert distill.main(argv) == 0
    row = json.loads((tmp_path / "out" / "history.json").read_text())["iterations"][-1]
    assert row["iteration"] == 0 and row["train_envelope"] == {"lambda_c": [2.5, 2.6]}


def test_an_ensemble_flies_the_mean_of_its_students_actions(tmp_path):
    """agents.ensemble: the ensemble zip, loaded like any agent, acts as the mean of its members'
    own deterministic actions, each member loaded from its own zip; a zip that is not a law-skip student is
    refused in one line naming it."""
    import torch
    from inversion_gym.agents.loading import load_agent

    kwargs = distill.COMMAND_KWARGS
    paths = []
    for seed in (1, 2, 3):
        student = distill.new_student(seed, [16, 16], kwargs, law_skip=True)
        noise = torch.Generator().manual_seed(seed)
        with torch.no_grad():
            for p in student.policy.actor.parameters():  # members unlike one another and the zero residual
                p.add_(0.3 * torch.randn(p.shape, generator=noise))
        paths.append(tmp_path / f"student_{seed}.zip")
        student.save(paths[-1])
    assert ensemble.main(["--out", str(tmp_path / "ens.zip"), *map(str, paths)]) == 0
    model, meta = load_agent(tmp_path / "ens.zip")
    assert meta["env_kwargs"] == kwargs and meta["members"] == [p.name for p in paths]
    x, *_ = distill.teacher_episode((950_003, None, {**kwargs, "duration": 0.2}, 0.0, None))
    members = [load_agent(p)[0].predict(x, deterministic=True)[0] for p in paths]
    assert np.ptp(members, axis=0).max() > 1e-2  # the members differ, so a mean is not one of them
    np.testing.assert_allclose(model.predict(x, deterministic=True)[0], np.mean(members, axis=0), atol=1e-6)
    plain = distill.new_student(0, [16, 16], kwargs)  # an MlpPolicy student, not a law-skip one
    plain.save(tmp_path / "plain.zip")
    with pytest.raises(CLIError) as exc:
        ensemble.ensemble_students([str(paths[0]), str(tmp_path / "plain.zip")], tmp_path / "bad.zip")
    assert "plain.zip" in str(exc.value) and "law-skip" in str(exc.value) and "\n" not in str(exc.value)
    assert not (tmp_path / "bad.zip").exists()


class _InProcess:
    """A pool that maps in this process: the test's module is not importable by a worker."""

    def __init__(self, workers):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    map = staticmethod(lambda f, jobs: list(map(f, jobs)))


def test_conditions_fly_the_protocols_settings_in_turn(tmp_path, monkeypatch):
    """``conditions``: training draw k flies condition k modulo their number with that condition's turbulence,
    sensor noise and fault as the protocol file writes them (read here with PyYAML), on the student's own
    settings; the student is validated on each condition, and the pooled departures are their sum."""
    import dataclasses
    import json
    from pathlib import Path

    import yaml
    from inversion_gym.agents import benchmark

    protocols = Path(benchmark.__file__).with_name("protocols")
    protocol = yaml.safe_load(protocols.joinpath(f"{benchmark.LATEST_PROTOCOL}.yml").read_text())
    names = ("clean", "stuck_aileron", "severe")
    kwargs = {**distill.COMMAND_KWARGS, "duration": 0.2}
    monkeypatch.setattr(distill, "COMMAND_KWARGS", kwargs)
    monkeypatch.setattr(distill, "Pool", _InProcess)
    flown = []
    real_episode = distill.teacher_episode

    def recording(job):
        flown.append(job)
        return real_episode(job)

    monkeypatch.setattr(distill, "teacher_episode", recording)
    config = distill.DAggerConfig(
        iterations=1, episodes=5, workers=1, epochs=1, net_arch=(16, 16), validation_episodes=2,
        observe_command=True, conditions=distill.resolve_conditions(names),
    )  # fmt: skip
    distill.run(config, tmp_path / "out")
    assert [job[0] for job in flown] == list(range(distill.TRAIN_SEED, distill.TRAIN_SEED + 5))
    for k, job in enumerate(flown):
        spec = protocol["conditions"][names[k % 3]]
        expected = {**kwargs, **(spec.get("env") or {})}
        if spec.get("fault"):
            expected["fault"] = spec["fault"]
        assert job[2] == expected, (k, job[2])
    assert flown[1][2]["fault"] == "stuck:aileron:2" and "fault" not in flown[0][2]
    row = json.loads((tmp_path / "out" / "history.json").read_text())["iterations"][-1]
    assert list(row["validation_conditions"]) == list(names)
    assert row["validation"]["departures"] == sum(v["departures"] for v in row["validation_conditions"].values())
    assert len(row["validation_per_episode"]) == 2 * len(names)
    refit = dataclasses.replace(config, iterations=0, refit=True, law_skip=True)
    distill.run(refit, tmp_path / "refit", resume=tmp_path / "out")  # a refit is validated the same way
    row = json.loads((tmp_path / "refit" / "history.json").read_text())["iterations"][-1]
    assert row["flown_by"] == "refit" and list(row["validation_conditions"]) == list(names)


def test_conditions_all_and_a_wrong_name(capsys):
    """``all`` is every condition of the protocol file in its order; an unknown name is refused in one line
    that names it, before any flight."""
    from pathlib import Path

    import yaml
    from inversion_gym.agents import benchmark

    protocols = Path(benchmark.__file__).with_name("protocols")
    protocol = yaml.safe_load(protocols.joinpath(f"{benchmark.LATEST_PROTOCOL}.yml").read_text())
    assert distill.resolve_conditions(["all"]) == tuple(protocol["conditions"])
    assert distill.resolve_conditions(None) is None
    assert distill.main(["--out", "unused", "--conditions", "clean", "stuck_flap"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stuck_flap" in err[0] and "conditions" in err[0], err


SHIPPED = "sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta.zip"


def _pretrained(name: str):
    from pathlib import Path

    return Path(distill.__file__).resolve().parent / "pretrained" / name


def test_env_from_puts_the_student_on_the_agents_base_with_the_residual_widened():
    """``env_from``: the student's env is the agent's recorded env (as its loaded model records it), the task
    dropped, with the residual at twice the position limits, the law's command clipped, the teacher's weights
    equal and no residual penalty; the gated composite's recorded env is exactly this one."""
    import json
    from pathlib import Path

    from inversion_gym.agents.loading import load_agent

    path = _pretrained(SHIPPED)
    recorded = dict(load_agent(path)[1]["env_kwargs"])
    del recorded["task"]
    recorded.update(residual_scale_deg=[43.0, 60.0, 50.0], clip_inversion=True, reward_error_scale_deg=1.0)
    recorded.update(residual_penalty=0.0, observe_command=True)
    config = distill.DAggerConfig(env_from=str(path), observe_command=True)
    assert config.env_kwargs == recorded
    gated = json.loads((Path(__file__).resolve().parents[1] / "docs/results/gated.json").read_text())
    assert gated["env"]["env_kwargs"] == recorded and gated["env"]["env_id"] == distill.ENV_ID
    assert ManeuverEnv(**config.env_kwargs).config.residual_scale_deg == (43.0, 60.0, 50.0)


@pytest.mark.parametrize(
    "name, culprit",
    [
        ("sac_direct_phi_alpha_beta.zip", "direct"),
        ("sac_compensated_incremental_reconfigure_p_alpha_beta.zip", "p_alpha_beta"),
    ],
)
def test_env_from_refuses_an_agent_the_ceiling_cannot_teach(tmp_path, capsys, name, culprit):
    """An agent in direct mode or of another task gives no student's env: one line naming the zip and why,
    before any flight or folder."""
    out = tmp_path / "out"
    assert distill.main(["--out", str(out), "--env-from", str(_pretrained(name))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0] and culprit in err[0], err
    assert not out.exists()
