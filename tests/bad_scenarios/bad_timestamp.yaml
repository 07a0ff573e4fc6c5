# expect: not valid YAML
name: x
when: 2020-13-45
