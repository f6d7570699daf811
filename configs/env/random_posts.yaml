# Beyond the paper: 12 posts at random in a 0.8 x 0.8 m field centred on the path, every two at least 0.08 m
# apart (surface to surface, the grid's gap), goals as in training. Use it for a role: scenarios.train=random_posts
# (fictitious play, the single players) or scenarios.test=random_posts (evaluation).
defaults:
  - train
  - _self_

scenario: random_posts
obstacles:
  layout: random_posts
  count: 12
  min_gap: 0.08
  extent: [0.8, 0.8]
  noise_std: 0.0        # the draw is random already; the grid's coordinate noise would eat into min_gap
