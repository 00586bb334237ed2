# Bend evaluation set (docs/beyond_paper.md): the encounter file conf/encounters/bend.yaml
# (obstacles on circles and waypoint bends; relative to the directory the command starts in).
defaults:
  - file_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: file
path: conf/encounters/bend.yaml
