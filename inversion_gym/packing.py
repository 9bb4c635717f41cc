"""Named layouts of packed float64 rows: the one mechanism by which every packed array of the package is read.

The kernels take their data as flat float64 rows: the aircraft's parameters (``aircraft.AP``), the state and
the surfaces (``dynamics.X``, ``dynamics.U``), a reference (``reference.REF``) and its values
(``reference.RV``), the law's options (``saturation.SAT``), the env's rows (``envs.layout``). A ``Layout``
names the consecutive fields of such a row:

* ``L.name`` is a field's offset, an ``int``; a layout is a named tuple, so numba's kernels read the offsets
  as compile-time constants: ``row[L.name]`` for a one-entry field, ``row[L.name + i]`` or
  ``row[L.name : L.name + n]`` for a wider one;
* ``L["name"]`` is the field's slice, for Python code: ``row[L["name"]] = values``;
* ``L.size`` is the row's length (a last field of size 0 is sized at run time, see ``envs.layout.S``);
* ``L.table()`` lists (index range, name, description) for the docs.
"""

from __future__ import annotations

import collections

__all__ = ["Layout"]

_RESERVED = {"size", "table", "title", "spec", "width", "count", "index"}


class Layout(tuple):
    """A packed row's named fields (see the module docstring). ``Layout(title, fields)`` with ``fields`` the
    (name, size, description) of each field, in order."""

    __slots__ = ()

    def __new__(cls, title: str, fields: tuple[tuple[str, int, str], ...]):
        names = [name for name, _, _ in fields]
        clash = sorted(set(names) & _RESERVED)
        if clash or len(set(names)) != len(names):
            raise ValueError(f"layout {title!r}: field names must be unique and not {sorted(_RESERVED)}, got {names}")
        offsets, at = [], 0
        for _, size, _ in fields:
            if not (isinstance(size, int) and size >= 0):
                raise ValueError(f"layout {title!r}: field sizes must be whole numbers >= 0, got {size!r}")
            offsets.append(at)
            at += size
        type_name = "".join(ch if ch.isalnum() else "_" for ch in title)
        base = collections.namedtuple(type_name if type_name[0].isalpha() else "L" + type_name, [*names, "size"])
        spec = {"title": title, "fields": tuple(fields), "slices": {}}
        for (name, size, _), start in zip(fields, offsets, strict=True):
            spec["slices"][name] = slice(start, start + size)
        kind = type(base.__name__, (_Fields, base), {"__slots__": (), "_spec": spec})
        return kind(*offsets, at)


class _Fields:
    """The methods a layout adds to its named tuple of offsets."""

    __slots__ = ()

    def __getitem__(self, key):
        if isinstance(key, str):
            try:
                return self._spec["slices"][key]
            except KeyError:
                raise KeyError(f"layout {self._spec['title']!r} has no field {key!r}") from None
        return tuple.__getitem__(self, key)

    def __getattr__(self, name):  # only reached for a name that is no field
        raise AttributeError(f"layout {type(self)._spec['title']!r} has no field {name!r}")

    @property
    def title(self) -> str:
        return self._spec["title"]

    @property
    def spec(self) -> tuple[tuple[str, int, str], ...]:
        """The (name, size, description) of each field."""
        return self._spec["fields"]

    def width(self, name: str) -> int:
        """A field's number of entries."""
        sl = self[name]
        return sl.stop - sl.start

    def table(self) -> list[tuple[str, str, str]]:
        """(index range, name, description) per field, for docs."""
        rows = []
        for name, _, doc in self._spec["fields"]:
            sl = self._spec["slices"][name]
            span = f"{sl.start}" if sl.stop - sl.start == 1 else f"{sl.start}-{sl.stop - 1}"
            rows.append((span, name, doc))
        return rows
