# Point object parts with a pen (paper section 6.2): grasp the pen, then touch the two keypoints the
# demonstrator pointed at with the pen's tip. The demo's pointed object is a screwdriver, the
# target's a pen: a cross-category transfer (back end -> back end, tip -> tip).
task: point_object_parts_with_pen
description: grasp a pen and poke two parts of another object with it
demo: ../recordings/point_object_parts_with_pen_demo.mcap
target: ../recordings/point_object_parts_with_pen_target.mcap
calibration: ../calib/dual_arm.yaml
steps:
  - name: grasp_pen
    arm: ur5
    contact: 0
    approach: [0, 0, -1]
    pregrasp: 0.06
    gripper_after: close
    moves:
      - {offset: [0, 0, 0.12]}
  - name: poke_back
    arm: ur5
    action: poke
    contact: 1
    approach: [0, 0, -1]
    tool: held                            # the pen the arm holds: its far end, turned to point down
    pregrasp: 0.05
    gripper_after: keep
    retreat: 0.05
  - name: poke_tip
    arm: ur5
    action: poke
    contact: 2
    approach: [0, 0, -1]
    tool: held
    pregrasp: 0.05
    gripper_after: keep
    retreat: 0.05
# Checked by `execute --sim physics`: the pen stays in the fingers and its surface reaches both parts.
success:
  - held_by: {arm: ur5, object: pen, through: [poke_back, poke_tip]}
  - touched_part: {object: pointed, part: back_end, tool: pen, within: 0.01, during: poke_back}
  - touched_part: {object: pointed, part: tip, tool: pen, within: 0.01, during: poke_tip}
