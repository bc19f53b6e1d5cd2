within SIPCosim;
package Data "Inertial data of the bodies (one record per body, values and sources of sip_physics/data/*.toml)"
  annotation (Documentation(info="<html>
<p>Body k (k = 1..9) is described by the record <code>Linkk</code>, which extends
<a href=\"modelica://SIPCosim.Data.LinkData\">LinkData</a>. Links 1-6 are the CAD inertials of
the public KUKA LWR 4+ URDF (kuka-isir/rtt_lwr @ de7c1f5), given in the URDF link frame; the
record transforms them into the DH frame of Table 2.2. Bodies 7-9 are thesis Table A.2, given in
the DH frames directly. The records Link1..Link9 are generated from the TOML files by
modelica/generate.py.</p>
</html>"));
end Data;
