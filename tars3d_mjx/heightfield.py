"""Spheres against the heightfield in closed form: the terrain's foot contacts at the cost of a plane's.

MJX collides a sphere with a heightfield by building the two triangular prisms of every cell
near it (a 2 x 2 sub-grid for the terrain spheres: 8 prisms), running the sphere-convex test
against each and keeping 4 contacts, for each of the 80 spheres: most of a terrain physics
step (`benchmarks/physics_profile.py`). A sphere of 5 mm radius over 10 cm cells has one
triangle under its centre nearly always, and its contact with the triangulated surface is that
with the triangle's plane: height and slope from the three corner heights, one contact.

`sphere_collider("closed_form")` puts that function in MJX's collision table for
(heightfield, sphere) pairs while the block runs; MJX reads the table when it sizes the contact
arrays (`mjx.make_data`) and when it traces `mjx.collision`, so the env enters the block around
both (`physics.heightfield_collider`), and the compiled programs keep what they were traced
with. "mjx" leaves MJX's own prism collider.

Where the sphere's nearest surface point lies on a neighbouring triangle (within a radius of a
crease), the plane of the triangle under the centre gives a slightly different depth and
normal: against MJX's collider on the terrain of +-1 cm the depths agree within
`tests/test_heightfield.py`'s bound.
"""

from __future__ import annotations

import contextlib
import functools

import jax
import jax.numpy as jnp

from tars3d_mjx import compat

COLLIDERS = ("closed_form", "mjx")  # the first is the env default


def surface(h, x: jax.Array, y: jax.Array):
  """Height and slope (z, dz/dx, dz/dy) of the heightfield `h` (MJX's HFieldInfo, its own frame)
  at (x, y), on the triangles MJX builds: each cell split along its (0, 0)-(1, 1) diagonal."""
  ncol, nrow = h.ncol, h.nrow
  dx = 2.0 * h.size[0] / (ncol - 1)
  dy = 2.0 * h.size[1] / (nrow - 1)
  fx = (x + h.size[0]) / dx
  fy = (y + h.size[1]) / dy
  ci = jnp.clip(jnp.floor(fx), 0, ncol - 2).astype(int)
  ri = jnp.clip(jnp.floor(fy), 0, nrow - 2).astype(int)
  u = jnp.clip(fx - ci, 0.0, 1.0)
  v = jnp.clip(fy - ri, 0.0, 1.0)
  z00 = h.data[ci, ri] * h.size[2]
  z10 = h.data[ci + 1, ri] * h.size[2]
  z01 = h.data[ci, ri + 1] * h.size[2]
  z11 = h.data[ci + 1, ri + 1] * h.size[2]
  upper = v >= u  # the triangle (0, 0), (1, 1), (0, 1)
  a = jnp.where(upper, z11 - z01, z10 - z00)  # dz per cell along x
  b = jnp.where(upper, z01 - z00, z11 - z10)  # dz per cell along y
  return z00 + a * u + b * v, a / dx, b / dy


def _hfield_sphere(h, s, subgrid_size):
  """Distance, contact point and frame of a sphere against the triangle under its centre."""
  del subgrid_size  # MJX's prism sub-grid; one triangle here
  from mujoco.mjx._src import math as mjx_math

  centre = h.mat.T @ (s.pos - h.pos)
  radius = s.size[0]
  z, gx, gy = surface(h, centre[0], centre[1])
  normal = mjx_math.normalize(jnp.array([-gx, -gy, 1.0]))
  dist = jnp.dot(centre - jnp.array([centre[0], centre[1], z]), normal) - radius
  pos = centre - normal * (radius + 0.5 * dist)
  return dist, h.mat @ pos + h.pos, mjx_math.make_frame(h.mat @ normal)


@contextlib.contextmanager
def sphere_collider(kind: str):
  """Within the block, MJX collides heightfields with spheres by `kind` (COLLIDERS)."""
  if kind not in COLLIDERS:
    raise ValueError(f"unknown physics.heightfield_collider {kind!r}; valid choices: {', '.join(COLLIDERS)}")
  if kind == "mjx":
    yield
    return
  compat.import_mjx()
  from mujoco.mjx._src import collision_convex, collision_driver
  from mujoco.mjx._src.types import GeomType

  key = (GeomType.HFIELD, GeomType.SPHERE)
  table = getattr(collision_driver, "_COLLISION_FUNC", {})
  if key not in table:
    raise RuntimeError(
      "this MuJoCo's MJX has no (heightfield, sphere) entry in mujoco.mjx._src.collision_driver._COLLISION_FUNC; "
      "set physics.heightfield_collider=mjx or install the pinned mujoco-mjx (pyproject.toml)"
    )
  original = table[key]
  table[key] = _closed_form_collider(collision_convex.collider)
  try:
    yield
  finally:
    table[key] = original


@functools.lru_cache(maxsize=None)
def _closed_form_collider(collider):
  return collider(ncon=1)(_hfield_sphere)
