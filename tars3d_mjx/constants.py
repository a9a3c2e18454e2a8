"""Every physical number and every name of the TARS3D model, with its unit and source.

Sources:
  [paper]  the TARS3D paper (height, mass, arc radius/span, hip range, shank speed, servo).
  [cad]    the authors' public MuJoCo export (leg pitch, link masses, slide range, gains).
  [servo]  the Robotis 2XL430-W250 datasheet values quoted in the project spec.
  [assume] a documented, physically plausible choice where the sources are silent.

Frames: each leg's body frame has its origin on the hip axle, x forward, y along the axle
(to the robot's left), z along the leg's long axis (up when standing). A hip hinge turns the
child leg about +y; a positive slide moves the leg's foot frame along +z, which lengthens the
top spoke and shortens the bottom one.
"""

import math
import pathlib

# --------------------------------------------------------------------------- paths
PACKAGE_ROOT = pathlib.Path(__file__).resolve().parent
ASSETS_DIR = PACKAGE_ROOT.parent / "assets"
ROBOT_XML = ASSETS_DIR / "tars3d.xml"
SCENE_FLAT_XML = ASSETS_DIR / "scene_flat.xml"
SCENE_TERRAIN_XML = ASSETS_DIR / "scene_terrain.xml"

# --------------------------------------------------------------------------- names
TASKS = (
  "walk",
  "roll",
  "terrain",
  "transform",
)  # the registered envs (tars3d_mjx.envs); the CLI lists them without importing jax
NUM_LEGS = 4
LEG_BODIES = ("leg_1", "leg_2", "leg_3", "leg_4")  # L1 outer-left ... L4 outer-right
FOOT_BODIES = ("foot_1", "foot_2", "foot_3", "foot_4")
ROOT_BODY = LEG_BODIES[0]  # L1 carries the free joint and the IMU
ROOT_JOINT = "root"
# Serial chain L1 -> L2 -> L3 -> L4: hinge i turns leg i+1 with respect to leg i.
HIP_JOINTS = ("hip_outer_left", "hip_inner", "hip_outer_right")
SLIDE_JOINTS = ("slide_1", "slide_2", "slide_3", "slide_4")
ACTUATED_JOINTS = HIP_JOINTS + SLIDE_JOINTS  # actuator and action order
FOOT_GEOMS = tuple(f"foot_{i}_{end}" for i in range(1, 5) for end in ("bottom", "top"))
# The same plates as spheres, for the heightfield (see TERRAIN_FEET): foot_I_END_sK.
FOOT_SPHERE_PREFIXES = tuple(f"{g}_s" for g in FOOT_GEOMS)
FLOOR_GEOM = "floor"
IMU_SITE = "imu"
AXLE_SITE = "axle_centre"  # on L2, half-way between L2 and L3: the axle midpoint

# --------------------------------------------------------------------------- geometry
HEIGHT_M = 0.248  # [paper] total standing height
ARC_RADIUS_M = 0.1242  # [cad] outer radius of a foot plate about the axle (paper: 0.124 m)
PAPER_LEG_LENGTH_M = 0.124  # [paper] the gait models' spoke / leg length l: the foot-arc radius as printed
ARC_INNER_RADIUS_M = 0.1165  # [cad] inner radius: a 7.7 mm thick plate
ARC_SPAN_RAD = math.radians(45.0)  # [paper] each foot plate spans a 45 deg arc
ARC_SEGMENTS = 6  # [assume] polygon segments per arc: 0.38 mm sagitta error, cheap for MJX
FOOT_WIDTH_M = 0.052  # [cad] foot plate width along the axle
LEG_PITCH_M = (0.054, 0.0505, 0.054)  # [cad] axle spacing L1-L2, L2-L3, L3-L4
SHELL_HALF_SIZE_M = (0.031, 0.026, 0.100)  # [cad] leg shell box 0.062 x 0.052 x 0.200 (x, y, z)
SLIDE_FRAME_LENGTH_M = 0.233  # [cad] the rigid foot frame carrying both plates
SLIDE_FRAME_HALF_SIZE_M = (0.012, 0.020, SLIDE_FRAME_LENGTH_M / 2)  # [assume] frame bar section

# --------------------------------------------------------------------------- masses
LEG_SHELL_MASS_KG = 0.1476  # [cad] shell + motor of one leg
FOOT_FRAME_MASS_KG = 0.0826  # [cad] sliding foot frame with both plates
TOTAL_MASS_KG = 0.99  # [paper] with wiring
# [assume] the 0.069 kg between the CAD sum (0.921 kg) and the paper's 0.99 kg is wiring and the
# slip ring; it is spread evenly over the four shells, at the axle.
WIRING_MASS_PER_LEG_KG = (TOTAL_MASS_KG - NUM_LEGS * (LEG_SHELL_MASS_KG + FOOT_FRAME_MASS_KG)) / NUM_LEGS

# --------------------------------------------------------------------------- joints
HIP_RANGE_RAD = math.radians(150.0)  # [paper] +-150 deg (cad: +-2.618 rad)
SLIDE_RANGE_M = (-0.017, 0.016)  # [cad] foot-frame travel along the leg axis
SHANK_SPEED_M_S = 0.078  # [paper] rack-pinion shank speed
JOINT_ARMATURE = 0.005  # [cad] reflected rotor inertia (kg m^2 on hips, kg on slides)
JOINT_DAMPING = 0.01  # [assume] small passive damping (N m s/rad, N s/m)

# --------------------------------------------------------------------------- servo (2XL430-W250)
SERVO_STALL_TORQUE_NM = 1.4  # [servo] at 11.1 V
SERVO_NO_LOAD_SPEED_RAD_S = 6.0  # [servo] 57 rpm at 11.1 V
ENCODER_RESOLUTION_RAD = math.radians(0.088)  # [paper] 12-bit magnetic encoder
# [assume] the pinion radius that turns the servo's no-load speed into the paper's 78 mm/s.
PINION_RADIUS_M = SHANK_SPEED_M_S / SERVO_NO_LOAD_SPEED_RAD_S
SLIDE_FORCE_LIMIT_N = SERVO_STALL_TORQUE_NM / PINION_RADIUS_M  # ~108 N
HIP_KP = 50.0  # [cad] position gain, N m/rad
HIP_DAMPRATIO = 2.0  # [cad]
SLIDE_KP = 1500.0  # [cad] position gain, N/m
SLIDE_DAMPRATIO = 1.2  # [cad]

# --------------------------------------------------------------------------- simulation
CONTROL_DT_S = 0.01  # [paper] 100 Hz servo command rate
PHYSICS_DT_S = 0.002  # [assume] 5 substeps per control step (as Brax MJX ant)
N_SUBSTEPS = round(CONTROL_DT_S / PHYSICS_DT_S)
SOLVER_ITERATIONS = 2  # [assume] Newton iterations per step from the warm start, in the MJCF (C MuJoCo)
# [assume] The MJX training envs' default physics: Euler with 1 Newton iteration (as Brax's MJX ant),
# 1.6x the physics steps/s of implicitfast with 2 on this model (0.82x and 0.50x Brax's ant on an H100:
# benchmarks/results/bench_h100_2048.json, its variant rows). 1
# iteration needs Euler here: with implicitfast the robot buzzes and hops on a drop, in C MuJoCo
# and in MJX (tests/test_envs.py checks the env's own physics on that drop). The MJCF keeps
# implicitfast with 2 iterations: the runtime's C MuJoCo stand-in for the robot differs from the
# training physics, as the robot does.
MJX_INTEGRATOR = "euler"
MJX_SOLVER_ITERATIONS = 1
SOLVER_LS_ITERATIONS = 4  # [assume] as Brax MJX ant
# [assume] MJX keeps only this many deepest foot contacts per step. A touching plate gives two
# (its two edges across the axle); four plates touch at most when standing, so 8 loses nothing
# in practice and keeps the constraint solver as small as Brax's ant.
MAX_CONTACT_POINTS = 8
GROUND_FRICTION = 1.0  # [assume] PLA foot on a hard floor with high-friction pads
# [assume] contact softness: 5 ms time constant, critically damped; stiff enough for a 1 kg robot.
CONTACT_SOLREF = (0.005, 1.0)
GRAVITY_M_S2 = 9.81

# --------------------------------------------------------------------------- poses
# Hip angles (rad) of named poses: all legs aligned (standing block), and the rolling prior
# with both outer hips at 90 deg so each side forms an 8-spoke rimless wheel.
STAND_HIPS_RAD = (0.0, 0.0, 0.0)
ROLL_OUTER_HIP_RAD = math.pi / 2
ROLL_HIPS_RAD = (ROLL_OUTER_HIP_RAD, 0.0, ROLL_OUTER_HIP_RAD)
INITIAL_DROP_M = 0.005  # [assume] spawn clearance above the floor

# --------------------------------------------------------------------------- terrain
# The field must outlast an episode: off its edge there is no ground. With the 8 m field and a
# 1.5 m margin of before, a 0.25 m/s scripted roll ran off the edge in 2 of 8 episodes. Its size
# does not change the collision cost (MJX collides each foot with the cells near it only).
TERRAIN_SIZE_M = 30.0  # [assume] side of the square heightfield
TERRAIN_CELLS = 300  # [assume] 10 cm cells, about one foot plate
TERRAIN_SPAWN_MARGIN_M = 11.0  # [assume] spawn this far inside the edge: 10 s at 1.1 m/s (fastest policy: 0.99)
# On the heightfield each foot plate also collides as spheres along its outer arc: MJX collides
# a heightfield with a convex mesh by clipping the mesh against every terrain prism near it (18
# per plate here), 75x slower than the plane on the CPU; spheres against the same prisms are ~10x
# cheaper, and the mesh sinks 8 mm into a level heightfield where the spheres rest as the plates do
# on the plane (experiments/bench_cpu_2026-12-15_terrain_feet.json, physics_checks_terrain_feet.json). Which one touches the
# heightfield is the env's `physics.terrain_feet`. Two rows (the plate's side edges) of this many
# spheres per plate:
TERRAIN_FOOT_SPHERES_PER_ROW = 5  # [assume] 10.3 deg apart: the surface sags 0.5 mm between them
TERRAIN_FOOT_SPHERE_RADIUS_M = (ARC_RADIUS_M - ARC_INNER_RADIUS_M) / 2  # [cad] half the plate's thickness
TERRAIN_FEET = ("spheres", "mesh")  # the first is the default
# How many spheres of each row collide (the env's `physics.terrain_foot_spheres`): all, or the
# ends and the middle, or the ends only. Fewer pairs with the heightfield, a rougher arc (the
# surface sags 0.5 mm between 5 spheres, 2.0 mm between 3, 8.0 mm between 2).
TERRAIN_FOOT_SPHERE_CHOICES = (5, 3, 2)
FOOT_MESH_COLLISION_BIT = 1  # contype of the mesh plates; the plane's conaffinity
FOOT_SPHERE_COLLISION_BIT = 2  # contype of the spheres; the heightfield's conaffinity by default
