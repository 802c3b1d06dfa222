"""Scoring detections: the metrics, dataset evaluation, the model card's tables and the NPG analysis.

Public names are re-exported lazily (``from model.evaluation import X`` imports X's module on first use),
so importing one module of the package does not import the others."""

from model.exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "metrics": ('coverage_rate', 'earth_movers_distance', 'twin_distances', 'coverage_rate_twin', 'earth_movers_distance_twin', 'collision_free_rate', 'target_rate', 'mask_iou', 'confusion_rate', 'grasp_landing', 'grasp_success', 'success_rate', 'collision_breakdown',),
    "evaluate": ('final_noun', 'has_same_category_distractor', 'EvalPair', 'eval_pairs', 'EvalResult', 'detection_metrics', 'scene_masks',),
    "report_tables": ('Run', 'runs', 'run_all', 'markdown',),
    "npg_analysis": ('ObjectResult', 'NPGAnalysis', 'landing_counts', 'sample_npg_sets', 'embed_tsne', 'format_counts',),
})
