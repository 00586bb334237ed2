# Encounters from a YAML/JSON file (schema: docs/encounters.md), e.g.
#   python evaluate.py scenario=file scenario.path=conf/encounters/example.yaml
defaults:
  - file_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: file
path: null
