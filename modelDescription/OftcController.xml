<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="OftcController" guid="{ee1f1a8b-6be0-231d-facd-56b9859ec052}" description="Finite-time output-feedback tracking controller (OFTC) with a nonlinear high-gain observer, for a 2-joint arm" version="0.1.0" generationTool="robot_arm_fmu 0.1.0" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="OftcController" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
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
    <Category name="logStatusWarning" description="Calls that returned fmi2Warning"/>
    <Category name="logStatusError" description="Calls that returned fmi2Error, with the reason"/>
    <Category name="logAll" description="All of the above"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="10.0" tolerance="1e-9" stepSize="5e-5"/>
  <ModelVariables>
    <ScalarVariable name="q[1]" valueReference="0" description="Measured angle of joint 1, sampled at the start of each step" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q[2]" valueReference="1" description="Measured angle of joint 2, sampled at the start of each step" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_ref[1]" valueReference="2" description="Reference angle q_d of joint 1" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_ref[2]" valueReference="3" description="Reference angle q_d of joint 2" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd_ref[1]" valueReference="4" description="Reference velocity of joint 1" causality="input" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="-100000.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd_ref[2]" valueReference="5" description="Reference velocity of joint 2" causality="input" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="-100000.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qdd_ref[1]" valueReference="6" description="Reference acceleration of joint 1" causality="input" variability="continuous">
      <Real unit="rad/s2" start="0.0" min="-10000000.0" max="10000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qdd_ref[2]" valueReference="7" description="Reference acceleration of joint 2" causality="input" variability="continuous">
      <Real unit="rad/s2" start="0.0" min="-10000000.0" max="10000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="tau[1]" valueReference="8" description="Control torque of joint 1: computed from the inputs at the step&apos;s start t and held over [t, t+h]" causality="output" variability="continuous">
      <Real unit="N.m"/>
    </ScalarVariable>
    <ScalarVariable name="tau[2]" valueReference="9" description="Control torque of joint 2: computed from the inputs at the step&apos;s start t and held over [t, t+h]" causality="output" variability="continuous">
      <Real unit="N.m"/>
    </ScalarVariable>
    <ScalarVariable name="q_hat[1]" valueReference="10" description="Observer estimate p1_hat of the angle of joint 1 at the end of the step" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <ScalarVariable name="q_hat[2]" valueReference="11" description="Observer estimate p1_hat of the angle of joint 2 at the end of the step" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <ScalarVariable name="qd_hat[1]" valueReference="12" description="Observer estimate p2_hat of the velocity of joint 1 at the end of the step" causality="output" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <ScalarVariable name="qd_hat[2]" valueReference="13" description="Observer estimate p2_hat of the velocity of joint 2 at the end of the step" causality="output" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <ScalarVariable name="Kp[1]" valueReference="14" description="Proportional gain of joint 1" causality="parameter" variability="tunable">
      <Real start="100.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="Kp[2]" valueReference="15" description="Proportional gain of joint 2" causality="parameter" variability="tunable">
      <Real start="100.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="Kd[1]" valueReference="16" description="Derivative gain of joint 1" causality="parameter" variability="tunable">
      <Real start="50.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="Kd[2]" valueReference="17" description="Derivative gain of joint 2" causality="parameter" variability="tunable">
      <Real start="50.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="alpha1" valueReference="18" description="Finite-time exponent alpha1 in (0, 1]; alpha2 = 2 alpha1 / (alpha1 + 1)" causality="parameter" variability="tunable">
      <Real start="0.8" min="0.01" max="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="h1" valueReference="19" description="Observer gain h1 (h1, h2 &gt; 0 make s^2 + h1 s + h2 Hurwitz)" causality="parameter" variability="tunable">
      <Real start="1.0" min="1e-6" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="h2" valueReference="20" description="Observer gain h2" causality="parameter" variability="tunable">
      <Real start="1.0" min="1e-6" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="epsilon" valueReference="21" description="Observer small parameter epsilon: error dynamics scale as 1/epsilon" causality="parameter" variability="tunable">
      <Real unit="s" start="0.01" min="1e-6" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_nom[1]" valueReference="22" description="Nominal p1 of the controller&apos;s model M0, C0" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.0268" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_nom[2]" valueReference="23" description="Nominal p2" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.01528" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_nom[3]" valueReference="24" description="Nominal p3" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="-0.00025" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_nom[4]" valueReference="25" description="Nominal p4" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.0041" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="fv_nom[1]" valueReference="26" description="Nominal viscous friction of joint 1 (used by the observer if observer_friction)" causality="parameter" variability="fixed">
      <Real unit="N.m.s/rad" start="0.6144" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="fv_nom[2]" valueReference="27" description="Nominal viscous friction of joint 2" causality="parameter" variability="fixed">
      <Real unit="N.m.s/rad" start="0.012" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="fc_nom[1]" valueReference="28" description="Nominal Coulomb friction of joint 1 (used by the observer if observer_friction)" causality="parameter" variability="fixed">
      <Real unit="N.m" start="0.8575" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="fc_nom[2]" valueReference="29" description="Nominal Coulomb friction of joint 2" causality="parameter" variability="fixed">
      <Real unit="N.m" start="0.0447" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="observer_friction" valueReference="0" description="If true, the observer&apos;s H also subtracts the nominal friction F0(p2_hat); false is the paper&apos;s eq. (22)" causality="parameter" variability="fixed">
      <Boolean start="false"/>
    </ScalarVariable>
    <ScalarVariable name="law" valueReference="0" description="Observer and control law: 0 = the paper&apos;s high-gain observer eq. (22) with OFTC eq. (23); 1 = Khalil&apos;s extended high-gain observer: a third state sigma_hat (dsigma_hat/dt = (h3/epsilon^3)(q - p1_hat), added to dp2_hat/dt) estimates the lumped uncertainty, and tau -= M(q) sat(sigma_hat) cancels it; 2 = sampled-data law for the communication step h: discrete extended-state observer (ZOH-exact, poles exp(-omega_obs h)), computed torque with online identification of p, fv, fc (adapt), delay compensation (delay_steps)" causality="parameter" variability="fixed">
      <Integer start="0" min="0" max="2"/>
    </ScalarVariable>
    <ScalarVariable name="h3" valueReference="30" description="Extended observer gain h3 (s^3 + h1 s^2 + h2 s + h3 Hurwitz: h1 h2 &gt; h3 &gt; 0; critically damped: h1 = h2 = 3, h3 = 1)" causality="parameter" variability="tunable">
      <Real start="1.0" min="1e-6" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="friction_compensation" valueReference="1" description="If true, tau += F0(v), the nominal friction at the (saturated) velocity estimate v; false is the paper&apos;s eq. (23)" causality="parameter" variability="fixed">
      <Boolean start="false"/>
    </ScalarVariable>
    <ScalarVariable name="model_inertia_scale" valueReference="31" description="Factor s on the inertial parameters p_nom used by the observer and by the control law (M, C terms and the cancellation); 1 is the paper" causality="parameter" variability="fixed">
      <Real start="1.0" min="0.001" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd_hat_max" valueReference="32" description="Saturation |v_i| &lt;= qd_hat_max of the velocity estimate used by the control law (against observer peaking); 1e6 = off" causality="parameter" variability="tunable">
      <Real unit="rad/s" displayUnit="deg/s" start="1000000.0" min="0.001" max="1000000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="sigma_hat_max" valueReference="33" description="Saturation of sigma_hat in the control law&apos;s cancellation; 1e9 = off" causality="parameter" variability="tunable">
      <Real unit="rad/s2" start="1000000000.0" min="0.001" max="1000000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="tau_max" valueReference="34" description="Saturation |tau_i| &lt;= tau_max of the control torque; 1e9 = off" causality="parameter" variability="tunable">
      <Real unit="N.m" start="1000000000.0" min="0.001" max="1000000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="sigma_hat[1]" valueReference="35" description="Extended observer estimate of the lumped uncertainty (acceleration) of joint 1 at the end of the step; 0 unless law = 1" causality="output" variability="continuous">
      <Real unit="rad/s2"/>
    </ScalarVariable>
    <ScalarVariable name="sigma_hat[2]" valueReference="36" description="Extended observer estimate of the lumped uncertainty of joint 2; 0 unless law = 1" causality="output" variability="continuous">
      <Real unit="rad/s2"/>
    </ScalarVariable>
    <ScalarVariable name="omega_obs" valueReference="37" description="law 2: discrete ESO bandwidth; its three poles per joint are at exp(-omega_obs h) for the communication step h" causality="parameter" variability="tunable">
      <Real unit="rad/s" displayUnit="deg/s" start="300.0" min="0.001" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="omega_c" valueReference="38" description="law 2: PD bandwidth, Kp = omega_c^2, Kd = 2 omega_c (acceleration units, through the estimated inertia)" causality="parameter" variability="tunable">
      <Real unit="rad/s" displayUnit="deg/s" start="50.0" min="0.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="delay_steps" valueReference="1" description="law 2: steps between computing and applying tau: -1 = detected by the law during the start-up phase (one observer per hypothesis; a known probe torque, timing_probe, and a matched filter on the third difference of q decide; Jacobi timing until the evidence for Gauss-Seidel is conclusive; one switch at most); 0 = forced Gauss-Seidel timing; 1 = forced Jacobi timing (the observer uses the torque already on its way and tau is computed from the one-step prediction)" causality="parameter" variability="fixed">
      <Integer start="-1" min="-1" max="1"/>
    </ScalarVariable>
    <ScalarVariable name="adapt" valueReference="2" description="law 2: online identification of p, fv, fc (RLS with forgetting on the filtered regressor, projected): 0 = off (the model is s p_nom, fv_nom, fc_nom), 1 = on" causality="parameter" variability="fixed">
      <Integer start="0" min="0" max="1"/>
    </ScalarVariable>
    <ScalarVariable name="adapt_until" valueReference="39" description="law 2: the estimate is frozen from this time on" causality="parameter" variability="tunable">
      <Real unit="s" start="1000000000.0" min="-1000000000000.0" max="1000000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="adapt_memory" valueReference="40" description="law 2: forgetting time constant T of the RLS (lambda = exp(-h/T))" causality="parameter" variability="tunable">
      <Real unit="s" start="2.0" min="0.001" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="adapt_filter" valueReference="41" description="law 2: pole of the first-order low-pass filter applied to regressor and torque" causality="parameter" variability="tunable">
      <Real unit="rad/s" displayUnit="deg/s" start="20.0" min="0.001" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="adapt_dead_zone" valueReference="42" description="law 2: no update while the filtered prediction error is below this on both joints" causality="parameter" variability="tunable">
      <Real unit="N.m" start="0.0" min="0.0" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="adapt_excitation" valueReference="43" description="law 2: no update (and no forgetting) while the filtered regressor could explain less torque than this over the parameter box" causality="parameter" variability="tunable">
      <Real unit="N.m" start="0.05" min="0.0" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="adapt_range" valueReference="44" description="law 2: parameter box: p1, p2 in [p_nom/r, r p_nom], |p3|, |p4| &lt;= r sqrt(p1_nom p2_nom), friction in [0, 4 nominal]; M_hat kept positive definite (p1 p2 &gt;= (p3^2 + p4^2)/0.95)" causality="parameter" variability="fixed">
      <Real start="20.0" min="1.0" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="omega_obs0" valueReference="45" description="law 2: start-up ESO bandwidth, ramped linearly to omega_obs over [ramp_start, ramp_start + ramp_time] after initialization" causality="parameter" variability="tunable">
      <Real unit="rad/s" displayUnit="deg/s" start="100.0" min="0.001" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="omega_c0" valueReference="46" description="law 2: start-up PD bandwidth, ramped to omega_c likewise" causality="parameter" variability="tunable">
      <Real unit="rad/s" displayUnit="deg/s" start="20.0" min="0.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="ramp_start" valueReference="47" description="law 2: time after initialization at which the gains start to ramp from the start-up values, and the loop&apos;s model from the start model (model_inertia_scale p_nom, nominal friction) to the estimate (0 with ramp_time 0: no start-up phase)" causality="parameter" variability="tunable">
      <Real unit="s" start="0.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="ramp_time" valueReference="48" description="law 2: duration of the linear ramp of gains and model" causality="parameter" variability="tunable">
      <Real unit="s" start="0.0" min="0.0" max="1000000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="p_hat[1]" valueReference="49" description="law 2: estimate of p1 (0 unless law = 2)" causality="output" variability="continuous">
      <Real unit="kg.m2"/>
    </ScalarVariable>
    <ScalarVariable name="p_hat[2]" valueReference="50" description="law 2: estimate of p2" causality="output" variability="continuous">
      <Real unit="kg.m2"/>
    </ScalarVariable>
    <ScalarVariable name="p_hat[3]" valueReference="51" description="law 2: estimate of p3" causality="output" variability="continuous">
      <Real unit="kg.m2"/>
    </ScalarVariable>
    <ScalarVariable name="p_hat[4]" valueReference="52" description="law 2: estimate of p4" causality="output" variability="continuous">
      <Real unit="kg.m2"/>
    </ScalarVariable>
    <ScalarVariable name="fv_hat[1]" valueReference="53" description="law 2: estimate of fv1" causality="output" variability="continuous">
      <Real unit="N.m.s/rad"/>
    </ScalarVariable>
    <ScalarVariable name="fv_hat[2]" valueReference="54" description="law 2: estimate of fv2" causality="output" variability="continuous">
      <Real unit="N.m.s/rad"/>
    </ScalarVariable>
    <ScalarVariable name="fc_hat[1]" valueReference="55" description="law 2: estimate of fc1" causality="output" variability="continuous">
      <Real unit="N.m"/>
    </ScalarVariable>
    <ScalarVariable name="fc_hat[2]" valueReference="56" description="law 2: estimate of fc2" causality="output" variability="continuous">
      <Real unit="N.m"/>
    </ScalarVariable>
    <ScalarVariable name="adapt_disturbance_omega" valueReference="57" description="law 2: angular frequency of the sinusoidal disturbance modelled in the identification (unknown amplitude and phase per joint, two regressor columns each); 0 = not modelled" causality="parameter" variability="fixed">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="0.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="timing_probe" valueReference="58" description="law 2 with delay_steps = -1: amplitude per joint of the known probe torque added while the master&apos;s timing is detected (a differenced pseudo-random sequence, until the decision or the start of the gain ramp)" causality="parameter" variability="fixed">
      <Real unit="N.m" start="0.05" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="omega_rate" valueReference="59" description="law 2: pole of the ESO&apos;s disturbance-rate state (a fourth state per joint, sigma_hat ramping over the step; the torque cancels sigma_hat + h/2 dsigma_hat), from the end of the start-up ramp; 0 = no rate state (a third-order ESO)" causality="parameter" variability="fixed">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="0.0" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="chatter_limit" valueReference="60" description="law 2: RMS of the high-frequency torque (deviation from its 10 ms moving average, worse joint, over about 50 ms) above which, after the start-up ramp, the law lowers omega_obs and omega_c by 0.7 (at most three times, never back up); 0 = off" causality="parameter" variability="fixed">
      <Real unit="N.m" start="0.0" min="0.0" max="1000000.0"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="39" dependencies=""/>
      <Unknown index="40" dependencies=""/>
      <Unknown index="55" dependencies=""/>
      <Unknown index="56" dependencies=""/>
      <Unknown index="57" dependencies=""/>
      <Unknown index="58" dependencies=""/>
      <Unknown index="59" dependencies=""/>
      <Unknown index="60" dependencies=""/>
      <Unknown index="61" dependencies=""/>
      <Unknown index="62" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="9" dependencies="1 2 3 5 6 7 8 15 17 19 23 24 25 26 35" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="10" dependencies="2 4 5 6 7 8 16 18 19 24 25 26 35" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="11" dependencies="1" dependenciesKind="dependent"/>
      <Unknown index="12" dependencies="2" dependenciesKind="dependent"/>
      <Unknown index="13" dependencies="" dependenciesKind=""/>
      <Unknown index="14" dependencies="" dependenciesKind=""/>
      <Unknown index="39" dependencies="" dependenciesKind=""/>
      <Unknown index="40" dependencies="" dependenciesKind=""/>
      <Unknown index="55" dependencies="" dependenciesKind=""/>
      <Unknown index="56" dependencies="" dependenciesKind=""/>
      <Unknown index="57" dependencies="" dependenciesKind=""/>
      <Unknown index="58" dependencies="" dependenciesKind=""/>
      <Unknown index="59" dependencies="" dependenciesKind=""/>
      <Unknown index="60" dependencies="" dependenciesKind=""/>
      <Unknown index="61" dependencies="" dependenciesKind=""/>
      <Unknown index="62" dependencies="" dependenciesKind=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
