# Training scenario of Section IV-A: 3x3 field, goals 1.5 m away at U(0, 60 deg).
defaults:
  - base
  - _self_

scenario: train
goal:
  level: 2              # fictitious play starts from the pretrained C1, which finished its curriculum
