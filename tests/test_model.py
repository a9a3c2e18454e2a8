"""Model facts against the paper / CAD numbers, the generated assets, and the drop test."""

import math

import mujoco
import numpy as np
import pytest

from tars3d_mjx import constants as c
from tars3d_mjx import model as robot_model


@pytest.fixture(scope="module")
def mj_model():
  return robot_model.load_model("flat")


def _id(m, kind, name):
  return mujoco.mj_name2id(m, kind, name)


def test_mass_and_actuators(mj_model):
  assert abs(mj_model.body_mass.sum() - 0.99) <= 0.02
  assert mj_model.nu == 7
  names = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(mj_model.nu)]
  assert tuple(names) == c.ACTUATED_JOINTS


def test_joint_ranges(mj_model):
  for j in c.HIP_JOINTS:
    lo, hi = mj_model.jnt_range[_id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j)]
    assert math.degrees(hi) == pytest.approx(150.0) and math.degrees(lo) == pytest.approx(-150.0)
  for j in c.SLIDE_JOINTS:
    lo, hi = mj_model.jnt_range[_id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j)]
    assert (lo, hi) == pytest.approx((-0.017, 0.016))
  # Servo limits on the actuators: 1.4 N m on hips, 1.4 N m / 13 mm pinion = 108 N on slides.
  hip = _id(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, c.HIP_JOINTS[0])
  slide = _id(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, c.SLIDE_JOINTS[0])
  assert mj_model.actuator_forcerange[hip] == pytest.approx((-1.4, 1.4))
  assert mj_model.actuator_forcerange[slide] == pytest.approx((-107.7, 107.7), abs=0.1)


def test_foot_arcs_and_height(mj_model):
  """Each foot plate's outer edge lies on r = 0.1242 m about the axle and spans 45 deg."""
  for top in (False, True):
    v = robot_model.foot_arc_vertices(top)
    r = np.hypot(v[:, 0], v[:, 2])
    assert r.max() == pytest.approx(0.1242, abs=1e-6)
    outer = v[np.isclose(r, r.max())]
    angles = np.degrees(np.arctan2(outer[:, 0], np.abs(outer[:, 2])))
    assert angles.max() - angles.min() == pytest.approx(45.0)
  # Standing height: top of the top plates to the bottom of the bottom plates, 2 x 0.1242 m.
  d = mujoco.MjData(mj_model)
  mujoco.mj_forward(mj_model, d)
  zs = []
  for g in range(mj_model.ngeom):
    if mj_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
      mesh = mj_model.geom_dataid[g]
      start, n = mj_model.mesh_vertadr[mesh], mj_model.mesh_vertnum[mesh]
      verts = mj_model.mesh_vert[start : start + n]
      zs.append((d.geom_xpos[g] + verts @ d.geom_xmat[g].reshape(3, 3).T)[:, 2])
  zs = np.concatenate(zs)
  assert zs.max() - zs.min() == pytest.approx(0.248, abs=0.005)


def test_assets_match_generator():
  assert c.ROBOT_XML.read_text() == robot_model.robot_mjcf()
  assert c.SCENE_FLAT_XML.read_text() == robot_model.scene_mjcf("flat")
  assert c.SCENE_TERRAIN_XML.read_text() == robot_model.scene_mjcf("terrain")


def test_only_feet_collide(mj_model):
  feet = {_id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in c.FOOT_GEOMS}
  floor = _id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM)
  for a in range(mj_model.ngeom):
    for b in range(a + 1, mj_model.ngeom):
      collide = (mj_model.geom_contype[a] & mj_model.geom_conaffinity[b]) or (
        mj_model.geom_contype[b] & mj_model.geom_conaffinity[a]
      )
      assert bool(collide) == ({a, b} & feet != set() and floor in {a, b}), (a, b)


def test_drop_settles_on_its_feet(mj_model):
  """Dropped from 2 cm it comes to rest standing: no deep penetration, no blow-up.

  Contacts are soft (5 ms time constant), so the landing at 0.63 m/s sinks in by about
  v * tau = 3 mm for a moment; at rest the plates sit on the floor within a fraction of a mm.
  """
  d = mujoco.MjData(mj_model)
  d.qpos[2] += 0.02
  d.ctrl[:] = 0.0
  worst = 0.0
  for _ in range(int(2.0 / mj_model.opt.timestep)):
    mujoco.mj_step(mj_model, d)
    if d.ncon:
      worst = min(worst, min(d.contact[i].dist for i in range(d.ncon)))
  assert np.all(np.isfinite(d.qpos))
  assert worst > -0.005
  rest = min(d.contact[i].dist for i in range(d.ncon))
  assert -0.0005 < rest <= 0.0
  # At rest on the bottom plates: axle at the arc radius less the slides' sag under load.
  assert d.qpos[2] == pytest.approx(c.ARC_RADIUS_M, abs=0.003)
  assert np.abs(d.qvel).max() < 1e-2
  leg_z = d.xmat[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, c.ROOT_BODY)].reshape(3, 3)[:, 2]
  assert leg_z[2] > 0.99


def test_terrain_amplitude():
  m = robot_model.load_model("terrain", terrain_amplitude_m=0.0125, terrain_seed=3)
  floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM)
  heights = m.hfield_data * m.hfield_size[0, 2] + m.geom_pos[floor, 2]
  assert heights.max() <= 0.0125 + 1e-6 and heights.min() >= -0.0125 - 1e-6
  assert heights.max() - heights.min() > 0.015  # really rough, not flat
  with pytest.raises(ValueError, match="amplitude"):
    robot_model.load_model("terrain", terrain_amplitude_m=-0.01)
  with pytest.raises(ValueError, match="valid choices: flat, terrain"):
    robot_model.load_model("moon")


def test_leg_pair_inertia_matches_the_gait_models(mj_model):
  # The hybrid rolling model's wheel is one leg pair (L1 + L2) about the axle.
  from tars3d_mjx.analytic import hybrid_roll

  pair = robot_model.inertia_about_axle(mj_model, ("leg_1", "leg_2"))
  assert pair == pytest.approx(hybrid_roll.HybridParams().wheel_inertia, rel=0.01)
  assert robot_model.inertia_about_axle(mj_model) == pytest.approx(2 * pair, rel=1e-6)  # the pairs are alike


def test_terrain_spheres_trace_the_plates():
  """The heightfield's spheres: outer surfaces on the plate's outer arc, inside its 45 deg and its
  width, close enough that the surface between two neighbours sags < 0.6 mm below the arc."""
  r = c.TERRAIN_FOOT_SPHERE_RADIUS_M
  for top in (False, True):
    s = robot_model.foot_sphere_centres(top)
    assert len(s) == 2 * c.TERRAIN_FOOT_SPHERES_PER_ROW
    assert np.hypot(s[:, 0], s[:, 2]) + r == pytest.approx(c.ARC_RADIUS_M)
    assert np.all(np.sign(s[:, 2]) == (1.0 if top else -1.0))
    angles = np.arctan2(s[:, 0], np.abs(s[:, 2]))
    assert np.abs(angles).max() + math.asin(r / (c.ARC_RADIUS_M - r)) <= c.ARC_SPAN_RAD / 2 + 1e-9
    assert np.abs(s[:, 1]).max() + r == pytest.approx(c.FOOT_WIDTH_M / 2)
    step = np.diff(np.unique(angles.round(9))).max()
    assert (c.ARC_RADIUS_M - r) * (1 - math.cos(step / 2)) < 0.0006


@pytest.mark.parametrize("feet", c.TERRAIN_FEET)
def test_terrain_feet_choose_what_touches_the_heightfield(mj_model, feet):
  m = robot_model.load_model("terrain", terrain_feet=feet)
  floor = _id(m, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM)
  names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
  spheres = {n for n in names if n.startswith(c.FOOT_SPHERE_PREFIXES)}
  assert len(spheres) == len(c.FOOT_GEOMS) * 2 * c.TERRAIN_FOOT_SPHERES_PER_ROW
  touching = {names[g] for g in range(m.ngeom) if m.geom_contype[g] & m.geom_conaffinity[floor]}
  assert touching == (spheres if feet == "spheres" else set(c.FOOT_GEOMS))
  assert [g for g in range(m.ngeom) if m.geom_conaffinity[g]] == [floor]  # nothing else collides
  # The flat scene leaves the spheres out: its contacts are the plates' alone.
  flat = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(mj_model.ngeom)]
  assert not spheres & set(flat) and set(c.FOOT_GEOMS) <= set(flat)
  with pytest.raises(ValueError, match="valid choices: spheres, mesh"):
    robot_model.load_model("terrain", terrain_feet="cubes")


@pytest.mark.parametrize("per_row, arc_places", [(5, [0, 1, 2, 3, 4]), (3, [0, 2, 4]), (2, [0, 4])])
def test_terrain_foot_spheres_keep_the_ends_and_spread_the_rest(per_row, arc_places):
  m = robot_model.load_model("terrain", terrain_foot_spheres=per_row)
  floor = _id(m, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM)
  names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
  touching = [names[g] for g in range(m.ngeom) if m.geom_contype[g] & m.geom_conaffinity[floor]]
  assert len(touching) == len(c.FOOT_GEOMS) * 2 * per_row
  n = c.TERRAIN_FOOT_SPHERES_PER_ROW
  assert sorted({int(name.rsplit("_s", 1)[1]) % n for name in touching}) == arc_places
  # Every plate keeps both rows (index // n).
  rows = {(name.rsplit("_s", 1)[0], int(name.rsplit("_s", 1)[1]) // n) for name in touching}
  assert rows == {(g, row) for g in c.FOOT_GEOMS for row in (0, 1)}
  with pytest.raises(ValueError, match=r"physics.terrain_foot_spheres 4; valid choices: 5, 3, 2"):
    robot_model.load_model("terrain", terrain_foot_spheres=4)


def test_drop_on_a_level_heightfield_rests_as_on_the_floor(mj_model):
  """On a heightfield of zero amplitude the spheres hold the robot at the plates' height on the plane."""

  def drop(m):
    d = mujoco.MjData(m)
    d.qpos[2] += 0.02
    for _ in range(int(2.0 / m.opt.timestep)):
      mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.qpos)) and np.abs(d.qvel).max() < 1e-2
    return d.qpos[2], min(d.contact[i].dist for i in range(d.ncon))

  plane_z, _ = drop(mj_model)
  field_z, rest = drop(robot_model.load_model("terrain", terrain_amplitude_m=0.0))
  assert field_z == pytest.approx(plane_z, abs=0.001)
  assert -0.0005 < rest <= 0.0


def test_the_heightfield_outlasts_an_episode():
  """From anywhere it spawns, the robot stays on the field for a whole episode at 1.1 m/s (the
  fastest policy so far rolled at 0.99 m/s); off the edge there is no ground."""
  from tars3d_mjx.envs.base import default_config

  seconds = default_config().episode_length * c.CONTROL_DT_S
  spawn_half = c.TERRAIN_SIZE_M / 2 - c.TERRAIN_SPAWN_MARGIN_M
  assert spawn_half > 0
  assert spawn_half + 1.1 * seconds <= c.TERRAIN_SIZE_M / 2
  m = robot_model.load_model("terrain")
  assert m.hfield_size[0, 0] == m.hfield_size[0, 1] == pytest.approx(c.TERRAIN_SIZE_M / 2)


def test_the_flat_scene_without_its_terrain_spheres_steps_as_the_mjcf_does(mj_model):
  """The flat scene's model is its MJCF's less the 80 terrain spheres, which never touch the plane
  and carry no mass: the same bodies and inertias, and C MuJoCo steps a drop and a few hundred
  steps of joint targets on both to the same state."""
  with robot_model.flat_scene_as_written():
    full = robot_model.load_model("flat")
  assert robot_model.load_model("flat").ngeom == mj_model.ngeom  # the block's end restores the lean model
  spheres = len(c.FOOT_GEOMS) * 2 * c.TERRAIN_FOOT_SPHERES_PER_ROW
  assert mj_model.ngeom == full.ngeom - spheres
  for name in ("body_mass", "body_inertia", "body_ipos", "dof_armature", "actuator_gainprm"):
    np.testing.assert_array_equal(getattr(mj_model, name), getattr(full, name), name)
  paths = []
  for m in (mj_model, full):
    d, path = mujoco.MjData(m), []
    for i in range(400):
      d.ctrl[:] = 0.3 * np.sin(i / 40)  # the slides push it off the floor and it lands again
      mujoco.mj_step(m, d)
      path.append((*d.qpos, d.ncon))
    paths.append(np.array(path))
  assert (paths[0][:, -1] >= 1).sum() > 100  # on the floor most of the time
  np.testing.assert_allclose(paths[0], paths[1], atol=1e-9)
