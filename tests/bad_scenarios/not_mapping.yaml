# expect: expected a YAML mapping of scenario fields at top level
- just
- a list
