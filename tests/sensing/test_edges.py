"""Edge detection on tactile images (§5.1.1) against NumPy/SciPy references and a true cube."""

import numpy as np
import pytest
import scipy.ndimage as ndi

import jax
import jax.numpy as jnp
import trimesh

import tactile_jax as tj
from tactile_jax.exploration import FollowParams, follow_step, init_follow, press_aligned
from tactile_jax.sensing import EdgeParams, canny, edge_endpoints, sobel

ROWS, COLS = 27, 12


def _images(rng, n):
    """Step images with noise: a face ending along a random line, plus smooth bumps."""
    ii, jj = np.meshgrid(np.arange(ROWS), np.arange(COLS), indexing="ij")
    out = []
    for _ in range(n):
        a = rng.uniform(0, np.pi)
        c = rng.uniform(-3, 3)
        step = ((ii - 13) * np.cos(a) + (jj - 5.5) * np.sin(a) > c) * rng.uniform(0.5, 0.9)
        bump = 0.3 * np.exp(-((ii - rng.uniform(0, 27)) ** 2 + (jj - rng.uniform(0, 12)) ** 2) / 20)
        out.append(step + bump + 0.01 * rng.normal(size=step.shape))
    return np.asarray(out, np.float32)


def canny_reference(img, high, low):
    """Loop-based NumPy Canny with the same conventions (Sobel/8, 4 sectors, ties to the lower side)."""
    gi = ndi.sobel(img.astype(np.float64), axis=0, mode="nearest") / 8
    gj = ndi.sobel(img.astype(np.float64), axis=1, mode="nearest") / 8
    mag = np.hypot(gi, gj)
    offs = [(1, 0), (1, 1), (0, 1), (1, -1)]
    r, c = img.shape
    at = lambda i, j: mag[i, j] if 0 <= i < r and 0 <= j < c else 0.0
    thin = np.zeros_like(mag, bool)
    for i in range(r):
        for j in range(c):
            ang = np.mod(np.arctan2(gj[i, j], gi[i, j]), np.pi)
            di, dj = offs[int(np.round(ang / (np.pi / 4))) % 4]
            thin[i, j] = mag[i, j] > at(i + di, j + dj) and mag[i, j] >= at(i - di, j - dj)
    strong, weak = thin & (mag >= high), thin & (mag >= low)
    lab, n = ndi.label(weak, structure=np.ones((3, 3)))
    keep = np.isin(lab, np.unique(lab[strong & (lab > 0)]))
    return keep & weak


def test_sobel_matches_scipy_under_jit_and_vmap(rng):
    imgs = _images(rng, 6)
    gi, gj = jax.jit(jax.vmap(sobel))(jnp.asarray(imgs))
    for k in range(len(imgs)):
        np.testing.assert_allclose(gi[k], ndi.sobel(imgs[k], axis=0, mode="nearest") / 8, atol=1e-6)
        np.testing.assert_allclose(gj[k], ndi.sobel(imgs[k], axis=1, mode="nearest") / 8, atol=1e-6)
        single = jax.jit(sobel)(jnp.asarray(imgs[k]))
        np.testing.assert_array_equal(np.asarray(single[0]), np.asarray(gi[k]))


def test_canny_matches_numpy_reference(rng):
    p = EdgeParams()
    imgs = _images(rng, 12)
    got = np.asarray(jax.jit(jax.vmap(lambda x: canny(x, 1.0, p).edge))(jnp.asarray(imgs)))
    n_edge = 0
    for k in range(len(imgs)):
        ref = canny_reference(imgs[k], p.high, p.low)
        assert (got[k] != ref).sum() == 0, (k, np.argwhere(got[k] != ref))
        n_edge += ref.sum()
    assert n_edge > 100


def test_endpoints_of_a_line_and_an_l():
    line = np.zeros((ROWS, COLS), bool)
    line[5:20, 6] = True
    is_end, d = jax.jit(edge_endpoints)(jnp.asarray(line))
    ends = np.argwhere(np.asarray(is_end))
    np.testing.assert_array_equal(ends, [[5, 6], [19, 6]])
    np.testing.assert_allclose(np.asarray(d)[5, 6], [-1, 0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(d)[19, 6], [1, 0], atol=1e-6)
    ell = np.zeros((ROWS, COLS), bool)
    ell[10, 2:8] = True
    ell[10:22, 7] = True
    is_end, d = edge_endpoints(jnp.asarray(ell))
    np.testing.assert_array_equal(np.argwhere(np.asarray(is_end)), [[10, 2], [21, 7]])
    np.testing.assert_allclose(np.asarray(d)[10, 2], [0, -1], atol=1e-6)


# ---- on the simulated pad and a true cube ------------------------------------------------------

CUBE = 0.06


@pytest.fixture(scope="module")
def cube():
    return tj.sensing.build_true_geometry([trimesh.creation.box((CUBE, CUBE, CUBE))])


def _cube_edges():
    h = CUBE / 2
    v = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    return [(v[a], v[b]) for a in range(8) for b in range(a + 1, 8)
            if np.isclose(np.linalg.norm(v[a] - v[b]), CUBE)]


def _dist_to_cube_edges(p):
    d = []
    for a, b in _cube_edges():
        u = np.clip((p - a) @ (b - a) / CUBE ** 2, 0, 1)
        d.append(np.linalg.norm(p - (a + u[:, None] * (b - a)), axis=1))
    return np.min(d, axis=0)


def _pad_down(yaw):
    """Pad frame facing down (z = −world z), its long axis at ``yaw`` in the horizontal plane."""
    x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.stack([x, np.cross(z, x), z], 1).astype(np.float32)


def _cube_presses(cube, profile, n):
    rng = np.random.default_rng(7)
    p = FollowParams()

    @jax.jit
    def one(k, R, t):
        _, info = follow_step(k, init_follow(R, t, p), cube, jnp.int32(0), jnp.eye(4), profile, p)
        return info.edges.points, info.edges.mask, info.contact

    d, counts = [], []
    for trial in range(n):
        yaw = rng.uniform(-0.4, 0.4)
        t = np.array([rng.uniform(-0.01, 0.01), 0.03 - rng.uniform(0.003, 0.012), 0.04], np.float32)
        pts, mask, contact = one(jax.random.key(trial), jnp.asarray(_pad_down(yaw)), jnp.asarray(t))
        assert bool(contact)
        pts = np.asarray(pts)[np.asarray(mask)]
        counts.append(len(pts))
        d.append(_dist_to_cube_edges(pts))
    return np.concatenate(d), counts


def test_cube_edge_points_within_2mm_of_the_true_edge(cube):
    """Acceptance: a pad pressed on a cube's top face across an edge gives edge points within
    2 mm of the true edge (random offsets and in-plane rotations). The detection's own error is at
    most half a sensel pitch (1.25 mm) plus the sensel noise: with the ground profile's signal and
    sensel noise (σ 0.2 mm) and an exact arm, every point is within 2 mm (40 presses: max 1.8 mm).
    The arm's own pose error (σ 0.5 mm per axis) adds to that: with it, 95 % are within 2 mm
    (40 presses: max 2.2 mm)."""
    import dataclasses
    exact_arm = dataclasses.replace(tj.GROUND, eef_sigma_pos=0.0, eef_sigma_rot=0.0)
    d, counts = _cube_presses(cube, exact_arm, 12)
    assert min(counts) >= 20, counts
    assert d.max() < 0.002, d.max()
    d, _ = _cube_presses(cube, tj.GROUND, 12)
    assert np.quantile(d, 0.95) < 0.002 and d.max() < 0.003, (np.quantile(d, 0.95), d.max())


def test_curved_patch_gives_no_edge(cube):
    """A pad pressed on a 5 cm sphere: the fading rim of the patch is not an edge."""
    sphere = tj.sensing.build_true_geometry([trimesh.creation.icosphere(4, radius=0.05)])
    p = FollowParams()
    R = jnp.asarray(_pad_down(0.3))
    _, info = jax.jit(lambda k: follow_step(k, init_follow(R, jnp.array([0.0, 0.0, 0.06]), p), sphere,
                                            jnp.int32(0), jnp.eye(4), tj.GROUND, p))(jax.random.key(0))
    assert bool(info.contact) and int(info.contact_mask.sum()) > 20
    assert int(info.edges.mask.sum()) == 0


def test_press_aligns_the_pad_with_a_tilted_face(cube):
    """Pressed 20° off, the pad is turned flat onto the face (rotation about its in-plane axes)."""
    a = np.radians(20)
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    R = jnp.asarray(Rx @ _pad_down(0.0), jnp.float32)
    pr = press_aligned(cube, jnp.int32(0), jnp.eye(4), R, jnp.array([0.0, 0.0, 0.045]), tj.PAD_324,
                       FollowParams())
    assert bool(pr.contact)
    assert np.degrees(np.arccos(np.clip(-float(pr.R[2, 2]), -1, 1))) < 0.5
    np.testing.assert_allclose(np.asarray(pr.compression).max(), 0.0025, atol=2e-5)
