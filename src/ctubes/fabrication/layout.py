"""The fabrication pipeline: unroll, chain, split, label, pack and write the files."""

from __future__ import annotations

from pathlib import Path

from .options import FabricationOptions
from .result import FabricationResult


def fabricate(tube, options: FabricationOptions | None = None, out_dir=".") -> FabricationResult:
    """Write cutting files for ``tube`` into ``out_dir``.

    Writes ``strips.svg``, ``strips.dxf``, ``strips.pdf``, ``strips_flat.obj``,
    ``supports.obj`` and ``strips.png`` (as selected by ``options.formats``),
    each atomically.

    Parameters
    ----------
    tube : ctubes.Tube
    options : FabricationOptions, optional
    out_dir : str or Path
        Created if missing.

    Returns
    -------
    FabricationResult
    """
    options = FabricationOptions() if options is None else options
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    raise NotImplementedError("fabricate: being written (issue 4)")
