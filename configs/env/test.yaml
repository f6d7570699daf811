# Test scenario of Section IV-C: 5x6 field, goals 2 m away at U(0, 90 deg).
defaults:
  - base
  - _self_

scenario: test
obstacles:
  rows: 5
  cols: 6
goal:
  distance: 2.0
  angle_max_deg: 90.0
  level: 2              # evaluation uses the final (smallest) accepting radius
