import numpy as np
import pytest

from tactile_jax.objects import catalog


def test_paper45_has_45_distinct_watertight_graspable_objects():
    names = catalog.object_names("paper45")
    assert len(names) == 45 and len(set(names)) == 45
    signatures = set()
    for n in names:
        m = catalog.make_object(n)
        assert m.is_watertight and m.is_volume, n
        assert m.extents.max() <= catalog.S_OBJ_MAX + 1e-9, (n, m.extents)
        assert m.extents.max() >= 0.05, (n, m.extents)          # hand-sized, not a pebble
        np.testing.assert_allclose(m.bounds.mean(0), 0, atol=1e-9)   # origin at box centre
        signatures.add((round(m.area, 6), round(m.volume, 8)))
    assert len(signatures) == 45                                  # no two identical shapes


def test_named_objects_and_subsets():
    names = catalog.object_names("paper45")
    for required in ("pitcher", "cuboid", "sphere", "nut", "teapot", "martini_glass", "mug",
                     "bottle", "bowl", "vase", "funnel", "wrench", "l_bracket", "torus",
                     "pipe_elbow"):
        assert required in names
    assert catalog.display_name("martini_glass") == "Martini glass"
    p5 = catalog.object_names("paper5")
    assert len(p5) == 5 and {"pitcher", "cuboid", "sphere", "nut"} <= set(p5)
    e20 = catalog.object_names("edges20")
    assert len(e20) == 20 and set(e20) <= set(names)
    assert {"pitcher", "teapot", "martini_glass"} <= set(e20)    # Fig. 20 objects
    assert set(p5) <= set(names)
    with pytest.raises(KeyError, match="unknown object subset"):
        catalog.object_names("paper46")
    with pytest.raises(KeyError, match="unknown catalog object"):
        catalog.make_object("spaceship")


def test_nut_has_a_hole():
    nut = catalog.make_object("nut")
    assert not nut.contains([[0.0, 0.0, 0.0]])[0]                 # the bore is empty
    assert nut.contains([[0.025, 0.0, 0.0]])[0]
    assert nut.euler_number == 0                                   # genus 1


@pytest.mark.parametrize("name,extent,kind", [
    ("a1_cube_5cm", (0.05, 0.05, 0.05), "box"), ("a1_cube_10cm", (0.1, 0.1, 0.1), "box"),
    ("a1_cylinder_r3", (0.06, 0.06, 0.05), "cyl"), ("a1_cylinder_r5", (0.1, 0.1, 0.05), "cyl"),
    ("a1_cylinder_r10", (0.2, 0.2, 0.05), "cyl"), ("a1_sphere_r3", (0.06,) * 3, "sph"),
    ("a1_sphere_r5", (0.1,) * 3, "sph"), ("a1_sphere_r10", (0.2,) * 3, "sph"),
    ("a1_sphere_r15", (0.3,) * 3, "sph")])
def test_features9_matches_appendix_a(name, extent, kind):
    assert name in catalog.object_names("features9")
    m = catalog.make_object(name)
    np.testing.assert_allclose(m.extents, extent, rtol=0.01)
    r = extent[0] / 2
    vol = {"box": extent[0] ** 3, "cyl": np.pi * r * r * extent[2], "sph": 4 / 3 * np.pi * r ** 3}[kind]
    assert m.volume == pytest.approx(vol, rel=0.02)


def test_catalog_is_deterministic():
    a, b = catalog.make_object("teapot"), catalog.make_object("teapot")
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
