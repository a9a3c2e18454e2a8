"""The TARS3D MJCF, generated from `constants`, and the loaders for the two scenes.

`assets/*.xml` are the generated files (checked against this module by a test), so plain
MuJoCo tools can open them; the Python side always loads through `load_model`.
"""

from __future__ import annotations

import contextlib
import math
import re

import mujoco
import numpy as np

from tars3d_mjx import constants as c

SCENES = ("flat", "terrain")


def _fmt(*values: float) -> str:
  return " ".join(f"{v:.9g}" for v in values)


def foot_arc_vertices(top: bool) -> np.ndarray:
  """Vertices of one foot plate's convex hull in the foot frame, [2 * (ARC_SEGMENTS + 3), 3].

  The hull of a 45 deg annular plate is the outer arc closed by the chord between the inner
  arc's ends: only the outer arc can touch the ground.
  """
  half = c.ARC_SPAN_RAD / 2
  angles = np.linspace(-half, half, c.ARC_SEGMENTS + 1)
  sign = 1.0 if top else -1.0
  outline = [(c.ARC_RADIUS_M * math.sin(a), sign * c.ARC_RADIUS_M * math.cos(a)) for a in angles]
  outline += [(c.ARC_INNER_RADIUS_M * math.sin(a), sign * c.ARC_INNER_RADIUS_M * math.cos(a)) for a in (half, -half)]
  w = c.FOOT_WIDTH_M / 2
  return np.array([(x, y, z) for x, z in outline for y in (-w, w)])


def foot_sphere_centres(top: bool) -> np.ndarray:
  """Centres of one plate's terrain spheres in the foot frame, [2 * TERRAIN_FOOT_SPHERES_PER_ROW, 3].

  Two rows, at the plate's side edges, of spheres of the plate's half-thickness whose outer
  surfaces touch the outer arc, spread over the arc so that none sticks out past its ends.
  """
  r = c.TERRAIN_FOOT_SPHERE_RADIUS_M
  half = c.ARC_SPAN_RAD / 2 - math.asin(r / (c.ARC_RADIUS_M - r))
  angles = np.linspace(-half, half, c.TERRAIN_FOOT_SPHERES_PER_ROW)
  sign = 1.0 if top else -1.0
  w = c.FOOT_WIDTH_M / 2 - r
  return np.array(
    [
      ((c.ARC_RADIUS_M - r) * math.sin(a), y, sign * (c.ARC_RADIUS_M - r) * math.cos(a))
      for y in (-w, w)
      for a in angles
    ]
  )


def _foot_spheres_xml(i: int) -> str:
  lines = []
  for end, top in (("bottom", False), ("top", True)):
    for k, centre in enumerate(foot_sphere_centres(top)):
      lines.append(
        f'<geom name="foot_{i}_{end}_s{k}" type="sphere" size="{c.TERRAIN_FOOT_SPHERE_RADIUS_M:.6g}" '
        f'pos="{_fmt(*centre)}" class="terrain_foot"/>'
      )
  return "\n        ".join(lines)


def _box_inertia(mass: float, half_size: tuple[float, float, float]) -> tuple[float, ...]:
  x, y, z = (2 * h for h in half_size)
  return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)


def _foot_frame_inertia() -> tuple[float, ...]:
  # [assume] half the frame's mass in each plate, at the mean plate radius, plus the plates' spread.
  m, r = c.FOOT_FRAME_MASS_KG, (c.ARC_RADIUS_M + c.ARC_INNER_RADIUS_M) / 2
  chord = 2 * c.ARC_RADIUS_M * math.sin(c.ARC_SPAN_RAD / 2)
  w = c.FOOT_WIDTH_M
  return (m * (r * r + w * w / 12), m * (r * r + chord * chord / 12), m * (chord * chord + w * w) / 12)


def _leg_xml(i: int, children: str) -> str:
  """Body XML of leg i (1-based), its sliding foot frame, and the next leg in the chain."""
  shell_mass = c.LEG_SHELL_MASS_KG + c.WIRING_MASS_PER_LEG_KG
  shell = c.SHELL_HALF_SIZE_M
  frame = c.SLIDE_FRAME_HALF_SIZE_M
  rgba = "0.55 0.57 0.6 1" if i in (1, 4) else "0.42 0.44 0.48 1"
  return f"""
      <inertial pos="0 0 0" mass="{shell_mass:.6g}" diaginertia="{_fmt(*_box_inertia(shell_mass, shell))}"/>
      <geom name="shell_{i}" type="box" size="{_fmt(*shell)}" class="visual" rgba="{rgba}"/>
      <body name="foot_{i}">
        <joint name="slide_{i}" type="slide" axis="0 0 1" range="{_fmt(*c.SLIDE_RANGE_M)}" class="slide"/>
        <inertial pos="0 0 0" mass="{c.FOOT_FRAME_MASS_KG:.6g}" diaginertia="{_fmt(*_foot_frame_inertia())}"/>
        <geom name="frame_{i}" type="box" size="{_fmt(*frame)}" pos="{_fmt(-shell[0] - frame[0], 0, 0)}" class="visual" rgba="0.2 0.2 0.22 1"/>
        <geom name="foot_{i}_bottom" type="mesh" mesh="foot_arc_bottom" class="foot"/>
        <geom name="foot_{i}_top" type="mesh" mesh="foot_arc_top" class="foot"/>
        {_foot_spheres_xml(i)}
      </body>{children}"""


def robot_mjcf() -> str:
  """The robot alone (an MJCF `<mujoco>` file that scenes include)."""
  ys = [sum(c.LEG_PITCH_M) / 2]
  for pitch in c.LEG_PITCH_M:
    ys.append(ys[-1] - pitch)
  body = ""
  for i in (4, 3, 2):
    hinge = c.HIP_JOINTS[i - 2]
    body = f"""
      <body name="leg_{i}" pos="0 {-c.LEG_PITCH_M[i - 2]:.6g} 0">
        <joint name="{hinge}" type="hinge" axis="0 1 0" range="{_fmt(-c.HIP_RANGE_RAD, c.HIP_RANGE_RAD)}" class="hip"/>{_leg_xml(i, body)}
      </body>"""
  axle_centre_y = -c.LEG_PITCH_M[1] / 2  # in L2's frame: half-way to L3
  body = body.replace(
    '<body name="foot_2">',
    f'<site name="{c.AXLE_SITE}" pos="0 {axle_centre_y:.6g} 0" size="0.005"/>\n        <body name="foot_2">',
    1,
  )
  z0 = c.ARC_RADIUS_M + c.INITIAL_DROP_M
  verts = {top: " ".join(_fmt(*v) for v in foot_arc_vertices(top)) for top in (False, True)}
  actuators = "\n".join(
    f'    <position name="{j}" joint="{j}" class="hip" ctrlrange="{_fmt(-c.HIP_RANGE_RAD, c.HIP_RANGE_RAD)}"/>'
    for j in c.HIP_JOINTS
  )
  actuators += "\n" + "\n".join(
    f'    <position name="{j}" joint="{j}" class="slide" ctrlrange="{_fmt(*c.SLIDE_RANGE_M)}"/>' for j in c.SLIDE_JOINTS
  )
  return f"""<mujoco model="tars3d">
  <!-- Generated by tars3d_mjx.model from tars3d_mjx/constants.py: edit those, then run
       `tars3d assets`. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{c.PHYSICS_DT_S:g}" iterations="{c.SOLVER_ITERATIONS}" ls_iterations="{c.SOLVER_LS_ITERATIONS}" integrator="implicitfast">
    <flag eulerdamp="disable"/>
  </option>
  <custom>
    <numeric name="max_contact_points" data="{c.MAX_CONTACT_POINTS}"/>
  </custom>
  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" density="0"/>
    </default>
    <default class="foot">
      <geom contype="{c.FOOT_MESH_COLLISION_BIT}" conaffinity="0" condim="3" friction="{c.GROUND_FRICTION:g} 0.005 0.0001" solref="{_fmt(*c.CONTACT_SOLREF)}" density="0" rgba="0.85 0.45 0.1 1"/>
      <default class="terrain_foot">
        <!-- The plates again, as spheres, for the heightfield only (group 3: hidden). -->
        <geom contype="{c.FOOT_SPHERE_COLLISION_BIT}" group="3" rgba="0.85 0.45 0.1 0.5"/>
      </default>
    </default>
    <default class="hip">
      <joint armature="{c.JOINT_ARMATURE:g}" damping="{c.JOINT_DAMPING:g}"/>
      <position kp="{c.HIP_KP:g}" dampratio="{c.HIP_DAMPRATIO:g}" forcerange="{_fmt(-c.SERVO_STALL_TORQUE_NM, c.SERVO_STALL_TORQUE_NM)}"/>
    </default>
    <default class="slide">
      <joint armature="{c.JOINT_ARMATURE:g}" damping="{c.JOINT_DAMPING:g}"/>
      <position kp="{c.SLIDE_KP:g}" dampratio="{c.SLIDE_DAMPRATIO:g}" forcerange="{_fmt(-c.SLIDE_FORCE_LIMIT_N, c.SLIDE_FORCE_LIMIT_N)}"/>
    </default>
  </default>
  <asset>
    <mesh name="foot_arc_bottom" vertex="{verts[False]}"/>
    <mesh name="foot_arc_top" vertex="{verts[True]}"/>
  </asset>
  <worldbody>
    <body name="leg_1" pos="0 {ys[0]:.6g} {z0:.6g}">
      <freejoint name="{c.ROOT_JOINT}"/>
      <site name="{c.IMU_SITE}" pos="0 0 0" size="0.005"/>{_leg_xml(1, body)}
    </body>
  </worldbody>
  <actuator>
{actuators}
  </actuator>
  <sensor>
    <gyro name="imu_gyro" site="{c.IMU_SITE}"/>
    <framequat name="imu_quat" objtype="site" objname="{c.IMU_SITE}"/>
  </sensor>
</mujoco>
"""


def scene_mjcf(scene: str) -> str:
  """A scene that includes `tars3d.xml`: a flat plane, or a heightfield filled at load time."""
  check_choice("scene", scene, SCENES)
  if scene == "flat":
    ground = f'<geom name="{c.FLOOR_GEOM}" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="{c.FOOT_MESH_COLLISION_BIT}"/>'
    hfield = ""
  else:
    half = c.TERRAIN_SIZE_M / 2
    # Elevation and base are rescaled by `load_model` from the requested amplitude.
    hfield = f'<hfield name="terrain" nrow="{c.TERRAIN_CELLS}" ncol="{c.TERRAIN_CELLS}" size="{_fmt(half, half, 0.01, 0.01)}"/>'
    # The spheres touch it by default; `load_model(..., terrain_feet="mesh")` swaps in the plates.
    ground = f'<geom name="{c.FLOOR_GEOM}" type="hfield" hfield="terrain" material="grid" contype="0" conaffinity="{c.FOOT_SPHERE_COLLISION_BIT}"/>'
  return f"""<mujoco model="tars3d_{scene}">
  <!-- Generated by tars3d_mjx.model. -->
  <include file="tars3d.xml"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="300" height="300" mark="edge" markrgb="0.6 0.6 0.6"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
    {hfield}
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    {ground}
  </worldbody>
</mujoco>
"""


def check_choice(what: str, value, choices) -> None:
  """Raise ValueError naming `value` and the valid `choices` when value is not one of them."""
  if value not in choices:
    raise ValueError(f"unknown {what} {value!r}; valid choices: {', '.join(map(str, choices))}")


def write_assets() -> list[str]:
  """(Re)generate the MJCF files under `assets/`; returns the paths written."""
  c.ASSETS_DIR.mkdir(parents=True, exist_ok=True)
  files = {c.ROBOT_XML: robot_mjcf(), c.SCENE_FLAT_XML: scene_mjcf("flat"), c.SCENE_TERRAIN_XML: scene_mjcf("terrain")}
  for path, text in files.items():
    tmp = path.with_suffix(".xml.tmp")
    tmp.write_text(text)
    tmp.replace(path)
  return [str(p) for p in files]


def terrain_heights(amplitude_m: float, seed: int, cells: int = c.TERRAIN_CELLS) -> np.ndarray:
  """Random rough ground, [cells, cells] heights in metres within +-amplitude_m.

  Uniform noise on a 2x coarser grid, bilinearly refined, so each bump spans about two cells
  (20 cm): the scale of the paper's random-uniform terrain relative to a 0.25 m robot.
  """
  if amplitude_m < 0:
    raise ValueError(f"terrain amplitude must be >= 0 m, got {amplitude_m}")
  rng = np.random.default_rng(seed)
  coarse = rng.uniform(-1.0, 1.0, size=(cells // 2 + 1, cells // 2 + 1))
  grid = np.linspace(0, cells // 2, cells)
  i0 = np.clip(np.floor(grid).astype(int), 0, cells // 2 - 1)
  f = grid - i0
  rows = coarse[i0] * (1 - f)[:, None] + coarse[i0 + 1] * f[:, None]
  fine = rows[:, i0] * (1 - f)[None, :] + rows[:, i0 + 1] * f[None, :]
  return amplitude_m * fine


def load_model(
  scene: str = "flat",
  terrain_amplitude_m: float = 0.01,
  terrain_seed: int = 0,
  terrain_feet: str = c.TERRAIN_FEET[0],
  terrain_foot_spheres: int = c.TERRAIN_FOOT_SPHERES_PER_ROW,
) -> mujoco.MjModel:
  """Compile a scene. For `terrain`, fill the heightfield with +-terrain_amplitude_m bumps, and
  let `terrain_feet` (spheres or mesh, see constants.TERRAIN_FEET) touch it; of each row of
  spheres, `terrain_foot_spheres` evenly spread ones (constants.TERRAIN_FOOT_SPHERE_CHOICES)."""
  check_choice("scene", scene, SCENES)
  check_choice("physics.terrain_feet", terrain_feet, c.TERRAIN_FEET)
  check_choice("physics.terrain_foot_spheres", terrain_foot_spheres, c.TERRAIN_FOOT_SPHERE_CHOICES)
  if scene == "flat":
    model = mujoco.MjModel.from_xml_path(str(c.SCENE_FLAT_XML)) if _AS_WRITTEN else _without_terrain_spheres()
  else:
    model = mujoco.MjModel.from_xml_path(str(c.SCENE_TERRAIN_XML))
    heights = terrain_heights(terrain_amplitude_m, terrain_seed)
    span = max(2 * terrain_amplitude_m, 1e-6)
    # MuJoCo's heightfield spans [-base, elevation] around the geom; data lie in [0, 1].
    model.hfield_size[0, 2] = span
    model.hfield_size[0, 3] = 0.05
    model.hfield_data[:] = ((heights + terrain_amplitude_m) / span).ravel()
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, c.FLOOR_GEOM)
    model.geom_pos[floor, 2] = -terrain_amplitude_m
    bit = c.FOOT_SPHERE_COLLISION_BIT if terrain_feet == "spheres" else c.FOOT_MESH_COLLISION_BIT
    model.geom_conaffinity[floor] = bit
    for i in foot_sphere_geoms_off(model, terrain_foot_spheres):
      model.geom_contype[i] = 0
  return model


_AS_WRITTEN = False  # set by `flat_scene_as_written`


@contextlib.contextmanager
def flat_scene_as_written():
  """Within the block, `load_model("flat")` compiles `assets/scene_flat.xml` as written, with
  the plates' terrain spheres: the baseline that benchmarks compare the flat scene's model with."""
  global _AS_WRITTEN
  before, _AS_WRITTEN = _AS_WRITTEN, True
  try:
    yield
  finally:
    _AS_WRITTEN = before


def _without_terrain_spheres() -> mujoco.MjModel:
  """The flat scene compiled without the plates' terrain spheres. They touch the
  heightfield only (on the plane their contype is not the floor's conaffinity) and carry no mass,
  yet MJX poses every geom at every physics step: with them a roll or walk physics step takes
  1.05-1.11x as long on 2 CPU cores (benchmarks/results/step_profile_cpu.json). Everything else
  compiles as `MjModel.from_xml_path` does."""
  spec = mujoco.MjSpec.from_file(str(c.SCENE_FLAT_XML))
  for geom in [g for g in spec.geoms if _FOOT_SPHERE_NAME.fullmatch(g.name)]:
    spec.delete(geom)
  return spec.compile()


def foot_sphere_geoms_off(model: mujoco.MjModel, per_row: int) -> list[int]:
  """Ids of the terrain spheres left out when `per_row` of each row's spheres collide: the kept
  ones are evenly spread over the arc, both ends always among them."""
  n = c.TERRAIN_FOOT_SPHERES_PER_ROW
  kept = set(np.round(np.linspace(0, n - 1, per_row)).astype(int).tolist())
  off = []
  for g in range(model.ngeom):
    match = _FOOT_SPHERE_NAME.fullmatch(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "")
    if match and int(match.group(1)) % n not in kept:  # the index is row * n + place along the arc
      off.append(g)
  return off


_FOOT_SPHERE_NAME = re.compile(r"foot_\d+_(?:bottom|top)_s(\d+)")


def set_solver(model: mujoco.MjModel, iterations: int, max_contact_points: int) -> None:
  """Set the Newton iterations per step and the number of foot contacts MJX keeps, in place."""
  for name, value in (("physics.solver_iterations", iterations), ("physics.max_contact_points", max_contact_points)):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
      raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
  model.opt.iterations = iterations
  i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "max_contact_points")
  model.numeric_data[model.numeric_adr[i]] = max_contact_points


def inertia_about_axle(mj_model: mujoco.MjModel, legs=c.LEG_BODIES) -> float:
  """Moment of inertia (kg m^2) about the hip axle of the named legs with everything they carry
  (foot frames), in the standing pose: the reduced gait models' wheel / leg-pair inertia."""
  data = mujoco.MjData(mj_model)
  mujoco.mj_forward(mj_model, data)
  axle = data.site_xpos[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, c.AXLE_SITE)]
  roots = {mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, name) for name in legs}
  leg_ids = {mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, name) for name in c.LEG_BODIES}
  total = 0.0
  for b in range(1, mj_model.nbody):
    owner = b  # the leg a body belongs to: its nearest leg ancestor
    while owner not in leg_ids and owner != 0:
      owner = mj_model.body_parentid[owner]
    if owner not in roots:
      continue
    rot = data.ximat[b].reshape(3, 3)
    r = data.xipos[b] - axle
    total += (rot @ np.diag(mj_model.body_inertia[b]) @ rot.T)[1, 1] + mj_model.body_mass[b] * (r[0] ** 2 + r[2] ** 2)
  return float(total)
