# Pull out the carrot (paper section 6.2): pick up the kettle by its handle, tip it over the carrot
# to water it, put it back; then take the carrot by its leaves and pull it out.
task: pull_out_carrot
description: water the carrot with the kettle, then pull the carrot out by its leaves
demo: ../recordings/pull_out_carrot_demo.mcap
target: ../recordings/pull_out_carrot_target.mcap
calibration: ../calib/dual_arm.yaml
steps:
  - name: water
    arm: ur5
    contact: 0                            # the kettle's handle
    target_object: auto                   # the scanned object closest in length to the kettle template
    approach: [0, 0, -1]
    pregrasp: 0.06
    gripper_after: close
    moves:
      - {offset: [0, 0, 0.1]}
      - {offset: [0.08, -0.04, 0.12], rotate_deg: 25}   # over the carrot, tipped
      - {offset: [0, 0, 0.1]}
      - {offset: [0, 0, 0.005]}          # back down where it stood
    release: true
    retreat: 0.06
  - name: pull
    arm: ur5
    contact: 1                            # the carrot's leaves
    approach: [0, 0, -1]
    pregrasp: 0.06
    gripper_after: close
    moves:
      - {offset: [0, 0, 0.15]}            # pull it out, straight up
    release: false
# Checked by `execute --sim physics`. The carrot lies on the table (no soil is modelled): pulling it out
# is lifting it 12 cm by its leaves; the kettle is lifted by its handle, tipped and set back down.
success:
  - lifted: {object: kettle, by: 0.08, arm: ur5}
  - placed: {object: kettle, offset: [0.0, 0.0], tolerance: 0.03}
  - moved_part: {object: carrot, part: leaves, by: 0.12, during: pull}
  - held_by: {arm: ur5, object: carrot, through: [pull], fraction: 0.6}
