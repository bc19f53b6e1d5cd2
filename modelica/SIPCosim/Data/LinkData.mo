within SIPCosim.Data;
record LinkData "Mass, centre of mass and inertia of one body, given in a data frame fixed to the body"
  parameter Real mass(unit="kg") = 1 "mass m_i";
  parameter Real com[3](each unit="m") = {0, 0, 0} "centre of mass in the data frame";
  parameter Real inertia[6](each unit="kg.m2") = {1, 1, 1, 0, 0, 0}
    "inertia tensor about the centre of mass in the data frame, order xx, yy, zz, xy, xz, yz (2.15)";
  parameter Real rotX(unit="rad") = 0
    "rotation about x from the DH frame of the body to the data frame";
  parameter Real origin[3](each unit="m") = {0, 0, 0} "origin of the data frame in the DH frame";
  // The values in the DH frame: c = R_x(rotX) com + origin, I = R_x(rotX) inertia R_x(rotX)^T.
  // (The unary + in front of a bare reference keeps pymoca 0.12 from failing on it inside {...}.)
  final parameter Real comDH[3](each unit="m") = {
    com[1] + origin[1],
    cos(rotX)*com[2] - sin(rotX)*com[3] + origin[2],
    sin(rotX)*com[2] + cos(rotX)*com[3] + origin[3]} "centre of mass in the DH frame of the body";
  final parameter Real inertiaDH[6](each unit="kg.m2") = {
    +inertia[1],
    cos(rotX)^2*inertia[2] - 2*cos(rotX)*sin(rotX)*inertia[6] + sin(rotX)^2*inertia[3],
    sin(rotX)^2*inertia[2] + 2*cos(rotX)*sin(rotX)*inertia[6] + cos(rotX)^2*inertia[3],
    cos(rotX)*inertia[4] - sin(rotX)*inertia[5],
    sin(rotX)*inertia[4] + cos(rotX)*inertia[5],
    cos(rotX)*sin(rotX)*(inertia[2] - inertia[3]) + (cos(rotX)^2 - sin(rotX)^2)*inertia[6]}
    "inertia tensor about the centre of mass in the DH frame of the body (xx, yy, zz, xy, xz, yz)";
  annotation (Documentation(info="<html>
<p>Inertial data of one rigid body. The data frame is the DH frame of the body (Table 2.2/2.3)
rotated about its x axis by <code>rotX</code> and shifted to <code>origin</code>; for bodies
given in the DH frame (7, 8, 9) both are zero. The DH-frame values <code>comDH</code>,
<code>inertiaDH</code> are what the plant models use; they are the FMU parameters
<code>com[i,k]</code>, <code>I[i,k]</code>.</p>
</html>"));
end LinkData;
