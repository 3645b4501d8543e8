"""Every built-in design runs end to end (few iterations) and matches the golden values kept beside the test.

Regenerate the golden files after an intended change with
``CTUBES_UPDATE_GOLDEN=1 pytest tests/test_gallery.py``; full-size runs are in
``benchmarks/gallery.py`` and in the ``slow`` tests below.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from _golden import assert_close
from ctubes.design import gallery, load_design
from ctubes.runs.pipeline import run_design

GOLDEN = Path(__file__).parent / "golden" / "gallery"
UPDATE = os.environ.get("CTUBES_UPDATE_GOLDEN") == "1"
QUICK_ITERATIONS = 4
METRICS = ("objective", "closure_error", "defect_angle_deg", "min_gluing_edge_length", "strips", "M", "N")


# result.json entries of the rest-of-paper features, kept in the golden file when a design has them
FEATURES = ("folding", "network", "smooth", "cone_net", "second_directrix")


def summary(result: dict) -> dict:
    got = {
        **{k: result.get(k) for k in METRICS},
        "stages": [{"name": s["name"], "variables": s.get("variables"), "iterations": s["iterations"],
                    "terms": s["terms"]} for s in result["stages"]],
    }
    for key in FEATURES:
        if key in result:
            got[key] = {k: v for k, v in result[key].items() if k not in ("messages", "nfev")}
    return got


def close(a, b) -> None:
    # few L-BFGS steps are deterministic on one machine; allow for BLAS differences elsewhere. An adaptive
    # ODE solve (the smooth C-tube) moves with round-off in its inputs; its deviations and the observed
    # order derived from them are compared to 1e-3.
    assert_close(a, b, rel_tol=1e-5, abs_tol=1e-10, rel_tol_by_prefix={".smooth.": 1e-3})


def is_network(name: str) -> bool:
    try:
        from ctubes.design.network import is_network_design
    except ImportError:
        return False
    return is_network_design(name)


def quick_run(name: str, out):
    if is_network(name):  # [network] designs (Fig. 21) have their own loader and pipeline
        from ctubes.runs.network import run_network_design
        return run_network_design(name, out, quiet=True, max_iterations=QUICK_ITERATIONS, fabrication=False,
                                  render_size=(160, 120))
    design = load_design(name, max_iterations=QUICK_ITERATIONS)
    return run_design(design, out, quiet=True, render_size=(160, 120), fabrication=False)


# The quick runs kept in the default test run: one per kind of design (the default lamp, integer closure, non-planar
# cross-sections, a C-tube at its golden values, a surface and self-intersection design, a repulsion design, the
# second directrix, a line network, a double cone net), the cheaper of each pair. The other designs' quick runs
# repeat the same pipeline at more cost (their features have unit tests: test_smooth, test_folding, test_network);
# they run under ``-m slow`` with the full-size runs.
DEFAULT_RUN = ("trefoil-lamp", "fig9-2-integer-closure", "fig10-nonplanar", "fig12-ctube", "fig15-rocking-chair",
               "fig16-bridge-repulsion", "fig18-supports", "fig20-hollow-beam", "double-cone-net")


def quick_params():
    return [pytest.param(name, marks=() if name in DEFAULT_RUN else pytest.mark.slow) for name in gallery.names()]


def test_the_default_runs_quick_set_names_gallery_designs():
    assert set(DEFAULT_RUN) <= set(gallery.names())


@pytest.mark.parametrize("name", quick_params())
def test_gallery_design_runs(name, tmp_path):
    outcome = quick_run(name, tmp_path / name)
    assert outcome.exit_code == 0, outcome.message
    result = outcome.result
    assert result["max_quad_nonplanarity"] < 1e-10  # exact developability, whatever the design
    assert (tmp_path / name / "tube.obj").is_file() and (tmp_path / name / "render.png").is_file()
    got = summary(result)
    path = GOLDEN / f"{name}.json"
    if UPDATE or not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(got, indent=2) + "\n")
        if not UPDATE:
            pytest.fail(f"golden file {path} was missing and has been written; check it in")
    close(got, json.loads(path.read_text()))
    for kind, rel in result.get("files", {}).items():
        assert (tmp_path / name / rel).exists(), (kind, rel)
    # the rest-of-paper features must reach their invariants, not just repeat the golden values
    if name in FEATURE_CHECKS:
        assert FEATURE_CHECKS[name](result), {k: result.get(k) for k in FEATURES}
    for rel in FEATURE_FILES.get(name, ()):
        assert (tmp_path / name / rel).stat().st_size > 0, rel


def test_fig20_hollow_beam_fabricates(tmp_path):
    """Fig. 20's line network is cut like any tube: files written, every flat quad keeps its 3D edge lengths."""
    import numpy as np

    from ctubes.design import tube_params
    from ctubes.io.mesh import read_obj_groups
    from ctubes.runs.features import main_tube

    design = load_design("fig20-hollow-beam", max_iterations=QUICK_ITERATIONS)
    out = tmp_path / "fig20"
    outcome = run_design(design, out, quiet=True, render_size=(160, 120))
    assert outcome.exit_code == 0, outcome.message
    result = outcome.result
    for name in ("strips.svg", "strips.dxf", "strips.pdf", "strips_flat.obj", "supports.obj"):
        assert (out / name).stat().st_size > 0, name
    assert result["segments"] >= result["strips"] == 12 and result["sheets"] >= 1
    assert not [n for n in result["notes"] if "fabrication failed" in n or "skipped" in n]
    net = main_tube(design, tube_params(design))  # no stages: the run's tube is the initial one
    pts, groups = read_obj_groups(out / "strips_flat.obj")
    for s, S in enumerate(net.strips()):
        F = pts[np.array(groups[f"strip_{s}"])][..., :2]
        Q = np.stack([S[:-1, 0], S[:-1, 1], S[1:, 1], S[1:, 0]], axis=1)
        flat = np.linalg.norm(F - np.roll(F, -1, axis=1), axis=-1)
        space = np.linalg.norm(Q - np.roll(Q, -1, axis=1), axis=-1)
        assert np.abs(flat - space).max() < 1e-9, s


# Invariants of the rest-of-paper features in the quick runs: what each feature must reach, not just repeat.
FEATURE_CHECKS = {
    "fig19-accordion": lambda r: (r["folding"]["max_rigidity_error"] < 1e-8
                                  and r["folding"]["max_face_nonplanarity"] < 1e-10 and r["folding"]["lobes"] == 3),
    "fig20-hollow-beam": lambda r: (r["network"]["max_strips_per_gluing_curve"] == 3 and r["strips"] == 12
                                    and r["network"]["unroll_ruling_length_error"] < 1e-10),
    "smooth-trefoil": lambda r: (r["smooth"]["smooth_deviation"] < 1e-3
                                 and abs(r["smooth"]["observed_order"] - 2.0) < 0.1),
    "double-cone-net": lambda r: r["cone_net"]["ruling_concurrency"] < 1e-9,
    "fig18-supports": lambda r: (r["second_directrix"]["tube_unchanged"] < 1e-9
                                 and r["second_directrix"]["torsion_residual"] < 1e-9
                                 and r["second_directrix"]["mean_distance"] > 0.05),
}
FEATURE_FILES = {
    "fig19-accordion": ("folding.gif", "folding/frame_000.png"),
    "fig20-hollow-beam": ("strips_flat.obj",),
    "smooth-trefoil": ("smooth.obj",),
    "fig18-supports": ("supports_second.obj",),
}


# What the full-size runs reach (measured when the designs were made; the paper's outcome where it gives one).
EXPECT = {
    "trefoil-lamp": {"defect_angle_deg": 240.0, "closure_error": 1e-4},
    "fig9-1-chamfer-closure": {"defect_angle_deg": 240.0, "closure_error": 1e-4},
    "fig9-2-integer-closure": {"defect_angle_deg": 360.0, "closure_error": 1e-5},
    "fig9-3-plane-normals": {"closure_error": 1e-4},
    "fig9-4-normals-apex": {"closure_error": 1e-4},
    "fig10-planar": {"closure_error": 1e-4, "min_gluing_edge_length": 0.0},
    "fig10-nonplanar": {"closure_error": 1e-4, "min_gluing_edge_length": 0.0},
    "fig11-scaling": {"closure_error": 1e-3},
    "fig12-ctube": {"closure_error": 1e-4},
    "fig15-rocking-chair": {"closure_error": 1e-6, "self_intersections": 0},
    "fig16-bridge-repulsion": {"self_intersections": 0},
    "fig17-minimal-surface": {"closure_error": 1e-4, "self_intersections": 0},
    "fig19-accordion": {"closure_error": 1e-4},
}


@pytest.mark.slow
@pytest.mark.parametrize("name", gallery.names())
def test_gallery_design_full_size(name, tmp_path):
    if is_network(name):
        from ctubes.runs.network import run_network_design
        outcome = run_network_design(name, tmp_path / name, quiet=True)
    else:
        outcome = run_design(load_design(name), tmp_path / name, quiet=True)
    assert outcome.exit_code == 0, outcome.message
    result = outcome.result
    assert result["max_quad_nonplanarity"] < 1e-10
    for key, value in EXPECT.get(name, {}).items():
        if key == "defect_angle_deg":
            diff = (result[key] - value + 180.0) % 360.0 - 180.0
            assert abs(diff) < 0.1, (key, result[key])
        elif key == "closure_error":
            assert result[key] <= value, (key, result[key])
        elif key == "min_gluing_edge_length":
            assert result[key] > value, (key, result[key])
        else:
            assert result[key] == value, (key, result[key])
    if name in FEATURE_CHECKS:
        assert FEATURE_CHECKS[name](result), {k: result.get(k) for k in FEATURES}
    if name == "fig19-accordion":  # measured: every lobe folds to 10 % of its diagonal, no frame self-intersects
        assert result["folding"]["self_intersecting_frames"] == 0
        assert min(result["folding"]["fold_end"]) <= 0.1 + 1e-9
