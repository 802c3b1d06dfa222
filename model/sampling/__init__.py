"""Detection: guidance forms, the diffusion sampler, the detector and the one detection pipeline.

Public names are re-exported lazily (``from model.sampling import X`` imports X's module on first use),
so importing one module of the package does not import the others."""

from model.exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "guidance": ('GuidanceForm', 'guidance_form', 'combine', 'negated_attention',),
    "diffusion": ('Cancelled', 'Schedule', 'ddpm_step', 'ddim_step', 'ddim_timesteps', 'generator_device', 'gaussian', 'Guidance', 'guidance_embeddings', 'GuidedEps', 'sample',),
    "detector": ('Detection', 'EncodedScene', 'Progress', 'Detector',),
    "pipeline": ('Move', 'DetectRequest', 'Verdicts', 'Delivery', 'SceneCache', 'check', 'apply_move', 'repair', 'support', 'deliver_order', 'Pipeline', 'warm_up',),
    "default_checkpoint": ('resolve_checkpoint', 'load_detector',),
    "convert": ('load_official', 'check_schedule', 'convert_state_dict', 'convert_checkpoint',),
})
