"""Rasterisation and smoothing rules on cases whose answer is known by hand."""

import numpy as np

from pipelines.physics.grid import node_materials, rasterise
from pipelines.physics.model import Box, Cylinder, Mask, Material, Model


def _model(*objects):
    m = Model(domain=(0.1, 0.1), cell=(0.002, 0.002), time_window=1e-9)
    m.materials["soil"] = Material("soil", 6.0, 0.01)
    m.materials["pvc"] = Material("pvc", 4.0, 0.0)
    m.geometry.extend(objects)
    return m


def test_box_covers_the_cells_between_its_snapped_corners():
    cells = rasterise(_model(Box(0.0, 0.0, 0.1, 0.03, "soil")))
    soil = cells.material == cells.materials.index(Material("soil", 6.0, 0.01))
    assert soil.sum() == 50 * 15 and soil[:, :15].all() and not soil[:, 15:].any()


def test_mask_equals_the_box_with_the_same_cells():
    mask = np.zeros((50, 50), dtype=bool)
    mask[10:30, 5:20] = True
    a = node_materials(rasterise(_model(Mask(mask, "soil"))))
    b = node_materials(rasterise(_model(Box(0.02, 0.01, 0.06, 0.04, "soil"))))
    np.testing.assert_array_equal(a.eps_r, b.eps_r)
    np.testing.assert_array_equal(a.sigma, b.sigma)


def test_cylinder_cells_are_those_with_centres_inside_and_later_objects_override():
    r = 0.02
    cells = rasterise(_model(Cylinder(0.05, 0.05, r, "pvc"), Cylinder(0.05, 0.05, r / 2, "free_space")))
    pvc = cells.material == [m.name for m in cells.materials].index("pvc")
    xc = (np.arange(50) + 0.5) * 0.002
    d2 = (xc[:, None] - 0.05) ** 2 + (xc[None, :] - 0.05) ** 2
    np.testing.assert_array_equal(pvc, (d2 <= r**2) & (d2 > (r / 2) ** 2))
    assert abs(pvc.sum() - np.pi * (r**2 - (r / 2) ** 2) / 0.002**2) < 0.05 * pvc.sum()


def test_smoothing_averages_an_interface_and_pec_forces_its_corners():
    nodes = node_materials(rasterise(_model(Box(0.0, 0.0, 0.1, 0.05, "soil"), Box(0.04, 0.01, 0.06, 0.02, "pec"))))
    assert nodes.eps_r[10, 25] == 3.5  # 2 air + 2 soil cells around the node
    assert nodes.sigma[10, 25] == 0.005
    assert nodes.pec[20:31, 5:11].all() and not nodes.pec[19, 5:11].any() and not nodes.pec[20:31, 4].any()
