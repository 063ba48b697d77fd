<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="OftcController" instantiationToken="{ee1f1a8b-6be0-231d-facd-56b9859ec052}" description="Finite-time output-feedback tracking controller (OFTC) with a nonlinear high-gain observer, for a 2-joint arm" version="0.1.0" generationTool="robot_arm_fmu 0.1.0" variableNamingConvention="structured">
  <ScheduledExecution modelIdentifier="OftcController" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false"/>
  <UnitDefinitions>
    <Unit name="rad">
      <BaseUnit rad="1"/>
      <DisplayUnit name="deg" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1"/>
      <DisplayUnit name="deg/s" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rad/s2">
      <BaseUnit s="-2" rad="1"/>
    </Unit>
    <Unit name="N.m">
      <BaseUnit kg="1" m="2" s="-2"/>
    </Unit>
    <Unit name="kg.m2">
      <BaseUnit kg="1" m="2"/>
    </Unit>
    <Unit name="N.m.s/rad">
      <BaseUnit kg="1" m="2" s="-1" rad="-1"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Mode changes and the experiment&apos;s setup"/>
    <Category name="logStatusWarning" description="Calls that returned fmi3Warning"/>
    <Category name="logStatusError" description="Calls that returned fmi3Error, with the reason"/>
    <Category name="logAll" description="All of the above"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="10.0" tolerance="1e-9" stepSize="0.001"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" description="Simulation time" causality="independent" variability="continuous"/>
    <Float64 name="q" valueReference="1" description="q[1]: Measured angle of joint 1, sampled at the start of each step; q[2]: Measured angle of joint 2, sampled at the start of each step" causality="input" variability="discrete" clocks="47" unit="rad" displayUnit="deg" start="0.0 0.0" min="-10000.0" max="10000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q_ref" valueReference="2" description="q_ref[1]: Reference angle q_d of joint 1; q_ref[2]: Reference angle q_d of joint 2" causality="input" variability="discrete" clocks="47" unit="rad" displayUnit="deg" start="0.0 0.0" min="-10000.0" max="10000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qd_ref" valueReference="3" description="qd_ref[1]: Reference velocity of joint 1; qd_ref[2]: Reference velocity of joint 2" causality="input" variability="discrete" clocks="47" unit="rad/s" displayUnit="deg/s" start="0.0 0.0" min="-100000.0" max="100000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qdd_ref" valueReference="4" description="qdd_ref[1]: Reference acceleration of joint 1; qdd_ref[2]: Reference acceleration of joint 2" causality="input" variability="discrete" clocks="47" unit="rad/s2" start="0.0 0.0" min="-10000000.0" max="10000000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="tau" valueReference="5" description="tau[1]: Control torque of joint 1: computed from the inputs at the step&apos;s start t and held over [t, t+h]; tau[2]: Control torque of joint 2: computed from the inputs at the step&apos;s start t and held over [t, t+h]" causality="output" variability="discrete" clocks="47" initial="calculated" unit="N.m">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q_hat" valueReference="6" description="q_hat[1]: Observer estimate p1_hat of the angle of joint 1 at the end of the step; q_hat[2]: Observer estimate p1_hat of the angle of joint 2 at the end of the step" causality="output" variability="discrete" clocks="47" initial="calculated" unit="rad" displayUnit="deg">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qd_hat" valueReference="7" description="qd_hat[1]: Observer estimate p2_hat of the velocity of joint 1 at the end of the step; qd_hat[2]: Observer estimate p2_hat of the velocity of joint 2 at the end of the step" causality="output" variability="discrete" clocks="47" initial="calculated" unit="rad/s" displayUnit="deg/s">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="Kp" valueReference="8" description="Kp[1]: Proportional gain of joint 1; Kp[2]: Proportional gain of joint 2" causality="parameter" variability="tunable" initial="exact" start="100.0 100.0" min="0.0" max="1000000000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="Kd" valueReference="9" description="Kd[1]: Derivative gain of joint 1; Kd[2]: Derivative gain of joint 2" causality="parameter" variability="tunable" initial="exact" start="50.0 50.0" min="0.0" max="1000000000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="alpha1" valueReference="10" description="Finite-time exponent alpha1 in (0, 1]; alpha2 = 2 alpha1 / (alpha1 + 1)" causality="parameter" variability="tunable" initial="exact" start="0.8" min="0.01" max="1.0"/>
    <Float64 name="h1" valueReference="11" description="Observer gain h1 (h1, h2 &gt; 0 make s^2 + h1 s + h2 Hurwitz)" causality="parameter" variability="tunable" initial="exact" start="1.0" min="1e-6" max="1000000.0"/>
    <Float64 name="h2" valueReference="12" description="Observer gain h2" causality="parameter" variability="tunable" initial="exact" start="1.0" min="1e-6" max="1000000.0"/>
    <Float64 name="epsilon" valueReference="13" description="Observer small parameter epsilon: error dynamics scale as 1/epsilon" causality="parameter" variability="tunable" initial="exact" unit="s" start="0.01" min="1e-6" max="10.0"/>
    <Float64 name="p_nom" valueReference="14" description="p_nom[1]: Nominal p1 of the controller&apos;s model M0, C0; p_nom[2]: Nominal p2; p_nom[3]: Nominal p3; p_nom[4]: Nominal p4" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="0.0268 0.01528 -0.00025 0.0041" min="-10.0" max="10.0">
      <Dimension start="4"/>
    </Float64>
    <Float64 name="fv_nom" valueReference="15" description="fv_nom[1]: Nominal viscous friction of joint 1 (used by the observer if observer_friction); fv_nom[2]: Nominal viscous friction of joint 2" causality="parameter" variability="fixed" initial="exact" unit="N.m.s/rad" start="0.6144 0.012" min="0.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="fc_nom" valueReference="16" description="fc_nom[1]: Nominal Coulomb friction of joint 1 (used by the observer if observer_friction); fc_nom[2]: Nominal Coulomb friction of joint 2" causality="parameter" variability="fixed" initial="exact" unit="N.m" start="0.8575 0.0447" min="0.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Boolean name="observer_friction" valueReference="17" description="If true, the observer&apos;s H also subtracts the nominal friction F0(p2_hat); false is the paper&apos;s eq. (22)" causality="parameter" variability="fixed" initial="exact" start="false"/>
    <Int32 name="law" valueReference="18" description="Observer and control law: 0 = the paper&apos;s high-gain observer eq. (22) with OFTC eq. (23); 1 = Khalil&apos;s extended high-gain observer: a third state sigma_hat (dsigma_hat/dt = (h3/epsilon^3)(q - p1_hat), added to dp2_hat/dt) estimates the lumped uncertainty, and tau -= M(q) sat(sigma_hat) cancels it; 2 = sampled-data law for the communication step h: discrete extended-state observer (ZOH-exact, poles exp(-omega_obs h)), computed torque with online identification of p, fv, fc (adapt), delay compensation (delay_steps)" causality="parameter" variability="fixed" initial="exact" start="0" min="0" max="2"/>
    <Float64 name="h3" valueReference="19" description="Extended observer gain h3 (s^3 + h1 s^2 + h2 s + h3 Hurwitz: h1 h2 &gt; h3 &gt; 0; critically damped: h1 = h2 = 3, h3 = 1)" causality="parameter" variability="tunable" initial="exact" start="1.0" min="1e-6" max="1000000.0"/>
    <Boolean name="friction_compensation" valueReference="20" description="If true, tau += F0(v), the nominal friction at the (saturated) velocity estimate v; false is the paper&apos;s eq. (23)" causality="parameter" variability="fixed" initial="exact" start="false"/>
    <Float64 name="model_inertia_scale" valueReference="21" description="Factor s on the inertial parameters p_nom used by the observer and by the control law (M, C terms and the cancellation); 1 is the paper" causality="parameter" variability="fixed" initial="exact" start="1.0" min="0.001" max="1000.0"/>
    <Float64 name="qd_hat_max" valueReference="22" description="Saturation |v_i| &lt;= qd_hat_max of the velocity estimate used by the control law (against observer peaking); 1e6 = off" causality="parameter" variability="tunable" initial="exact" unit="rad/s" displayUnit="deg/s" start="1000000.0" min="0.001" max="1000000000000.0"/>
    <Float64 name="sigma_hat_max" valueReference="23" description="Saturation of sigma_hat in the control law&apos;s cancellation; 1e9 = off" causality="parameter" variability="tunable" initial="exact" unit="rad/s2" start="1000000000.0" min="0.001" max="1000000000000.0"/>
    <Float64 name="tau_max" valueReference="24" description="Saturation |tau_i| &lt;= tau_max of the control torque; 1e9 = off" causality="parameter" variability="tunable" initial="exact" unit="N.m" start="1000000000.0" min="0.001" max="1000000000000.0"/>
    <Float64 name="sigma_hat" valueReference="25" description="sigma_hat[1]: Extended observer estimate of the lumped uncertainty (acceleration) of joint 1 at the end of the step; 0 unless law = 1; sigma_hat[2]: Extended observer estimate of the lumped uncertainty of joint 2; 0 unless law = 1" causality="output" variability="discrete" clocks="47" initial="calculated" unit="rad/s2">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="omega_obs" valueReference="26" description="law 2: discrete ESO bandwidth; its three poles per joint are at exp(-omega_obs h) for the communication step h" causality="parameter" variability="tunable" initial="exact" unit="rad/s" displayUnit="deg/s" start="300.0" min="0.001" max="1000000.0"/>
    <Float64 name="omega_c" valueReference="27" description="law 2: PD bandwidth, Kp = omega_c^2, Kd = 2 omega_c (acceleration units, through the estimated inertia)" causality="parameter" variability="tunable" initial="exact" unit="rad/s" displayUnit="deg/s" start="50.0" min="0.0" max="100000.0"/>
    <Int32 name="delay_steps" valueReference="28" description="law 2: steps between computing and applying tau: -1 = detected by the law during the start-up phase (one observer per hypothesis; a known probe torque, timing_probe, and a matched filter on the third difference of q decide; Jacobi timing until the evidence for Gauss-Seidel is conclusive; one switch at most); 0 = forced Gauss-Seidel timing; 1 = forced Jacobi timing (the observer uses the torque already on its way and tau is computed from the one-step prediction)" causality="parameter" variability="fixed" initial="exact" start="-1" min="-1" max="1"/>
    <Int32 name="adapt" valueReference="29" description="law 2: online identification of p, fv, fc (RLS with forgetting on the filtered regressor, projected): 0 = off (the model is s p_nom, fv_nom, fc_nom), 1 = on" causality="parameter" variability="fixed" initial="exact" start="0" min="0" max="1"/>
    <Float64 name="adapt_until" valueReference="30" description="law 2: the estimate is frozen from this time on" causality="parameter" variability="tunable" initial="exact" unit="s" start="1000000000.0" min="-1000000000000.0" max="1000000000000.0"/>
    <Float64 name="adapt_memory" valueReference="31" description="law 2: forgetting time constant T of the RLS (lambda = exp(-h/T))" causality="parameter" variability="tunable" initial="exact" unit="s" start="2.0" min="0.001" max="1000000000.0"/>
    <Float64 name="adapt_filter" valueReference="32" description="law 2: pole of the first-order low-pass filter applied to regressor and torque" causality="parameter" variability="tunable" initial="exact" unit="rad/s" displayUnit="deg/s" start="20.0" min="0.001" max="1000000.0"/>
    <Float64 name="adapt_dead_zone" valueReference="33" description="law 2: no update while the filtered prediction error is below this on both joints" causality="parameter" variability="tunable" initial="exact" unit="N.m" start="0.0" min="0.0" max="1000000.0"/>
    <Float64 name="adapt_excitation" valueReference="34" description="law 2: no update (and no forgetting) while the filtered regressor could explain less torque than this over the parameter box" causality="parameter" variability="tunable" initial="exact" unit="N.m" start="0.05" min="0.0" max="1000000.0"/>
    <Float64 name="adapt_range" valueReference="35" description="law 2: parameter box: p1, p2 in [p_nom/r, r p_nom], |p3|, |p4| &lt;= r sqrt(p1_nom p2_nom), friction in [0, 4 nominal]; M_hat kept positive definite (p1 p2 &gt;= (p3^2 + p4^2)/0.95)" causality="parameter" variability="fixed" initial="exact" start="20.0" min="1.0" max="1000000.0"/>
    <Float64 name="omega_obs0" valueReference="36" description="law 2: start-up ESO bandwidth, ramped linearly to omega_obs over [ramp_start, ramp_start + ramp_time] after initialization" causality="parameter" variability="tunable" initial="exact" unit="rad/s" displayUnit="deg/s" start="100.0" min="0.001" max="1000000.0"/>
    <Float64 name="omega_c0" valueReference="37" description="law 2: start-up PD bandwidth, ramped to omega_c likewise" causality="parameter" variability="tunable" initial="exact" unit="rad/s" displayUnit="deg/s" start="20.0" min="0.0" max="100000.0"/>
    <Float64 name="ramp_start" valueReference="38" description="law 2: time after initialization at which the gains start to ramp from the start-up values, and the loop&apos;s model from the start model (model_inertia_scale p_nom, nominal friction) to the estimate (0 with ramp_time 0: no start-up phase)" causality="parameter" variability="tunable" initial="exact" unit="s" start="0.0" min="0.0" max="1000000000.0"/>
    <Float64 name="ramp_time" valueReference="39" description="law 2: duration of the linear ramp of gains and model" causality="parameter" variability="tunable" initial="exact" unit="s" start="0.0" min="0.0" max="1000000000.0"/>
    <Float64 name="p_hat" valueReference="40" description="p_hat[1]: law 2: estimate of p1 (0 unless law = 2); p_hat[2]: law 2: estimate of p2; p_hat[3]: law 2: estimate of p3; p_hat[4]: law 2: estimate of p4" causality="output" variability="discrete" clocks="47" initial="calculated" unit="kg.m2">
      <Dimension start="4"/>
    </Float64>
    <Float64 name="fv_hat" valueReference="41" description="fv_hat[1]: law 2: estimate of fv1; fv_hat[2]: law 2: estimate of fv2" causality="output" variability="discrete" clocks="47" initial="calculated" unit="N.m.s/rad">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="fc_hat" valueReference="42" description="fc_hat[1]: law 2: estimate of fc1; fc_hat[2]: law 2: estimate of fc2" causality="output" variability="discrete" clocks="47" initial="calculated" unit="N.m">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="adapt_disturbance_omega" valueReference="43" description="law 2: angular frequency of the sinusoidal disturbance modelled in the identification (unknown amplitude and phase per joint, two regressor columns each); 0 = not modelled" causality="parameter" variability="fixed" initial="exact" unit="rad/s" displayUnit="deg/s" start="0.0" min="0.0" max="100000.0"/>
    <Float64 name="timing_probe" valueReference="44" description="law 2 with delay_steps = -1: amplitude per joint of the known probe torque added while the master&apos;s timing is detected (a differenced pseudo-random sequence, until the decision or the start of the gain ramp)" causality="parameter" variability="fixed" initial="exact" unit="N.m" start="0.05" min="0.0" max="1000.0"/>
    <Float64 name="omega_rate" valueReference="45" description="law 2: pole of the ESO&apos;s disturbance-rate state (a fourth state per joint, sigma_hat ramping over the step; the torque cancels sigma_hat + h/2 dsigma_hat), from the end of the start-up ramp; 0 = no rate state (a third-order ESO)" causality="parameter" variability="fixed" initial="exact" unit="rad/s" displayUnit="deg/s" start="0.0" min="0.0" max="1000000.0"/>
    <Float64 name="chatter_limit" valueReference="46" description="law 2: RMS of the high-frequency torque (deviation from its 10 ms moving average, worse joint, over about 50 ms) above which, after the start-up ramp, the law lowers omega_obs and omega_c by 0.7 (at most three times, never back up); 0 = off" causality="parameter" variability="fixed" initial="exact" unit="N.m" start="0.0" min="0.0" max="1000000.0"/>
    <Clock name="sample" valueReference="47" description="Periodic input clock of the model partition: each tick at t0 + k·0.001 s samples the inputs and computes tau held to the next tick" causality="input" variability="discrete" intervalVariability="constant" intervalDecimal="0.001"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="5"/>
    <Output valueReference="6"/>
    <Output valueReference="7"/>
    <Output valueReference="25"/>
    <Output valueReference="40"/>
    <Output valueReference="41"/>
    <Output valueReference="42"/>
  </ModelStructure>
</fmiModelDescription>
