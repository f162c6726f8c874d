"""stdout or stderr muted at the file-descriptor level, for pybullet's C code.

pybullet's C code prints ``pybullet build time: ...`` on stderr when it is imported (by every
``mrr`` command, failing ones too, and every node) and ``argv[0]=`` on stdout when a client
connects. :func:`muted` points the descriptor at /dev/null meanwhile and flushes C's stdio
buffers before restoring it (with stdout a pipe or file, text would otherwise sit in the
buffer and come out later).
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator

_LIBC = ctypes.CDLL(None)
STDOUT, STDERR = 1, 2


@contextlib.contextmanager
def muted(fd: int = STDOUT) -> Iterator[None]:
    (sys.stdout if fd == STDOUT else sys.stderr).flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        _LIBC.fflush(None)
        os.dup2(saved, fd)
        os.close(saved)
