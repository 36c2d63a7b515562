# The expert-encoded lookup table: the paper's Table I (Stage 2, "Priority-based Sorting").
#
#   priority  component       required tool
#   1         screws          3F gripper
#   2         battery module  vacuum gripper   (the paper's "leaf cell": class leaf_cell)
#   3         service plug    3F gripper
#   4         busbar          3F gripper
#   5         cable           3F gripper
#
# priority: smaller = earlier. Equal priorities form one level that only `after` orders.
# after:    classes whose every instance must be completed first (precedence); only classes
#           with an equal or smaller priority number; no cycles. The paper's own example of a
#           logical ordering is "screws before the battery module".
# held_by:  object-level precedence: {class, within_m}: only the instances of that class whose
#           plan-view footprint lies within within_m of this instance's footprint are completed
#           first ("the screws of module k before module k"); refines `after` for that class.
#           Same rules as `after`. Resolution on what perception sees: tasks/precedence.py.
# safety:   a note for operators and reports.
# A new class is a new row. Schema and semantics: src/takeapart/tasks/lookup.py.

classes:
  - class: screw
    priority: 1
    tool: three_finger_gripper
    safety: "Fasteners first: the module must be free before it is lifted."
  - class: leaf_cell
    priority: 2
    tool: vacuum_gripper
    after: [screw]
    held_by: [{class: screw, within_m: 0.0}]
    safety: "Battery module: lift flat with the vacuum gripper; never drop or pierce."
  - class: service_plug
    priority: 3
    tool: three_finger_gripper
    safety: "High-voltage interlock: pull straight out."
  - class: busbar
    priority: 4
    tool: three_finger_gripper
    # the fingers close across the bar; a module within 5 cm of it leaves them no room
    held_by: [{class: leaf_cell, within_m: 0.05}]
    safety: "Conductive part: keep clear of other terminals while carrying."
  - class: cable
    priority: 5
    tool: three_finger_gripper
    safety: "Lift by the connector, not by the wire."

# Release of tasks to robots working at once (src/takeapart/tasks/policy.py).
# sequential + priority_gates: true is the paper's behaviour: one robot at a time, strictly in
# table order. concurrent lets robots work at once where precedence allows; with
# priority_gates: false only `after` gates across robots.
release:
  concurrency: sequential
  priority_gates: true
