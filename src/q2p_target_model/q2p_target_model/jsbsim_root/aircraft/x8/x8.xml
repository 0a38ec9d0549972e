<?xml version="1.0"?>
<!--
  Skywalker X8 flying wing for JSBSim, written for q2p from the published model of
  Gryte et al., "Aerodynamic modeling of the Skywalker X8 fixed-wing UAV", ICUAS 2018
  (numbers: the authors' repository krisgry/x8, x8_param.mat and forces.m). Not derived from the
  public JSBSim X8 file.

  Conventions
  - Body axes FRD, the aerodynamic reference point and the CG both at the structural origin
    (Gryte: r_cg = 0), so no moment transfer.
  - Every coefficient of the table is a named constant property aero/x8/<name> (declared in the
    system below) and the six dimensionless coefficients are named functions aero/x8/C_L ... C_n,
    so a test can read both back.
  - Deflections in rad: positive elevator = trailing edge down (nose-down moment), positive aileron
    = right wing down rolling moment. The elevons are mixed into an equivalent elevator and aileron,
    each limited to +-30 deg; normalized commands +-1 map to +-30 deg. The rudder command is
    accepted and has no effect (the X8 has no rudder).
  - Actuators (a documented, settable property each):
      surfaces: discrete first-order lag, time constant fcs/x8/surface-tau-s (0.05 s),
                followed by a rate limit fcs/x8/surface-rate-limit-radps (3.49 rad/s);
      throttle: first-order lag fcs/x8/throttle-tau-s (0.2 s).
    Each actuator's whole state is its output property (fcs/x8/*-pos-*), read from itself in the
    previous frame, so a wrapper can save and set it exactly. With integration suspended
    (simulation/dt = 0, e.g. run_ic) the actuators do not move.
  - Propeller: Gryte's thrust model is not a JSBSim engine type; it is an external force along
    body x through the CG whose magnitude is a function of true airspeed, density and throttle:
      Vd = Va + tla (k_motor - Va),  F = 0.5 rho S_prop C_prop Vd (Vd - Va),  no propeller torque.
-->
<fdm_config name="x8" version="2.0" release="BETA">

  <fileheader>
    <author>q2p developers</author>
    <filecreationdate>2026-12-13</filecreationdate>
    <version>1.0</version>
    <description>Skywalker X8 (Gryte et al. 2018 aerodynamic and propeller model)</description>
  </fileheader>

  <metrics>
    <wingarea unit="M2">0.75</wingarea>
    <wingspan unit="M">2.1</wingspan>
    <chord unit="M">0.357143</chord>
    <location name="AERORP" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="EYEPOINT" unit="M"><x>0</x><y>0</y><z>0</z></location>
    <location name="VRP" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </metrics>

  <!-- Gryte's I = [[Jx,0,-Jxz],[0,Jy,0],[-Jxz,0,Jz]] (FRD), Jxz = 0.9343. ixz below is the product of
       inertia itself; with negated_crossproduct_inertia="false" JSBSim 1.3 puts -ixz into its J matrix,
       so J13 = -0.9343 kg m^2 (checked by tests/test_x8_model.py with the FDM's mass-balance J). With
       the default "true" the same file would give J13 = +0.9343, the public file's sign fault. -->
  <mass_balance negated_crossproduct_inertia="false">
    <!-- In SLUG*FT2 with the exact factor 1 kg m^2 = 1/(14.5939029 * 0.3048^2) slug ft^2: JSBSim's own
         KG*M2 conversion is 9e-5 off. In kg m^2: Jx 1.229, Jy 0.1702, Jz 0.8808, Jxz 0.9343. -->
    <ixx unit="SLUG*FT2">0.906463884</ixx>
    <iyy unit="SLUG*FT2">0.125533078</iyy>
    <izz unit="SLUG*FT2">0.649644743</izz>
    <ixy unit="SLUG*FT2">0</ixy>
    <ixz unit="SLUG*FT2">0.689104318</ixz>
    <iyz unit="SLUG*FT2">0</iyz>
    <emptywt unit="KG">3.364</emptywt>
    <location name="CG" unit="M"><x>0</x><y>0</y><z>0</z></location>
  </mass_balance>

  <ground_reactions>
    <!-- Three light contact points so a run that reaches the ground stops instead of sinking;
         the X8 is simulated in flight only. -->
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M"><x>-0.5</x><y>0</y><z>-0.1</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">2000</spring_coeff><damping_coeff unit="N/M/SEC">200</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_TIP">
      <location unit="M"><x>0.3</x><y>-1.05</y><z>-0.1</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">2000</spring_coeff><damping_coeff unit="N/M/SEC">200</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_TIP">
      <location unit="M"><x>0.3</x><y>1.05</y><z>-0.1</z></location>
      <static_friction>0.8</static_friction><dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">2000</spring_coeff><damping_coeff unit="N/M/SEC">200</damping_coeff>
    </contact>
  </ground_reactions>

  <external_reactions>
    <!-- Gryte's propeller: thrust along body x through the CG, magnitude in lbf. -->
    <force name="propeller" frame="BODY" unit="LBS">
      <function>
        <description>F = 0.5 rho S_prop C_prop Vd (Vd - Va), Vd = Va + tla (k_motor - Va), N -> lbf</description>
        <product>
          <value>0.5</value>
          <value>0.22480894</value>                                    <!-- N -> lbf -->
          <property>atmosphere/rho-slugs_ft3</property>
          <value>515.378818</value>                                    <!-- slug/ft^3 -> kg/m^3 -->
          <property>propulsion/x8/S_prop-m2</property>
          <property>propulsion/x8/C_prop</property>
          <property>propulsion/x8/discharge-velocity-mps</property>
          <difference>
            <property>propulsion/x8/discharge-velocity-mps</property>
            <property>propulsion/x8/airspeed-mps</property>
          </difference>
        </product>
      </function>
      <location unit="M"><x>0</x><y>0</y><z>0</z></location>
      <direction><x>1</x><y>0</y><z>0</z></direction>
    </force>
  </external_reactions>

  <system name="x8-parameters">
    <!-- The coefficient table (Gryte et al. 2018), one constant property each. -->
    <property value="0.0867356">aero/x8/C_L_0</property>
    <property value="4.020328">aero/x8/C_L_alpha</property>
    <property value="3.87">aero/x8/C_L_q</property>
    <property value="0.2780736">aero/x8/C_L_delta_e</property>

    <property value="0.0197">aero/x8/C_D_0</property>
    <property value="0.0790915">aero/x8/C_D_alpha1</property>
    <property value="1.05547">aero/x8/C_D_alpha2</property>
    <property value="-0.005843">aero/x8/C_D_beta1</property>
    <property value="0.1478119">aero/x8/C_D_beta2</property>
    <property value="0">aero/x8/C_D_q</property>
    <property value="0.0633474">aero/x8/C_D_delta_e</property>

    <property value="0.02275">aero/x8/C_m_0</property>
    <property value="-0.4629">aero/x8/C_m_alpha</property>
    <property value="-1.301237">aero/x8/C_m_q</property>
    <property value="-0.2292">aero/x8/C_m_delta_e</property>

    <property value="0">aero/x8/C_Y_0</property>
    <property value="-0.2238722">aero/x8/C_Y_beta</property>
    <property value="-0.1373551">aero/x8/C_Y_p</property>
    <property value="0.0838688">aero/x8/C_Y_r</property>
    <property value="0.0432764">aero/x8/C_Y_delta_a</property>

    <property value="0">aero/x8/C_l_0</property>
    <property value="-0.0848963">aero/x8/C_l_beta</property>
    <property value="-0.404198">aero/x8/C_l_p</property>
    <property value="0.0555206">aero/x8/C_l_r</property>
    <property value="0.1201881">aero/x8/C_l_delta_a</property>

    <property value="0">aero/x8/C_n_0</property>
    <property value="0.0283">aero/x8/C_n_beta</property>
    <property value="0.0043655">aero/x8/C_n_p</property>
    <property value="-0.072">aero/x8/C_n_r</property>
    <property value="-0.00339">aero/x8/C_n_delta_a</property>

    <property value="0.1017876">propulsion/x8/S_prop-m2</property>
    <property value="1.0">propulsion/x8/C_prop</property>
    <property value="40.0">propulsion/x8/k_motor-mps</property>

    <!-- Actuator model (see the header). -->
    <property value="0.52359877559830">fcs/x8/surface-limit-rad</property>
    <property value="0.05">fcs/x8/surface-tau-s</property>
    <property value="3.49">fcs/x8/surface-rate-limit-radps</property>
    <property value="0.2">fcs/x8/throttle-tau-s</property>
    <property value="0">fcs/throttle-cmd-norm</property>

  </system>

  <flight_control name="x8-fcs">
    <!-- Each surface: target = clip(cmd, -1, 1) * limit; pos += clip((target - pos)(1 - exp(-dt/tau)), +-rate dt). -->
    <channel name="elevator">
      <fcs_function name="fcs/x8/elevator-pos-rad">
        <function>
          <sum>
            <property>fcs/x8/elevator-pos-rad</property>
            <min>
              <product><property>fcs/x8/surface-rate-limit-radps</property><property>simulation/dt</property></product>
              <max>
                <product><value>-1</value><property>fcs/x8/surface-rate-limit-radps</property><property>simulation/dt</property></product>
                <product>
                  <difference>
                    <product>
                      <property>fcs/x8/surface-limit-rad</property>
                      <min><value>1</value><max><value>-1</value><property>fcs/elevator-cmd-norm</property></max></min>
                    </product>
                    <property>fcs/x8/elevator-pos-rad</property>
                  </difference>
                  <difference>
                    <value>1</value>
                    <exp><quotient><product><value>-1</value><property>simulation/dt</property></product><property>fcs/x8/surface-tau-s</property></quotient></exp>
                  </difference>
                </product>
              </max>
            </min>
          </sum>
        </function>
      </fcs_function>
    </channel>
    <channel name="aileron">
      <fcs_function name="fcs/x8/aileron-pos-rad">
        <function>
          <sum>
            <property>fcs/x8/aileron-pos-rad</property>
            <min>
              <product><property>fcs/x8/surface-rate-limit-radps</property><property>simulation/dt</property></product>
              <max>
                <product><value>-1</value><property>fcs/x8/surface-rate-limit-radps</property><property>simulation/dt</property></product>
                <product>
                  <difference>
                    <product>
                      <property>fcs/x8/surface-limit-rad</property>
                      <min><value>1</value><max><value>-1</value><property>fcs/aileron-cmd-norm</property></max></min>
                    </product>
                    <property>fcs/x8/aileron-pos-rad</property>
                  </difference>
                  <difference>
                    <value>1</value>
                    <exp><quotient><product><value>-1</value><property>simulation/dt</property></product><property>fcs/x8/surface-tau-s</property></quotient></exp>
                  </difference>
                </product>
              </max>
            </min>
          </sum>
        </function>
      </fcs_function>
    </channel>
    <channel name="rudder">
      <!-- Accepted, reported, and used nowhere: the X8 has no rudder. -->
      <fcs_function name="fcs/x8/rudder-pos-rad">
        <function>
          <product>
            <property>fcs/x8/surface-limit-rad</property>
            <min><value>1</value><max><value>-1</value><property>fcs/rudder-cmd-norm</property></max></min>
          </product>
        </function>
      </fcs_function>
    </channel>
    <channel name="throttle">
      <fcs_function name="fcs/x8/throttle-pos-norm">
        <function>
          <sum>
            <property>fcs/x8/throttle-pos-norm</property>
            <product>
              <difference>
                <min><value>1</value><max><value>0</value><property>fcs/throttle-cmd-norm</property></max></min>
                <property>fcs/x8/throttle-pos-norm</property>
              </difference>
              <difference>
                <value>1</value>
                <exp><quotient><product><value>-1</value><property>simulation/dt</property></product><property>fcs/x8/throttle-tau-s</property></quotient></exp>
              </difference>
            </product>
          </sum>
        </function>
      </fcs_function>
    </channel>
    <channel name="elevons">
      <!-- The physical elevons the equivalent surfaces stand for (reporting only). -->
      <fcs_function name="fcs/x8/left-elevon-pos-rad">
        <function><sum><property>fcs/x8/elevator-pos-rad</property><property>fcs/x8/aileron-pos-rad</property></sum></function>
      </fcs_function>
      <fcs_function name="fcs/x8/right-elevon-pos-rad">
        <function><difference><property>fcs/x8/elevator-pos-rad</property><property>fcs/x8/aileron-pos-rad</property></difference></function>
      </fcs_function>
    </channel>
    <channel name="propeller">
      <!-- After the throttle actuator, so the force of a frame uses that frame's throttle. -->
      <fcs_function name="propulsion/x8/airspeed-mps">
        <function><product><property>velocities/vt-fps</property><value>0.3048</value></product></function>
      </fcs_function>
      <fcs_function name="propulsion/x8/discharge-velocity-mps">
        <function>
          <sum>
            <property>propulsion/x8/airspeed-mps</property>
            <product>
              <property>fcs/x8/throttle-pos-norm</property>
              <difference>
                <property>propulsion/x8/k_motor-mps</property>
                <property>propulsion/x8/airspeed-mps</property>
              </difference>
            </product>
          </sum>
        </function>
      </fcs_function>
    </channel>
  </flight_control>

  <aerodynamics>
    <!-- Dimensionless coefficients of forces.m; p, q, r are normalized by b/2Va and c/2Va
         (aero/bi2vel, aero/ci2vel). -->
    <function name="aero/x8/C_L">
      <sum>
        <property>aero/x8/C_L_0</property>
        <product><property>aero/x8/C_L_alpha</property><property>aero/alpha-rad</property></product>
        <product><property>aero/x8/C_L_q</property><property>aero/ci2vel</property><property>velocities/q-aero-rad_sec</property></product>
        <product><property>aero/x8/C_L_delta_e</property><property>fcs/x8/elevator-pos-rad</property></product>
      </sum>
    </function>
    <function name="aero/x8/C_D">
      <sum>
        <property>aero/x8/C_D_0</property>
        <product><property>aero/x8/C_D_alpha1</property><property>aero/alpha-rad</property></product>
        <product><property>aero/x8/C_D_alpha2</property><property>aero/alpha-rad</property><property>aero/alpha-rad</property></product>
        <product><property>aero/x8/C_D_beta1</property><property>aero/beta-rad</property></product>
        <product><property>aero/x8/C_D_beta2</property><property>aero/beta-rad</property><property>aero/beta-rad</property></product>
        <product><property>aero/x8/C_D_q</property><property>aero/ci2vel</property><property>velocities/q-aero-rad_sec</property></product>
        <product><property>aero/x8/C_D_delta_e</property><property>fcs/x8/elevator-pos-rad</property><property>fcs/x8/elevator-pos-rad</property></product>
      </sum>
    </function>
    <function name="aero/x8/C_m">
      <sum>
        <property>aero/x8/C_m_0</property>
        <product><property>aero/x8/C_m_alpha</property><property>aero/alpha-rad</property></product>
        <product><property>aero/x8/C_m_q</property><property>aero/ci2vel</property><property>velocities/q-aero-rad_sec</property></product>
        <product><property>aero/x8/C_m_delta_e</property><property>fcs/x8/elevator-pos-rad</property></product>
      </sum>
    </function>
    <function name="aero/x8/C_Y">
      <sum>
        <property>aero/x8/C_Y_0</property>
        <product><property>aero/x8/C_Y_beta</property><property>aero/beta-rad</property></product>
        <product><property>aero/x8/C_Y_p</property><property>aero/bi2vel</property><property>velocities/p-aero-rad_sec</property></product>
        <product><property>aero/x8/C_Y_r</property><property>aero/bi2vel</property><property>velocities/r-aero-rad_sec</property></product>
        <product><property>aero/x8/C_Y_delta_a</property><property>fcs/x8/aileron-pos-rad</property></product>
      </sum>
    </function>
    <function name="aero/x8/C_l">
      <sum>
        <property>aero/x8/C_l_0</property>
        <product><property>aero/x8/C_l_beta</property><property>aero/beta-rad</property></product>
        <product><property>aero/x8/C_l_p</property><property>aero/bi2vel</property><property>velocities/p-aero-rad_sec</property></product>
        <product><property>aero/x8/C_l_r</property><property>aero/bi2vel</property><property>velocities/r-aero-rad_sec</property></product>
        <product><property>aero/x8/C_l_delta_a</property><property>fcs/x8/aileron-pos-rad</property></product>
      </sum>
    </function>
    <function name="aero/x8/C_n">
      <sum>
        <property>aero/x8/C_n_0</property>
        <product><property>aero/x8/C_n_beta</property><property>aero/beta-rad</property></product>
        <product><property>aero/x8/C_n_p</property><property>aero/bi2vel</property><property>velocities/p-aero-rad_sec</property></product>
        <product><property>aero/x8/C_n_r</property><property>aero/bi2vel</property><property>velocities/r-aero-rad_sec</property></product>
        <product><property>aero/x8/C_n_delta_a</property><property>fcs/x8/aileron-pos-rad</property></product>
      </sum>
    </function>

    <axis name="DRAG">
      <function name="aero/force/x8_drag">
        <product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><property>aero/x8/C_D</property></product>
      </function>
    </axis>
    <axis name="SIDE">
      <function name="aero/force/x8_side">
        <product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><property>aero/x8/C_Y</property></product>
      </function>
    </axis>
    <axis name="LIFT">
      <function name="aero/force/x8_lift">
        <product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><property>aero/x8/C_L</property></product>
      </function>
    </axis>
    <axis name="ROLL">
      <function name="aero/moment/x8_roll">
        <product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><property>metrics/bw-ft</property><property>aero/x8/C_l</property></product>
      </function>
    </axis>
    <axis name="PITCH">
      <function name="aero/moment/x8_pitch">
        <product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><property>metrics/cbarw-ft</property><property>aero/x8/C_m</property></product>
      </function>
    </axis>
    <axis name="YAW">
      <function name="aero/moment/x8_yaw">
        <product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property><property>metrics/bw-ft</property><property>aero/x8/C_n</property></product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
