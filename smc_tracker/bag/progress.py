"""A one-line progress bar on stderr for long bag reads."""

from __future__ import annotations

import sys

__all__ = ['Progress', 'progress_enabled']


class Progress:
    """A one-line progress bar on stderr (only when enabled)."""

    def __init__(self, label: str, total: int, enabled: bool) -> None:
        """Bar for ``total`` messages; silent unless ``enabled``."""
        self.label, self.total, self.enabled = label, max(int(total), 1), enabled
        self.n, self._shown = 0, -1
        # on a terminal the bar is redrawn in place every 1 %; in a log, a line every 10 %
        self._tty = sys.stderr.isatty()
        self._step = 1 if self._tty else 10
        self._next = 0  # message count of the next redraw

    def update(self, n: int = 1) -> None:
        """Count ``n`` more messages."""
        self.n += n
        if not self.enabled or self.n < self._next:
            return
        pct = min(100, 100 * self.n // self.total)
        pct -= pct % self._step
        self._next = (pct + self._step) * self.total // 100
        if pct != self._shown:
            self._shown = pct
            bar = '#' * (pct // 4)
            line = f'{self.label}: [{bar:<25}] {pct:3d}% ({self.n}/{self.total})'
            sys.stderr.write(f'\r{line}' if self._tty else f'{line}\n')
            sys.stderr.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled and self._shown >= 0 and self._tty:
            sys.stderr.write('\n')
            sys.stderr.flush()


def progress_enabled(progress: bool | None, total: int) -> bool:
    """Say whether a read of ``total`` messages shows the bar (None: long reads on a tty)."""
    if progress is not None:
        return progress
    return total >= 20000 and sys.stderr.isatty()
