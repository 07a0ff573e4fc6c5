# expect: order[3]: unknown robot 'r9'
name: case3-adversarial1
dimension: 2
bounds: {x: [0, 35], y: [0, 35]}
obstacles:
  - circle: {center: [5.0, 5.0], radius: 0.75}
  - circle_row: {from: [0, 0], to: [0, 35], count: 65, radius: 0.75}   # like numpy.linspace, ends included
  - polygon: {points: [[10, 10], [12, 10], [12, 14]]}
robots:
  - {name: r0, start: [2, 2], goal: [26, 27], anchor: true}
  - {name: r1, start: [2, 4], goal: [26, 29], anchor: true}
  - {name: r2, start: [4, 2], goal: [28, 27], anchor: true}
  - {name: r3, start: [4, 4], goal: [28, 29]}
sensing_radius: 8.0
noise: {model: gaussian, sigma: 0.25}        # or lognormal
constraints: {e_optimality: 0.25, a_optimality: null}
robot_radius: 0.2                            # robots closer than 2*radius collide
roadmap: {samples: 850, max_edge: 2.0, neighbors: 9}
seed: 0
order: [r0, r1, r2, r9]
