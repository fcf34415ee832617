"""Save a matplotlib figure atomically (temporary file beside the target, then rename)."""

from __future__ import annotations

import os
from pathlib import Path


def save_figure(fig, path: str | os.PathLike[str], dpi: int = 110, close: bool = True) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix) so that no half-written file is ever seen."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.stem}.tmp{target.suffix}")
    try:
        fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
        if close:
            import matplotlib.pyplot as plt

            plt.close(fig)
    return target
