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


def test_variants_are_stretched_copies_within_the_papers_size():
    """Every variant is its object scaled per axis (trimesh's own scaling as the oracle), watertight,
    at most s_obj_max long, at least 15 % off in one axis, and the same on every call."""
    base_names = catalog.object_names("paper45")
    for j in range(1, catalog.N_VARIANTS + 1):
        for b in base_names:
            f = catalog.variant_stretch(b, j)
            assert np.all((f >= 1 / 1.4 - 1e-12) & (f <= 1.4 + 1e-12)), (b, j, f)
            assert np.abs(np.log(f)).max() >= np.log(1.15) - 1e-12, (b, j, f)
            v = catalog.make_object(f"{b}_v{j:02d}")
            ref = catalog.make_object(b)
            ref.apply_transform(np.diag(np.append(f, 1.0)))
            np.testing.assert_allclose(v.vertices, ref.vertices, atol=1e-12)
            assert v.is_watertight and v.volume > 0 and v.extents.max() <= catalog.S_OBJ_MAX + 1e-9, (b, j)
    np.testing.assert_array_equal(catalog.variant_stretch("teapot", 3), catalog.variant_stretch("teapot", 3))
    assert not np.allclose(catalog.variant_stretch("teapot", 3), catalog.variant_stretch("teapot", 4))


def test_variant_subsets_and_names():
    p45 = catalog.object_names("paper45")
    v100, v500 = catalog.object_names("variants100"), catalog.object_names("variants500")
    assert len(v100) == 100 == len(set(v100)) and len(v500) == 500 == len(set(v500))
    assert v100[:45] == p45 and v500[:100] == v100
    assert v100[45:90] == tuple(f"{b}_v01" for b in p45) and v100[90] == "pitcher_v02"
    assert catalog.display_name("cuboid_v03") == "Cuboid (variant 3)"
    for bad in ("cuboid_v17", "cuboid_v00", "a1_cube_5cm_v01", "spaceship_v01"):
        with pytest.raises(KeyError, match="unknown catalog object"):
            catalog.make_object(bad)
    with pytest.raises(KeyError, match="paper45 objects only"):
        catalog.variant_stretch("a1_cube_5cm", 1)
    with pytest.raises(ValueError, match="1..16"):
        catalog.variant_stretch("cuboid", 0)
