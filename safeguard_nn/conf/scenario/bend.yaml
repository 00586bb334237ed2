# Bend evaluation set (docs/beyond_paper.md): the encounter file conf/encounters/bend.yaml
# (obstacles on circles and waypoint bends; relative to the directory the command starts in).
name: file
path: conf/encounters/bend.yaml
