"""Every shell command of the README and docs/: each parses with the CLI it names (a flag the docs show
and the code no longer takes fails here), and the README's own run at their smallest size."""

import argparse
import re
import shlex
from pathlib import Path

import pytest
from inversion_gym.agents import cli as project_cli
from inversion_gym.agents import dagger, ensemble, selection

from tests import cli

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


def _readme(command_start: str) -> list[str]:
    hits = [shlex.split(c)[1:] for p, c in COMMANDS if p == "README.md" and c.startswith(command_start)]
    assert hits, command_start
    return hits[0]


def _smaller(args: list[str], **values) -> list[str]:
    """``args`` with each ``--flag value`` of ``values`` (underscores for dashes) replaced."""
    args = list(args)
    for flag, value in values.items():
        flag = "--" + flag.replace("_", "-")
        if flag in args:
            args[args.index(flag) + 1] = str(value)
        else:
            args += [flag, str(value)]
    return args


@pytest.mark.slow
def test_the_readmes_evaluate_commands_run_at_their_smallest(tmp_path):
    enjoy = _smaller(_readme("python evaluate.py enjoy"), episodes=1, video=tmp_path / "gifs")
    proc = cli.run(*enjoy, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert list((tmp_path / "gifs").glob("*.gif"))
    suite = _smaller(_readme("python evaluate.py suite --agent"), episodes=2) + ["--no-plots"]
    proc = cli.run(*suite, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    sequence = _smaller(_readme("python evaluate.py suite --task sequence"), episodes=1, video=tmp_path / "mp4")
    proc = cli.run(*sequence, "--video-episodes", "1", "--no-plots", cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "mp4").glob("*.mp4"))) >= 1
