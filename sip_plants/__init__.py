"""The plant definitions (components of :mod:`fmu_build.contract`): the robot with the
pendulum (rigid, elastic, quasi-static) and the Cartesian pendulum, in Python
(:mod:`sip_plants.plants`) and, for the Cartesian pendulum, from Modelica
(:mod:`sip_plants.from_modelica`). Above the physics and the contract, below the catalog."""
