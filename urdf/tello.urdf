<?xml version="1.0"?>
<!--
  DJI/Ryze Tello EDU for pb_pursuit.

  Everything the simulator needs is read from this file BY NAME (pb_pursuit.params.TelloParams.from_urdf):
  mass and inertia from base_link's <inertial>, the motor positions from the four prop joints (prop0..prop3),
  the collider from base_link's <collision>, and every other number from <properties>, one <param> each with
  its unit and where it comes from. Reorder, add or comment out elements freely: nothing is read by position.

  Motor layout, body frame FLU (x forward, y left, z up), seen from above:
      prop0 front-left (+x,+y) CW     prop3 front-right (+x,-y) CCW
      prop1 back-left  (-x,+y) CCW    prop2 back-right  (-x,-y) CW
  spin: +1 = the propeller turns counter-clockwise seen from above, which pushes the body clockwise (-z).
-->
<robot name="tello">
  <properties>
    <!-- Propulsion. kf is set so that hover = sqrt(m g / 4 kf) = 15,000 rpm (the hover speed quoted for
         the Tello's 8520 coreless motors on 3-inch props); max_rpm so that thrust-to-weight = 4 kf max_rpm^2
         / (m g) = (22500 / 15000)^2 = 2.25, the figure reported for the Tello. -->
    <param name="kf" value="9.48e-10" unit="N/rpm^2" source="scaling: hover at 15,000 rpm with m = 0.087 kg"/>
    <param name="max_rpm" value="22500" unit="rpm" source="scaling: thrust-to-weight 2.25"/>
    <!-- km/kf = (C_Q/C_T) D: small fixed-pitch props have C_Q/C_T ~ 0.08 (UIUC propeller data base), D = 0.076 m. -->
    <param name="km" value="5.7e-12" unit="N m/rpm^2" source="scaling: km = 0.006 m x kf"/>
    <param name="spin" value="-1 1 -1 1" unit="" source="convention: diagonal pairs spin alike, as on every X quadrotor"/>
    <param name="prop_radius" value="0.038" unit="m" source="spec sheet: 3-inch propellers"/>
    <!-- Coreless DC motors of this size spin up in a few tens of milliseconds; calibrate from flight logs. -->
    <param name="motor_tau" value="0.03" unit="s" source="assumption: coreless 8520 motor, first-order lag"/>

    <!-- Drag. Rotor (induced) drag is linear in the body velocity and proportional to the rotor speed sum, as in
         Faessler et al. 2018; the coefficients are the Crazyflie's (gym-pybullet-drones cf2x: 9.18e-7 and
         1.03e-6 N s/m per rad/s) scaled by the mass ratio 0.087/0.027 and converted to rpm. Body drag is
         quadratic, 0.5 rho CdA |v| v, with Cd ~ 1 on the spec-sheet frontal (98 x 41 mm) and top
         (98 x 92.5 mm) areas. -->
    <param name="rotor_drag_xy" value="3.1e-7" unit="N s/m per rpm" source="scaling from Crazyflie (see above)"/>
    <param name="rotor_drag_z" value="3.5e-7" unit="N s/m per rpm" source="scaling from Crazyflie (see above)"/>
    <param name="body_drag_area_xy" value="0.0040" unit="m^2 (Cd A)" source="spec sheet area, Cd ~ 1"/>
    <param name="body_drag_area_z" value="0.0091" unit="m^2 (Cd A)" source="spec sheet area, Cd ~ 1"/>
    <param name="air_density" value="1.225" unit="kg/m^3" source="ISA sea level"/>

    <!-- Downwash: the four rotors act as one disk of radius 2 R; momentum theory gives its induced velocity,
         and the wake spreads like a turbulent round jet, Gaussian in profile with its e-folding radius growing
         by downwash_spread per metre (Pope, Turbulent Flows, 2000, sec. 5.1: half-width spreading 0.094, so
         e-folding 0.094 / sqrt(ln 2) = 0.113). The lower drone loses downwash_coeff times the wake's momentum
         flux through its own rotor disks: see pb_pursuit.aerodynamics.downwash_force. -->
    <param name="downwash_coeff" value="1.0" unit="" source="momentum flux fully intercepted; calibrate"/>
    <param name="downwash_spread" value="0.113" unit="m/m" source="Pope 2000, round-jet spreading rate"/>
    <!-- Ground effect: Cheeseman and Bennett 1955, T/T_inf = 1 / (1 - (R / 4 h)^2), taken to zero at
         ground_effect_height (0.04% there) and held at its value for h = R / 2 below that. -->
    <param name="ground_effect_height" value="0.5" unit="m" source="cut-off where Cheeseman-Bennett gives under 0.04%"/>
    <param name="prop_height" value="0.015" unit="m" source="spec sheet: rotor plane 15 mm above the body centre"/>

    <!-- Onboard velocity controller (Tello firmware stand-in), a stick command [vx vy vz yaw_rate] in the yaw
         frame. Time constants match the few-tenths-of-a-second response of a Tello to rc sticks; calibrate with
         `pb-pursuit calibrate`. -->
    <param name="vmax" value="1.0" unit="m/s" source="paper Table I: v_max = 1 m/s"/>
    <param name="yaw_rate_max" value="1.75" unit="rad/s" source="assumption: ~100 deg/s full-stick yaw"/>
    <!-- The response to a stick command, per axis (xy, z, yaw rate) a first-order reference model with a
         static gain (achieved / commanded) and a time constant (pb_pursuit/controller.py); the command latency
         is pb_pursuit.latency's. `pb-pursuit calibrate FLIGHT_LOG` fits them; its YAML overrides these values
         (TelloParams.from_calibration). -->
    <param name="vel_gain_xy" value="1.0" unit="" source="assumption: the Tello flies the commanded speed, calibrate"/>
    <param name="vel_gain_z" value="1.0" unit="" source="assumption: the Tello flies the commanded speed, calibrate"/>
    <param name="vel_gain_yaw" value="1.0" unit="" source="assumption: the Tello turns at the commanded rate, calibrate"/>
    <param name="vel_tau_xy" value="0.3" unit="s" source="assumption: Tello rc response, calibrate"/>
    <param name="vel_tau_z" value="0.3" unit="s" source="assumption: Tello rc response, calibrate"/>
    <param name="vel_tau_yaw" value="0.1" unit="s" source="assumption: Tello rc yaw response, calibrate"/>
    <!-- The PI loop that tracks the response model, s^2 + vel_track_gain s + vel_ki = (s + 2)^2: critically
         damped, faster than vel_tau, slower than the attitude loop; its integral removes drag and model error. -->
    <param name="vel_track_gain" value="4.0" unit="1/s" source="tuned: critically damped with vel_ki"/>
    <param name="vel_ki" value="4.0" unit="1/s^2" source="tuned: critically damped with vel_track_gain"/>
    <param name="max_tilt" value="0.35" unit="rad" source="assumption: ~20 deg tilt limit in slow mode"/>
    <param name="att_gain" value="10.0" unit="1/s" source="tuned: attitude loop well inside the velocity loop"/>
    <param name="rate_gain_rp" value="30.0" unit="1/s" source="tuned against motor_tau"/>
    <param name="rate_gain_yaw" value="10.0" unit="1/s" source="tuned against yaw authority (km)"/>
  </properties>

  <material name="shell"><color rgba="0.95 0.95 0.95 1"/></material>
  <material name="rotor"><color rgba="0.3 0.3 0.3 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0"/>
      <!-- spec sheet mass (87 g with guards); inertia from a CAD-free estimate of shell, battery and motors -->
      <mass value="0.087"/>
      <inertia ixx="7.4e-5" ixy="0" ixz="0" iyy="8.2e-5" iyz="0" izz="1.3e-4"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0"/>
      <geometry><box size="0.098 0.0925 0.041"/></geometry>
      <material name="shell"/>
    </visual>
    <!-- the paper's collider (Table I): 30 x 30 x 5 cm, larger than the body to include the prop guards' reach -->
    <collision>
      <origin xyz="0 0 0"/>
      <geometry><box size="0.30 0.30 0.05"/></geometry>
    </collision>
  </link>

  <!-- Props are massless here: their mass is part of base_link's 87 g. -->
  <link name="prop0_link"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial><visual><geometry><cylinder radius="0.038" length="0.002"/></geometry><material name="rotor"/></visual></link>
  <link name="prop1_link"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial><visual><geometry><cylinder radius="0.038" length="0.002"/></geometry><material name="rotor"/></visual></link>
  <link name="prop2_link"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial><visual><geometry><cylinder radius="0.038" length="0.002"/></geometry><material name="rotor"/></visual></link>
  <link name="prop3_link"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial><visual><geometry><cylinder radius="0.038" length="0.002"/></geometry><material name="rotor"/></visual></link>

  <joint name="prop0" type="fixed"><parent link="base_link"/><child link="prop0_link"/><origin xyz="0.043 0.039 0.015"/></joint>
  <joint name="prop1" type="fixed"><parent link="base_link"/><child link="prop1_link"/><origin xyz="-0.043 0.039 0.015"/></joint>
  <joint name="prop2" type="fixed"><parent link="base_link"/><child link="prop2_link"/><origin xyz="-0.043 -0.039 0.015"/></joint>
  <joint name="prop3" type="fixed"><parent link="base_link"/><child link="prop3_link"/><origin xyz="0.043 -0.039 0.015"/></joint>
</robot>
