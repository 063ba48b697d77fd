<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TwoLinkArm" guid="{917af100-d246-1749-7037-1bfe4dd230f1}" description="Planar 2-joint robot arm (inertia coupling, Coriolis, viscous + Coulomb friction, sinusoidal disturbance torque)" version="0.1.0" generationTool="robot_arm_fmu 0.1.0" variableNamingConvention="structured" numberOfEventIndicators="4">
  <ModelExchange modelIdentifier="TwoLinkArm" needsExecutionTool="false" completedIntegratorStepNotNeeded="true" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true"/>
  <CoSimulation modelIdentifier="TwoLinkArm" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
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
    <ScalarVariable name="tau[1]" valueReference="0" description="Control torque on joint 1, held over each communication step" causality="input" variability="continuous">
      <Real unit="N.m" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="tau[2]" valueReference="1" description="Control torque on joint 2, held over each communication step" causality="input" variability="continuous">
      <Real unit="N.m" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q[1]" valueReference="2" description="Angle of joint 1 at the end of the last step" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <ScalarVariable name="q[2]" valueReference="3" description="Angle of joint 2 at the end of the last step" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <ScalarVariable name="qd[1]" valueReference="4" description="Velocity of joint 1 at the end of the last step" causality="output" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <ScalarVariable name="qd[2]" valueReference="5" description="Velocity of joint 2 at the end of the last step" causality="output" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <ScalarVariable name="p[1]" valueReference="6" description="Minimal inertial parameter p1 (m11 = p1 + p2 + 2 p3 cos q2 - 2 p4 sin q2)" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.0289" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p[2]" valueReference="7" description="Minimal inertial parameter p2 (m22 = p2)" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.0029" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p[3]" valueReference="8" description="Minimal inertial parameter p3 (cos q2 coupling)" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="-0.0035" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="p[4]" valueReference="9" description="Minimal inertial parameter p4 (sin q2 coupling)" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.0079" min="-10.0" max="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="fv[1]" valueReference="10" description="Viscous friction coefficient of joint 1" causality="parameter" variability="fixed">
      <Real unit="N.m.s/rad" start="0.5279" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="fv[2]" valueReference="11" description="Viscous friction coefficient of joint 2" causality="parameter" variability="fixed">
      <Real unit="N.m.s/rad" start="0.001" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="fc[1]" valueReference="12" description="Coulomb friction torque of joint 1 (fc sgn(qd), with stiction at qd = 0)" causality="parameter" variability="fixed">
      <Real unit="N.m" start="0.6996" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="fc[2]" valueReference="13" description="Coulomb friction torque of joint 2 (fc sgn(qd), with stiction at qd = 0)" causality="parameter" variability="fixed">
      <Real unit="N.m" start="0.002" min="0.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="dist_amp[1]" valueReference="14" description="Amplitude a1 of the disturbance a1 sin(dist_freq t) added to tau[1]" causality="parameter" variability="tunable">
      <Real unit="N.m" start="0.2" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="dist_amp[2]" valueReference="15" description="Amplitude a2 of the disturbance a2 sin(dist_freq t) added to tau[2]" causality="parameter" variability="tunable">
      <Real unit="N.m" start="0.1" min="-1000.0" max="1000.0"/>
    </ScalarVariable>
    <ScalarVariable name="dist_freq" valueReference="16" description="Angular frequency of the disturbance, evaluated in continuous time" causality="parameter" variability="tunable">
      <Real unit="rad/s" displayUnit="deg/s" start="10.0" min="0.0" max="100000.0"/>
    </ScalarVariable>
    <ScalarVariable name="q0[1]" valueReference="17" description="Initial angle of joint 1" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.2" min="-100.0" max="100.0"/>
    </ScalarVariable>
    <ScalarVariable name="q0[2]" valueReference="18" description="Initial angle of joint 2" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.2" min="-100.0" max="100.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd0[1]" valueReference="19" description="Initial velocity of joint 1" causality="parameter" variability="fixed">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd0[2]" valueReference="20" description="Initial velocity of joint 2" causality="parameter" variability="fixed">
      <Real unit="rad/s" displayUnit="deg/s" start="0.0" min="-10000.0" max="10000.0"/>
    </ScalarVariable>
    <ScalarVariable name="internal_step" valueReference="21" description="Longest internal RK4 step; each communication step is split into equal steps no longer than this" causality="parameter" variability="fixed">
      <Real unit="s" start="5e-5" min="1e-8" max="0.01"/>
    </ScalarVariable>
    <ScalarVariable name="der(q[1])" valueReference="22" description="Derivative of q[1]: qd[1], or 0 while joint 1 is stuck" causality="local" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s" derivative="3"/>
    </ScalarVariable>
    <ScalarVariable name="der(q[2])" valueReference="23" description="Derivative of q[2]: qd[2], or 0 while joint 2 is stuck" causality="local" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s" derivative="4"/>
    </ScalarVariable>
    <ScalarVariable name="der(qd[1])" valueReference="24" description="Acceleration of joint 1 from eq. (24) in the current stick/slip modes" causality="local" variability="continuous">
      <Real unit="rad/s2" derivative="5"/>
    </ScalarVariable>
    <ScalarVariable name="der(qd[2])" valueReference="25" description="Acceleration of joint 2 from eq. (24) in the current stick/slip modes" causality="local" variability="continuous">
      <Real unit="rad/s2" derivative="6"/>
    </ScalarVariable>
    <ScalarVariable name="encoder_counts" valueReference="0" description="Encoder resolution: q_meas is the nearest of encoder_counts counts per revolution (0 = ideal sensor)" causality="parameter" variability="fixed">
      <Integer start="0" min="0" max="1073741824"/>
    </ScalarVariable>
    <ScalarVariable name="noise_std[1]" valueReference="26" description="Standard deviation of the Gaussian measurement noise added to q_meas[1] (0 = none)" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="0.0" max="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="noise_std[2]" valueReference="27" description="Standard deviation of the Gaussian measurement noise added to q_meas[2]" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="0.0" max="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="noise_seed" valueReference="1" description="Seed of the noise generator (xorshift64*, Box-Muller): the same seed gives the same noise, across reset and FMU-state restore" causality="parameter" variability="fixed">
      <Integer start="1" min="-2147483648" max="2147483647"/>
    </ScalarVariable>
    <ScalarVariable name="q_meas[1]" valueReference="28" description="Measured angle of joint 1 at the end of the last step: q[1] quantized to encoder_counts plus noise (= q[1] with the defaults; in Model Exchange q[1] quantized, without noise)" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <ScalarVariable name="q_meas[2]" valueReference="29" description="Measured angle of joint 2 at the end of the last step (= q[2] with the defaults)" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3" dependencies="3" dependenciesKind="dependent"/>
      <Unknown index="4" dependencies="4" dependenciesKind="dependent"/>
      <Unknown index="5" dependencies="5" dependenciesKind="dependent"/>
      <Unknown index="6" dependencies="6" dependenciesKind="dependent"/>
      <Unknown index="31" dependencies=""/>
      <Unknown index="32" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="23" dependencies="5" dependenciesKind="dependent"/>
      <Unknown index="24" dependencies="6" dependenciesKind="dependent"/>
      <Unknown index="25" dependencies="1 2 4 5 6" dependenciesKind="dependent dependent dependent dependent dependent"/>
      <Unknown index="26" dependencies="1 2 4 5 6" dependenciesKind="dependent dependent dependent dependent dependent"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="3" dependencies="18" dependenciesKind="dependent"/>
      <Unknown index="4" dependencies="19" dependenciesKind="dependent"/>
      <Unknown index="5" dependencies="20" dependenciesKind="dependent"/>
      <Unknown index="6" dependencies="21" dependenciesKind="dependent"/>
      <Unknown index="23" dependencies="20" dependenciesKind="dependent"/>
      <Unknown index="24" dependencies="21" dependenciesKind="dependent"/>
      <Unknown index="25" dependencies="1 2 7 8 9 10 11 12 13 14 15 16 17 19 20 21" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="26" dependencies="1 2 7 8 9 10 11 12 13 14 15 16 17 19 20 21" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="31" dependencies="18 27 28 30" dependenciesKind="dependent dependent dependent dependent"/>
      <Unknown index="32" dependencies="19 27 29 30" dependenciesKind="dependent dependent dependent dependent"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
