"""The README and docs: their generated blocks agree with the results files and the env's docstring."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import sync_docs  # noqa: E402


@pytest.mark.parametrize("name", sync_docs.FILES)
def test_generated_blocks_are_current(name):
    text = (ROOT / name).read_text()
    assert sync_docs.BLOCK.search(text) or name == "docs/model.md"
    assert sync_docs.synced(text) == text, f"{name} is stale: run python tools/sync_docs.py"


def test_every_block_has_a_renderer_and_the_env_card_is_the_docstring():
    import inspect

    from inversion_gym.envs import ManeuverEnv

    env_md = (ROOT / "docs" / "env.md").read_text()
    assert inspect.cleandoc(ManeuverEnv.__doc__).replace("## ", "### ") in env_md
    for name in sync_docs.FILES:
        for m in sync_docs.BLOCK.finditer((ROOT / name).read_text()):
            assert m.group("name") in sync_docs.RENDER


def test_the_headline_table_reads_the_suite_json():
    import json

    suite = json.loads((ROOT / "docs" / "results" / "suite.json").read_text())
    readme = (ROOT / "README.md").read_text()
    for method, r in suite["methods"].items():
        assert f"| {sync_docs.LABELS.get(method, method)} | {r['rms_error_deg']:.4g} " in readme


def test_readme_is_a_short_front_door():
    readme = (ROOT / "README.md").read_bytes()
    assert len(readme) <= 15_000, len(readme)
    text = readme.decode()
    for phrase in ("issue", "previous stop", "this stop", "MODEL.md"):
        assert phrase not in text.lower() if phrase != "MODEL.md" else phrase not in text
    for link in (
        "docs/model.md",
        "docs/env.md",
        "docs/results.md",
        "docs/paper.md",
        "docs/robustness.md",
        "docs/speed.md",
        "docs/saturation.md",
    ):
        assert link in text and (ROOT / link).is_file()


def test_the_readme_snippets_run():
    import re

    text = (ROOT / "README.md").read_text()
    code = "\n".join(re.findall(r"```python\n(.*?)```", text, re.S))
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["summary"]["episodes"] == 20 and namespace["action"].shape == (3,)
