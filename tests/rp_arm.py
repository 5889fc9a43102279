"""A tiny RP arm as URDF text, shared by the tests of units, the singular watch, joint-limit
crossings and the design bounds: a continuous joint about z, then a prismatic joint along x
0.5 m out (travel ``-travel .. travel`` m) carrying a 2 kg body. In the plane,
J = [[-(0.5 + d) s, c], [(0.5 + d) c, s]] and det J = -(0.5 + d) [m]."""


def rp_urdf(travel: float) -> str:
    """The RP arm's URDF with the slide's limits at -travel and travel [m]."""
    return f"""<?xml version="1.0"?>
<robot name="rp">
  <link name="base"/>
  <joint name="turn" type="continuous">
    <parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
  </joint>
  <link name="arm">
    <inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="arm"/><child link="slider"/><origin xyz="0.5 0 0"/><axis xyz="1 0 0"/>
    <limit lower="{-travel:g}" upper="{travel:g}" effort="1" velocity="1"/>
  </joint>
  <link name="slider">
    <inertial><mass value="2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
</robot>
"""
