<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="TwoLinkArm" instantiationToken="{917af100-d246-1749-7037-1bfe4dd230f1}" description="Planar 2-joint robot arm (inertia coupling, Coriolis, viscous + Coulomb friction, sinusoidal disturbance torque)" version="0.1.0" generationTool="robot_arm_fmu 0.1.0" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="TwoLinkArm" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="true" providesAdjointDerivatives="true" providesPerElementDependencies="false" needsCompletedIntegratorStep="false" providesEvaluateDiscreteStates="false"/>
  <CoSimulation modelIdentifier="TwoLinkArm" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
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
  <DefaultExperiment startTime="0.0" stopTime="10.0" tolerance="1e-9" stepSize="5e-5"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" description="Simulation time" causality="independent" variability="continuous"/>
    <Float64 name="tau" valueReference="1" description="tau[1]: Control torque on joint 1, held over each communication step; tau[2]: Control torque on joint 2, held over each communication step" causality="input" variability="continuous" unit="N.m" start="0.0 0.0" min="-1000000.0" max="1000000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q" valueReference="2" description="q[1]: Angle of joint 1 at the end of the last step; q[2]: Angle of joint 2 at the end of the last step" causality="output" variability="continuous" initial="calculated" unit="rad" displayUnit="deg">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qd" valueReference="3" description="qd[1]: Velocity of joint 1 at the end of the last step; qd[2]: Velocity of joint 2 at the end of the last step" causality="output" variability="continuous" initial="calculated" unit="rad/s" displayUnit="deg/s">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="p" valueReference="4" description="p[1]: Minimal inertial parameter p1 (m11 = p1 + p2 + 2 p3 cos q2 - 2 p4 sin q2); p[2]: Minimal inertial parameter p2 (m22 = p2); p[3]: Minimal inertial parameter p3 (cos q2 coupling); p[4]: Minimal inertial parameter p4 (sin q2 coupling)" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="0.0289 0.0029 -0.0035 0.0079" min="-10.0" max="10.0">
      <Dimension start="4"/>
    </Float64>
    <Float64 name="fv" valueReference="5" description="fv[1]: Viscous friction coefficient of joint 1; fv[2]: Viscous friction coefficient of joint 2" causality="parameter" variability="fixed" initial="exact" unit="N.m.s/rad" start="0.5279 0.001" min="0.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="fc" valueReference="6" description="fc[1]: Coulomb friction torque of joint 1 (fc sgn(qd), with stiction at qd = 0); fc[2]: Coulomb friction torque of joint 2 (fc sgn(qd), with stiction at qd = 0)" causality="parameter" variability="fixed" initial="exact" unit="N.m" start="0.6996 0.002" min="0.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="dist_amp" valueReference="7" description="dist_amp[1]: Amplitude a1 of the disturbance a1 sin(dist_freq t) added to tau[1]; dist_amp[2]: Amplitude a2 of the disturbance a2 sin(dist_freq t) added to tau[2]" causality="parameter" variability="tunable" initial="exact" unit="N.m" start="0.2 0.1" min="-1000.0" max="1000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="dist_freq" valueReference="8" description="Angular frequency of the disturbance, evaluated in continuous time" causality="parameter" variability="tunable" initial="exact" unit="rad/s" displayUnit="deg/s" start="10.0" min="0.0" max="100000.0"/>
    <Float64 name="q0" valueReference="9" description="q0[1]: Initial angle of joint 1; q0[2]: Initial angle of joint 2" causality="parameter" variability="fixed" initial="exact" unit="rad" displayUnit="deg" start="0.2 0.2" min="-100.0" max="100.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="qd0" valueReference="10" description="qd0[1]: Initial velocity of joint 1; qd0[2]: Initial velocity of joint 2" causality="parameter" variability="fixed" initial="exact" unit="rad/s" displayUnit="deg/s" start="0.0 0.0" min="-10000.0" max="10000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="internal_step" valueReference="11" description="Longest internal RK4 step; each communication step is split into equal steps no longer than this" causality="parameter" variability="fixed" initial="exact" unit="s" start="5e-5" min="1e-8" max="0.01"/>
    <Float64 name="der(q)" valueReference="12" description="der(q[1]): Derivative of q[1]: qd[1], or 0 while joint 1 is stuck; der(q[2]): Derivative of q[2]: qd[2], or 0 while joint 2 is stuck" causality="local" variability="continuous" initial="calculated" unit="rad/s" displayUnit="deg/s" derivative="2">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="der(qd)" valueReference="13" description="der(qd[1]): Acceleration of joint 1 from eq. (24) in the current stick/slip modes; der(qd[2]): Acceleration of joint 2 from eq. (24) in the current stick/slip modes" causality="local" variability="continuous" initial="calculated" unit="rad/s2" derivative="3">
      <Dimension start="2"/>
    </Float64>
    <Int32 name="encoder_counts" valueReference="14" description="Encoder resolution: q_meas is the nearest of encoder_counts counts per revolution (0 = ideal sensor)" causality="parameter" variability="fixed" initial="exact" start="0" min="0" max="1073741824"/>
    <Float64 name="noise_std" valueReference="15" description="noise_std[1]: Standard deviation of the Gaussian measurement noise added to q_meas[1] (0 = none); noise_std[2]: Standard deviation of the Gaussian measurement noise added to q_meas[2]" causality="parameter" variability="fixed" initial="exact" unit="rad" displayUnit="deg" start="0.0 0.0" min="0.0" max="1.0">
      <Dimension start="2"/>
    </Float64>
    <Int32 name="noise_seed" valueReference="16" description="Seed of the noise generator (xorshift64*, Box-Muller): the same seed gives the same noise, across reset and FMU-state restore" causality="parameter" variability="fixed" initial="exact" start="1" min="-2147483648" max="2147483647"/>
    <Float64 name="q_meas" valueReference="17" description="q_meas[1]: Measured angle of joint 1 at the end of the last step: q[1] quantized to encoder_counts plus noise (= q[1] with the defaults; in Model Exchange q[1] quantized, without noise); q_meas[2]: Measured angle of joint 2 at the end of the last step (= q[2] with the defaults)" causality="output" variability="continuous" initial="calculated" unit="rad" displayUnit="deg">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="z" valueReference="18" description="Event indicators (Model Exchange), as fmi3GetEventIndicators: z1: joint 1 velocity; z2: joint 2 velocity; z3: joint 1 break-away; z4: joint 2 break-away" causality="local" variability="continuous" initial="calculated">
      <Dimension start="4"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies="2" dependenciesKind="dependent"/>
    <Output valueReference="3" dependencies="3" dependenciesKind="dependent"/>
    <Output valueReference="17" dependencies=""/>
    <ContinuousStateDerivative valueReference="12" dependencies="3" dependenciesKind="dependent"/>
    <ContinuousStateDerivative valueReference="13" dependencies="1 2 3" dependenciesKind="dependent dependent dependent"/>
    <InitialUnknown valueReference="2" dependencies="9" dependenciesKind="dependent"/>
    <InitialUnknown valueReference="3" dependencies="10" dependenciesKind="dependent"/>
    <InitialUnknown valueReference="12" dependencies="10" dependenciesKind="dependent"/>
    <InitialUnknown valueReference="13" dependencies="1 4 5 6 7 8 9 10" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent"/>
    <InitialUnknown valueReference="17" dependencies="9 14 15 16" dependenciesKind="dependent dependent dependent dependent"/>
    <EventIndicator valueReference="18"/>
  </ModelStructure>
</fmiModelDescription>
