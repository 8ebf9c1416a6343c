"""Outputs appear complete or not at all, and never replace what is not a plain file."""

import os
import threading

import pytest

from fapcodec.errors import InputError
from fapcodec.fileio import atomic_output


def test_a_failed_write_leaves_nothing_and_keeps_the_old_file(tmp_path):
    out = tmp_path / "out.csv"
    out.write_text("old")
    with pytest.raises(RuntimeError), atomic_output(out) as tmp:
        tmp.write_text("half")
        raise RuntimeError("the writer failed")
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_a_symbolic_link_is_written_through(tmp_path):
    target, link = tmp_path / "target.csv", tmp_path / "link.csv"
    target.write_text("old")
    link.symlink_to(target)
    with atomic_output(link) as tmp:
        tmp.write_text("new")
    assert link.is_symlink() and target.read_text() == "new"


def test_a_named_pipe_is_written_directly_not_renamed_over(tmp_path):
    pipe = tmp_path / "pipe"
    os.mkfifo(pipe)
    received = []
    reader = threading.Thread(target=lambda: received.append(pipe.read_text()), daemon=True)
    reader.start()
    with atomic_output(pipe) as tmp:
        assert tmp == pipe
        tmp.write_text("through the pipe")
    reader.join(timeout=10)
    assert received == ["through the pipe"]
    assert not pipe.is_file()  # still the pipe


def test_frames_are_not_written_into_a_pipe(tmp_path):
    pipe = tmp_path / "pipe"
    os.mkfifo(pipe)
    with pytest.raises(InputError, match="not a directory"), atomic_output(pipe, directory=True):
        pass
