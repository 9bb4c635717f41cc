"""Every shell command of the README and docs/: each parses with the CLI it names (a flag the docs show
and the code no longer takes fails here), and each runs, at its smallest size, in a sandbox."""

import argparse
import contextlib
import filecmp
import io
import re
import shlex
import shutil
from pathlib import Path

import pytest
from inversion_gym.agents import cli as project_cli
from inversion_gym.agents import dagger, ensemble, selection

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MAINS = {
    "train.py": project_cli.train_main,
    "evaluate.py": project_cli.evaluate_main,
    "inversion_gym.agents.selection": selection.main,
    "inversion_gym.agents.dagger": dagger.main,
    "inversion_gym.agents.ensemble": ensemble.main,
}


def _loops(lines: list[str]) -> list[str]:
    """A block's commands with each ``for v in a b ...; do`` loop's variable set to its first value."""
    values, out = {}, []
    for line in lines:
        for var, first in re.findall(r"for (\w+) in (\S+)[^;]*;", line):
            values[var] = first
        line = re.sub(r"^(for \w+ in [^;]*; do\s*)+", "", line).strip()
        if line.startswith("done"):
            continue
        for var, value in values.items():
            line = line.replace(f"${{{var}}}", value).replace(f"${var}", value)
        out.append(line)
    return out


def documented_commands() -> list[tuple[str, str]]:
    """(page, command) for every ``python ...`` command of the pages' bash blocks (continuations joined,
    comments dropped)."""
    found = []
    for page in PAGES:
        for block in re.findall(r"```bash\n(.*?)```", page.read_text(), re.S):
            joined = re.sub(r"\\\n\s*", " ", block)
            lines = [re.sub(r"\s+#.*$", "", line).strip() for line in joined.splitlines()]
            for line in _loops([x for x in lines if x and not x.startswith("#")]):
                for part in line.split("&&"):
                    part = part.strip()
                    if part.startswith("python ") and "..." not in part:
                        found.append((page.name, part))
    return found


COMMANDS = documented_commands()


class Parsed(Exception):
    pass


def _target(argv: list[str]) -> tuple[str, list[str]]:
    if argv[1] == "-m":
        return argv[2], argv[3:]
    return Path(argv[1]).name, argv[2:]


def test_the_docs_show_commands_of_every_cli():
    names = {_target(shlex.split(c))[0] for _, c in COMMANDS}
    assert {"train.py", "evaluate.py", "inversion_gym.agents.selection", "inversion_gym.agents.dagger"} <= names
    assert len(COMMANDS) >= 30


@pytest.mark.parametrize("page, command", COMMANDS, ids=[f"{p}:{i}" for i, (p, _) in enumerate(COMMANDS)])
def test_every_documented_command_parses(page, command, monkeypatch):
    argv = shlex.split(command)
    name, args = _target(argv)
    if name in ("sync_docs.py", "pytest"):
        assert (ROOT / "tools" / "sync_docs.py").is_file() or name == "pytest"
        return
    assert name in MAINS, f"{page}: {command}: an unknown CLI"
    original = argparse.ArgumentParser.parse_args

    def parse_only(self, *a, **k):
        raise Parsed(original(self, *a, **k))

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_only)
    with pytest.raises(Parsed):
        try:
            MAINS[name](args)
        except SystemExit as exc:  # argparse refused a documented flag
            pytest.fail(f"{page}: {command}: the CLI refused it (exit {exc.code})")


# ---- every documented command runs, at its smallest ---------------------------------------------------
#: The documented placeholders: files the sandbox holds under their names, copies of shipped agents (the
#: seed runs of one recipe are copies of one zip).
PLACEHOLDERS = {
    "path/to/agent.zip": "pretrained/sac_compensated_incremental_reconfigure_p_alpha_beta.zip",
    "RUN1.zip": "retired/sac_residual_phi_alpha_beta.zip",
    "RUN2.zip": "retired/sac_residual_phi_alpha_beta.zip",
    "RUN3.zip": "retired/sac_residual_phi_alpha_beta.zip",
    "A.zip": "pretrained/sac_direct_phi_alpha_beta.zip",
    "B.zip": "pretrained/sac_direct_phi_alpha_beta.zip",
    "SEED1.zip": "pretrained/sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta.zip",
    "SEED2.zip": "pretrained/sac_filtered_compensated_incremental_reconfigure_phi_alpha_beta.zip",
}
#: Run elsewhere: the test command itself, and the docs' generator (``test_docs`` runs it on every block).
ELSEWHERE = ("python -m pytest", "python tools/sync_docs.py")
#: Per CLI and subcommand, the flags set to their smallest (a flag the command has keeps its place).
SMALLEST = {
    "train.py": {
        "-n": 64,
        "--eval-freq": 32,
        "--eval-episodes": 1,
        "--n-eval-envs": 1,
        "--save-freq": 32,
        "--n-envs": 2,
        "--n-trials": 1,
        "--n-evaluations": 1,
    },
    "suite": {"--episodes": 2, "--video-episodes": 1},
    "seeds": {"--episodes": 2},
    "enjoy": {"--episodes": 1},
    "benchmark": {"--episodes": 1, "--workers": 1},
    "inversion_gym.agents.selection": {"--episodes": 2},
    "inversion_gym.agents.dagger": {
        "--iterations": 1,
        "--episodes": 1,
        "--validation-episodes": 1,
        "--epochs": 1,
        "--workers": 1,
    },
}
#: The smallest training: a short buffer and warm-up, and behaviour cloning on a few samples where the
#: recipe clones (``pretrain``).
SMALL_HYPERPARAMS = ["buffer_size:2000", "learning_starts:16", "batch_size:16", "gradient_steps:1"]
SMALL_PRETRAIN = "pretrain:{expert: incremental, samples: 64, epochs: 1, anchor_steps: 1}"
SMALL_SELECT = "select:{episodes: 1, every: 0}"
#: The gated composite's recipe at its smallest (agents.gated: one DAgger iteration of one draw, one
#: validation draw a stuck cell of one envelope).
SMALL_GATED = ["iterations:1", "episodes:1", "validation_episodes:1", "selection_episodes:1", "workers:1"]
SMALL_GATED += ["epochs:1", "net_arch:[16,16]", "selection_tasks:[phi_alpha_beta]"]
CONDITIONS = 9  # the benchmark's conditions, a recipe's ``conditions: all``
ALIASES = {"-n": ("--n-timesteps", "--timesteps"), "--hyperparams": ("-params",)}


def _set(args: list[str], flag: str, value) -> list[str]:
    """``args`` with ``flag``'s value (or an alias's) set to ``value``, appended where it has none."""
    for name in (flag, *ALIASES.get(flag, ())):
        if name in args:
            args[args.index(name) + 1] = str(value)
            return args
    return args + [flag, str(value)]


def _extend(args: list[str], flag: str, items: list[str]) -> list[str]:
    """``items`` added to a many-valued ``flag`` (after its values where the command has it)."""
    for name in (flag, *ALIASES.get(flag, ())):
        if name in args:
            i = args.index(name) + 1
            while i < len(args) and not args[i].startswith("-"):
                i += 1
            return args[:i] + items + args[i:]
    return args + [flag, *items]


def smallest(command: str, sandbox: Path) -> tuple[str, list[str]]:
    """The documented command as run here: its CLI and arguments, placeholders filled, brace lists
    expanded to the files the run before it made, and its sizes at their smallest."""
    name, args = _target(shlex.split(command))
    expanded = []
    for a in args:
        braces = re.fullmatch(r"(.*)\{(\d+)\.\.(\d+)\}(.*)", a)
        if braces:  # a shell brace list of a run's files: those this smaller run wrote
            head, _, _, tail = braces.groups()
            expanded += sorted(str(p.relative_to(sandbox)) for p in sandbox.glob(f"{head}*{tail}"))
        else:
            expanded.append(a)
    args = expanded
    key = name if name != "evaluate.py" else args[0]
    for flag, value in SMALLEST.get(key, {}).items():
        if flag in ("--n-trials", "--n-evaluations") and "-optimize" not in args:
            continue
        if flag == "--video-episodes" and "--video" not in args:
            continue
        args = _set(args, flag, value)
    if key == "benchmark" and "--tasks" not in args:  # an agent's own task (the ceiling: test_benchmark)
        args += ["--tasks", "p_alpha_beta"]
    if name == "train.py" and "gated" in args[args.index("--algo") + 1 :][:1]:
        return name, _extend(args, "--hyperparams", SMALL_GATED)
    if name == "train.py":
        conf = args[args.index("--conf-file") + 1] if "--conf-file" in args else None
        recipe = (ROOT / conf).read_text() if conf else ""
        extra = SMALL_HYPERPARAMS + ([SMALL_PRETRAIN] if "pretrain:" in recipe else [])
        if "select:" in recipe:  # the in-run selection at the start and the end, on one draw a cell
            extra.append(SMALL_SELECT)
        if "conditions:" in recipe:  # one env per training condition
            args = _set(args, "--n-envs", CONDITIONS)
        args = _extend(args, "--hyperparams", extra) + ["--no-progress"]
    return name, args


def _sandbox(tmp_path: Path) -> Path:
    """A folder that looks like the repository to the commands: the recipes, copies of the shipped agents
    (a command that writes one writes the copy) and the folders the docs write to."""
    (tmp_path / "agents").mkdir()
    (tmp_path / "agents" / "hyperparams").symlink_to(ROOT / "agents" / "hyperparams")
    for folder in ("pretrained", "retired"):
        shutil.copytree(ROOT / "agents" / folder, tmp_path / "agents" / folder)
    for folder in ("docs/results", "docs/figures", "results", "figures", "logs"):
        (tmp_path / folder).mkdir(parents=True)
    for placeholder, shipped in PLACEHOLDERS.items():
        (tmp_path / placeholder).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / "agents" / shipped, tmp_path / placeholder)
    return tmp_path


def _run(name: str, args: list[str], cwd: Path) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), contextlib.chdir(cwd):
        try:
            code = MAINS[name](args)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return code or 0, err.getvalue()[-2000:]


PAGES_WITH_COMMANDS = sorted({p for p, c in COMMANDS if not c.startswith(ELSEWHERE)})


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES_WITH_COMMANDS)
def test_every_documented_command_runs_at_its_smallest(page, tmp_path):
    """The page's commands in their order (a run a later command reads is made by an earlier one), each at
    its smallest size, in a sandbox: every one exits 0."""
    sandbox = _sandbox(tmp_path)
    failures = []
    for _, command in [(p, c) for p, c in COMMANDS if p == page and not c.startswith(ELSEWHERE)]:
        name, args = smallest(command, sandbox)
        code, err = _run(name, args, sandbox)
        if code != 0:
            failures.append(f"{command}\n  ran as {name} {shlex.join(args)}\n  exit {code}: {err}")
    assert not failures, "\n".join(failures)
    if page == "README.md":  # the enjoy GIFs and the sequence's MP4s, into the README's videos/
        assert list((sandbox / "videos").glob("*.gif")) and list((sandbox / "videos").glob("*.mp4"))
    for shipped in sorted((ROOT / "agents" / "pretrained").glob("*.zip")):  # no command overwrote one
        assert filecmp.cmp(shipped, sandbox / "agents" / "pretrained" / shipped.name, shallow=False)


def test_the_smallest_run_keeps_the_command_and_only_shrinks_it(tmp_path):
    name, args = smallest(
        "python train.py --algo sac --env InversionGym/PhiAlphaBeta-v0 -n 200000 --seed 0 --hyperparams "
        'learning_rate:0.0003 "policy_kwargs:{net_arch: [128, 128]}" --eval-freq 25000',
        tmp_path,
    )
    assert name == "train.py"
    assert args[: args.index("-n") + 2] == ["--algo", "sac", "--env", "InversionGym/PhiAlphaBeta-v0", "-n", "64"]
    hp = args.index("--hyperparams")
    assert args[hp + 1 : hp + 3] == ["learning_rate:0.0003", "policy_kwargs:{net_arch: [128, 128]}"]
    assert "buffer_size:2000" in args and args[args.index("--eval-freq") + 1] == "32"
    assert not any(a.startswith("pretrain:") for a in args)  # the command's recipe clones nothing
    (tmp_path / "logs" / "d").mkdir(parents=True)
    for i in (11, 12):
        (tmp_path / "logs" / "d" / f"student_{i}.zip").touch()
    name, args = smallest("python -m inversion_gym.agents.ensemble --out x.zip logs/d/student_{11..25}.zip", tmp_path)
    assert args == ["--out", "x.zip", "logs/d/student_11.zip", "logs/d/student_12.zip"]
    name, args = smallest("python evaluate.py benchmark --agent path/to/agent.zip --json my.json", tmp_path)
    assert args[:3] == ["benchmark", "--agent", "path/to/agent.zip"]
    assert args[args.index("--episodes") + 1] == "1" and args[args.index("--tasks") + 1] == "p_alpha_beta"
