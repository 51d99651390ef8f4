# A corridor maze, 100 x 60 cm: three block walls make a serpentine of four ~12 cm corridors (the 5.5 cm robot
# fits with ~3 cm either side), joined by 15 cm gaps at alternating ends; a pen and a stub narrow two of them.
# Never used for tuning (issue 16): a held-out arena for the driving robot and the Braitenberg policy.
name: corridor
size: [1.0, 0.6]
obstacles:
  - {type: box, center: [0.425, 0.15], size: [0.85, 0.03]}   # wall 1, gap at the right end
  - {type: box, center: [0.575, 0.30], size: [0.85, 0.03]}   # wall 2, gap at the left end
  - {type: box, center: [0.425, 0.45], size: [0.85, 0.03]}   # wall 3, gap at the right end
  - {type: box, center: [0.60, 0.57], size: [0.03, 0.06]}    # a stub from the top wall (7.5 cm gap below)
  - {type: circle, center: [0.30, 0.05], radius: 0.012}      # a pen in the bottom corridor (7 cm gap above)
