# A random cell: takeapart cell --random 1792112356 (takeapart.random_cell).
# World frame: origin at the centre of the table top, z up. Metres and radians.
name: random_cell
static:
- name: table
  center: [0.0, 0.0, -0.4]
  size: [1.4421, 1.6, 0.8]
  color: [0.55, 0.45, 0.35]
- name: pedestal_r1
  center: [-0.871, 0.0, -0.4]
  size: [0.3, 0.3, 0.8]
  color: [0.3, 0.3, 0.32]
  mount_for: [r1]
- name: pedestal_r2
  center: [0.871, 0.0, -0.4]
  size: [0.3, 0.3, 0.8]
  color: [0.3, 0.3, 0.32]
  mount_for: [r2]
- name: pedestal_r3
  center: [-0.1768, -0.95, -0.4]
  size: [0.3, 0.3, 0.8]
  color: [0.3, 0.3, 0.32]
  mount_for: [r3]
- name: floor
  center: [0.0, 0.0, -0.825]
  size: [3.7421, 3.7421, 0.05]
  color: [0.75, 0.75, 0.75]
robots:
- name: r1
  model: ur10e
  tool: vacuum_gripper
  base:
    xyz: [-0.871, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.1191]
  home: [3.1416, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
  camera:
    name: r1_wrist_camera
    mount:
      xyz: [0.0, -0.11, 0.1]
      rpy: [0.0, 0.0, 0.0]
    width: 640
    height: 480
- name: r2
  model: ur10e
  tool: three_finger_gripper
  base:
    xyz: [0.871, 0.0, 0.0]
    rpy: [0.0, 0.0, -2.8744]
  home: [3.1416, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
  camera:
    name: r2_wrist_camera
    mount:
      xyz: [0.0, -0.11, 0.1]
      rpy: [0.0, 0.0, 0.0]
    width: 640
    height: 480
- name: r3
  model: ur10e
  tool: three_finger_gripper
  base:
    xyz: [-0.1768, -0.95, 0.0]
    rpy: [0.0, 0.0, 2.0218]
  home: [3.1416, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
  camera:
    name: r3_wrist_camera
    mount:
      xyz: [0.0, -0.11, 0.1]
      rpy: [0.0, 0.0, 0.0]
    width: 640
    height: 480
cameras:
- name: fixed_depth_camera
  position: [0.0, 2.2, 1.8]
  look_at: [0.0, 0.0, 0.35]
  up: [0.0, 0.0, 1.0]
  width: 320
  height: 240
  rate_hz: 10.0
pack:
  name: random_pack
  tray:
    center: [0.0, 0.0, 0.0]
    size: [0.64, 0.62, 0.1]
    wall: 0.02
    floor: 0.01
    color: [0.25, 0.27, 0.3]
  components:
  - id: leaf_cell_1
    label: leaf_cell
    center: [-0.13, 0.12, 0.0275]
    size: [0.22, 0.3, 0.035]
    color: [0.72, 0.74, 0.78]
  - id: leaf_cell_2
    label: leaf_cell
    center: [0.13, 0.12, 0.0275]
    size: [0.22, 0.3, 0.035]
    color: [0.72, 0.74, 0.78]
  - id: service_plug_1
    label: service_plug
    size: [0.07, 0.05, 0.06]
    color: [0.1, 0.45, 0.85]
    center: [-0.0142, -0.18, 0.04]
  - id: service_plug_2
    label: service_plug
    size: [0.07, 0.05, 0.06]
    color: [0.1, 0.45, 0.85]
    center: [0.2234, -0.18, 0.04]
  - id: screw_1
    label: screw
    center: [-0.21, 0.24, 0.049]
    size: [0.012, 0.012, 0.008]
    enabled: false
    color: [0.6, 0.6, 0.6]
  - id: screw_2
    label: screw
    center: [-0.05, 0.24, 0.049]
    size: [0.012, 0.012, 0.008]
    enabled: false
    color: [0.6, 0.6, 0.6]
  - id: screw_3
    label: screw
    center: [0.21, 0.24, 0.049]
    size: [0.012, 0.012, 0.008]
    enabled: false
    color: [0.6, 0.6, 0.6]
  pose:
    xyz: [0.1374, 0.2125, 0.0]
    yaw: -0.3064
dropoffs:
- label: leaf_cell
  center: [-0.171, -0.45, 0.0]
  size: [0.35, 0.8164]
  yaw: 1.5708
- label: service_plug
  center: [0.479, 0.65, 0.0]
  size: [0.12, 0.3589]
  yaw: 1.5708
- label: screw
  center: [-0.571, 0.1, 0.0]
  size: [0.062, 0.3933]
  yaw: 0.0
