"""The transverse-feedback-linearisation derivations kept on disk (`cvdrake.tfl`): one JSON
record per derivation (its relative degree and the generated code of its formulas), by the
hash of what it starts from, in the kernel cache's folder; `GENERATOR` (the versions of
the code that generates them) is part of the hash, so an upgrade derives again.
"""

from __future__ import annotations

import hashlib
import json
import pathlib
from importlib import metadata

from cvdrake import kernels as _kernels
from cvdrake.kernels import kernel_cache_dir, write_atomically

__all__ = ["DERIVATION_VERSION", "GENERATOR", "derivation_path", "load_derivation",
           "store_derivation", "generator_digest"]


# Derivations kept on disk (`kernel_cache_dir()/tfl`, one JSON file per derivation, named
# by the hash of the vector fields, output map, virtual outputs, variables, `at` and the
# order searched): the relative degree and the generated code of the formulas. A rerun
# starts from them in milliseconds; the symbolic formulas are derived again only when asked
# for. Bump the version when the derivation or the generated code changes.
DERIVATION_VERSION = 2


def derivation_path(key):
    """The cache file of the derivation with key `key` (its folder made where missing)."""
    path = kernel_cache_dir() / "tfl"
    path.mkdir(exist_ok=True)
    return path / f"{key}.json"


def load_derivation(key):
    """The record kept for `key`, or None (none kept, unreadable, or no usable cache)."""
    try:
        record = json.loads(derivation_path(key).read_text())
    except (OSError, ValueError):
        return None
    if not (isinstance(record, dict) and {"relative_degree", "python", "kernel"} <= set(record)):
        return None
    return record


def store_derivation(key, record):
    """Keep `record` for `key` (atomically; not at all where the cache is unusable)."""
    try:
        write_atomically(derivation_path(key), json.dumps(record))
    except OSError:
        pass


def generator_digest() -> str:
    """A digest of what turns formulas into code (this module, `cvdrake.kernels`, Drake's
    version): a change to any of them makes every kept derivation stale."""
    try:
        drake = metadata.version("drake")
    except metadata.PackageNotFoundError:
        drake = "unknown"
    code = b"".join(pathlib.Path(f).read_bytes() for f in (__file__, _kernels.__file__))
    return hashlib.sha256(code + drake.encode()).hexdigest()[:16]


GENERATOR = generator_digest()
