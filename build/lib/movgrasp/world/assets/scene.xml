<!--
  The conveyor-grasp scene: the OpenManipulator-X (open_manipulator_x.xml) beside a conveyor.
  World frame: the joint-1 axis of the arm is the z axis, the arm faces +y (across the belt),
  the belt surface is the plane z = 0 and the belt carries objects toward +x, which is
  left -> right in the overhead camera image. Lanes A-E lie at y = 0.12 ... 0.22 m. The object itself is added in code (movgrasp.world.objects),
  one per compiled model, so the scene holds exactly the object of the trial.

  Physics (notes: grasps that hold): elliptic friction cone, impratio 10, implicitfast, 2 ms.
-->
<mujoco model="conveyor_grasp">
  <include file="open_manipulator_x.xml"/>

  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <visual>
    <!-- Shadows and multisampling off: a 64x128 frame then costs about 1 ms on a CPU renderer. -->
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
  </visual>

  <default>
    <default class="static">
      <!-- contype 1 = scenery; collides with objects (2) and the arm (4). -->
      <geom contype="1" conaffinity="6" condim="3" friction="1 0.005 0.0001"/>
      <default class="wall">
        <!-- Negative solref = direct stiffness/damping: a rolling ball bounces back at about
             its incoming speed. -->
        <geom type="box" solref="-3000 -1" material="rail"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="floor" rgba="0.55 0.53 0.50 1"/>
    <material name="belt" rgba="0.16 0.17 0.18 1"/>
    <material name="belt_frame" rgba="0.45 0.47 0.50 1"/>
    <material name="rail" rgba="0.70 0.72 0.74 1"/>
    <material name="pedestal" rgba="0.35 0.36 0.40 1"/>
  </asset>

  <worldbody>
    <light name="top" pos="0.15 0 1.2" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
    <!-- Floor: a box (a plane with a fine grid spacing triples the frame cost). Contact bits
         contype 1 / conaffinity 2: it touches objects (contype 2, conaffinity 1|2|4) only, never
         the arm (contype 4, conaffinity 2) nor the other scenery. Its top is at z = -0.080 and it
         is 0.1 m thick (it was 4 mm): an object let go above it reaches 2-6 m/s, i.e. 4-12 mm
         per 2 ms step, and tunnelled through the thin box (past its mid-plane the contact
         pushes it down) and fell out of the world. -->
    <geom name="floor" class="static" type="box" pos="0 0.1 -0.130" size="0.8 0.8 0.050"
          material="floor" contype="1" conaffinity="2"/>
    <geom name="pedestal" type="box" pos="0 -0.017 -0.041" size="0.045 0.05 0.039"
          material="pedestal" contype="0" conaffinity="0"/>

    <!-- Conveyor. The belt is a static box whose surface moves (geom/surfacevel, MuJoCo >= 3.11):
         friction carries touching objects at exactly the surface speed. The compile-time speed
         is non-zero on purpose: model.flg_surfacevel is only set when some geom has a non-zero
         surfacevel, and without it run-time writes to geom_surfacevel are ignored. The env
         writes the speed of the trial's profile every control step. -->
    <geom name="belt" class="static" type="box" pos="0 0.17 -0.01" size="0.6 0.085 0.01"
          surfacevel="0.10472 0 0" material="belt" friction="1 0.005 0.002"/>
    <geom name="belt_frame" type="box" pos="0 0.17 -0.05" size="0.62 0.095 0.03"
          material="belt_frame" contype="0" conaffinity="0"/>
    <!-- Side walls of the conveyor (a rolling ball bounces off them). Height 25 mm. -->
    <geom name="wall_near" class="wall" pos="0 0.079 0.0125" size="0.6 0.006 0.0125"/>
    <geom name="wall_far" class="wall" pos="0 0.261 0.0125" size="0.6 0.006 0.0125"/>

    <!-- A hand that holds the object before release and carries it for the take-off event
         (welded to the object by an equality added in code). Mocap: no dynamics, no contacts. -->
    <body name="hand" mocap="true" pos="-0.33 0.17 0.1"/>

    <!-- Training camera: above the conveyor looking straight down; image right = world +x
         (belt direction), image up = world +y (away from the robot). 64 x 128 pixels cover
         about 0.36 m x 0.72 m of the belt plane (5.6 mm per pixel). -->
    <camera name="overhead" pos="0 0.34 0.52" xyaxes="1 0 0 0 0.921 -0.3897" fovy="32"/>
    <!-- A wider oblique view for figures. -->
    <camera name="scene" pos="-0.5 0.75 0.5" xyaxes="-0.7833 -0.6217 0 0.3186 -0.4014 0.8587" fovy="45"/>
  </worldbody>
</mujoco>
