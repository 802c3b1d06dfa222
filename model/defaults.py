"""Every detection default, written once: the pipeline's request, the detector, the viewer, the API and the commands read them here."""

DEFAULT_N = 64  # grasps returned per prompt (the paper's protocol)
DEFAULT_SAMPLER = "ddim"
DEFAULT_STEPS = 20  # DDIM steps: quality is flat from 10 on for the shipped checkpoint (MODEL_CARD.md, steps table)
DEFAULT_W = 0.2  # the paper's negative guidance scale
DEFAULT_OVERSAMPLE = 4  # K: raw candidates per returned grasp (chosen on the validation folder, MODEL_CARD.md)
