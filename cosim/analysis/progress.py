"""The progress bar of runs of many points (tqdm when asked for, else nothing)."""
from __future__ import annotations

__all__ = ["progress_bar"]


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def progress_bar(total: int, progress: bool, desc: str):
    """A ``tqdm`` bar of ``total`` points when ``progress`` is true, else one that shows nothing."""
    if not progress:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="pt", leave=False)
