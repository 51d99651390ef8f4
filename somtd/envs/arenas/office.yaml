# The default arena: a 120 x 80 cm office desk (paper, section 5.2: "a normal office desk, where obstacles and
# walls were built up with wooden blocks"). Walls of blocks, loose blocks at angles, and round blocks (a mug,
# a pen holder). Gaps between obstacles are at least ~8 cm so the 5.5 cm robot can pass everywhere.
name: office
size: [1.2, 0.8]
obstacles:
  - {type: box, center: [0.27, 0.56], size: [0.30, 0.04]}              # block wall, left half
  - {type: box, center: [0.56, 0.22], size: [0.04, 0.26]}              # block wall, middle
  - {type: box, center: [0.86, 0.56], size: [0.12, 0.06], angle: 30}
  - {type: box, center: [0.98, 0.20], size: [0.08, 0.08], angle: 45}
  - {type: box, center: [0.16, 0.20], size: [0.10, 0.05], angle: -20}
  - {type: box, center: [0.62, 0.64], size: [0.06, 0.06], angle: 10}
  - {type: box, center: [1.10, 0.42], size: [0.03, 0.14]}
  - {type: circle, center: [0.38, 0.36], radius: 0.035}                # pen holder
  - {type: circle, center: [0.76, 0.34], radius: 0.04}                 # mug
  - {type: circle, center: [1.03, 0.68], radius: 0.03}
