"""Offline analysis of recorded experiments and identification of the model parameters. No ROS.

- ``prediction``  batch reduced-model prediction from sampled joints
- ``experiment``  bag -> arrays; alignment, per-cycle displacement, pose errors, joint tracking
- ``analyze``     the comparison of one experiment;  ``report``  PNG plots and Markdown
- ``identify``    least-squares fit of m, j, m0, j0 and joint zero offsets
- ``synthetic``   experiment bags written from arrays (tests, simulations)
"""
