"""The ledger: one record of every run that was tried, shipped or not, in JSON lines (``docs/ledger.jsonl``).

Each line is one entry with the fields of ``FIELDS`` (``REQUIRED`` ones always):

* ``id``: a unique slug; ``date``: when it was measured (YYYY-MM-DD);
* ``area``: what it was for (``AREAS``); ``what``: one sentence, what was done;
* ``command``: how it was made (a command of the project at the revision ``revision`` names, or of today's);
* ``settings``: the env, recipe or study settings that matter; ``seeds``: which draws it was trained,
  selected and measured on (``train``, ``validation``, ``test``: first seed and count);
* ``numbers``: what it measured, flat ``name: value`` pairs with their units in the names;
* ``verdict``: ``shipped`` (it made something in the product), ``tried`` (not shipped), ``superseded``
  (shipped once, replaced) or ``finding`` (a measurement that shipped nothing but a conclusion);
* ``reason``: why that verdict, in one or two sentences; ``revision``: the git revision where its code and
  raw results lived (``git show REV:PATH`` brings them back).

``read(path)`` reads and checks every entry (one-line errors naming the line and the field); ``tried_table``
draws the docs' "what was tried" table from the entries.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from .files import atomic_file

__all__ = ["FIELDS", "REQUIRED", "AREAS", "AGENT_AREAS", "LAW_AREAS", "VERDICTS", "read", "check_entry", "append"]
__all__ += ["TRIED_PAGES", "tried_table"]

FIELDS = ("id", "date", "area", "what", "command", "settings", "seeds", "numbers", "verdict", "reason", "revision")
REQUIRED = ("id", "date", "area", "what", "numbers", "verdict", "reason")
AREAS = (
    "phi_alpha_beta",
    "phi_alpha_beta_full_envelope",
    "phi_theta_beta",
    "p_alpha_beta",
    "sequence",
    "saturation",
    "faults",
    "ceiling",
    "hyperparameters",
    "learning",
)
#: The areas of the agents' runs, of the bounds' studies and of the rest; each docs page of the "what was
#: tried" tables and its areas.
AGENT_AREAS = ("phi_alpha_beta", "phi_alpha_beta_full_envelope", "phi_theta_beta", "p_alpha_beta")
BOUND_AREAS = ("ceiling",)
LAW_AREAS = tuple(a for a in AREAS if a not in AGENT_AREAS + BOUND_AREAS)
TRIED_PAGES = {
    "tried.md": LAW_AREAS,
    "tried_agents.md": AGENT_AREAS[:1],
    "tried_tasks.md": AGENT_AREAS[1:],
    "tried_bounds.md": BOUND_AREAS,
}
VERDICTS = ("shipped", "tried", "superseded", "finding")
_DATE = re.compile(r"\d{4}-\d{2}-\d{2}")
_REVISION = re.compile(r"[0-9a-f]{7,40}")


def check_entry(entry, where: str = "entry") -> dict:
    """``entry`` if it follows the schema, else ``ValueError`` naming ``where`` and the field."""
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: an entry is a JSON object, got {type(entry).__name__}")
    unknown = sorted(set(entry) - set(FIELDS))
    missing = [f for f in REQUIRED if f not in entry]
    if unknown or missing:
        raise ValueError(f"{where}: unknown field(s) {unknown}, missing {missing}; the fields are {list(FIELDS)}")
    for field in ("id", "what", "reason", "command"):
        if field in entry and not (isinstance(entry[field], str) and entry[field].strip()):
            raise ValueError(f"{where}: {field} must be a non-empty string")
    if not _DATE.fullmatch(str(entry["date"])):
        raise ValueError(f"{where}: date must be YYYY-MM-DD, got {entry['date']!r}")
    if entry["area"] not in AREAS:
        raise ValueError(f"{where}: unknown area {entry['area']!r}; valid areas are {list(AREAS)}")
    if entry["verdict"] not in VERDICTS:
        raise ValueError(f"{where}: unknown verdict {entry['verdict']!r}; valid verdicts are {list(VERDICTS)}")
    numbers = entry["numbers"]
    if not (isinstance(numbers, dict) and numbers):
        raise ValueError(f"{where}: numbers must be a non-empty mapping of name to value")
    for name, value in numbers.items():
        if not (isinstance(value, (int, float, str)) or value is None) or isinstance(value, bool):
            raise ValueError(f"{where}: numbers.{name} must be a number, a string or null, got {value!r}")
    for field in ("settings", "seeds"):
        if field in entry and not isinstance(entry[field], dict):
            raise ValueError(f"{where}: {field} must be a mapping")
    if "revision" in entry and not _REVISION.fullmatch(str(entry["revision"])):
        raise ValueError(f"{where}: revision must be a git revision (hex), got {entry['revision']!r}")
    return entry


def read(path: str | Path) -> list[dict]:
    """Every entry of the ledger at ``path``, checked; ids must be unique."""
    path = Path(path)
    entries, seen = [], set()
    for k, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path.name} line {k}"
        try:
            entry = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{where}: not JSON ({exc.msg})") from None
        check_entry(entry, where)
        if entry["id"] in seen:
            raise ValueError(f"{where}: id {entry['id']!r} is used twice")
        seen.add(entry["id"])
        entries.append(entry)
    return entries


def append(path: str | Path, entry: dict) -> None:
    """Add ``entry`` (checked, its id new) as the ledger's last line; the file is replaced atomically."""
    path = Path(path)
    entries = read(path) if path.is_file() else []
    check_entry(entry, "new entry")
    if entry["id"] in {e["id"] for e in entries}:
        raise ValueError(f"new entry: id {entry['id']!r} is used already")
    text = path.read_text() if path.is_file() else ""
    if text and not text.endswith("\n"):
        text += "\n"
    with atomic_file(path) as tmp:
        tmp.write_text(text + json.dumps(entry, sort_keys=False, allow_nan=False) + "\n")


def _numbers(numbers: dict, limit: int = 2) -> str:
    shown = []
    for name, value in list(numbers.items())[:limit]:
        shown.append(f"{name} {value:.4g}" if isinstance(value, float) else f"{name} {value}")
    more = len(numbers) - limit
    return "; ".join(shown) + (f"; ({more} more)" if more > 0 else "")


def tried_table(entries: list[dict], areas: tuple[str, ...] | None = None) -> str:
    """The "what was tried" table: one row per entry of ``areas`` (all by default), newest last."""
    rows = [e for e in entries if areas is None or e["area"] in areas]
    lines = ["| id | area | what | verdict | numbers | why |", "|---|---|---|---|---|---|"]
    for e in rows:
        cells = [e["id"], e["area"], e["what"], e["verdict"], _numbers(e["numbers"]), e["reason"]]
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in cells) + " |")
    lines.append("")
    what = f" (areas {', '.join(areas)})" if areas is not None else ""
    lines.append(
        f"{len(rows)} entries of `docs/ledger.jsonl`{what} (`inversion_gym.agents.ledger`: schema and reader)."
    )
    return "\n".join(lines)
