"""Progress bars on stderr for long stages, silent when asked or when stderr is not a terminal."""

from __future__ import annotations

import sys


class _Silent:
    """The part of tqdm's interface the stages use, doing nothing."""

    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        pass


def progress_bar(total: int, desc: str, unit: str = "it", *, enabled: bool = True):
    """A tqdm bar on stderr, or a silent stand-in when ``enabled`` is False or stderr is not a
    terminal (logs and pipes stay clean)."""
    if not enabled or not getattr(sys.stderr, "isatty", lambda: False)():
        return _Silent()
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False)


def note(message: str, *, enabled: bool = True) -> None:
    """One status line on stderr for a stage without steps to count (same rule as the bars)."""
    if enabled and getattr(sys.stderr, "isatty", lambda: False)():
        print(message, file=sys.stderr, flush=True)
