<?xml version="1.0"?>
<!-- Shadow Dexterous Hand (E-series, right), written for shadowmap from the
     published kinematics (joint origins, axes, limits). Geometry is primitive:
     capsules for phalanges with the commonly used radii, boxes and cylinders
     for palm, wrist and a forearm stub, so it renders and collides without
     mesh files. Frames: forearm at the origin, fingers along +z, palm facing -y. -->
<robot name="shadow_hand_right">
  <link name="forearm">
    <visual>
      <origin xyz="0 0 0.155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.09"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.09"/></geometry>
    </collision>
  </link>
  <link name="wrist">
    <visual>
      <origin xyz="0 0 0.012" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.02" length="0.056"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.012" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.02" length="0.056"/></geometry>
    </collision>
  </link>
  <link name="palm">
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.084 0.024 0.082"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.084 0.024 0.082"/></geometry>
    </collision>
  </link>
  <joint name="WRJ2" type="revolute">
    <parent link="forearm"/>
    <child link="wrist"/>
    <origin xyz="0 -0.010 0.21301" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.523599" upper="0.174533" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="WRJ1" type="revolute">
    <parent link="wrist"/>
    <child link="palm"/>
    <origin xyz="0 0 0.034" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.698132" upper="0.488692" effort="2.0" velocity="2.0"/>
  </joint>
  <link name="ffknuckle"/>
  <link name="ffproximal">
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </collision>
  </link>
  <link name="ffmiddle">
    <visual>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </collision>
  </link>
  <link name="ffdistal">
    <visual>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </collision>
  </link>
  <link name="fftip"/>
  <joint name="FFJ4" type="revolute">
    <parent link="palm"/>
    <child link="ffknuckle"/>
    <origin xyz="0.033 0 0.095" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.349066" upper="0.349066" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="FFJ3" type="revolute">
    <parent link="ffknuckle"/>
    <child link="ffproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="FFJ2" type="revolute">
    <parent link="ffproximal"/>
    <child link="ffmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="FFJ1" type="revolute">
    <parent link="ffmiddle"/>
    <child link="ffdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="FFtip" type="fixed">
    <parent link="ffdistal"/>
    <child link="fftip"/>
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
  </joint>
  <link name="mfknuckle"/>
  <link name="mfproximal">
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </collision>
  </link>
  <link name="mfmiddle">
    <visual>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </collision>
  </link>
  <link name="mfdistal">
    <visual>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </collision>
  </link>
  <link name="mftip"/>
  <joint name="MFJ4" type="revolute">
    <parent link="palm"/>
    <child link="mfknuckle"/>
    <origin xyz="0.011 0 0.099" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.349066" upper="0.349066" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="MFJ3" type="revolute">
    <parent link="mfknuckle"/>
    <child link="mfproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="MFJ2" type="revolute">
    <parent link="mfproximal"/>
    <child link="mfmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="MFJ1" type="revolute">
    <parent link="mfmiddle"/>
    <child link="mfdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="MFtip" type="fixed">
    <parent link="mfdistal"/>
    <child link="mftip"/>
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
  </joint>
  <link name="rfknuckle"/>
  <link name="rfproximal">
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </collision>
  </link>
  <link name="rfmiddle">
    <visual>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </collision>
  </link>
  <link name="rfdistal">
    <visual>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </collision>
  </link>
  <link name="rftip"/>
  <joint name="RFJ4" type="revolute">
    <parent link="palm"/>
    <child link="rfknuckle"/>
    <origin xyz="-0.011 0 0.095" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349066" upper="0.349066" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="RFJ3" type="revolute">
    <parent link="rfknuckle"/>
    <child link="rfproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="RFJ2" type="revolute">
    <parent link="rfproximal"/>
    <child link="rfmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="RFJ1" type="revolute">
    <parent link="rfmiddle"/>
    <child link="rfdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="RFtip" type="fixed">
    <parent link="rfdistal"/>
    <child link="rftip"/>
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
  </joint>
  <link name="lfmetacarpal">
    <visual>
      <origin xyz="0.027 0 0.0189" rpy="0 0.9599 0"/>
      <geometry><capsule radius="0.011" length="0.045"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.027 0 0.0189" rpy="0 0.9599 0"/>
      <geometry><capsule radius="0.011" length="0.045"/></geometry>
    </collision>
  </link>
  <joint name="LFJ5" type="revolute">
    <parent link="palm"/>
    <child link="lfmetacarpal"/>
    <origin xyz="-0.033 0 0.02071" rpy="0 -0.9599 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.785398" effort="2.0" velocity="2.0"/>
  </joint>
  <link name="lfknuckle"/>
  <link name="lfproximal">
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><capsule radius="0.01" length="0.045"/></geometry>
    </collision>
  </link>
  <link name="lfmiddle">
    <visual>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><capsule radius="0.00805" length="0.025"/></geometry>
    </collision>
  </link>
  <link name="lfdistal">
    <visual>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><capsule radius="0.00705" length="0.024"/></geometry>
    </collision>
  </link>
  <link name="lftip"/>
  <joint name="LFJ4" type="revolute">
    <parent link="lfmetacarpal"/>
    <child link="lfknuckle"/>
    <origin xyz="0.05397275 0 0.03779463" rpy="0 0.9599 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349066" upper="0.349066" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="LFJ3" type="revolute">
    <parent link="lfknuckle"/>
    <child link="lfproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="LFJ2" type="revolute">
    <parent link="lfproximal"/>
    <child link="lfmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="LFJ1" type="revolute">
    <parent link="lfmiddle"/>
    <child link="lfdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="LFtip" type="fixed">
    <parent link="lfdistal"/>
    <child link="lftip"/>
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
  </joint>
  <link name="thbase"/>
  <link name="thproximal">
    <visual>
      <origin xyz="0 0 0.019" rpy="0 0 0"/>
      <geometry><capsule radius="0.013" length="0.038"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.019" rpy="0 0 0"/>
      <geometry><capsule radius="0.013" length="0.038"/></geometry>
    </collision>
  </link>
  <link name="thhub"/>
  <link name="thmiddle">
    <visual>
      <origin xyz="0 0 0.016" rpy="0 0 0"/>
      <geometry><capsule radius="0.011" length="0.032"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.016" rpy="0 0 0"/>
      <geometry><capsule radius="0.011" length="0.032"/></geometry>
    </collision>
  </link>
  <link name="thdistal">
    <visual>
      <origin xyz="0 0 0.013" rpy="0 0 0"/>
      <geometry><capsule radius="0.00918" length="0.026"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.013" rpy="0 0 0"/>
      <geometry><capsule radius="0.00918" length="0.026"/></geometry>
    </collision>
  </link>
  <link name="thtip"/>
  <joint name="THJ5" type="revolute">
    <parent link="palm"/>
    <child link="thbase"/>
    <origin xyz="0.034 -0.00858 0.029" rpy="-0.785398 0 -1.570796"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.047198" upper="1.047198" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="THJ4" type="revolute">
    <parent link="thbase"/>
    <child link="thproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.22173" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="THJ3" type="revolute">
    <parent link="thproximal"/>
    <child link="thhub"/>
    <origin xyz="0 0 0.038" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.20944" upper="0.20944" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="THJ2" type="revolute">
    <parent link="thhub"/>
    <child link="thmiddle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.698132" upper="0.698132" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="THJ1" type="revolute">
    <parent link="thmiddle"/>
    <child link="thdistal"/>
    <origin xyz="0 0 0.032" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>
  <joint name="THtip" type="fixed">
    <parent link="thdistal"/>
    <child link="thtip"/>
    <origin xyz="0 0 0.0275" rpy="0 0 0"/>
  </joint>
</robot>
