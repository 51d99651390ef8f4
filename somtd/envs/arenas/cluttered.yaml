# A cluttered 80 x 80 cm arena: many small blocks and round obstacles, narrow passages (>= ~7 cm).
name: cluttered
size: [0.8, 0.8]
obstacles:
  - {type: box, center: [0.15, 0.15], size: [0.08, 0.04], angle: 15}
  - {type: box, center: [0.40, 0.12], size: [0.05, 0.10]}
  - {type: box, center: [0.65, 0.16], size: [0.10, 0.05], angle: -30}
  - {type: box, center: [0.12, 0.42], size: [0.06, 0.06], angle: 45}
  - {type: box, center: [0.36, 0.38], size: [0.14, 0.03], angle: 60}
  - {type: box, center: [0.62, 0.42], size: [0.05, 0.05]}
  - {type: box, center: [0.20, 0.68], size: [0.12, 0.04], angle: -10}
  - {type: box, center: [0.50, 0.66], size: [0.04, 0.12], angle: 20}
  - {type: box, center: [0.72, 0.70], size: [0.07, 0.07], angle: 30}
  - {type: circle, center: [0.26, 0.27], radius: 0.025}
  - {type: circle, center: [0.52, 0.28], radius: 0.03}
  - {type: circle, center: [0.48, 0.51], radius: 0.02}
  - {type: circle, center: [0.72, 0.55], radius: 0.03}
  - {type: circle, center: [0.10, 0.56], radius: 0.025}
  - {type: circle, center: [0.34, 0.54], radius: 0.02}
