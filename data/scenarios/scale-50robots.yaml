name: scale-50robots
description: 'Scaling benchmark: 50 robots in an S-corridor world of side 55.3 m (case-5
  density); every seventh robot is an anchor.'
dimension: 2
bounds:
  x: [0.0, 55.3]
  y: [0.0, 55.3]
obstacles:
- circle_row:
    from: [0, 0]
    to: [0, 55.3]
    count: 103
    radius: 0.75
- circle_row:
    from: [55.3, 0]
    to: [55.3, 55.3]
    count: 103
    radius: 0.75
- circle_row:
    from: [0, 0]
    to: [55.3, 0]
    count: 103
    radius: 0.75
- circle_row:
    from: [0, 55.3]
    to: [55.3, 55.3]
    count: 103
    radius: 0.75
- circle_row:
    from: [18.433333333333334, 0]
    to: [18.433333333333334, 44.24]
    count: 103
    radius: 0.75
- circle_row:
    from: [36.86666666666667, 11.06]
    to: [36.86666666666667, 55.3]
    count: 103
    radius: 0.75
robots:
- name: r0
  start: [2.0, 2.0]
  goal: [39.3, 53.3]
  anchor: true
- name: r1
  start: [4.0, 2.0]
  goal: [41.3, 53.3]
  anchor: false
- name: r2
  start: [6.0, 2.0]
  goal: [43.3, 53.3]
  anchor: false
- name: r3
  start: [8.0, 2.0]
  goal: [45.3, 53.3]
  anchor: false
- name: r4
  start: [10.0, 2.0]
  goal: [47.3, 53.3]
  anchor: false
- name: r5
  start: [12.0, 2.0]
  goal: [49.3, 53.3]
  anchor: false
- name: r6
  start: [14.0, 2.0]
  goal: [51.3, 53.3]
  anchor: false
- name: r7
  start: [16.0, 2.0]
  goal: [53.3, 53.3]
  anchor: true
- name: r8
  start: [2.0, 4.0]
  goal: [39.3, 51.3]
  anchor: false
- name: r9
  start: [4.0, 4.0]
  goal: [41.3, 51.3]
  anchor: false
- name: r10
  start: [6.0, 4.0]
  goal: [43.3, 51.3]
  anchor: false
- name: r11
  start: [8.0, 4.0]
  goal: [45.3, 51.3]
  anchor: false
- name: r12
  start: [10.0, 4.0]
  goal: [47.3, 51.3]
  anchor: false
- name: r13
  start: [12.0, 4.0]
  goal: [49.3, 51.3]
  anchor: false
- name: r14
  start: [14.0, 4.0]
  goal: [51.3, 51.3]
  anchor: true
- name: r15
  start: [16.0, 4.0]
  goal: [53.3, 51.3]
  anchor: false
- name: r16
  start: [2.0, 6.0]
  goal: [39.3, 49.3]
  anchor: false
- name: r17
  start: [4.0, 6.0]
  goal: [41.3, 49.3]
  anchor: false
- name: r18
  start: [6.0, 6.0]
  goal: [43.3, 49.3]
  anchor: false
- name: r19
  start: [8.0, 6.0]
  goal: [45.3, 49.3]
  anchor: false
- name: r20
  start: [10.0, 6.0]
  goal: [47.3, 49.3]
  anchor: false
- name: r21
  start: [12.0, 6.0]
  goal: [49.3, 49.3]
  anchor: true
- name: r22
  start: [14.0, 6.0]
  goal: [51.3, 49.3]
  anchor: false
- name: r23
  start: [16.0, 6.0]
  goal: [53.3, 49.3]
  anchor: false
- name: r24
  start: [2.0, 8.0]
  goal: [39.3, 47.3]
  anchor: false
- name: r25
  start: [4.0, 8.0]
  goal: [41.3, 47.3]
  anchor: false
- name: r26
  start: [6.0, 8.0]
  goal: [43.3, 47.3]
  anchor: false
- name: r27
  start: [8.0, 8.0]
  goal: [45.3, 47.3]
  anchor: false
- name: r28
  start: [10.0, 8.0]
  goal: [47.3, 47.3]
  anchor: true
- name: r29
  start: [12.0, 8.0]
  goal: [49.3, 47.3]
  anchor: false
- name: r30
  start: [14.0, 8.0]
  goal: [51.3, 47.3]
  anchor: false
- name: r31
  start: [16.0, 8.0]
  goal: [53.3, 47.3]
  anchor: false
- name: r32
  start: [2.0, 10.0]
  goal: [39.3, 45.3]
  anchor: false
- name: r33
  start: [4.0, 10.0]
  goal: [41.3, 45.3]
  anchor: false
- name: r34
  start: [6.0, 10.0]
  goal: [43.3, 45.3]
  anchor: false
- name: r35
  start: [8.0, 10.0]
  goal: [45.3, 45.3]
  anchor: true
- name: r36
  start: [10.0, 10.0]
  goal: [47.3, 45.3]
  anchor: false
- name: r37
  start: [12.0, 10.0]
  goal: [49.3, 45.3]
  anchor: false
- name: r38
  start: [14.0, 10.0]
  goal: [51.3, 45.3]
  anchor: false
- name: r39
  start: [16.0, 10.0]
  goal: [53.3, 45.3]
  anchor: false
- name: r40
  start: [2.0, 12.0]
  goal: [39.3, 43.3]
  anchor: false
- name: r41
  start: [4.0, 12.0]
  goal: [41.3, 43.3]
  anchor: false
- name: r42
  start: [6.0, 12.0]
  goal: [43.3, 43.3]
  anchor: true
- name: r43
  start: [8.0, 12.0]
  goal: [45.3, 43.3]
  anchor: false
- name: r44
  start: [10.0, 12.0]
  goal: [47.3, 43.3]
  anchor: false
- name: r45
  start: [12.0, 12.0]
  goal: [49.3, 43.3]
  anchor: false
- name: r46
  start: [14.0, 12.0]
  goal: [51.3, 43.3]
  anchor: false
- name: r47
  start: [16.0, 12.0]
  goal: [53.3, 43.3]
  anchor: false
- name: r48
  start: [2.0, 14.0]
  goal: [39.3, 41.3]
  anchor: false
- name: r49
  start: [4.0, 14.0]
  goal: [41.3, 41.3]
  anchor: true
sensing_radius: 8.0
noise: {model: gaussian, sigma: 0.25}
constraints: {e_bound: 0.25, a_bound: null}
robot_radius: 0.2
roadmap: {samples: 2122, max_edge: 2.0, neighbors: 9, margin: 0.1}
seed: 0
