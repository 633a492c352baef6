# @package _global_
# Fig. A1: descriptiveness heat maps of Spin Image, PFH and FPFH over the 19 basic shapes of the
# features9 objects (Appendix A). No exploration runs: `kind: descriptors`.
defaults:
  - override /db: features9
experiment:
  name: figA1
  kind: descriptors
  title: "Fig. A1: discriminative characteristics of the descriptors"
  normal_radius: 0.01     # Appendix A: 1 cm normals
  feature_radius: 0.015   # Appendix A: 1.5 cm descriptors
  paper:
    - "FPFH and Spin Images are comparable except in a few cases; FPFH separates curved cylinder sides, cylinder edges and spheres of different radii better than Spin Images."
    - "PFH and FPFH perform very similarly; FPFH is chosen (33 dimensions, much faster)."
