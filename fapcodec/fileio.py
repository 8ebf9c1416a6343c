"""Output files that appear complete or not at all.

Every writer in fapcodec goes through :func:`atomic_output`: it writes to a temporary
sibling and renames it over the destination only when the writer finished, so an
interrupted or failed run never leaves a half-written file, and an existing output is
only ever replaced by a completed one.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from fapcodec.errors import InputError


def check_outputs(outputs: Sequence[Path | None], inputs: Sequence[Path | None]) -> None:
    """Refuse to write over a file the user gave as input, or two outputs to one path
    (None: an output or input not given)."""
    given = [Path(p).resolve() for p in inputs if p is not None]
    written: list[Path] = []
    for output in filter(None, outputs):
        out = Path(output).resolve()
        if out in given:
            raise InputError(f"output {output} is also an input; choose another output path")
        if out in written:
            raise InputError(f"output {output} is named twice; give each output its own path")
        written.append(out)


def read_text_file(path: Path, kind: str) -> str:
    """The text of ``path``, a ``kind`` file; InputError when it cannot be read or is not
    text (a stream or a video given where a parameter file belongs)."""
    try:
        return Path(path).read_text()
    except UnicodeDecodeError:
        raise InputError(f"{path} is not a {kind}: it is not text") from None
    except OSError as exc:
        raise InputError(f"cannot read {kind} {path}: {exc.strerror}") from None


@contextlib.contextmanager
def atomic_output(path: Path | str, directory: bool = False) -> Iterator[Path]:
    """Yield a temporary path to write to; move it to ``path`` on success.

    With ``directory=True`` the temporary path is a fresh directory. An existing output
    directory is replaced only if it holds nothing but files a previous run wrote
    (``frame_*.png``); anything else in it is the user's and the write is refused.

    A symbolic link is written through: the file it points to is replaced, not the link.
    A path that exists but is neither a file nor a directory (``/dev/stdout``, a named
    pipe) cannot be renamed over: it is yielded itself and written directly.
    """
    path = Path(path)
    if path.is_symlink():
        path = Path(os.path.realpath(path))
    if path.exists() and not path.is_file() and not path.is_dir():
        if directory:
            raise InputError(f"cannot write frames to {path}: it is not a directory")
        yield path
        return
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"cannot write {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InputError(f"cannot write {path}: directory {parent} is not writable")
    if directory and path.exists():
        if not path.is_dir():
            raise InputError(f"cannot write frames to {path}: it exists and is not a directory")
        foreign = [p.name for p in path.iterdir() if not p.name.startswith("frame_")]
        if foreign:
            raise InputError(
                f"refusing to replace directory {path}: it holds files fapcodec did not write"
            )
    elif not directory and path.is_dir():
        raise InputError(f"cannot write {path}: it is a directory")
    try:
        if directory:
            tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
        else:
            fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
            os.close(fd)
            tmp = Path(name)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror}") from None
    _being_written.add(tmp)
    try:
        yield tmp
        # mkstemp/mkdtemp create owner-only files; outputs get the usual umask-based mode
        os.chmod(tmp, (0o777 if directory else 0o666) & ~_umask())
        if directory:
            _replace_directory(tmp, path)
        else:
            os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise
    finally:
        _being_written.discard(tmp)


# the temporary outputs of the atomic_output blocks now open
_being_written: set[Path] = set()


def remove_unfinished_outputs() -> None:
    """Remove every temporary output being written, for a process that stops at once (a
    signal handler: ``cli.main``)."""
    for tmp in list(_being_written):
        _remove(tmp)


def _remove(tmp: Path) -> None:
    if tmp.is_dir():
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        tmp.unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _replace_directory(new: Path, path: Path) -> None:
    if not path.exists():
        os.replace(new, path)
        return
    old = path.with_name(f".{path.name}.old")
    shutil.rmtree(old, ignore_errors=True)
    os.replace(path, old)
    os.replace(new, path)
    shutil.rmtree(old, ignore_errors=True)
