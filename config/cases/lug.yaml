# The verification part of the dissertation's chapter 4, as a prismatic (3-D) case: a main body with
# two ears (lugs) with holes, pressed by four punches -- three lower (the body and the two ears) and
# one upper -- compression ratio 2.1 in every portion, fill density 3.2 g/cm3 (FLC2-4808, the ring's
# card), Coulomb friction 0.17 on the die and the ear-hole core rods, punches tied.  The
# dissertation gives no dimensions (its Figure 68 is an image); this part is designed from its
# description (drawing and dimensions: docs/verification-part.md, docs/verification-part.png).
#
# Outline (mm): body circle R 10 about the origin, ear circles R 6 about (+-18, 0), joined by their
# outer tangents; ear holes R 3 about (+-18, 0).  Regions: the body |x| <= 11, the ears beyond.
# Final part: body z 0..10, ears z 5..10 (flush top, one upper punch: the three columns' upper faces
# move together).  Fill: every upper face at 21; body lower punch fixed at 0 (fill height 21 = 2.1 x
# 10); ear lower punches 10.5 -> 5 (fill height 10.5 = 2.1 x 5).
# Modelled: the quarter x >= 0, y >= 0 (mirror planes x = 0 and y = 0); the measured section is the
# plane y = 0 through the ear-hole centres.
geometry: prismatic
material: ../ring-material.yaml
outline:
  path:
    - [19.3333333333333, -5.84997625826141]
    - {arc: {centre: [18.0, 0.0], ccw: true}}
    - [19.3333333333333, 5.84997625826141]
    - [2.22222222222222, 9.74996043043569]
    - {arc: {centre: [0.0, 0.0], ccw: true}}
    - [-2.22222222222222, 9.74996043043569]
    - [-19.3333333333333, 5.84997625826141]
    - {arc: {centre: [-18.0, 0.0], ccw: true}}
    - [-19.3333333333333, -5.84997625826141]
    - [-2.22222222222222, -9.74996043043569]
    - {arc: {centre: [0.0, 0.0], ccw: true}}
    - [2.22222222222222, -9.74996043043569]
holes:
  - circle: {centre: [18.0, 0.0], radius: 3.0}
  - circle: {centre: [-18.0, 0.0], radius: 3.0}
regions:
  - path:                       # the body
      - [11.0, -7.74931919925538]
      - [11.0, 7.74931919925538]
      - [2.22222222222222, 9.74996043043569]
      - {arc: {centre: [0.0, 0.0], ccw: true}}
      - [-2.22222222222222, 9.74996043043569]
      - [-11.0, 7.74931919925538]
      - [-11.0, -7.74931919925538]
      - [-2.22222222222222, -9.74996043043569]
      - {arc: {centre: [0.0, 0.0], ccw: true}}
      - [2.22222222222222, -9.74996043043569]
  - path:                       # the right ear
      - [11.0, -7.74931919925538]
      - [19.3333333333333, -5.84997625826141]
      - {arc: {centre: [18.0, 0.0], ccw: true}}
      - [19.3333333333333, 5.84997625826141]
      - [11.0, 7.74931919925538]
  - path:                       # the left ear
      - [-11.0, 7.74931919925538]
      - [-19.3333333333333, 5.84997625826141]
      - {arc: {centre: [-18.0, 0.0], ccw: true}}
      - [-19.3333333333333, -5.84997625826141]
      - [-11.0, -7.74931919925538]
mirror:
  - {point: [0.0, 0.0], normal: [-1.0, 0.0]}     # keeps x >= 0
  - {point: [0.0, 0.0], normal: [0.0, -1.0]}     # keeps y >= 0
columns:
  - {fill: [0.0, 21.0], final: [0.0, 10.0]}      # body
  - {fill: [10.5, 21.0], final: [5.0, 10.0]}     # right ear
  - {fill: [10.5, 21.0], final: [5.0, 10.0]}     # left ear
friction: {die: 0.17, core_rod: 0.17, punch: tied}
process: double
mesh: {size: 0.5}
