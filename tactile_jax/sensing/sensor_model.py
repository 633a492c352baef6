"""The sensor model: a sensing environment (profile), the tactile signal (Fig. 5), and contacts
from tactile images (eq. 1-3). Pure array maps with no geometry: contact physics (approach, Close
Fingers, foam compression by ray casting) lives in :mod:`.contact`, so that edge following and
other explorations that make their own compression import only this module.

All functions handle one grasp (or pad); ``jax.vmap`` them over grasps.

Signal model (§3, Fig. 5). A sensel's foam compression c ∈ [0, T] (T = 4 mm) is the depth of the
true surface along the sensel normal: a ray from the sensel's base point along the pad normal
hits the surface at distance t, and c = clip(T − t, 0, T). The calibrated signal rises linearly
up to the peak e_max at c_peak = 0.8 T and drops after it (the light in an over-compressed foam
dims):

    e(c) = gain · c / c_peak                          for c ≤ c_peak
    e(c) = gain · (1 − drop · (c − c_peak)/(T − c_peak))   beyond,

plus Gaussian signal noise. Calibration (§3) maps each sensel to e_max = gain, so the inversion
below is unbiased in the rising range.

Sensor model (eq. 1-2). Sensels with e_j > 0.1 · e_max report contact; the height of contact
above the peak-compression plane is z*_j = z_max (e_max − e_j)/e_max with z_max = c_peak, and
the reported height is z_j ~ N(z*_j, σ_sensel²). In the pad frame (z from the pad base) the
contact point is P^L = (x_j, y_j, (T − c_peak) + z_j), and eq. 3 maps it to the world with the
measured wrist pose and joint angles.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import jax
import jax.numpy as jnp
import numpy as np

from ..config import ConfigError, label_field, param_tree, replace_traced, traced_field



@param_tree
@dataclass(frozen=True)
class SensorProfile:
    """A sensing environment: a pytree whose values are all traced under jit, so that the ground
    and the underwater profile (and any noise setting) share one compiled program.

    active: which of the six pads report contact, a mask (all six on the ground; only the middle
      finger's distal pad underwater, §6.1.1); ``active_pads`` gives their indices. Free space
      always uses all fingers. name: a label only (it does not key jit's cache).
    gain: signal at the peak compression (the calibrated e_max), arbitrary units.
    signal_noise: σ of the additive signal noise, in units of e_max.
    sigma_sensel: σ_sensel of eq. 2, metres.
    detect_frac: detection threshold as a fraction of e_max (the paper: 10 %).
    peak_frac: compression fraction of the signal peak (Fig. 5: 80 %); drop: relative fall-off.
    stop_compression: compression (m) of a finger's deepest sensel at which the finger stops
      (contact detected). 2.5 mm by default: at 1 mm a pad reports one or two sensels per
      contact, too sparse for local features; squeezing to 2.5 mm gives 2-3 times the points.
      Close Fingers backs a finger off where a sensel would read past the signal peak.
    eef_sigma_pos, eef_sigma_rot: σ of the commanded-minus-true wrist pose (m, rad per axis).
    lead_pad: the pad that pad-first exploration steers onto the surface (§4.1.3 points the middle
      finger's proximal pad, 0; underwater the only sensing pad is the middle distal one, 1).
    """

    name: str = label_field()
    active: tuple[bool, ...] = traced_field()
    gain: float
    signal_noise: float
    sigma_sensel: float
    eef_sigma_pos: float
    eef_sigma_rot: float
    detect_frac: float = 0.1
    peak_frac: float = 0.8
    drop: float = 0.6
    stop_compression: float = 0.0025
    lead_pad: int = traced_field(0)

    def __post_init__(self):
        if len(self.active) != 6 or not all(isinstance(a, (bool, np.bool_)) for a in self.active):
            raise ConfigError(f"sensor.active: a mask of the six pads (true or false each), got {self.active!r}")
        if not any(self.active):
            raise ConfigError("sensor.active: no pad reports contact; set at least one true")
        if not 0 <= self.lead_pad < 6:
            raise ConfigError(f"sensor.lead_pad: a pad index in 0-5, got {self.lead_pad}")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in (float, "float") and not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"sensor.{f.name}: expected a finite number ≥ 0, got {v!r}")
        if not self.gain > 0:
            raise ConfigError("sensor.gain: must be positive")

    @property
    def active_pads(self) -> tuple[int, ...]:
        """Indices of the pads that report contact (concrete profiles only)."""
        return tuple(i for i, a in enumerate(self.active) if a)

    def noiseless(self) -> "SensorProfile":
        """The same profile with every noise source off (for tests, ground truth and a planner's
        predictions). Works on a traced profile too, inside a program (zeros need no check)."""
        return replace_traced(self, signal_noise=0.0, sigma_sensel=0.0, eef_sigma_pos=0.0, eef_sigma_rot=0.0)


#: In air with the light gripper on a Mitsubishi PA10 (§6.1.2): all six pads, air-filled foam,
#: a repeatable arm (0.5 mm, 0.1°).
GROUND = SensorProfile("ground", active=(True,) * 6, gain=1.0, signal_noise=0.01,
                       sigma_sensel=0.0002, eef_sigma_pos=0.0005, eef_sigma_rot=np.radians(0.1))
#: Underwater on the hydraulic Orion7P (§6.1.1): only the middle finger's distal pad, silicone-oil
#: foam (weaker, noisier light: half the gain, three times the noise; a 0.5 mm change is still
#: above the detection threshold), a less precise arm (5 mm, 1°).
UNDERWATER = SensorProfile("underwater", active=(False, True, False, False, False, False), gain=0.5, signal_noise=0.03,
                           sigma_sensel=0.0005, eef_sigma_pos=0.005, eef_sigma_rot=np.radians(1.0),
                           lead_pad=1)
#: Beyond the paper (§8 expects "robust recognition within 4-5 grasps" once every sensor works
#: underwater): all six pads report contact, with the underwater foam's signal and noise and the
#: Orion7P's EEF error; the lead pad stays the distal one, as the underwater approach.
UNDERWATER6 = SensorProfile("underwater6", active=(True,) * 6, gain=0.5, signal_noise=0.03,
                            sigma_sensel=0.0005, eef_sigma_pos=0.005, eef_sigma_rot=np.radians(1.0),
                            lead_pad=1)
PROFILES = {"ground": GROUND, "underwater": UNDERWATER, "underwater6": UNDERWATER6}

def signal(compression: jax.Array, profile: SensorProfile, foam: float) -> jax.Array:
    """Noise-free calibrated signal e(c) of Fig. 5 (see module docstring)."""
    c_peak = profile.peak_frac * foam
    rise = compression / c_peak
    fall = 1.0 - profile.drop * (compression - c_peak) / (foam - c_peak)
    return profile.gain * jnp.where(compression <= c_peak, rise, fall)


def read_pads(key: jax.Array, compression: jax.Array, profile: SensorProfile, foam: float) -> jax.Array:
    """Tactile images: signal plus Gaussian noise, (6, n). Inactive pads read zero."""
    e = signal(compression, profile, foam)
    e = e + profile.signal_noise * profile.gain * jax.random.normal(key, e.shape)
    active = jnp.asarray(profile.active, bool)
    return jnp.where(active[:, None], jnp.maximum(e, 0.0), 0.0)


def contact_points_pad(key: jax.Array, e: jax.Array, sensel_xy: jax.Array, profile: SensorProfile,
                       foam: float) -> tuple[jax.Array, jax.Array]:
    """Eq. 1-2: contact points in the pad frames, (6, n, 3), and their validity (6, n)."""
    e_max = profile.gain
    valid = e > profile.detect_frac * e_max
    z_max = profile.peak_frac * foam
    z_star = z_max * (e_max - jnp.minimum(e, e_max)) / e_max                        # eq. 1
    z = z_star + profile.sigma_sensel * jax.random.normal(key, e.shape)              # eq. 2
    height = (foam - z_max) + z
    xy = jnp.broadcast_to(sensel_xy, e.shape + (2,))
    return jnp.concatenate([xy, height[..., None]], -1), valid


def contact_points_world(p_pad: jax.Array, pad_R_w: jax.Array, pad_t_w: jax.Array) -> jax.Array:
    """Eq. 3: P^W = T_EEF(Θ_arm) · T_sensor(Θ_finger) · P^L, with the pad frames given in the
    world (already composed with the measured wrist pose). (6, n, 3) -> (6, n, 3)."""
    return jnp.einsum("lij,lnj->lni", pad_R_w, p_pad) + pad_t_w[:, None]
