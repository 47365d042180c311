# Decorate the Christmas tree (paper section 6.2): take the ornament by its hanging loop and hang it
# on a branch of the tree beside the table.
task: decorate_christmas_tree
description: take an ornament by its loop and hang it on the tree
demo: ../recordings/decorate_christmas_tree_demo.mcap
target: ../recordings/decorate_christmas_tree_target.mcap
calibration: ../calib/dual_arm.yaml
steps:
  - name: take_loop
    arm: ur5
    contact: 0
    approach: [0, 0, -1]
    pregrasp: 0.06
    gripper_after: close
    moves:
      - {offset: [0, 0, 0.2]}             # lift
      - {offset: [0.2, 0.15, 0.3]}        # to the branch
      - {offset: [0.2, 0.15, 0.27]}       # hook it on
    release: true
    retreat: 0.05
# Checked by `execute --sim physics`. No tree is modelled: the ornament must be taken by its loop
# (the fingers within 1 cm of it: a ball held by its body cannot be hooked on), carried up to the
# branch's height and let go where the branch is (it then drops onto the table).
# The ornament stands loop up on its flat base, as ornaments set out for hanging do.
success:
  - touched_part: {object: ornament, part: loop, arm: ur5, within: 0.01, during: take_loop}
  - lifted: {object: ornament, by: 0.25, arm: ur5}
  - held_by: {arm: ur5, object: ornament, through: [take_loop]}
  - placed: {object: ornament, offset: [0.2, 0.15], tolerance: 0.03, when: release}
