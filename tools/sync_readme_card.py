"""Rewrite the env card in README.md from ManeuverEnv's docstring (between the markers)."""

import inspect
import re
from pathlib import Path

from inversion_gym.envs import ManeuverEnv

START = "<!-- ENV CARD START (generated from ManeuverEnv's docstring by tools/sync_readme_card.py; a test checks) -->"
END = "<!-- ENV CARD END -->"

readme = Path(__file__).resolve().parents[1] / "README.md"
text = readme.read_text()
card = inspect.cleandoc(ManeuverEnv.__doc__).replace("## ", "### ")
pattern = re.compile(re.escape(START) + ".*?" + re.escape(END), re.S)
block = f"{START}\n{card}\n{END}"
text = pattern.sub(lambda m: block, text) if pattern.search(text) else text.replace("@@ENV_CARD@@", block)
readme.write_text(text)
