"""The networks: the PointNet++ scene encoder, the denoiser, the text encoders and the grasp evaluator.

Public names are re-exported lazily (``from model.network import X`` imports X's module on first use),
so importing one module of the package does not import the others."""

from model.exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "pointnet2": ('farthest_point_sample', 'ball_query', 'SetAbstractionMSG', 'PointNet2Encoder',),
    "network": ('SinusoidalTimeEmbedding', 'GraspEncoder', 'SceneContext', 'LGrasp6DNet', 'anchor_mode',),
    "text_encoder": ('TextEncoder', 'MiniLMEncoder', 'CLIPEncoder', 'CachedTextEncoder', 'default_cache_dir', 'get_text_encoder',),
    "reference_ops": ('fps_reference', 'square_distance_reference', 'ball_query_reference', 'set_abstraction_reference', 'encode_reference', 'predict_noise_reference',),
    "evaluator": ('EvaluatorConfig', 'patches', 'EvaluatorNet', 'GraspEvaluator',),
})
