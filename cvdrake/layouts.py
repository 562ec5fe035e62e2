"""Named layouts of flat vectors: the one type for the rigid body's state, the attitude
reference, the fast kernels' states and records (`cvdrake.sampled`) and the logs.

`RIGID_BODY_STATE` and `REFERENCE` are in `cvdrake.plants` and `cvdrake.references`:
`x[RIGID_BODY_STATE["Omega"]]` instead of `x[9:12]`, `data[:, RIGID_BODY_STATE["chi"]]`
for a log's positions.
"""

from __future__ import annotations

__all__ = ["Layout"]


class Layout:
    """A record layout: named fields, each a slice of one flat float vector, in order.

    `Layout([(name, size), ...], start=0)`; `layout[name]` the field's slice, `offset(name)`
    its first index, `size(name)` its length, `size()` the whole record's, `fields` the
    (name, size) pairs, `offsets()` {field: offset}, `constants(names)` {NAME: offset} for
    a kernel's globals."""

    def __init__(self, fields, start: int = 0):
        self.fields = [(str(name), int(size)) for name, size in fields]
        self._slices, at = {}, int(start)
        for name, size in self.fields:
            if size < 0 or name in self._slices:
                raise ValueError(f"Layout: field {name!r} repeated or of negative size")
            self._slices[name] = slice(at, at + size)
            at += size
        self.start, self.end = int(start), at

    def __getitem__(self, name) -> slice:
        return self._slices[name]

    def __contains__(self, name) -> bool:
        return name in self._slices

    def offset(self, name) -> int:
        """Where field `name` starts in the vector."""
        return self._slices[name].start

    def size(self, name=None) -> int:
        """The size of field `name`, or of the whole layout without a name."""
        if name is None:
            return self.end - self.start
        s = self._slices[name]
        return s.stop - s.start

    def offsets(self) -> dict:
        """{field: offset} for every field, in order."""
        return {name: s.start for name, s in self._slices.items()}

    def constants(self, names: dict) -> dict:
        """{constant name: offset} for the fields `names` ({field: constant name})."""
        return {constant: self.offset(field) for field, constant in names.items()}
