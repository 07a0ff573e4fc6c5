name: scale-200robots
description: 'Scaling benchmark: 200 robots in an S-corridor world of side 110.7 m
  (case-5 density); every seventh robot is an anchor.'
dimension: 2
bounds:
  x: [0.0, 110.7]
  y: [0.0, 110.7]
obstacles:
- circle_row:
    from: [0, 0]
    to: [0, 110.7]
    count: 206
    radius: 0.75
- circle_row:
    from: [110.7, 0]
    to: [110.7, 110.7]
    count: 206
    radius: 0.75
- circle_row:
    from: [0, 0]
    to: [110.7, 0]
    count: 206
    radius: 0.75
- circle_row:
    from: [0, 110.7]
    to: [110.7, 110.7]
    count: 206
    radius: 0.75
- circle_row:
    from: [36.9, 0]
    to: [36.9, 88.56]
    count: 206
    radius: 0.75
- circle_row:
    from: [73.8, 22.14]
    to: [73.8, 110.7]
    count: 206
    radius: 0.75
robots:
- name: r0
  start: [2.0, 2.0]
  goal: [80.7, 108.7]
  anchor: true
- name: r1
  start: [4.0, 2.0]
  goal: [82.7, 108.7]
  anchor: false
- name: r2
  start: [6.0, 2.0]
  goal: [84.7, 108.7]
  anchor: false
- name: r3
  start: [8.0, 2.0]
  goal: [86.7, 108.7]
  anchor: false
- name: r4
  start: [10.0, 2.0]
  goal: [88.7, 108.7]
  anchor: false
- name: r5
  start: [12.0, 2.0]
  goal: [90.7, 108.7]
  anchor: false
- name: r6
  start: [14.0, 2.0]
  goal: [92.7, 108.7]
  anchor: false
- name: r7
  start: [16.0, 2.0]
  goal: [94.7, 108.7]
  anchor: true
- name: r8
  start: [18.0, 2.0]
  goal: [96.7, 108.7]
  anchor: false
- name: r9
  start: [20.0, 2.0]
  goal: [98.7, 108.7]
  anchor: false
- name: r10
  start: [22.0, 2.0]
  goal: [100.7, 108.7]
  anchor: false
- name: r11
  start: [24.0, 2.0]
  goal: [102.7, 108.7]
  anchor: false
- name: r12
  start: [26.0, 2.0]
  goal: [104.7, 108.7]
  anchor: false
- name: r13
  start: [28.0, 2.0]
  goal: [106.7, 108.7]
  anchor: false
- name: r14
  start: [30.0, 2.0]
  goal: [108.7, 108.7]
  anchor: true
- name: r15
  start: [2.0, 4.0]
  goal: [80.7, 106.7]
  anchor: false
- name: r16
  start: [4.0, 4.0]
  goal: [82.7, 106.7]
  anchor: false
- name: r17
  start: [6.0, 4.0]
  goal: [84.7, 106.7]
  anchor: false
- name: r18
  start: [8.0, 4.0]
  goal: [86.7, 106.7]
  anchor: false
- name: r19
  start: [10.0, 4.0]
  goal: [88.7, 106.7]
  anchor: false
- name: r20
  start: [12.0, 4.0]
  goal: [90.7, 106.7]
  anchor: false
- name: r21
  start: [14.0, 4.0]
  goal: [92.7, 106.7]
  anchor: true
- name: r22
  start: [16.0, 4.0]
  goal: [94.7, 106.7]
  anchor: false
- name: r23
  start: [18.0, 4.0]
  goal: [96.7, 106.7]
  anchor: false
- name: r24
  start: [20.0, 4.0]
  goal: [98.7, 106.7]
  anchor: false
- name: r25
  start: [22.0, 4.0]
  goal: [100.7, 106.7]
  anchor: false
- name: r26
  start: [24.0, 4.0]
  goal: [102.7, 106.7]
  anchor: false
- name: r27
  start: [26.0, 4.0]
  goal: [104.7, 106.7]
  anchor: false
- name: r28
  start: [28.0, 4.0]
  goal: [106.7, 106.7]
  anchor: true
- name: r29
  start: [30.0, 4.0]
  goal: [108.7, 106.7]
  anchor: false
- name: r30
  start: [2.0, 6.0]
  goal: [80.7, 104.7]
  anchor: false
- name: r31
  start: [4.0, 6.0]
  goal: [82.7, 104.7]
  anchor: false
- name: r32
  start: [6.0, 6.0]
  goal: [84.7, 104.7]
  anchor: false
- name: r33
  start: [8.0, 6.0]
  goal: [86.7, 104.7]
  anchor: false
- name: r34
  start: [10.0, 6.0]
  goal: [88.7, 104.7]
  anchor: false
- name: r35
  start: [12.0, 6.0]
  goal: [90.7, 104.7]
  anchor: true
- name: r36
  start: [14.0, 6.0]
  goal: [92.7, 104.7]
  anchor: false
- name: r37
  start: [16.0, 6.0]
  goal: [94.7, 104.7]
  anchor: false
- name: r38
  start: [18.0, 6.0]
  goal: [96.7, 104.7]
  anchor: false
- name: r39
  start: [20.0, 6.0]
  goal: [98.7, 104.7]
  anchor: false
- name: r40
  start: [22.0, 6.0]
  goal: [100.7, 104.7]
  anchor: false
- name: r41
  start: [24.0, 6.0]
  goal: [102.7, 104.7]
  anchor: false
- name: r42
  start: [26.0, 6.0]
  goal: [104.7, 104.7]
  anchor: true
- name: r43
  start: [28.0, 6.0]
  goal: [106.7, 104.7]
  anchor: false
- name: r44
  start: [30.0, 6.0]
  goal: [108.7, 104.7]
  anchor: false
- name: r45
  start: [2.0, 8.0]
  goal: [80.7, 102.7]
  anchor: false
- name: r46
  start: [4.0, 8.0]
  goal: [82.7, 102.7]
  anchor: false
- name: r47
  start: [6.0, 8.0]
  goal: [84.7, 102.7]
  anchor: false
- name: r48
  start: [8.0, 8.0]
  goal: [86.7, 102.7]
  anchor: false
- name: r49
  start: [10.0, 8.0]
  goal: [88.7, 102.7]
  anchor: true
- name: r50
  start: [12.0, 8.0]
  goal: [90.7, 102.7]
  anchor: false
- name: r51
  start: [14.0, 8.0]
  goal: [92.7, 102.7]
  anchor: false
- name: r52
  start: [16.0, 8.0]
  goal: [94.7, 102.7]
  anchor: false
- name: r53
  start: [18.0, 8.0]
  goal: [96.7, 102.7]
  anchor: false
- name: r54
  start: [20.0, 8.0]
  goal: [98.7, 102.7]
  anchor: false
- name: r55
  start: [22.0, 8.0]
  goal: [100.7, 102.7]
  anchor: false
- name: r56
  start: [24.0, 8.0]
  goal: [102.7, 102.7]
  anchor: true
- name: r57
  start: [26.0, 8.0]
  goal: [104.7, 102.7]
  anchor: false
- name: r58
  start: [28.0, 8.0]
  goal: [106.7, 102.7]
  anchor: false
- name: r59
  start: [30.0, 8.0]
  goal: [108.7, 102.7]
  anchor: false
- name: r60
  start: [2.0, 10.0]
  goal: [80.7, 100.7]
  anchor: false
- name: r61
  start: [4.0, 10.0]
  goal: [82.7, 100.7]
  anchor: false
- name: r62
  start: [6.0, 10.0]
  goal: [84.7, 100.7]
  anchor: false
- name: r63
  start: [8.0, 10.0]
  goal: [86.7, 100.7]
  anchor: true
- name: r64
  start: [10.0, 10.0]
  goal: [88.7, 100.7]
  anchor: false
- name: r65
  start: [12.0, 10.0]
  goal: [90.7, 100.7]
  anchor: false
- name: r66
  start: [14.0, 10.0]
  goal: [92.7, 100.7]
  anchor: false
- name: r67
  start: [16.0, 10.0]
  goal: [94.7, 100.7]
  anchor: false
- name: r68
  start: [18.0, 10.0]
  goal: [96.7, 100.7]
  anchor: false
- name: r69
  start: [20.0, 10.0]
  goal: [98.7, 100.7]
  anchor: false
- name: r70
  start: [22.0, 10.0]
  goal: [100.7, 100.7]
  anchor: true
- name: r71
  start: [24.0, 10.0]
  goal: [102.7, 100.7]
  anchor: false
- name: r72
  start: [26.0, 10.0]
  goal: [104.7, 100.7]
  anchor: false
- name: r73
  start: [28.0, 10.0]
  goal: [106.7, 100.7]
  anchor: false
- name: r74
  start: [30.0, 10.0]
  goal: [108.7, 100.7]
  anchor: false
- name: r75
  start: [2.0, 12.0]
  goal: [80.7, 98.7]
  anchor: false
- name: r76
  start: [4.0, 12.0]
  goal: [82.7, 98.7]
  anchor: false
- name: r77
  start: [6.0, 12.0]
  goal: [84.7, 98.7]
  anchor: true
- name: r78
  start: [8.0, 12.0]
  goal: [86.7, 98.7]
  anchor: false
- name: r79
  start: [10.0, 12.0]
  goal: [88.7, 98.7]
  anchor: false
- name: r80
  start: [12.0, 12.0]
  goal: [90.7, 98.7]
  anchor: false
- name: r81
  start: [14.0, 12.0]
  goal: [92.7, 98.7]
  anchor: false
- name: r82
  start: [16.0, 12.0]
  goal: [94.7, 98.7]
  anchor: false
- name: r83
  start: [18.0, 12.0]
  goal: [96.7, 98.7]
  anchor: false
- name: r84
  start: [20.0, 12.0]
  goal: [98.7, 98.7]
  anchor: true
- name: r85
  start: [22.0, 12.0]
  goal: [100.7, 98.7]
  anchor: false
- name: r86
  start: [24.0, 12.0]
  goal: [102.7, 98.7]
  anchor: false
- name: r87
  start: [26.0, 12.0]
  goal: [104.7, 98.7]
  anchor: false
- name: r88
  start: [28.0, 12.0]
  goal: [106.7, 98.7]
  anchor: false
- name: r89
  start: [30.0, 12.0]
  goal: [108.7, 98.7]
  anchor: false
- name: r90
  start: [2.0, 14.0]
  goal: [80.7, 96.7]
  anchor: false
- name: r91
  start: [4.0, 14.0]
  goal: [82.7, 96.7]
  anchor: true
- name: r92
  start: [6.0, 14.0]
  goal: [84.7, 96.7]
  anchor: false
- name: r93
  start: [8.0, 14.0]
  goal: [86.7, 96.7]
  anchor: false
- name: r94
  start: [10.0, 14.0]
  goal: [88.7, 96.7]
  anchor: false
- name: r95
  start: [12.0, 14.0]
  goal: [90.7, 96.7]
  anchor: false
- name: r96
  start: [14.0, 14.0]
  goal: [92.7, 96.7]
  anchor: false
- name: r97
  start: [16.0, 14.0]
  goal: [94.7, 96.7]
  anchor: false
- name: r98
  start: [18.0, 14.0]
  goal: [96.7, 96.7]
  anchor: true
- name: r99
  start: [20.0, 14.0]
  goal: [98.7, 96.7]
  anchor: false
- name: r100
  start: [22.0, 14.0]
  goal: [100.7, 96.7]
  anchor: false
- name: r101
  start: [24.0, 14.0]
  goal: [102.7, 96.7]
  anchor: false
- name: r102
  start: [26.0, 14.0]
  goal: [104.7, 96.7]
  anchor: false
- name: r103
  start: [28.0, 14.0]
  goal: [106.7, 96.7]
  anchor: false
- name: r104
  start: [30.0, 14.0]
  goal: [108.7, 96.7]
  anchor: false
- name: r105
  start: [2.0, 16.0]
  goal: [80.7, 94.7]
  anchor: true
- name: r106
  start: [4.0, 16.0]
  goal: [82.7, 94.7]
  anchor: false
- name: r107
  start: [6.0, 16.0]
  goal: [84.7, 94.7]
  anchor: false
- name: r108
  start: [8.0, 16.0]
  goal: [86.7, 94.7]
  anchor: false
- name: r109
  start: [10.0, 16.0]
  goal: [88.7, 94.7]
  anchor: false
- name: r110
  start: [12.0, 16.0]
  goal: [90.7, 94.7]
  anchor: false
- name: r111
  start: [14.0, 16.0]
  goal: [92.7, 94.7]
  anchor: false
- name: r112
  start: [16.0, 16.0]
  goal: [94.7, 94.7]
  anchor: true
- name: r113
  start: [18.0, 16.0]
  goal: [96.7, 94.7]
  anchor: false
- name: r114
  start: [20.0, 16.0]
  goal: [98.7, 94.7]
  anchor: false
- name: r115
  start: [22.0, 16.0]
  goal: [100.7, 94.7]
  anchor: false
- name: r116
  start: [24.0, 16.0]
  goal: [102.7, 94.7]
  anchor: false
- name: r117
  start: [26.0, 16.0]
  goal: [104.7, 94.7]
  anchor: false
- name: r118
  start: [28.0, 16.0]
  goal: [106.7, 94.7]
  anchor: false
- name: r119
  start: [30.0, 16.0]
  goal: [108.7, 94.7]
  anchor: true
- name: r120
  start: [2.0, 18.0]
  goal: [80.7, 92.7]
  anchor: false
- name: r121
  start: [4.0, 18.0]
  goal: [82.7, 92.7]
  anchor: false
- name: r122
  start: [6.0, 18.0]
  goal: [84.7, 92.7]
  anchor: false
- name: r123
  start: [8.0, 18.0]
  goal: [86.7, 92.7]
  anchor: false
- name: r124
  start: [10.0, 18.0]
  goal: [88.7, 92.7]
  anchor: false
- name: r125
  start: [12.0, 18.0]
  goal: [90.7, 92.7]
  anchor: false
- name: r126
  start: [14.0, 18.0]
  goal: [92.7, 92.7]
  anchor: true
- name: r127
  start: [16.0, 18.0]
  goal: [94.7, 92.7]
  anchor: false
- name: r128
  start: [18.0, 18.0]
  goal: [96.7, 92.7]
  anchor: false
- name: r129
  start: [20.0, 18.0]
  goal: [98.7, 92.7]
  anchor: false
- name: r130
  start: [22.0, 18.0]
  goal: [100.7, 92.7]
  anchor: false
- name: r131
  start: [24.0, 18.0]
  goal: [102.7, 92.7]
  anchor: false
- name: r132
  start: [26.0, 18.0]
  goal: [104.7, 92.7]
  anchor: false
- name: r133
  start: [28.0, 18.0]
  goal: [106.7, 92.7]
  anchor: true
- name: r134
  start: [30.0, 18.0]
  goal: [108.7, 92.7]
  anchor: false
- name: r135
  start: [2.0, 20.0]
  goal: [80.7, 90.7]
  anchor: false
- name: r136
  start: [4.0, 20.0]
  goal: [82.7, 90.7]
  anchor: false
- name: r137
  start: [6.0, 20.0]
  goal: [84.7, 90.7]
  anchor: false
- name: r138
  start: [8.0, 20.0]
  goal: [86.7, 90.7]
  anchor: false
- name: r139
  start: [10.0, 20.0]
  goal: [88.7, 90.7]
  anchor: false
- name: r140
  start: [12.0, 20.0]
  goal: [90.7, 90.7]
  anchor: true
- name: r141
  start: [14.0, 20.0]
  goal: [92.7, 90.7]
  anchor: false
- name: r142
  start: [16.0, 20.0]
  goal: [94.7, 90.7]
  anchor: false
- name: r143
  start: [18.0, 20.0]
  goal: [96.7, 90.7]
  anchor: false
- name: r144
  start: [20.0, 20.0]
  goal: [98.7, 90.7]
  anchor: false
- name: r145
  start: [22.0, 20.0]
  goal: [100.7, 90.7]
  anchor: false
- name: r146
  start: [24.0, 20.0]
  goal: [102.7, 90.7]
  anchor: false
- name: r147
  start: [26.0, 20.0]
  goal: [104.7, 90.7]
  anchor: true
- name: r148
  start: [28.0, 20.0]
  goal: [106.7, 90.7]
  anchor: false
- name: r149
  start: [30.0, 20.0]
  goal: [108.7, 90.7]
  anchor: false
- name: r150
  start: [2.0, 22.0]
  goal: [80.7, 88.7]
  anchor: false
- name: r151
  start: [4.0, 22.0]
  goal: [82.7, 88.7]
  anchor: false
- name: r152
  start: [6.0, 22.0]
  goal: [84.7, 88.7]
  anchor: false
- name: r153
  start: [8.0, 22.0]
  goal: [86.7, 88.7]
  anchor: false
- name: r154
  start: [10.0, 22.0]
  goal: [88.7, 88.7]
  anchor: true
- name: r155
  start: [12.0, 22.0]
  goal: [90.7, 88.7]
  anchor: false
- name: r156
  start: [14.0, 22.0]
  goal: [92.7, 88.7]
  anchor: false
- name: r157
  start: [16.0, 22.0]
  goal: [94.7, 88.7]
  anchor: false
- name: r158
  start: [18.0, 22.0]
  goal: [96.7, 88.7]
  anchor: false
- name: r159
  start: [20.0, 22.0]
  goal: [98.7, 88.7]
  anchor: false
- name: r160
  start: [22.0, 22.0]
  goal: [100.7, 88.7]
  anchor: false
- name: r161
  start: [24.0, 22.0]
  goal: [102.7, 88.7]
  anchor: true
- name: r162
  start: [26.0, 22.0]
  goal: [104.7, 88.7]
  anchor: false
- name: r163
  start: [28.0, 22.0]
  goal: [106.7, 88.7]
  anchor: false
- name: r164
  start: [30.0, 22.0]
  goal: [108.7, 88.7]
  anchor: false
- name: r165
  start: [2.0, 24.0]
  goal: [80.7, 86.7]
  anchor: false
- name: r166
  start: [4.0, 24.0]
  goal: [82.7, 86.7]
  anchor: false
- name: r167
  start: [6.0, 24.0]
  goal: [84.7, 86.7]
  anchor: false
- name: r168
  start: [8.0, 24.0]
  goal: [86.7, 86.7]
  anchor: true
- name: r169
  start: [10.0, 24.0]
  goal: [88.7, 86.7]
  anchor: false
- name: r170
  start: [12.0, 24.0]
  goal: [90.7, 86.7]
  anchor: false
- name: r171
  start: [14.0, 24.0]
  goal: [92.7, 86.7]
  anchor: false
- name: r172
  start: [16.0, 24.0]
  goal: [94.7, 86.7]
  anchor: false
- name: r173
  start: [18.0, 24.0]
  goal: [96.7, 86.7]
  anchor: false
- name: r174
  start: [20.0, 24.0]
  goal: [98.7, 86.7]
  anchor: false
- name: r175
  start: [22.0, 24.0]
  goal: [100.7, 86.7]
  anchor: true
- name: r176
  start: [24.0, 24.0]
  goal: [102.7, 86.7]
  anchor: false
- name: r177
  start: [26.0, 24.0]
  goal: [104.7, 86.7]
  anchor: false
- name: r178
  start: [28.0, 24.0]
  goal: [106.7, 86.7]
  anchor: false
- name: r179
  start: [30.0, 24.0]
  goal: [108.7, 86.7]
  anchor: false
- name: r180
  start: [2.0, 26.0]
  goal: [80.7, 84.7]
  anchor: false
- name: r181
  start: [4.0, 26.0]
  goal: [82.7, 84.7]
  anchor: false
- name: r182
  start: [6.0, 26.0]
  goal: [84.7, 84.7]
  anchor: true
- name: r183
  start: [8.0, 26.0]
  goal: [86.7, 84.7]
  anchor: false
- name: r184
  start: [10.0, 26.0]
  goal: [88.7, 84.7]
  anchor: false
- name: r185
  start: [12.0, 26.0]
  goal: [90.7, 84.7]
  anchor: false
- name: r186
  start: [14.0, 26.0]
  goal: [92.7, 84.7]
  anchor: false
- name: r187
  start: [16.0, 26.0]
  goal: [94.7, 84.7]
  anchor: false
- name: r188
  start: [18.0, 26.0]
  goal: [96.7, 84.7]
  anchor: false
- name: r189
  start: [20.0, 26.0]
  goal: [98.7, 84.7]
  anchor: true
- name: r190
  start: [22.0, 26.0]
  goal: [100.7, 84.7]
  anchor: false
- name: r191
  start: [24.0, 26.0]
  goal: [102.7, 84.7]
  anchor: false
- name: r192
  start: [26.0, 26.0]
  goal: [104.7, 84.7]
  anchor: false
- name: r193
  start: [28.0, 26.0]
  goal: [106.7, 84.7]
  anchor: false
- name: r194
  start: [30.0, 26.0]
  goal: [108.7, 84.7]
  anchor: false
- name: r195
  start: [2.0, 28.0]
  goal: [80.7, 82.7]
  anchor: false
- name: r196
  start: [4.0, 28.0]
  goal: [82.7, 82.7]
  anchor: true
- name: r197
  start: [6.0, 28.0]
  goal: [84.7, 82.7]
  anchor: false
- name: r198
  start: [8.0, 28.0]
  goal: [86.7, 82.7]
  anchor: false
- name: r199
  start: [10.0, 28.0]
  goal: [88.7, 82.7]
  anchor: false
sensing_radius: 8.0
noise: {model: gaussian, sigma: 0.25}
constraints: {e_bound: 0.25, a_bound: null}
robot_radius: 0.2
roadmap: {samples: 8503, max_edge: 2.0, neighbors: 9, margin: 0.1}
seed: 0
