# imumocap configuration. Every key is optional except schema_version; a missing key takes the
# built-in default shown here. Units: metres, seconds, hertz; degrees only in keys ending in _deg.
# Check a file with: imumocap config FILE
schema_version: 1

# Sensor channel of each bone. The paper pins channel 13 to the pelvis; every bone needs its own.
channels:
  pelvis: 13
  torso: 14
  upper_arm_l: 15
  upper_arm_r: 16
  forearm_l: 17
  forearm_r: 18
  thigh_l: 19
  thigh_r: 20
  shin_l: 21
  shin_r: 22

# The player's body. Segment lengths derive from the height (see docs/skeleton.md).
body:
  height_m: 1.75

calibration:
  countdown_s: 4.0          # paper IV.E: 4 s countdowns
  use_bow: false            # add a forward bow so the pelvis gets its own heading
  min_rotation_deg: 10.0    # a bone that turned less than this between poses is reported
  # Each bone's intended rotation from attention into the modified T-pose, as a rotation vector
  # in the world frame (X right, Y toward the screen, Z up), degrees.
  tpose_rotvec_deg:
    pelvis: [0.0, 0.0, 0.0]
    torso: [0.0, -15.0, 0.0]        # leaning 15 degrees to the player's left
    upper_arm_l: [0.0, 90.0, 0.0]   # arms straight out to the sides
    upper_arm_r: [0.0, -90.0, 0.0]
    forearm_l: [0.0, 90.0, 0.0]
    forearm_r: [0.0, -90.0, 0.0]
    thigh_l: [0.0, 25.0, 0.0]       # legs apart 25 degrees each
    thigh_r: [0.0, -25.0, 0.0]
    shin_l: [0.0, 25.0, 0.0]
    shin_r: [0.0, -25.0, 0.0]
  bow_rotvec_deg:
    pelvis: [-30.0, 0.0, 0.0]       # bend about 30 degrees at the hips
    torso: [-30.0, 0.0, 0.0]

smoothing:
  method: none              # none | blend (paper V) | one_euro
  blend_alpha: 0.5
  min_cutoff_hz: 1.0
  beta: 0.3
  d_cutoff_hz: 1.0
  per_bone: {}

solver:
  planted_epsilon_m: 0.0005 # paper IV.F.2: 0.0005 units
  pullback_fraction: 0.5    # paper: half-way back to the floor each frame

sensors:
  source: demo              # demo (built-in performer, no hardware) | ports
  stale_after_s: 0.25
  ports: []
  # Example: a Yost 3-Space dongle with ten paired sensors on logical ids 0-9.
  # ports:
  #   - url: /dev/ttyACM0
  #     protocol: yost2
  #     ids_to_channels: {0: 13, 1: 14, 2: 15, 3: 16, 4: 17, 5: 18, 6: 19, 7: 20, 8: 21, 9: 22}

game:
  straight_dot: 0.95        # paper IV.G
  aimed_dot: 0.975          # paper IV.G
  respawn_s: 2.0
  moving_after_hits: 3

render:
  width: 1280
  height: 720
  vsync: true
  samples: 4
  camera: third_person      # third_person | first_person | orbit
