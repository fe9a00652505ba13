"""Atomic file output: write to a temporary name beside the target, then rename over it.

A crash or a full disk never leaves a half-written file under the final name, and an existing file is
only replaced once the new one is complete. Outputs follow the umask (temporary files and folders are
made private by ``tempfile``; they are opened up before they get their final name).

Targets named with :func:`refuse_replacing` (the command line does so for every output not given
``--force``) are never replaced: their final step is a hard link, which fails when the name exists, so
of two runs writing the same new file at once exactly one succeeds and the other says so.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from ohgesture.errors import InputFileError

_NOT_REPLACED: contextvars.ContextVar[frozenset[Path]] = contextvars.ContextVar(
    "ohgesture_not_replaced", default=frozenset()
)


def refuse_replacing(paths: Iterable[str | os.PathLike]) -> None:
    """From now on (in this context), atomic writes to ``paths`` fail rather than replace a file there."""
    _NOT_REPLACED.set(_NOT_REPLACED.get() | {_key(path) for path in paths})


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``, on error removed.

    Makes ``path``'s folder when missing. Raises ``OSError`` when the folder cannot be written (callers
    turn it into their own error), and :class:`InputFileError` when ``path`` must not be replaced and
    exists by then.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    directory.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(handle)
    os.chmod(temporary, 0o666 & ~_umask())
    try:
        yield Path(temporary)
        os.chmod(temporary, 0o666 & ~_umask())  # again: some writers (safetensors) recreate the file private
        if _key(path) in _NOT_REPLACED.get():
            _rename_no_replace(Path(temporary), path)
        else:
            os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder beside ``path`` to fill; on success it replaces ``path``, on error it is
    removed. The folder and its files follow the umask.

    A folder cannot be renamed over a non-empty one, so an existing ``path`` is moved aside first and
    removed after: for an instant there is no folder at ``path``, but never a half-written one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        yield staging
        for item in staging.rglob("*"):
            os.chmod(item, (0o777 if item.is_dir() else 0o666) & ~_umask())
        os.chmod(staging, 0o777 & ~_umask())
        _swap_into_place(staging, path)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _swap_into_place(staging: Path, directory: Path) -> None:
    """Rename ``staging`` to ``directory``; an existing directory is moved aside first, then removed."""
    if not directory.exists():
        os.replace(staging, directory)
        return
    retired = directory.with_name(f".{directory.name}.old")
    shutil.rmtree(retired, ignore_errors=True)
    os.replace(directory, retired)
    os.replace(staging, directory)
    shutil.rmtree(retired, ignore_errors=True)


def _rename_no_replace(temporary: Path, path: Path) -> None:
    """Give ``temporary`` the name ``path`` only if nothing has it: link (fails on an existing name)."""
    try:
        os.link(temporary, path)
    except FileExistsError:
        raise InputFileError(path, "was created by another program meanwhile; it is left as it is "
                                   "(use --force to replace it)") from None
    except OSError as error:
        if error.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP):
            raise
        _claim_then_replace(temporary, path)  # a file system without hard links
        return
    temporary.unlink()


def _claim_then_replace(temporary: Path, path: Path) -> None:
    """Claim the name with an exclusive create (fails on an existing name), then rename over the claim."""
    try:
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
    except FileExistsError:
        raise InputFileError(path, "was created by another program meanwhile; it is left as it is "
                                   "(use --force to replace it)") from None
    os.replace(temporary, path)


def _key(path: str | os.PathLike) -> Path:
    return Path(os.path.abspath(path))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)


def atomic_save_arrays(path: str | os.PathLike, arrays: dict, metadata: dict[str, str] | None = None) -> None:
    """Numpy ``arrays`` as a safetensors file, atomically. A write that fails (a full disk) is an
    :class:`InputFileError`: safetensors reports it as its own error type, not as ``OSError``."""
    from safetensors import SafetensorError
    from safetensors.numpy import save_file

    try:
        with atomic_path(path) as temporary:
            save_file(arrays, temporary, metadata=metadata)
    except SafetensorError as error:
        raise InputFileError(path, f"cannot be written ({error})") from None
