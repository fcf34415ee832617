"""Measurements shipped with sma-opt.

``FLEXINOL_CONSTANT_STRESS``: the Flexinol constant-stress thermal cycles (50, 100, 150 MPa), copied unchanged
from shared/data/flexinol_constant_stress (source and licence in the folder's README.md); read them with
:func:`sma_opt.identify.logs.read_flexinol_constant_stress`.
"""

from pathlib import Path

FLEXINOL_CONSTANT_STRESS = Path(__file__).resolve().parent / "flexinol_constant_stress"
