"""Atomic file writes: a reader sees the old file or the whole new one, never half of it."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | Path, write: Callable[[str], None]) -> Path:
    """Calls ``write(tmp_path)`` on a temporary file beside ``path``, then renames it over ``path``.

    The file gets the usual permissions (``0o666`` less the umask), not ``mkstemp``'s ``0o600``;
    on any error the temporary file is removed and ``path`` is left as it was.

    Examples:
        >>> from torchrl_hvac._io import atomic_write
        >>> import tempfile, pathlib
        >>> target = pathlib.Path(tempfile.mkdtemp()) / "note.txt"
        >>> atomic_write(target, lambda tmp: pathlib.Path(tmp).write_text("hi")).read_text()
        'hi'
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


#: Progress bars anywhere in the package; the CLI's ``--quiet`` turns them off.
SHOW_PROGRESS = True


def progress_bar(iterable=None, *, progress: bool = True, **kwargs):
    """A tqdm bar that shows only if ``progress``, :data:`SHOW_PROGRESS` and stderr is a
    terminal (logs and CI stay clean); ``kwargs`` go to tqdm.

    Examples:
        >>> from torchrl_hvac._io import progress_bar
        >>> sum(progress_bar(range(3), progress=False))
        3
    """
    from tqdm.auto import tqdm

    disable = None if progress and SHOW_PROGRESS else True  # None: off when not a TTY
    return tqdm(iterable, disable=disable, **kwargs)


def stage(progress: bool, text: str, prefix: str = "reproduce") -> None:
    """Says which stage a long run is in, on stderr, when ``progress`` and
    :data:`SHOW_PROGRESS` (a terminal or not: a log shows it too)."""
    import sys

    if progress and SHOW_PROGRESS:
        print(f"{prefix}: {text}", file=sys.stderr, flush=True)


def read_torch(path: str | Path, what: str) -> dict:
    """Reads a weights-only torch file that must hold a dict; ``what`` names it in errors.

    A missing, truncated, corrupt or foreign file raises a :class:`ValueError` that says what the
    file is not. Torch's own message is left out on purpose: it advises ``weights_only=False``
    (running the file's code), which is the wrong advice for a corrupt file.

    Raises:
        ValueError: if ``path`` is not a file, or does not load as a weights-only dict.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} {str(path)!r} does not exist")
    try:
        payload = torch.load(path, weights_only=True)
    except Exception:
        raise ValueError(
            f"{str(path)!r} is not a torchrl-hvac {what}: it does not load as a weights-only "
            "torch file (truncated, corrupt, or written by other code)"
        ) from None
    if not isinstance(payload, dict):
        raise ValueError(
            f"{str(path)!r} is not a torchrl-hvac {what}: it holds a {type(payload).__name__}, "
            "not a dict"
        )
    return payload


def write_json(path: str | Path, payload) -> Path:
    """Writes ``payload`` as indented JSON, atomically."""
    import json

    text = json.dumps(payload, indent=2)
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def versions() -> dict[str, str]:
    """The versions a result was produced with (recorded in every report)."""
    import platform

    import tensordict
    import torch
    import torchrl

    import torchrl_hvac

    return {
        "torchrl_hvac": torchrl_hvac.__version__,
        "torch": str(torch.__version__),
        "torchrl": str(torchrl.__version__),
        "tensordict": str(tensordict.__version__),
        "python": platform.python_version(),
    }
