"""The closed-form sphere-heightfield collider against MJX's own prism collider."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from tars3d_mjx import compat, heightfield
from tars3d_mjx import constants as c
from tars3d_mjx import model as robot_model

mjx = compat.import_mjx()
from mujoco.mjx._src import collision_convex, collision_driver, mesh  # noqa: E402
from mujoco.mjx._src.collision_types import GeomInfo  # noqa: E402
from mujoco.mjx._src.types import GeomType  # noqa: E402

RADIUS = c.TERRAIN_FOOT_SPHERE_RADIUS_M


@pytest.fixture(scope="module")
def field():
  m = robot_model.load_model("terrain", terrain_amplitude_m=0.01)
  floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM)
  h = mesh.hfield(mjx.put_model(m), 0)
  return h.replace(pos=jnp.asarray(m.geom_pos[floor]), mat=jnp.eye(3))


def _spheres_near_the_surface(h, n, seed=0):
  rng = np.random.default_rng(seed)
  xy = rng.uniform(-5.0, 5.0, (n, 2))
  z = jax.vmap(lambda p: heightfield.surface(h, p[0] - h.pos[0], p[1] - h.pos[1])[0])(jnp.asarray(xy))
  return np.c_[xy, np.asarray(z) + h.pos[2] + RADIUS + rng.uniform(-0.002, 0.001, n)]


def test_closed_form_matches_mjx_prisms_on_the_terrain(field):
  """Depth within 10 um and normals within 0.1 deg for 99 % of contacts, the same spheres in
  contact: 2000 spheres from 2 mm deep to 1 mm above the +-1 cm terrain."""
  h = field
  xtick = 2 * h.size[0] / (h.ncol - 1)
  subgrid = (int(np.ceil(2 * RADIUS / xtick)) + 1,) * 2  # as MJX's collision driver sizes it

  def ours(p):
    d, _, frame = heightfield._hfield_sphere(h, GeomInfo(p, jnp.eye(3), jnp.array([RADIUS, 0.0, 0.0])), None)
    return d, frame[0]

  def theirs(p):
    s = GeomInfo(p, jnp.eye(3), jnp.array([RADIUS, 0.0, 0.0]))
    d, _, n = collision_convex._hfield_collision(collision_convex._sphere_convex, h, s, RADIUS, subgrid)
    i = jnp.argmin(d)
    return d[i], n[i]

  pos = jnp.asarray(_spheres_near_the_surface(h, 2000))
  d1, n1 = map(np.asarray, jax.jit(jax.vmap(ours))(pos))
  d2, n2 = map(np.asarray, jax.jit(jax.vmap(theirs))(pos))
  touching = d2 < 0
  assert 0.4 < touching.mean() < 0.95
  assert np.array_equal(d1 < 0, touching)
  assert np.abs(d1 - d2)[touching].max() < 1e-5
  angle = np.degrees(np.arccos(np.clip(np.sum(n1 * n2, axis=-1), -1.0, 1.0)))[touching]
  assert np.percentile(angle, 99) < 0.1 and angle.max() < 5.0


def test_surface_interpolates_the_corner_heights(field):
  h = field
  dx = 2 * h.size[0] / (h.ncol - 1)
  ci, ri = 137, 42
  corner = lambda i, j: float(h.data[ci + i, ri + j] * h.size[2])
  x0, y0 = dx * ci - h.size[0], dx * ri - h.size[1]
  for (u, v), want in [
    ((0.0, 0.0), corner(0, 0)),
    ((1.0, 1.0), corner(1, 1)),
    ((0.0, 1.0), corner(0, 1)),
    ((0.999999, 0.0), corner(1, 0)),
    ((0.25, 0.75), corner(0, 0) + 0.25 * (corner(1, 1) - corner(0, 1)) + 0.75 * (corner(0, 1) - corner(0, 0))),
  ]:
    z, _, _ = heightfield.surface(h, x0 + u * dx, y0 + v * dx)
    assert float(z) == pytest.approx(want, abs=1e-6)


def test_the_collider_is_swapped_only_within_the_block():
  key = (GeomType.HFIELD, GeomType.SPHERE)
  original = collision_driver._COLLISION_FUNC[key]
  with heightfield.sphere_collider("closed_form"):
    swapped = collision_driver._COLLISION_FUNC[key]
    assert swapped is not original and swapped.ncon == 1
  assert collision_driver._COLLISION_FUNC[key] is original
  with heightfield.sphere_collider("mjx"):
    assert collision_driver._COLLISION_FUNC[key] is original
  with pytest.raises(ValueError, match=r"heightfield_collider 'exact'; valid choices: closed_form, mjx"):
    with heightfield.sphere_collider("exact"):
      pass


def test_the_terrain_env_collides_by_its_config():
  """The env's physics steps are traced with the collider its config names; on the plane MJX's."""
  import tars3d_mjx
  from tars3d_mjx.envs import base

  assert tars3d_mjx.make_env("terrain").heightfield_collider == "closed_form"
  assert tars3d_mjx.make_env("terrain", {"physics.heightfield_collider": "mjx"}).heightfield_collider == "mjx"
  assert tars3d_mjx.make_env("roll").heightfield_collider == "mjx"
  key = (GeomType.HFIELD, GeomType.SPHERE)
  seen = base._with_collider(lambda m, d: collision_driver._COLLISION_FUNC[key].ncon, "closed_form")(None, None)
  assert seen == 1 and collision_driver._COLLISION_FUNC[key].ncon == 4
  with pytest.raises(ValueError, match=r"physics.heightfield_collider 'exact'; valid choices: closed_form, mjx"):
    tars3d_mjx.make_env("terrain", {"physics.heightfield_collider": "exact"})
