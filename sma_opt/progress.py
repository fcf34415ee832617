"""Progress bars for long loops: tqdm (elapsed time, rate and the estimate of the time left) or nothing."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def progress(items: Iterable[T], description: str, unit: str, enabled: bool = True) -> Iterator[T]:
    """Iterate ``items`` behind a tqdm bar on stderr labelled ``description`` (``unit`` per step) when ``enabled``;
    the bar shows the steps done, the elapsed time and the estimate of the time left. The bar is cleared at the end."""
    if not enabled:
        yield from items
        return
    from tqdm import tqdm

    yield from tqdm(items, desc=description, unit=unit, leave=False)
