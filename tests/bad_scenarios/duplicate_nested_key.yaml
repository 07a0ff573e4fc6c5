# expect: start: duplicate key
name: case1-rectangle-6robots
description: 'Paper case 1: 6 robots, rectangle (low complexity); the first three
  robots are anchors.'
dimension: 2
bounds:
  x: [0.0, 35.0]
  y: [0.0, 35.0]
obstacles:
- circle_row:
    from: [0, 0]
    to: [0, 35.0]
    count: 70
    radius: 0.75
- circle_row:
    from: [35.0, 0]
    to: [35.0, 35.0]
    count: 70
    radius: 0.75
- circle_row:
    from: [0, 0]
    to: [35.0, 0]
    count: 70
    radius: 0.75
- circle_row:
    from: [0, 35.0]
    to: [35.0, 35.0]
    count: 70
    radius: 0.75
robots:
- name: r0
  start: [3.0, 3.0]
  goal: [26.0, 31.0]
  start: [9.0, 9.0]
  anchor: true
- name: r1
  start: [4.0, 2.0]
  goal: [27.0, 28.0]
  anchor: true
- name: r2
  start: [2.0, 3.0]
  goal: [28.0, 27.0]
  anchor: true
- name: r3
  start: [6.0, 6.0]
  goal: [26.0, 28.0]
  anchor: false
- name: r4
  start: [5.0, 3.0]
  goal: [30.0, 31.0]
  anchor: false
- name: r5
  start: [2.0, 6.0]
  goal: [29.0, 28.0]
  anchor: false
sensing_radius: 8.0
noise: {model: gaussian, sigma: 0.25}
constraints: {e_bound: 0.25, a_bound: null}
robot_radius: 0.2
roadmap: {samples: 850, max_edge: 2.0, neighbors: 9, margin: 0.1}
seed: 0
