"""Inference: the Python API, detection, media, prediction, ONNX.

Defaults of every inference entry point (``SnapPose3D.lift``, ``snappose3d predict`` and
``demo``): H = 20 hypotheses as in the paper, but K = 2 DDIM steps, not the paper's 20.
For the shipped x0-predicting model, MPJPE against K is flat or better down to K = 2 (the
README's sweep), the spread of the hypotheses tracks the error better at small K, and
K = 2 is ten times faster. ``snappose3d evaluate`` keeps the paper's K = 20 as its default.
"""
DEFAULT_HYPOTHESES = 20
DEFAULT_STEPS = 2
FALLBACK_FPS = 25.0  # the frame rate of a video whose container does not say (its mp4, viewer, motion files)
# People looked at in a frame by default: more than a street scene or a team holds; a crowd
# beyond it is counted (the detector's ``dropped``) and said.
DEFAULT_MAX_PEOPLE = 20
