"""The models of issue 12's acceptance checks, fabricated once per test session and written to files."""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

from ctubes.fabrication import FabricationOptions
from ctubes.fabrication.layout import _write_sheets, plan

#: Drawing options of each model (besides ``joining``): the lamp as in its design file (tube radius 12 mm,
#: 7 segments, kerf 0.1 mm), the fig9-2 trefoil (three closed strips) and the fig21 network at a real size.
MODELS = {"lamp": dict(tube_radius=12.0, segments=7, kerf=0.1), "fig9-2": dict(tube_radius=12.0),
          "fig21": dict(tube_radius=10.0)}


@functools.cache
def tubes(model: str):
    if model == "lamp":
        from ctubes.fabrication.samples import closing_trefoil

        return [closing_trefoil(M=199)]
    if model == "fig9-2":
        import json

        from ctubes.optimize.params import TubeParams

        # The design optimized (``ctubes run fig9-2-integer-closure``: defect angle 360 degrees, three closed
        # strips), its parameters kept so the tests need no optimizer.
        data = json.loads((Path(__file__).parent / "golden" / "fabrication" / "fig9-2-params.json").read_text())
        return [TubeParams.from_dict({k: v for k, v in data.items() if k != "source"}).tube()]
    from ctubes.design.network import fig21_spec
    from ctubes.network.problem import initial_state, network_tubes

    spec = fig21_spec()
    return network_tubes(spec, initial_state(spec))


@functools.cache
def made(model: str, **extra):
    """``(options, plan, out_dir, tubes)``: the plan and its SVG and DXF files (what fabricate writes)."""
    opts = FabricationOptions(**{**MODELS[model], "nesting": "raster", "formats": ("svg", "dxf"),
                                 "per_sheet_files": False, **extra})
    tb = tubes(model)
    data = plan(tb if len(tb) > 1 else tb[0], opts)
    out = Path(tempfile.mkdtemp(prefix=f"fab-{model}-"))
    _write_sheets(data["drawings"], opts, out)
    return opts, data, out, tb


def made_with(model: str, **extra):
    return made(model, **dict(sorted(extra.items())))
