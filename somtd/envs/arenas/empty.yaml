# An empty 60 x 60 cm box: only the four border walls.
name: empty
size: [0.6, 0.6]
obstacles: []
