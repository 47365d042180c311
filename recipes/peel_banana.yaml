# Peel a banana (paper section 6.2): the A1 holds the banana's body where the demonstrator held it,
# the UR5 grasps the stem end where the peel starts and pulls the peel back along the banana.
task: peel_banana
description: dual-arm banana peeling; A1 holds, UR5 peels
demo: ../recordings/peel_banana_demo.mcap
target: ../recordings/peel_banana_target.mcap
calibration: ../calib/dual_arm.yaml
match: {features: auto}
steps:
  - name: hold_base
    arm: a1
    contact: 0            # the demo's first touch: where the banana is held
    approach: [0, 0, -1]  # from above
    pregrasp: 0.08
    gripper_after: close  # and keep holding while the UR5 peels
  - name: peel
    arm: ur5
    contact: 1            # the second touch: the stem end, where peeling starts
    approach: [0, 0, -1]
    pregrasp: 0.08
    gripper_after: close
    moves:
      # each move is relative to the grasp: x along the banana, away from the A1's hold; z up
      - {offset: [0.03, 0, 0], frame: away, away_from: hold_base}                   # pull the stem off
      - {offset: [0.03, 0, 0.04], frame: away, away_from: hold_base}                # lift the peel
      - {offset: [0.03, 0, 0.06], frame: away, away_from: hold_base, rotate_deg: 20}  # and back over the top with a twist
    release: true
    retreat: 0.06
# Checked by `execute --sim physics`. A rigid body cannot be peeled: the physics scene welds the stem
# end on and lets it tear off past 15 N (a banana stem snaps at about 10-20 N); the peel counts when
# the UR5 pulls the stem 4 cm away from the banana's body (torn off: a grasp beside the stem that
# swings the whole banana up does not count) while the A1 keeps the body through the whole pull.
# The first pull runs along the banana, away from the A1's hold: pulled straight up, the banana
# turns in the A1's fingers (their torsional friction gives way at about 5 N there) before it tears.
physics:
  tear: [{object: banana, parts: [stem, stem_end], force: 15.0}]
success:
  - held_by: {arm: a1, object: banana, through: [peel]}
  - moved_part: {object: banana, part: stem, by: 0.04, during: peel}
