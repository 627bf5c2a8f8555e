# Golden shot: the demo character (built from code into the run's folder) through its hop
# and landing, ARAP on a coarse voxel mesh, backward Euler. Expected points: demo_arap.npz
# (python shots/golden/make_golden.py).
name: demo_arap
input: demo_anim.usdc
output: out/demo_arap.usdc
frames: [12, 22]
characters:
  - prim: /Demo/blob
    material: {model: arap, youngs_modulus: 2.0e4, poisson_ratio: 0.45, density: 1000}
    sim_mesh: {type: voxel, resolution: 6}
