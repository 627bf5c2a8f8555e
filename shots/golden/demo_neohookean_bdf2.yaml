# Golden shot: the demo character with stable neo-Hookean, BDF2, mass damping and gravity,
# so that the golden set covers another material, integrator and the force terms.
# Expected points: demo_neohookean_bdf2.npz (python shots/golden/make_golden.py).
name: demo_neohookean_bdf2
input: demo_anim.usdc
output: out/demo_neohookean_bdf2.usdc
frames: [12, 22]
characters:
  - prim: /Demo/blob
    material: {model: neohookean, youngs_modulus: 3.0e4, poisson_ratio: 0.45, density: 1000}
    sim_mesh: {type: voxel, resolution: 5}
    integrator: bdf2
    damping: {mass: 0.5}
    gravity: true
