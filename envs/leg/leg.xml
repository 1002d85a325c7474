<!--
  MIT Cheetah leg on a vertical slider (docs/leg.md#model), as the reference simulates it
  (code_tdpo envs/leg.xml, MuJoCo 2.0, with the contact parameters that cleg/src/SimIF.cpp
  overrides at load time already written in).

  Options: the reference XML sets only the timestep and relies on MuJoCo 2.0's defaults. They are
  written out here so a MuJoCo upgrade cannot change them silently:
    * integrator Euler, semi-implicit in velocity with joint damping integrated implicitly (2.0
      did this too; MJX's `euler` does the same unless the `eulerdamp` disable flag is set);
    * Newton solver, pyramidal friction cone, gravity (0, 0, -9.81);
    * solver iterations / line-search iterations / tolerance are MuJoCo's defaults here; the MJX
      env overrides them from its config (`LegConfig.solver_*`), see envs/leg/env.py.

  Collisions: MJX has no cylinder-box (or cylinder-cylinder) collider, so every geom has
  contype = conaffinity = 0 and the ONLY colliding pair is the explicit `ground-contact` pair,
  plane vs the lower-leg capsule (MJX: capsule-plane, 2 contact slots, one per capsule end).
  In the reference, MuJoCo's dynamic collision could also generate other contacts (e.g. the
  upper-leg capsule with the ground); those states violate the reward's constraints anyway
  (hip_z < 0.05 or knee_z < 0.02), so the reward there is -100 either way.

  Angles are in degrees (default compiler). The joints' `ref` values make qpos_slider the base
  (hip) height in metres and qpos_hip = -pi/2 the thigh pointing straight down.
-->
<mujoco model="leg">
    <compiler angle="degree" inertiafromgeom="auto"/>
    <option timestep="0.00025" gravity="0 0 -9.81" integrator="Euler" solver="Newton"
            cone="pyramidal" iterations="100" ls_iterations="50" tolerance="1e-8"/>
    <default>
        <geom contype="0" conaffinity="0"/>
    </default>
    <worldbody>
        <light directional="false" diffuse=".8 .8 .8" pos="0 0 4.0" dir="0 0 -1"/>
        <geom name="ground" pos="0 0 0" size="0 0 .25" type="plane" rgba=".2 .3 .4 1"/>
        <!-- cosmetic: the vertical rail; it never overlaps the leg (which sits at y = -0.05) -->
        <geom name="rod" type="box" pos="0 0 0" size="0.01 0.01 0.5"/>
        <body name="base" pos="0 -0.025 0.5">
            <geom type="cylinder" pos="0 0 0" size="0.02 0.01" zaxis="0 1 0" rgba="1 0 0 1"/>
            <inertial pos="0 0 0" mass="0.4715" diaginertia="0.000078 0.000078 0.000078"/>
            <joint name="slider" type="slide" axis="0 0 1" frictionloss="0.55" damping="0.55"
                   ref="0.5"/>
            <site name="base-center" pos="0 0 0"/>
            <body name="upperleg" pos="0 -0.025 0">
                <geom type="cylinder" pos="0 0 0" size="0.014 0.01" zaxis="0 1 0" rgba="0 1 0 1"/>
                <geom name="upperleg-limb" type="capsule" pos="0 0 -0.07" size="0.005 0.07"
                      rgba="0 1 0 1"/>
                <!-- COM on the hip axis (y offset), not along the limb: as in the reference -->
                <inertial pos="0 -0.057 0" mass="0.315" diaginertia="0.0010888 0.0010888 0.000001"/>
                <joint name="hip" type="hinge" axis="0 -1 0" frictionloss="0.1" damping="0.01"
                       ref="-90" armature="2.2e-6"/>
                <site name="hip-center" pos="0 0 0"/>
                <body name="lowerleg" pos="0 0 -0.14">
                    <geom name="lowerleg-limb" type="capsule" pos="0 0 -0.07" size="0.005 0.07"
                          rgba="0 0 1 1"/>
                    <inertial pos="0 -0.016 0" mass="0.034"
                              diaginertia="0.0008888 0.0008888 0.0000005"/>
                    <joint name="knee" type="hinge" axis="0 -1 0" frictionloss="0.1"
                           damping="0.04" ref="0" armature="1.157e-5"/>
                    <site name="knee-center" pos="0 0 0"/>
                    <site name="foot-center" pos="0 0 -0.14"/>
                </body>
            </body>
        </body>
    </worldbody>
    <contact>
        <!-- reference XML: solref 0.015 0.18, solimp 0.01 0.95 0.001; the values below are the
             'compliant_v2' override of SimIF.cpp:1008-1015 (Python 'compliant', leg.py:452-471) -->
        <pair name="ground-contact" geom1="ground" geom2="lowerleg-limb" friction="0.7 0.7"
              solref="0.015 0.24" solimp="0.010 0.950 0.001 0.5 9.0"/>
    </contact>
    <actuator>
        <motor name="torquehip" joint="hip" gear="1" ctrllimited="false"/>
        <motor name="torqueknee" joint="knee" gear="1" ctrllimited="false"/>
    </actuator>
</mujoco>
