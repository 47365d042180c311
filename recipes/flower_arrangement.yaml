# Flower arrangement (paper section 6.2): grasp the flower by its stem where the demonstrator did,
# lift it and carry it over the vase, lower it in, let go.
task: flower_arrangement
description: grasp a flower by the stem and put it into a vase
demo: ../recordings/flower_arrangement_demo.mcap
target: ../recordings/flower_arrangement_target.mcap
calibration: ../calib/dual_arm.yaml
steps:
  - name: grasp_stem
    arm: ur5
    contact: 0
    approach: [0, 0, -1]
    pregrasp: 0.08
    gripper_after: close
    moves:
      - {offset: [0, 0, 0.15]}            # lift clear of the table
      - {offset: [0.18, 0.12, 0.2]}       # over the vase
      - {offset: [0.18, 0.12, 0.12]}      # down into it
    release: true
    retreat: 0.08
# Checked by `execute --sim physics`. No vase is modelled: the flower must come up by its stem, be
# carried over to where the vase stands and be let go there (it then lies on the table below).
success:
  - lifted: {object: flower, by: 0.15, arm: ur5}
  - placed: {object: flower, offset: [0.18, 0.12], tolerance: 0.03, when: release}
