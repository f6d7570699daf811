# C1 alone: the obstacle-free PPOC-CPG.
defaults:
  - contact_aware
  - _self_

name: ppoc_cpg
