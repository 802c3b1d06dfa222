"""Detection: guidance forms, the diffusion sampler, a request resolved into a plan, the detector and the one detection pipeline.

Public names are re-exported lazily (``from model.sampling import X`` imports X's module on first use),
so importing one module of the package does not import the others."""

from model.exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "guidance": ('GuidanceForm', 'guidance_form', 'combine', 'negated_attention',),
    "diffusion": ('Cancelled', 'Schedule', 'ddpm_step', 'ddim_step', 'ddim_timesteps', 'sampler_times', 'generator_device', 'gaussian', 'BranchEmbeddings', 'branch_embeddings', 'GuidedEps', 'sample',),
    "plan": ('ModelTraits', 'DetectionPlan', 'DetectRequest', 'plan_detection', 'resolve_form', 'resolve_negatives', 'prompt_text',),
    "detector": ('Detection', 'EncodedScene', 'Progress', 'Detector',),
    "candidates": ('Candidates', 'sample_rounds',),
    "pipeline": ('Move', 'Verdicts', 'Delivery', 'SceneCache', 'check', 'apply_move', 'repair', 'repair_colliders', 'support', 'deliver_order', 'Pipeline', 'warm_up',),
    "default_checkpoint": ('resolve_checkpoint', 'load_detector',),
    "convert": ('load_official', 'check_schedule', 'convert_state_dict', 'convert_checkpoint',),
})
