name: case3-adversarial1-8robots
description: 'Paper case 3: 8 robots, adversarial1 (high complexity); the first three
  robots are anchors.'
dimension: 2
bounds:
  x: [0.0, 35.0]
  y: [0.0, 35.0]
obstacles:
- circle_row:
    from: [0, 0]
    to: [0, 35.0]
    count: 65
    radius: 0.75
- circle_row:
    from: [35.0, 0]
    to: [35.0, 35.0]
    count: 65
    radius: 0.75
- circle_row:
    from: [0, 0]
    to: [35.0, 0]
    count: 65
    radius: 0.75
- circle_row:
    from: [0, 35.0]
    to: [35.0, 35.0]
    count: 65
    radius: 0.75
- circle_row:
    from: [11.666666666666666, 0]
    to: [11.666666666666666, 28]
    count: 65
    radius: 0.75
- circle_row:
    from: [23.333333333333332, 7]
    to: [23.333333333333332, 35.0]
    count: 65
    radius: 0.75
robots:
- name: r0
  start: [2.0, 2.0]
  goal: [26.0, 27.0]
  anchor: true
- name: r1
  start: [2.0, 4.0]
  goal: [26.0, 29.0]
  anchor: true
- name: r2
  start: [4.0, 2.0]
  goal: [28.0, 27.0]
  anchor: true
- name: r3
  start: [4.0, 4.0]
  goal: [28.0, 29.0]
  anchor: false
- name: r4
  start: [6.0, 4.0]
  goal: [30.0, 29.0]
  anchor: false
- name: r5
  start: [6.0, 6.0]
  goal: [30.0, 31.0]
  anchor: false
- name: r6
  start: [8.0, 6.0]
  goal: [32.0, 31.0]
  anchor: false
- name: r7
  start: [8.0, 8.0]
  goal: [32.0, 33.0]
  anchor: false
sensing_radius: 8.0
noise: {model: gaussian, sigma: 0.25}
constraints: {e_bound: 0.25, a_bound: null}
robot_radius: 0.2
roadmap: {samples: 850, max_edge: 2.0, neighbors: 9, margin: 0.1}
seed: 0
