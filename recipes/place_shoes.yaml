# Place shoes (paper section 6.2): pick the shoe up by the heel, as the demonstrator did, and set it
# down in its place on the shoe rack area, toes forward.
task: place_shoes
description: pick a shoe up by its heel and place it
demo: ../recordings/place_shoes_demo.mcap
target: ../recordings/place_shoes_target.mcap
calibration: ../calib/dual_arm.yaml
steps:
  - name: pick_heel
    arm: ur5
    contact: 0
    approach: [0, 0, -1]
    pregrasp: 0.08
    gripper_after: close
    moves:
      - {offset: [0, 0, 0.12]}
      - {offset: [-0.06, -0.06, 0.12]}
      - {offset: [-0.06, -0.06, 0.005]}   # set down (5 mm above where it was lifted)
    release: true
    retreat: 0.08
# Checked by `execute --sim physics`: the shoe comes up by the heel and is set down 8.5 cm away.
success:
  - lifted: {object: shoe, by: 0.08, arm: ur5}
  - placed: {object: shoe, offset: [-0.06, -0.06], tolerance: 0.03}
