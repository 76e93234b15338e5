# The most accurate settings measured (docs/accuracy.md, configuration D): everything of the
# shipped imumocap.yaml, plus
#  - the forward bow in the calibration wizard (attention, T-pose, bow, attention: 16 s), so the
#    pelvis gets its own heading. Needed when the sensors' headings are independent (sensors
#    without a magnetometer, or not switched on with their x-axes parallel);
#  - the rolling-foot contact, so the avatar covers the distance actually walked.
# Use it with:  imumocap --config config/accurate.yaml   (or copy the keys into your own file).
# A CSV stream without calibration events then needs --calibration-times A,T,BOW,A2.
schema_version: 1

calibration:
  use_bow: true

solver:
  contact: rocker
