"""What the camera sees: the camera model and line features (Eqs. 2, 3, 5), rendering,
segmentation, the per-frame row detector and feature noise. Imports only
:mod:`crowrow_env.sim`."""
