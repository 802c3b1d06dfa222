"""Every detection default, written once: the pipeline's request, the detector, the viewer, the API and the commands read them here."""

DEFAULT_N = 64  # grasps returned per prompt (the paper's protocol)
DEFAULT_SAMPLER = "ddim"
# DDIM steps. 10 (was 20; issue 33): on validation, delivered success 0.908 / 0.902 against 0.901 / 0.902 for DDIM-20
# (tabletop val, seeds 0 / 1), 0.798 / 0.777 against 0.792 / 0.771 (ga6d-style val), 0.542 against 0.529 (robot-style
# val, seed 0); delivered CR twin 0.01-0.04 lower. Sampling costs half (MODEL_CARD.md, "Latency").
DEFAULT_STEPS = 10
DEFAULT_W = 0.2  # the paper's negative guidance scale
DEFAULT_OVERSAMPLE = 4  # K: raw candidates per returned grasp (chosen on the validation folder, MODEL_CARD.md)
DEFAULT_GUIDANCE = "paper"  # the guidance form a checkpoint without its own choice uses (model.sampling.guidance)
# Each form's default (w, w_neg): its main scale and, where it has one, the separate negative strength.
# A checkpoint may record its own measured choice (config["sampling"]), which then wins.
GUIDANCE_SCALES: dict[str, tuple[float, float | None]] = {
    "paper": (DEFAULT_W, None),
    "cfg": (1.5, None),
    "composable": (1.0, 0.5),
    "perp": (1.0, 0.5),
    "where": (1.0, None),
}

# The bounds of one detection request, the same in the API, the viewer and the commands
# (model.sampling.pipeline.DetectRequest.check_bounds): a shared service must not be asked for 75 s of work.
MAX_GRASPS = 1024  # grasps returned per prompt
MAX_GRASPS_SHOWN = 256  # the viewer's slider: every returned gripper is drawn in the browser
MAX_GRASPS_LARGE = 16384  # the commands' --allow-large-n (a batch job on one's own machine)
MAX_STEPS = 200  # DDIM steps (T)
MAX_PROMPT = 300  # characters of a prompt or a negative prompt
MAX_NEGATIVES = 8
MAX_OVERSAMPLE = 8  # K
MAX_W = 10.0  # guidance scales w and w_neg
MAX_SEED = 2**31 - 1

# Grounding ("segment, then match", model.grounding): a prompt's object is found when the matcher gives its best
# proposal at least this probability; below it the grasps are still returned, marked as not on a found object.
GROUNDING_CONFIDENCE = 0.5
TARGET_PROMPT = "Grasp the object"  # the prompt of a detection on a pointed-at object when the user typed none
GROUNDING_ALTERNATIVES = 3  # runner-up proposals reported with each grounding
SAMPLE_ON_BEST_GUESS = True  # nothing matches: sample on the best proposal anyway (the grasps flagged), not the model's own
# of a detection on a grounded object (found or the best guess), the share of candidates drawn with the neutral
# TARGET_PROMPT (the anchor alone: on real clouds the words pull grasps off the object), the rest with the user's words
GROUNDED_NEUTRAL_SHARE = 0.5
