"""Inference: the Python API and ``predict`` (here), over ``detection`` (people, their 2D
joints, tracks) and ``outputs`` (what predict writes), which do not import each other.

Defaults of every inference entry point (``SnapPose3D.lift``, ``snappose3d predict`` and
``demo``): H = 20 hypotheses as in the paper, but K = 2 DDIM steps, not the paper's 20.
For the shipped x0-predicting model, MPJPE against K is flat or better down to K = 2 (the
README's sweep), the spread of the hypotheses tracks the error better at small K, and
K = 2 is ten times faster. ``snappose3d evaluate`` keeps the paper's K = 20 as its default.
"""
DEFAULT_HYPOTHESES = 20
# The shipped models by name (``SnapPose3D.load(name)``, the CLI's ``--model``), each
# weights/snappose3d_<name>.safetensors with its ONNX export (and, once trained, its
# deterministic twin) beside it: ``general``, the default, and ``large``, its recipe at d = 32,
# more accurate and 2 to 2.6 times slower (the README's "Which model").
SHIPPED_MODELS = ("general", "large")
DEFAULT_MODEL = "general"
DEFAULT_STEPS = 2
FALLBACK_FPS = 25.0  # the frame rate of a video whose container does not say (its mp4, viewer, motion files)
# People looked at in a frame by default: more than a street scene or a team holds; a crowd
# beyond it is counted (the detector's ``dropped``) and said.
DEFAULT_MAX_PEOPLE = 20
# Video frames lifted in one batch by default: on this project's 2-core machine a batch of 8
# lifts a pose in about 60 % of the time of one at a time (H = 20, K = 2), and the noise drawn
# per batch rather than per frame adds about 2 % to the acceleration error on Human3.6M clips
# with detector-like 2D (MPJPE unchanged).
DEFAULT_BATCH_FRAMES = 8
# A video's tracks that cover fewer frames (first to last lifted) are not exported as motion
# files by default, and said: at 30 fps a third of a second, a person glimpsed, not a motion.
DEFAULT_EXPORT_MIN_FRAMES = 10
