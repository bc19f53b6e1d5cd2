within SIPCosim;
package Examples "Plant, sensors and disturbance connected with the FMUs' variable names"
  annotation (Documentation(info="<html>
<p>Each component has the inputs and outputs of the FMU of the same name, so that in a Modelica
tool that imports FMUs the components can be replaced one by one by the project's FMUs
(build/fmus/*.fmu) and the connection equations stay as they are.</p>
</html>"));
end Examples;
