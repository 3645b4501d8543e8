"""The assembly map: every quad of the tube belongs to exactly one cut part, and the picture shows them all."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import ctubes
from ctubes.fabrication import FabricationOptions, fabricate
from ctubes.fabrication.assembly import assembly_image, quad_parts
from ctubes.fabrication.layout import plan
from ctubes.fabrication.samples import closing_trefoil
from ctubes.viz.render import PALETTE


@pytest.fixture(scope="module")
def lamp():
    tube = closing_trefoil(M=121)
    opts = FabricationOptions(tube_radius=15.0, joining="tabs", segments=7)
    return tube, opts, plan(tube, opts)


def test_every_quad_is_in_exactly_one_part(lamp):
    tube, _, planned = lamp
    segments = planned["segments"]
    owner = quad_parts(tube, segments)
    strip_parts = [k for k, s in enumerate(segments) if s.kind == "strip"]
    assert owner.shape == (tube.num_strips, tube.M - 1) and owner.min() >= 0  # nothing left uncut
    assert sorted(np.unique(owner)) == strip_parts  # and every part is somewhere on the tube
    counts = np.bincount(owner.ravel(), minlength=len(segments))
    assert [counts[k] for k in strip_parts] == [len(segments[k].quad_j) for k in strip_parts]  # no quad twice


def test_the_picture_shows_every_part_in_its_colour(lamp):
    tube, _, planned = lamp
    segments = planned["segments"]
    image = np.asarray(assembly_image([tube], segments, size=(500, 380)), dtype=float)
    for k, seg in enumerate(segments):
        colour = PALETTE[k % len(PALETTE)]
        # shaded Lambert colours are the part's colour scaled: look for pixels along that direction
        unit = colour / np.linalg.norm(colour)
        cosine = image @ unit / np.maximum(np.linalg.norm(image, axis=-1), 1e-9)
        assert np.mean(cosine > 0.9995) > 1e-4, seg.id


def test_fabricate_writes_assembly_png_and_a_network_gets_one_too(tmp_path):
    tube = closing_trefoil(M=81)
    res = fabricate(tube, FabricationOptions(tube_radius=15.0, segments=7, formats=("assembly",)), tmp_path / "a")
    assert sorted(res.files) == ["assembly"] and Image.open(res.files["assembly"]).size == (1500, 1000)
    X = ctubes.sample_spline(np.c_[np.linspace(0, 3, 6), np.zeros(6), np.sin(np.linspace(0, 3, 6))], 40, closed=False)
    tubes = [ctubes.build_tube(X, ctubes.regular_polygon(4, 0.2)), ctubes.build_tube(X + [0, 1, 0],
                                                                                     ctubes.regular_polygon(4, 0.2))]
    box = (np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float) * 0.3 + [1.4, 0.3, 0.5], [[0, 1, 2, 3]])
    res = fabricate(tubes, FabricationOptions(scale=40.0, formats=("assembly", "svg")), tmp_path / "b",
                    connectors=[box])
    assert (tmp_path / "b" / "assembly.png").is_file() and res.strips == 8
    rgb = np.asarray(Image.open(tmp_path / "b" / "assembly.png"), float)[..., :3]
    grey = np.all(np.abs(rgb - 150) < 60, axis=-1) & (np.ptp(rgb, axis=-1) < 2)  # shaded neutral grey
    assert grey.mean() > 1e-4  # the connector, in grey


def test_several_views_label_every_part(lamp):
    tube, _, planned = lamp
    segments = planned["segments"]
    labelled: set = set()
    image = assembly_image([tube], segments, labelled=labelled)
    assert image.size == (1500, 1000)
    assert labelled == {k for k, s in enumerate(segments) if s.kind == "strip"}
