"""Running the project's CLIs in the test process: the same ``main`` functions the scripts call, their exit
code and what they wrote to stdout and stderr, without paying a fresh interpreter for each run (the scripts
themselves are run as subprocesses by ``test_house.test_the_scripts_run_as_scripts``)."""

import contextlib
import io
import subprocess
from pathlib import Path

from inversion_gym.agents import cli

ROOT = Path(__file__).resolve().parents[1]
MAINS = {"train.py": cli.train_main, "evaluate.py": cli.evaluate_main}


def run(script, *args, cwd=None) -> subprocess.CompletedProcess:
    """Run ``script`` (``train.py`` or ``evaluate.py``, a path or a name) with ``args`` in this process."""
    main = MAINS[Path(script).name]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.ExitStack() as stack:
        stack.enter_context(contextlib.redirect_stdout(out))
        stack.enter_context(contextlib.redirect_stderr(err))
        if cwd is not None:
            stack.enter_context(contextlib.chdir(cwd))
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse's own errors (usage, exit code 2)
            code = exc.code if isinstance(exc.code, int) else 1
    return subprocess.CompletedProcess([script, *args], code, out.getvalue(), err.getvalue())
