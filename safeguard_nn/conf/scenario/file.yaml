# Encounters from a YAML/JSON file (schema: docs/encounters.md), e.g.
#   python evaluate.py scenario=file scenario.path=conf/encounters/example.yaml
name: file
path: null
