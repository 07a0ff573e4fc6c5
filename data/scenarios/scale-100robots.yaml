name: scale-100robots
description: 'Scaling benchmark: 100 robots in an S-corridor world of side 78.3 m
  (case-5 density); every seventh robot is an anchor.'
dimension: 2
bounds:
  x: [0.0, 78.3]
  y: [0.0, 78.3]
obstacles:
- circle_row:
    from: [0, 0]
    to: [0, 78.3]
    count: 145
    radius: 0.75
- circle_row:
    from: [78.3, 0]
    to: [78.3, 78.3]
    count: 145
    radius: 0.75
- circle_row:
    from: [0, 0]
    to: [78.3, 0]
    count: 145
    radius: 0.75
- circle_row:
    from: [0, 78.3]
    to: [78.3, 78.3]
    count: 145
    radius: 0.75
- circle_row:
    from: [26.099999999999998, 0]
    to: [26.099999999999998, 62.64]
    count: 145
    radius: 0.75
- circle_row:
    from: [52.199999999999996, 15.66]
    to: [52.199999999999996, 78.3]
    count: 145
    radius: 0.75
robots:
- name: r0
  start: [2.0, 2.0]
  goal: [58.3, 76.3]
  anchor: true
- name: r1
  start: [4.0, 2.0]
  goal: [60.3, 76.3]
  anchor: false
- name: r2
  start: [6.0, 2.0]
  goal: [62.3, 76.3]
  anchor: false
- name: r3
  start: [8.0, 2.0]
  goal: [64.3, 76.3]
  anchor: false
- name: r4
  start: [10.0, 2.0]
  goal: [66.3, 76.3]
  anchor: false
- name: r5
  start: [12.0, 2.0]
  goal: [68.3, 76.3]
  anchor: false
- name: r6
  start: [14.0, 2.0]
  goal: [70.3, 76.3]
  anchor: false
- name: r7
  start: [16.0, 2.0]
  goal: [72.3, 76.3]
  anchor: true
- name: r8
  start: [18.0, 2.0]
  goal: [74.3, 76.3]
  anchor: false
- name: r9
  start: [20.0, 2.0]
  goal: [76.3, 76.3]
  anchor: false
- name: r10
  start: [2.0, 4.0]
  goal: [58.3, 74.3]
  anchor: false
- name: r11
  start: [4.0, 4.0]
  goal: [60.3, 74.3]
  anchor: false
- name: r12
  start: [6.0, 4.0]
  goal: [62.3, 74.3]
  anchor: false
- name: r13
  start: [8.0, 4.0]
  goal: [64.3, 74.3]
  anchor: false
- name: r14
  start: [10.0, 4.0]
  goal: [66.3, 74.3]
  anchor: true
- name: r15
  start: [12.0, 4.0]
  goal: [68.3, 74.3]
  anchor: false
- name: r16
  start: [14.0, 4.0]
  goal: [70.3, 74.3]
  anchor: false
- name: r17
  start: [16.0, 4.0]
  goal: [72.3, 74.3]
  anchor: false
- name: r18
  start: [18.0, 4.0]
  goal: [74.3, 74.3]
  anchor: false
- name: r19
  start: [20.0, 4.0]
  goal: [76.3, 74.3]
  anchor: false
- name: r20
  start: [2.0, 6.0]
  goal: [58.3, 72.3]
  anchor: false
- name: r21
  start: [4.0, 6.0]
  goal: [60.3, 72.3]
  anchor: true
- name: r22
  start: [6.0, 6.0]
  goal: [62.3, 72.3]
  anchor: false
- name: r23
  start: [8.0, 6.0]
  goal: [64.3, 72.3]
  anchor: false
- name: r24
  start: [10.0, 6.0]
  goal: [66.3, 72.3]
  anchor: false
- name: r25
  start: [12.0, 6.0]
  goal: [68.3, 72.3]
  anchor: false
- name: r26
  start: [14.0, 6.0]
  goal: [70.3, 72.3]
  anchor: false
- name: r27
  start: [16.0, 6.0]
  goal: [72.3, 72.3]
  anchor: false
- name: r28
  start: [18.0, 6.0]
  goal: [74.3, 72.3]
  anchor: true
- name: r29
  start: [20.0, 6.0]
  goal: [76.3, 72.3]
  anchor: false
- name: r30
  start: [2.0, 8.0]
  goal: [58.3, 70.3]
  anchor: false
- name: r31
  start: [4.0, 8.0]
  goal: [60.3, 70.3]
  anchor: false
- name: r32
  start: [6.0, 8.0]
  goal: [62.3, 70.3]
  anchor: false
- name: r33
  start: [8.0, 8.0]
  goal: [64.3, 70.3]
  anchor: false
- name: r34
  start: [10.0, 8.0]
  goal: [66.3, 70.3]
  anchor: false
- name: r35
  start: [12.0, 8.0]
  goal: [68.3, 70.3]
  anchor: true
- name: r36
  start: [14.0, 8.0]
  goal: [70.3, 70.3]
  anchor: false
- name: r37
  start: [16.0, 8.0]
  goal: [72.3, 70.3]
  anchor: false
- name: r38
  start: [18.0, 8.0]
  goal: [74.3, 70.3]
  anchor: false
- name: r39
  start: [20.0, 8.0]
  goal: [76.3, 70.3]
  anchor: false
- name: r40
  start: [2.0, 10.0]
  goal: [58.3, 68.3]
  anchor: false
- name: r41
  start: [4.0, 10.0]
  goal: [60.3, 68.3]
  anchor: false
- name: r42
  start: [6.0, 10.0]
  goal: [62.3, 68.3]
  anchor: true
- name: r43
  start: [8.0, 10.0]
  goal: [64.3, 68.3]
  anchor: false
- name: r44
  start: [10.0, 10.0]
  goal: [66.3, 68.3]
  anchor: false
- name: r45
  start: [12.0, 10.0]
  goal: [68.3, 68.3]
  anchor: false
- name: r46
  start: [14.0, 10.0]
  goal: [70.3, 68.3]
  anchor: false
- name: r47
  start: [16.0, 10.0]
  goal: [72.3, 68.3]
  anchor: false
- name: r48
  start: [18.0, 10.0]
  goal: [74.3, 68.3]
  anchor: false
- name: r49
  start: [20.0, 10.0]
  goal: [76.3, 68.3]
  anchor: true
- name: r50
  start: [2.0, 12.0]
  goal: [58.3, 66.3]
  anchor: false
- name: r51
  start: [4.0, 12.0]
  goal: [60.3, 66.3]
  anchor: false
- name: r52
  start: [6.0, 12.0]
  goal: [62.3, 66.3]
  anchor: false
- name: r53
  start: [8.0, 12.0]
  goal: [64.3, 66.3]
  anchor: false
- name: r54
  start: [10.0, 12.0]
  goal: [66.3, 66.3]
  anchor: false
- name: r55
  start: [12.0, 12.0]
  goal: [68.3, 66.3]
  anchor: false
- name: r56
  start: [14.0, 12.0]
  goal: [70.3, 66.3]
  anchor: true
- name: r57
  start: [16.0, 12.0]
  goal: [72.3, 66.3]
  anchor: false
- name: r58
  start: [18.0, 12.0]
  goal: [74.3, 66.3]
  anchor: false
- name: r59
  start: [20.0, 12.0]
  goal: [76.3, 66.3]
  anchor: false
- name: r60
  start: [2.0, 14.0]
  goal: [58.3, 64.3]
  anchor: false
- name: r61
  start: [4.0, 14.0]
  goal: [60.3, 64.3]
  anchor: false
- name: r62
  start: [6.0, 14.0]
  goal: [62.3, 64.3]
  anchor: false
- name: r63
  start: [8.0, 14.0]
  goal: [64.3, 64.3]
  anchor: true
- name: r64
  start: [10.0, 14.0]
  goal: [66.3, 64.3]
  anchor: false
- name: r65
  start: [12.0, 14.0]
  goal: [68.3, 64.3]
  anchor: false
- name: r66
  start: [14.0, 14.0]
  goal: [70.3, 64.3]
  anchor: false
- name: r67
  start: [16.0, 14.0]
  goal: [72.3, 64.3]
  anchor: false
- name: r68
  start: [18.0, 14.0]
  goal: [74.3, 64.3]
  anchor: false
- name: r69
  start: [20.0, 14.0]
  goal: [76.3, 64.3]
  anchor: false
- name: r70
  start: [2.0, 16.0]
  goal: [58.3, 62.3]
  anchor: true
- name: r71
  start: [4.0, 16.0]
  goal: [60.3, 62.3]
  anchor: false
- name: r72
  start: [6.0, 16.0]
  goal: [62.3, 62.3]
  anchor: false
- name: r73
  start: [8.0, 16.0]
  goal: [64.3, 62.3]
  anchor: false
- name: r74
  start: [10.0, 16.0]
  goal: [66.3, 62.3]
  anchor: false
- name: r75
  start: [12.0, 16.0]
  goal: [68.3, 62.3]
  anchor: false
- name: r76
  start: [14.0, 16.0]
  goal: [70.3, 62.3]
  anchor: false
- name: r77
  start: [16.0, 16.0]
  goal: [72.3, 62.3]
  anchor: true
- name: r78
  start: [18.0, 16.0]
  goal: [74.3, 62.3]
  anchor: false
- name: r79
  start: [20.0, 16.0]
  goal: [76.3, 62.3]
  anchor: false
- name: r80
  start: [2.0, 18.0]
  goal: [58.3, 60.3]
  anchor: false
- name: r81
  start: [4.0, 18.0]
  goal: [60.3, 60.3]
  anchor: false
- name: r82
  start: [6.0, 18.0]
  goal: [62.3, 60.3]
  anchor: false
- name: r83
  start: [8.0, 18.0]
  goal: [64.3, 60.3]
  anchor: false
- name: r84
  start: [10.0, 18.0]
  goal: [66.3, 60.3]
  anchor: true
- name: r85
  start: [12.0, 18.0]
  goal: [68.3, 60.3]
  anchor: false
- name: r86
  start: [14.0, 18.0]
  goal: [70.3, 60.3]
  anchor: false
- name: r87
  start: [16.0, 18.0]
  goal: [72.3, 60.3]
  anchor: false
- name: r88
  start: [18.0, 18.0]
  goal: [74.3, 60.3]
  anchor: false
- name: r89
  start: [20.0, 18.0]
  goal: [76.3, 60.3]
  anchor: false
- name: r90
  start: [2.0, 20.0]
  goal: [58.3, 58.3]
  anchor: false
- name: r91
  start: [4.0, 20.0]
  goal: [60.3, 58.3]
  anchor: true
- name: r92
  start: [6.0, 20.0]
  goal: [62.3, 58.3]
  anchor: false
- name: r93
  start: [8.0, 20.0]
  goal: [64.3, 58.3]
  anchor: false
- name: r94
  start: [10.0, 20.0]
  goal: [66.3, 58.3]
  anchor: false
- name: r95
  start: [12.0, 20.0]
  goal: [68.3, 58.3]
  anchor: false
- name: r96
  start: [14.0, 20.0]
  goal: [70.3, 58.3]
  anchor: false
- name: r97
  start: [16.0, 20.0]
  goal: [72.3, 58.3]
  anchor: false
- name: r98
  start: [18.0, 20.0]
  goal: [74.3, 58.3]
  anchor: true
- name: r99
  start: [20.0, 20.0]
  goal: [76.3, 58.3]
  anchor: false
sensing_radius: 8.0
noise: {model: gaussian, sigma: 0.25}
constraints: {e_bound: 0.25, a_bound: null}
robot_radius: 0.2
roadmap: {samples: 4254, max_edge: 2.0, neighbors: 9, margin: 0.1}
seed: 0
