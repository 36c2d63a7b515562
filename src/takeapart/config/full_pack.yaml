# The full pack: the built-in cell with its six module screws switched on (issue 16). The
# screws hold the modules down (lookup table: `held_by`), so every module waits for its own two
# screws; the screw pass looks for them on every detected module (`perception.screw_pass`).
#
# The screws sit on the modules' front flange (y = 0.0 in the pack frame, 3 cm inside the
# module's edge). In the built-in cell they sit at the back (y = 0.24), 5 cm from the tray's
# inner wall; the three-finger tool's fingers reach at least 4.7 cm from its axis at every yaw,
# so with the contact margin (1 cm) no top-down grasp of a back-row screw is free there.
name: dual_ur10e_ev_pack_full

static:
  # boxes: centre and full size; the table top is the plane z = 0
  - {name: table, center: [0.0, 0.0, -0.40], size: [1.40, 1.60, 0.80], color: [0.55, 0.45, 0.35]}
  - {name: pedestal_r1, center: [-0.85, 0.0, -0.40], size: [0.30, 0.30, 0.80], color: [0.3, 0.3, 0.32], mount_for: [r1]}
  - {name: pedestal_r2, center: [0.85, 0.0, -0.40], size: [0.30, 0.30, 0.80], color: [0.3, 0.3, 0.32], mount_for: [r2]}
  - {name: floor, center: [0.0, 0.0, -0.825], size: [4.0, 4.0, 0.05], color: [0.75, 0.75, 0.75]}

robots:
  - name: r1
    model: ur10e
    tool: three_finger_gripper
    base: {xyz: [-0.85, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    home: [3.14159, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    camera:
      name: r1_wrist_camera
      mount: {xyz: [0.0, -0.11, 0.10], rpy: [0.0, 0.0, 0.0]}
      width: 640
      height: 480
    # optional: without it the pose is computed from the pack (camera 1.0 m above the tray's
    # base, 0.22 m from its centre towards the robot's base, looking at the centre: the pose
    # below); `frame: pack` gives camera_position, look_at and up in the pack frame
    observation: {camera_position: [-0.22, 0.0, 1.0], look_at: [0.0, 0.0, 0.0], up: [0.0, 1.0, 0.0]}
  - name: r2
    model: ur10e
    tool: vacuum_gripper
    base: {xyz: [0.85, 0.0, 0.0], rpy: [0.0, 0.0, 3.14159265358979]}
    home: [3.14159, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    camera:
      name: r2_wrist_camera
      mount: {xyz: [0.0, -0.11, 0.10], rpy: [0.0, 0.0, 0.0]}
      width: 640
      height: 480
    observation: {camera_position: [0.22, 0.0, 1.0], look_at: [0.0, 0.0, 0.0], up: [0.0, -1.0, 0.0]}

cameras:
  # the fixed eye-to-hand depth camera that watches the shared workspace (collision avoidance)
  - name: fixed_depth_camera
    position: [0.0, -2.1, 1.7]
    look_at: [0.0, 0.0, 0.35]
    up: [0.0, 0.0, 1.0]
    width: 320
    height: 240
    rate_hz: 10.0

pack:
  name: nissan_env200_section
  # optional `pose: {xyz: [x, y, z], yaw: rad}`: the pack frame in the world; the tray's centre
  # and every component's centre and yaw below are then in the pack frame (default: identity)
  tray: {center: [0.0, 0.0, 0.0], size: [0.90, 0.62, 0.10], wall: 0.02, floor: 0.01, color: [0.25, 0.27, 0.30]}
  components:
    # leaf-cell modules: 0.30 x 0.22 x 0.035 m, lying flat on the tray floor
    - {id: leaf_cell_1, label: leaf_cell, center: [-0.26, 0.12, 0.0275], size: [0.22, 0.30, 0.035], color: [0.72, 0.74, 0.78]}
    - {id: leaf_cell_2, label: leaf_cell, center: [0.0, 0.12, 0.0275], size: [0.22, 0.30, 0.035], color: [0.72, 0.74, 0.78]}
    - {id: leaf_cell_3, label: leaf_cell, center: [0.26, 0.12, 0.0275], size: [0.22, 0.30, 0.035], color: [0.72, 0.74, 0.78]}
    # the busbar that joins the terminals of modules 1 and 2, on the terminal strip
    - {id: busbar_1, label: busbar, center: [-0.13, -0.085, 0.014], size: [0.14, 0.03, 0.008], color: [0.85, 0.55, 0.20]}
    - {id: cable_1, label: cable, center: [0.02, -0.19, 0.02], size: [0.30, 0.022, 0.022], yaw: 0.15, color: [0.90, 0.35, 0.05]}
    - {id: service_plug_1, label: service_plug, center: [0.30, -0.18, 0.04], size: [0.07, 0.05, 0.06], color: [0.10, 0.45, 0.85]}
    # the screws that hold the modules down, two per module, on its front flange
    - {id: screw_1, label: screw, center: [-0.34, 0.0, 0.049], size: [0.012, 0.012, 0.008], color: [0.6, 0.6, 0.6]}
    - {id: screw_2, label: screw, center: [-0.18, 0.0, 0.049], size: [0.012, 0.012, 0.008], color: [0.6, 0.6, 0.6]}
    - {id: screw_3, label: screw, center: [-0.08, 0.0, 0.049], size: [0.012, 0.012, 0.008], color: [0.6, 0.6, 0.6]}
    - {id: screw_4, label: screw, center: [0.08, 0.0, 0.049], size: [0.012, 0.012, 0.008], color: [0.6, 0.6, 0.6]}
    - {id: screw_5, label: screw, center: [0.18, 0.0, 0.049], size: [0.012, 0.012, 0.008], color: [0.6, 0.6, 0.6]}
    - {id: screw_6, label: screw, center: [0.34, 0.0, 0.049], size: [0.012, 0.012, 0.008], color: [0.6, 0.6, 0.6]}

dropoffs:
  # one place per component class: parts are set down in slots inside the area (centre, size
  # along x and y, optional `yaw` of the area's axes, default 0)
  - {label: leaf_cell, center: [0.29, -0.575, 0.0], size: [0.80, 0.45]}
  - {label: busbar, center: [-0.50, -0.55, 0.0], size: [0.20, 0.20]}
  - {label: cable, center: [-0.50, 0.55, 0.0], size: [0.20, 0.36]}
  - {label: service_plug, center: [-0.25, -0.62, 0.0], size: [0.20, 0.20]}
  # the screws' area is larger than the built-in cell's: the fingers reach 6 cm round a screw,
  # so screws are set down 11 cm apart (`sphere_scene.set_down_gap_m` with the tool)
  - {label: screw, center: [-0.22, 0.60, 0.0], size: [0.30, 0.30]}

perception:
  screw_pass: true
