"""
When a numba kernel may be cached on disk: only while the files it compiles in are recorded.

numba checks a cached function against the source file of its own module only, not against
the files of the jitted functions it calls (and compiles into itself). A kernel that calls into
another module therefore records the SHA-256 of each such file, and is cached only while they
all match; otherwise every process compiles it afresh (correct, only slower). An edit of a
callee's file makes a test fail until the record in the caller is updated, which edits the
caller's file and so invalidates its cache. :mod:`grasp_planner.core._socp_ipm` does the same
for its cone operations.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Mapping


def file_sha256(module_file: str, name: str) -> str:
    """Return the SHA-256 of ``name``, a file next to ``module_file`` ('' when unreadable)."""
    try:
        return hashlib.sha256(Path(module_file).with_name(name).read_bytes()).hexdigest()
    except OSError:
        return ''


def recorded(module_file: str, hashes: Mapping[str, str]) -> bool:
    """Tell whether every file of ``hashes`` (names next to ``module_file``) is as recorded."""
    return all(file_sha256(module_file, name) == digest for name, digest in hashes.items())
