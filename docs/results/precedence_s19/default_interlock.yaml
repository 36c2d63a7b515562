name: hv_interlock
static:
- name: table
  center:
  - 0.0
  - 0.0
  - -0.4
  size:
  - 1.4
  - 1.6
  - 0.8
  color:
  - 0.55
  - 0.45
  - 0.35
- name: pedestal_r1
  center:
  - -0.85
  - 0.0
  - -0.4
  size:
  - 0.3
  - 0.3
  - 0.8
  color:
  - 0.3
  - 0.3
  - 0.32
  mount_for:
  - r1
- name: pedestal_r2
  center:
  - 0.85
  - 0.0
  - -0.4
  size:
  - 0.3
  - 0.3
  - 0.8
  color:
  - 0.3
  - 0.3
  - 0.32
  mount_for:
  - r2
- name: floor
  center:
  - 0.0
  - 0.0
  - -0.825
  size:
  - 4.0
  - 4.0
  - 0.05
  color:
  - 0.75
  - 0.75
  - 0.75
robots:
- name: r1
  model: ur10e
  tool: three_finger_gripper
  base:
    xyz:
    - -0.85
    - 0.0
    - 0.0
    rpy:
    - 0.0
    - 0.0
    - 0.0
  home:
  - 3.14159
  - -1.5708
  - 1.5708
  - -1.5708
  - -1.5708
  - 0.0
  camera:
    name: r1_wrist_camera
    mount:
      xyz:
      - 0.0
      - -0.11
      - 0.1
      rpy:
      - 0.0
      - 0.0
      - 0.0
    width: 640
    height: 480
  observation:
    camera_position:
    - -0.22
    - 0.0
    - 1.0
    look_at:
    - 0.0
    - 0.0
    - 0.0
    up:
    - 0.0
    - 1.0
    - 0.0
- name: r2
  model: ur10e
  tool: vacuum_gripper
  base:
    xyz:
    - 0.85
    - 0.0
    - 0.0
    rpy:
    - 0.0
    - 0.0
    - 3.14159265358979
  home:
  - 3.14159
  - -1.5708
  - 1.5708
  - -1.5708
  - -1.5708
  - 0.0
  camera:
    name: r2_wrist_camera
    mount:
      xyz:
      - 0.0
      - -0.11
      - 0.1
      rpy:
      - 0.0
      - 0.0
      - 0.0
    width: 640
    height: 480
  observation:
    camera_position:
    - 0.22
    - 0.0
    - 1.0
    look_at:
    - 0.0
    - 0.0
    - 0.0
    up:
    - 0.0
    - -1.0
    - 0.0
cameras:
- name: fixed_depth_camera
  position:
  - 0.0
  - -2.1
  - 1.7
  look_at:
  - 0.0
  - 0.0
  - 0.35
  up:
  - 0.0
  - 0.0
  - 1.0
  width: 320
  height: 240
  rate_hz: 10.0
pack:
  name: nissan_env200_section
  tray:
    center:
    - 0.0
    - 0.0
    - 0.0
    size:
    - 0.9
    - 0.62
    - 0.1
    wall: 0.02
    floor: 0.01
    color:
    - 0.25
    - 0.27
    - 0.3
  components:
  - id: leaf_cell_1
    label: leaf_cell
    center:
    - -0.26
    - 0.12
    - 0.0275
    size:
    - 0.22
    - 0.3
    - 0.035
    color:
    - 0.72
    - 0.74
    - 0.78
  - id: leaf_cell_2
    label: leaf_cell
    center:
    - 0.0
    - 0.12
    - 0.0275
    size:
    - 0.22
    - 0.3
    - 0.035
    color:
    - 0.72
    - 0.74
    - 0.78
  - id: leaf_cell_3
    label: leaf_cell
    center:
    - 0.26
    - 0.12
    - 0.0275
    size:
    - 0.22
    - 0.3
    - 0.035
    color:
    - 0.72
    - 0.74
    - 0.78
  - id: busbar_1
    label: busbar
    center:
    - -0.13
    - -0.085
    - 0.014
    size:
    - 0.14
    - 0.03
    - 0.008
    color:
    - 0.85
    - 0.55
    - 0.2
  - id: cable_1
    label: cable
    center:
    - 0.02
    - -0.19
    - 0.02
    size:
    - 0.3
    - 0.022
    - 0.022
    yaw: 0.15
    color:
    - 0.9
    - 0.35
    - 0.05
  - id: service_plug_1
    label: service_plug
    center:
    - 0.3
    - -0.18
    - 0.04
    size:
    - 0.07
    - 0.05
    - 0.06
    color:
    - 0.1
    - 0.45
    - 0.85
  - id: screw_1
    label: screw
    center:
    - -0.34
    - 0.24
    - 0.049
    size:
    - 0.012
    - 0.012
    - 0.008
    enabled: false
    color:
    - 0.6
    - 0.6
    - 0.6
  - id: screw_2
    label: screw
    center:
    - -0.18
    - 0.24
    - 0.049
    size:
    - 0.012
    - 0.012
    - 0.008
    enabled: false
    color:
    - 0.6
    - 0.6
    - 0.6
  - id: screw_3
    label: screw
    center:
    - -0.08
    - 0.24
    - 0.049
    size:
    - 0.012
    - 0.012
    - 0.008
    enabled: false
    color:
    - 0.6
    - 0.6
    - 0.6
  - id: screw_4
    label: screw
    center:
    - 0.08
    - 0.24
    - 0.049
    size:
    - 0.012
    - 0.012
    - 0.008
    enabled: false
    color:
    - 0.6
    - 0.6
    - 0.6
  - id: screw_5
    label: screw
    center:
    - 0.18
    - 0.24
    - 0.049
    size:
    - 0.012
    - 0.012
    - 0.008
    enabled: false
    color:
    - 0.6
    - 0.6
    - 0.6
  - id: screw_6
    label: screw
    center:
    - 0.34
    - 0.24
    - 0.049
    size:
    - 0.012
    - 0.012
    - 0.008
    enabled: false
    color:
    - 0.6
    - 0.6
    - 0.6
dropoffs:
- label: leaf_cell
  center:
  - 0.29
  - -0.575
  - 0.0
  size:
  - 0.8
  - 0.45
- label: busbar
  center:
  - -0.5
  - -0.55
  - 0.0
  size:
  - 0.2
  - 0.2
- label: cable
  center:
  - -0.5
  - 0.55
  - 0.0
  size:
  - 0.2
  - 0.36
- label: service_plug
  center:
  - -0.25
  - -0.62
  - 0.0
  size:
  - 0.2
  - 0.2
- label: screw
  center:
  - -0.25
  - 0.62
  - 0.0
  size:
  - 0.15
  - 0.15
precedence:
- first: service_plug_1
  then:
  - leaf_cell_1
  - leaf_cell_2
  - leaf_cell_3
  - busbar_1
  - cable_1
